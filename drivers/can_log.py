"""Bus traces: every frame a process sends and receives, written by python-can's own writers.

``CanLog(path)`` picks python-can's writer by the file's suffix (``can.Logger``: ``.asc``
Vector ASCII, ``.blf`` Vector binary, ``.log`` SocketCAN candump ``-L``, ``.mf4`` ASAM MDF
through asammdf); there is no writer of ours. ``LoggingBus`` wraps one opened bus
(``drivers.bus.open_buses(..., can_log=...)``) and hands the log every frame given to ``send``
(``is_rx`` False) and every frame ``recv`` returns (``is_rx`` True), with ``channel`` the
bus's channel name as the config spells it. A bus that echoes what it sends
(``receive_own_messages``: SocketCAN and python-can's virtual mark the echo ``is_rx`` False)
does not log the echo again: a frame sent by the logging side appears once — except a SYNC
produced by the kernel's broadcast manager (``send_periodic``), which never passes ``send``
and is logged from its echo as sent.

Two policies, one queue: the cycle only appends a small tuple (the frame's fields, its data
copied: the link rewrites its RPDO buffers every cycle); a writer thread turns them into
``can.Message`` and writes them.

* ``period_s`` given (lockstep, ``safehrc sim``): complete — a full queue makes the cycle wait
  for the writer (lockstep has no deadline) — and deterministic: timestamps are the simulated
  time, the SYNC that opens cycle k at (k − 1) T [s] (the daemon's ``t``), every later frame
  of the cycle 1 µs after the one before (their order on the bus), frames before the first
  SYNC (the setup) at 0. The same run gives the same trace.
* ``period_s`` None (realtime: ``safehrc run``, ``safehrc plant``): never blocks — a full queue
  drops the frame and counts it (``dropped``); timestamps are the receive stamps of the bus
  (kernel time on SocketCAN) and the wall clock at ``send``.
"""

from __future__ import annotations

import importlib.util
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import can

from safehrc.drivers import codec
from safehrc.errors import ConfigError

SUFFIXES = {".asc": "Vector ASC", ".blf": "Vector BLF", ".log": "candump -L", ".mf4": "ASAM MDF4"}
"""Trace formats by file suffix (python-can's writers)."""
QUEUE_FRAMES = 1 << 16
"""Frames the queue holds between the cycle and the writer thread (≈ 9 s of a 3-drive bus)."""
_ORDER_STEP_S = 1e-6
"""Lockstep: the time step between two frames of one cycle [s] (keeps their bus order)."""
_WRITER_WAKE_S = 0.01
_WRITER_BATCH = 16
"""Frames the writer converts and writes before it lets the GIL go (``time.sleep(0)``): a
thread that waits for the GIL gets it only after the 5 ms switch interval otherwise, and the
realtime cycle would wait that long."""


def check_log_path(path: str | Path, option: str = "--can-log") -> Path:
    """The trace file to write, checked before any bus is opened: a known suffix, a writable
    folder, asammdf installed for ``.mf4`` (ConfigError naming the file otherwise)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        formats = ", ".join(SUFFIXES)
        raise ConfigError(
            str(path), option, f"a trace file ending in {formats}", suffix or path.name
        )
    if suffix == ".mf4" and importlib.util.find_spec("asammdf") is None:
        raise ConfigError(
            str(path), option, "asammdf installed for .mf4 (pip install asammdf) or another suffix"
        )
    if not path.parent.is_dir():
        raise ConfigError(str(path), option, "a file in an existing folder", str(path.parent))
    return path


class CanLog:
    """One trace file and its writer thread (module docstring). ``close()`` flushes it."""

    def __init__(
        self, path: str | Path, *, period_s: float | None = None, capacity: int = QUEUE_FRAMES
    ) -> None:
        self.path = check_log_path(path)
        try:
            self._writer = can.Logger(str(self.path))
        except (OSError, ValueError, ImportError) as exc:
            raise ConfigError(
                str(self.path), "--can-log", "a trace file that can be written", str(exc)
            ) from None
        self.period_s = period_s
        self.capacity = capacity
        self.lossless = period_s is not None
        self.frames = 0
        """Frames handed to the log (written or queued to be)."""
        self.dropped = 0
        """Frames dropped on a full queue (realtime only; lockstep waits instead)."""
        self._queue: deque[tuple[Any, ...]] = deque()
        self._space = threading.Event()
        self._cycle = 0  # lockstep: cycles opened by a SYNC
        self._in_cycle = 0  # lockstep: frames since the cycle's first SYNC
        self._after_sync = False
        self._stop = False
        self._thread = threading.Thread(target=self._drain_forever, name="can-log", daemon=True)
        self._thread.start()

    def record(self, msg: can.Message, is_rx: bool, channel: str) -> None:
        """Queue one frame (called by ``LoggingBus`` in the cycle: no I/O, no clock in
        lockstep)."""
        if self.lossless:
            stamp = self._lockstep_time(msg.arbitration_id == codec.SYNC_COB_ID and not is_rx)
            queue = self._queue
            while len(queue) >= self.capacity:
                self._space.clear()
                self._space.wait(_WRITER_WAKE_S)
        else:
            if len(self._queue) >= self.capacity:
                self.dropped += 1
                return
            stamp = msg.timestamp if is_rx and msg.timestamp else time.time()
        self.frames += 1
        self._queue.append(
            (
                stamp,
                msg.arbitration_id,
                msg.is_extended_id,
                msg.is_remote_frame,
                msg.is_error_frame,
                msg.is_fd,
                msg.bitrate_switch,
                msg.dlc,
                bytes(msg.data),
                is_rx,
                channel,
            )
        )

    def _lockstep_time(self, own_sync: bool) -> float:
        """Simulated time of the next frame (module docstring)."""
        assert self.period_s is not None
        if own_sync and not self._after_sync:  # the first SYNC of a cycle (one per bus)
            self._cycle += 1
            self._in_cycle = 0
        self._after_sync = own_sync
        if self._cycle == 0:
            return 0.0
        stamp = (self._cycle - 1) * self.period_s + self._in_cycle * _ORDER_STEP_S
        self._in_cycle += 1
        return stamp

    def _drain(self, batch: int | None = None) -> None:
        """Write queued frames: all of them, or in batches of ``batch`` with the GIL let go
        between two."""
        queue, writer = self._queue, self._writer
        done = 0
        while queue:
            done += 1
            if batch is not None and done % batch == 0:
                time.sleep(0)
            (stamp, cob, ext, rtr, err, fd, brs, dlc, data, is_rx, channel) = queue.popleft()
            writer.on_message_received(
                can.Message(
                    timestamp=stamp,
                    arbitration_id=cob,
                    is_extended_id=ext,
                    is_remote_frame=rtr,
                    is_error_frame=err,
                    is_fd=fd,
                    bitrate_switch=brs,
                    dlc=dlc,
                    data=data,
                    is_rx=is_rx,
                    channel=channel,
                    check=False,
                )
            )
            self._space.set()

    def _drain_forever(self) -> None:
        while not self._stop:
            self._drain(None if self.lossless else _WRITER_BATCH)  # lockstep: no deadline
            time.sleep(_WRITER_WAKE_S)

    def close(self) -> None:
        """Write what is queued and close the file (idempotent)."""
        if self._stop:
            return
        self._stop = True
        self._thread.join()
        self._drain()
        self._writer.stop()

    def summary(self) -> dict[str, Any]:
        """What went into the trace: file, format, frames written, frames dropped."""
        return {
            "file": str(self.path),
            "format": SUFFIXES[self.path.suffix.lower()],
            "frames": self.frames,
            "dropped": self.dropped,
        }

    def __enter__(self) -> CanLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LoggingBus(can.BusABC):
    """A bus that hands every frame it sends or receives to a ``CanLog`` (module docstring);
    everything else is the wrapped bus's. ``channel`` is the name logged with each frame."""

    def __init__(self, bus: can.BusABC, log: CanLog, channel: str) -> None:
        self.bus = bus  # before BusABC's __init__, which sets (here: passes on) the filters
        super().__init__(channel=channel)
        self.log = log
        self.channel_info = f"{bus.channel_info} (logged to {log.path.name})"
        self._logged_channel = channel
        self._periodic = False  # a kernel-produced SYNC: logged from its echo

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.bus.send(msg, timeout)
        self.log.record(msg, False, self._logged_channel)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        msg = self.bus.recv(timeout)
        if msg is not None:
            if msg.is_rx:
                self.log.record(msg, True, self._logged_channel)
            elif self._periodic and msg.arbitration_id == codec.SYNC_COB_ID:
                self.log.record(msg, False, self._logged_channel)
        return msg

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True  # not reached: recv is overridden

    def _send_periodic_internal(
        self,
        msgs: Any,
        period: float,
        duration: float | None = None,
        autostart: bool = True,
        modifier_callback: Any = None,
    ) -> Any:
        self._periodic = True
        return self.bus.send_periodic(
            msgs,
            period,
            duration,
            store_task=False,
            autostart=autostart,
            modifier_callback=modifier_callback,
        )

    def set_filters(self, filters: Any = None) -> None:
        self.bus.set_filters(filters)

    @property
    def protocol(self) -> Any:
        return self.bus.protocol

    @property
    def state(self) -> can.BusState:
        return self.bus.state

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        self.bus.state = new_state

    def fileno(self) -> int:
        return self.bus.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.bus.shutdown()
