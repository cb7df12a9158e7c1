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

One path for both modes, so that the cycle never waits for the GIL of a writer: the cycle
packs each frame into a fixed-size record of a single-producer single-consumer ring in shared
memory (``struct.pack_into``: no lock, no syscall; the data copied, as the link rewrites its
RPDO buffers every cycle); a writer *process* (``multiprocessing`` "spawn") polls the ring,
turns the records into ``can.Message`` and writes them with python-can's writer, at a low
CPU priority (``WRITER_NICE``): it writes in the time the cycle leaves (in lockstep, a ring
that fills makes the cycle wait for it, and what the ring holds at the end is written at
``close()``). A writer that
fails or dies is reported at ``close()`` (``summary()["writer_error"]``) and never stalls the
cycle (frames that find the ring full are then dropped and counted). The two modes differ in
what a full ring does and where timestamps come from:

* ``period_s`` given (lockstep, ``safehrc sim``): complete — a full ring makes the cycle wait
  for the writer (lockstep has no deadline) — and deterministic: timestamps are the simulated
  time, computed in the cycle: the SYNC that opens cycle k at (k − 1) T [s] (the daemon's
  ``t``), every later frame of the cycle 1 µs after the one before (their order on the bus),
  frames before the first SYNC (the setup) at 0. The same run gives the same trace.
* ``period_s`` None (realtime: ``safehrc run``, ``safehrc plant``): never blocks. A full ring
  drops the frame and counts it (``dropped``). Timestamps are the receive stamps of the bus
  (kernel time on SocketCAN) and the wall clock at ``send``.

Ring layout (``_Ring``): a header of u64 words — ``head`` (records written, stored by the
producer after the record), ``tail`` (records handed to the file's writer, stored by the
consumer after it copied the record out), the writer's state, the channel count — the channel
names (index → name, registered by ``LoggingBus`` before its first frame), the writer's error
text, then ``capacity`` records (``_RECORD``). The counters are aligned native u64 stores (one
machine store each, never torn). While running, the consumer reads records only up to the
head it saw one poll earlier, so a record it reads was complete a poll ago even on a CPU that
makes stores visible out of order; at the stop (set through a semaphore, a full barrier) it
reads up to the final head.
"""

from __future__ import annotations

import contextlib
import importlib.util
import multiprocessing
import os
import signal
import struct
import sys
import time
import types
from collections.abc import Iterator
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

import can

from safehrc.drivers import codec
from safehrc.errors import ConfigError

SUFFIXES = {".asc": "Vector ASC", ".blf": "Vector BLF", ".log": "candump -L", ".mf4": "ASAM MDF4"}
"""Trace formats by file suffix (python-can's writers)."""
QUEUE_FRAMES = 1 << 16
"""Frames the ring holds between the cycle and the writer (≈ 9 s of a 3-drive bus)."""
MAX_CHANNELS = 16
"""Channels one trace can name (the ring's channel table)."""
WRITER_JOIN_S = 30.0
"""How long ``close()`` waits for the writer process to write what the ring holds [s]."""
WRITER_NICE = 10
"""The writer process's niceness (SCHED_OTHER), taken once it has started: it writes in the
time the cycle leaves (a SCHED_FIFO cycle preempts it whatever its niceness), and a machine
busy with other work still gives it enough to start and to drain the ring at close."""
_ORDER_STEP_S = 1e-6
"""Lockstep: the time step between two frames of one cycle [s] (keeps their bus order)."""
_WRITER_POLL_S = 0.005
"""How often the writer process looks at the ring [s]."""
_FULL_WAIT_S = 0.001
"""Lockstep: how long the cycle sleeps between looks at a full ring's tail [s]."""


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


_RECORD = struct.Struct("<dIBBBB64s")
"""One ring record: timestamp [s] f8, arbitration id u4, flags u1 (``_FLAG_*``), dlc u1,
channel index u1, data length [bytes] u1, data (64 bytes, zero-padded)."""
_PACK_RECORD = _RECORD.pack_into
_FLAG_EXTENDED, _FLAG_REMOTE, _FLAG_ERROR, _FLAG_FD, _FLAG_BRS, _FLAG_RX = (
    1 << i for i in range(6)
)
_HEAD, _TAIL, _STATE, _CHANNEL_COUNT = range(4)
"""Header words (u64) of the ring."""
_HEADER_WORDS = 8
_CHANNEL_BYTES = 64
_ERROR_BYTES = 512
_STARTING, _WRITING, _FINISHED, _FAILED = range(4)
"""Writer process states (header word ``_STATE``)."""


class _Ring:
    """The shared-memory ring's views (module docstring: layout). Producer and consumer each
    map the same block; ``release()`` before the block is closed."""

    def __init__(self, shm: SharedMemory, capacity: int) -> None:
        buf = shm.buf
        assert buf is not None  # an open block
        self.capacity = capacity
        self.buf = buf
        self.words = buf[: 8 * _HEADER_WORDS].cast("Q")
        self._names_at = 8 * _HEADER_WORDS
        self._error_at = self._names_at + MAX_CHANNELS * _CHANNEL_BYTES
        self.records_at = self._error_at + _ERROR_BYTES

    @staticmethod
    def size(capacity: int) -> int:
        """Bytes of the shared block for ``capacity`` records."""
        head = 8 * _HEADER_WORDS + MAX_CHANNELS * _CHANNEL_BYTES + _ERROR_BYTES
        return head + capacity * _RECORD.size

    def set_channel(self, index: int, name: bytes) -> None:
        """Producer: name channel ``index`` (before any record that uses it)."""
        at = self._names_at + index * _CHANNEL_BYTES
        self.buf[at : at + _CHANNEL_BYTES] = name.ljust(_CHANNEL_BYTES, b"\0")
        self.words[_CHANNEL_COUNT] = index + 1

    def channels(self) -> list[str]:
        """Consumer: the channel names registered so far, by index."""
        names = []
        for index in range(self.words[_CHANNEL_COUNT]):
            at = self._names_at + index * _CHANNEL_BYTES
            names.append(bytes(self.buf[at : at + _CHANNEL_BYTES]).rstrip(b"\0").decode())
        return names

    def fail(self, error: str) -> None:
        """Consumer: record why the writer stopped (read by ``CanLog.close``)."""
        text = error.encode(errors="replace")[: _ERROR_BYTES - 1]
        self.buf[self._error_at : self._error_at + _ERROR_BYTES] = text.ljust(_ERROR_BYTES, b"\0")
        self.words[_STATE] = _FAILED

    def error(self) -> str:
        raw = bytes(self.buf[self._error_at : self._error_at + _ERROR_BYTES])
        return raw.rstrip(b"\0").decode(errors="replace")

    def release(self) -> None:
        self.words.release()


def _lower_priority(pid: int = 0, *, nice: bool = True) -> None:
    """Run ``pid`` (0: this process) under SCHED_OTHER, where the OS allows it (a process
    spawned by a SCHED_FIFO thread inherits its policy), and with ``nice`` at
    ``WRITER_NICE``: a writer that takes the time the realtime cycle leaves."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(pid, os.SCHED_OTHER, os.sched_param(0))
    if nice:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, pid, WRITER_NICE)


@contextlib.contextmanager
def _bare_main() -> Iterator[None]:
    """Hide the program's main module while a "spawn" process starts: the writer needs
    nothing of it (its target lives here), and a spawned process otherwise imports it again
    — a benchmark's or a test runner's main module makes the writer's start a heavy import,
    on the CPUs the cycle runs on, and one without a ``__main__`` guard would run."""
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


def _write_ring(
    shm_name: str,
    path: str,
    capacity: int,
    stop: Any,
    start_delay_s: float = 0.0,
) -> None:
    """The writer process: write every record of the ring to ``path`` with python-can's
    writer until ``stop`` is set, then what is left, then close the file.

    The daemon's stop signals (SIGINT from a terminal, SIGTERM to the service's group) are
    ignored: the parent stops this process through ``stop`` once its buses are shut, so the
    last frames are written; if the parent dies, what the ring holds is written and the
    process ends. ``start_delay_s`` (tests): wait that long, or until ``stop``, before writing.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _lower_priority()
    parent = os.getppid()
    shm = SharedMemory(name=shm_name)
    ring = _Ring(shm, capacity)
    try:
        _write_records(ring, path, stop, parent, start_delay_s)
    except BaseException as exc:  # reported to the parent, which logs it
        ring.fail(f"trace writer: {type(exc).__name__}: {exc}")
    finally:
        ring.release()
        shm.close()


def _write_records(ring: _Ring, path: str, stop: Any, parent: int, start_delay_s: float) -> None:
    """The writer's loop: every ``_WRITER_POLL_S`` the records up to the previous poll's head
    (module docstring), each as a ``can.Message`` to the file's writer, ``tail`` advanced per
    record so the producer gets the slot back at once; at the stop or the parent's death, the
    rest up to the final head."""
    if start_delay_s > 0:
        stop.wait(start_delay_s)
    writer = can.Logger(path)
    words, buf, capacity, base = ring.words, ring.buf, ring.capacity, ring.records_at
    ring.words[_STATE] = _WRITING
    names: list[str] = []
    tail = words[_TAIL]
    seen = tail  # the head at the previous poll: records below it are complete
    try:
        while True:
            stopping = stop.is_set() or os.getppid() != parent
            head = words[_HEAD]
            end = head if stopping else seen
            while tail < end:
                stamp, cob, flags, dlc, index, length, data = _RECORD.unpack_from(
                    buf, base + (tail % capacity) * _RECORD.size
                )
                if index >= len(names):
                    names = ring.channels()
                writer.on_message_received(
                    can.Message(
                        timestamp=stamp,
                        arbitration_id=cob,
                        is_extended_id=bool(flags & _FLAG_EXTENDED),
                        is_remote_frame=bool(flags & _FLAG_REMOTE),
                        is_error_frame=bool(flags & _FLAG_ERROR),
                        is_fd=bool(flags & _FLAG_FD),
                        bitrate_switch=bool(flags & _FLAG_BRS),
                        dlc=dlc,
                        data=data[:length],
                        is_rx=bool(flags & _FLAG_RX),
                        channel=names[index] if index < len(names) else str(index),
                        check=False,
                    )
                )
                tail += 1
                words[_TAIL] = tail
            if stopping:
                break
            seen = head
            time.sleep(_WRITER_POLL_S)
    finally:
        writer.stop()
    words[_STATE] = _FINISHED


class CanLog:
    """One trace file, its ring and its writer process (module docstring). ``close()`` writes
    what is left and closes the file."""

    def __init__(
        self,
        path: str | Path,
        *,
        period_s: float | None = None,
        capacity: int = QUEUE_FRAMES,
        start_delay_s: float = 0.0,
    ) -> None:
        """``capacity``: frames the ring holds. ``start_delay_s`` (tests): the writer process
        starts writing that long after it starts (a ring that fills)."""
        self.path = check_log_path(path)
        self.period_s = period_s
        self.capacity = capacity
        self.lossless = period_s is not None
        self.dropped = 0
        """Frames dropped on a full ring (realtime; lockstep waits instead, and drops only
        once the writer has failed or died)."""
        self.written: int | None = None
        """Frames the writer wrote, known after ``close()``."""
        self.writer_error: str | None = None
        """Why the writer did not write everything (after ``close()``), or None."""
        self._channels: dict[str, int] = {}
        self._closed = False
        self._cycle = 0  # lockstep: cycles opened by a SYNC
        self._in_cycle = 0  # lockstep: frames since the cycle's first SYNC
        self._after_sync = False
        self._start_process(start_delay_s)

    def _start_process(self, start_delay_s: float) -> None:
        """Open (and close) the file here, so that a file that cannot be written is a
        ConfigError before any bus opens; then the ring and the writer process (started
        without the program's main module: ``_bare_main``)."""
        try:
            can.Logger(str(self.path)).stop()
        except (OSError, ValueError, ImportError) as exc:
            raise ConfigError(
                str(self.path), "--can-log", "a trace file that can be written", str(exc)
            ) from None
        self._shm = SharedMemory(create=True, size=_Ring.size(self.capacity))
        self._ring = _Ring(self._shm, self.capacity)
        self._buf, self._words = self._ring.buf, self._ring.words  # the cycle's views
        self._records_at = self._ring.records_at
        # Touch every page of the records now: their first touch is then not in the cycle.
        self._buf[self._records_at :] = bytes(len(self._buf) - self._records_at)
        self._head = 0
        context = multiprocessing.get_context("spawn")  # the daemon has threads: no fork
        self._stop_event = context.Event()
        self._process = context.Process(
            target=_write_ring,
            args=(
                self._shm.name,
                str(self.path),
                self.capacity,
                self._stop_event,
                start_delay_s,
            ),
            name="can-log-writer",
            daemon=True,
        )
        try:
            with _bare_main():
                self._process.start()
        except BaseException:
            self._ring.release()
            self._shm.close()
            self._shm.unlink()
            raise
        assert self._process.pid is not None
        # at once out of an inherited SCHED_FIFO; its niceness it takes itself once started
        _lower_priority(self._process.pid, nice=False)

    @property
    def frames(self) -> int:
        """Frames handed to the log (written or in the ring to be): the ring's head."""
        return self._head

    def register(self, channel: str) -> int:
        """The index of ``channel`` in this trace (new ones registered: call before the
        channel's first frame, e.g. when its bus opens). ValueError for more than
        ``MAX_CHANNELS`` channels or a name over 63 bytes."""
        index = self._channels.get(channel)
        if index is not None:
            return index
        index = len(self._channels)
        name = channel.encode()
        if index >= MAX_CHANNELS or len(name) >= _CHANNEL_BYTES:
            raise ValueError(
                f"trace channel {channel!r}: at most {MAX_CHANNELS} channels of up to "
                f"{_CHANNEL_BYTES - 1} bytes"
            )
        self._ring.set_channel(index, name)
        self._channels[channel] = index
        return index

    def record(self, msg: can.Message, is_rx: bool, channel: str) -> None:
        """One frame of ``channel`` (registered on first use) into the ring: ``record_at``."""
        self.record_at(msg, is_rx, self.register(channel))

    def record_at(self, msg: can.Message, is_rx: bool, index: int) -> None:
        """One frame of the registered channel ``index`` into the ring, then the head (called
        by ``LoggingBus`` in the cycle: no lock, no syscall, no I/O). Lockstep: the simulated
        time (no clock), and a full ring waits for the writer; realtime: the bus's or the
        wall clock's time, and a full ring drops and counts."""
        if self.lossless:
            stamp = self._lockstep_time(msg.arbitration_id == codec.SYNC_COB_ID and not is_rx)
        else:
            stamp = msg.timestamp if is_rx and msg.timestamp else time.time()
        head = self._head
        words = self._words
        if self._closed or (head - words[_TAIL] >= self.capacity and not self._wait_for_space()):
            self.dropped += 1
            return
        data = msg.data
        _PACK_RECORD(
            self._buf,
            self._records_at + (head % self.capacity) * _RECORD.size,
            stamp,
            msg.arbitration_id,
            msg.is_extended_id
            | msg.is_remote_frame << 1
            | msg.is_error_frame << 2
            | msg.is_fd << 3
            | msg.bitrate_switch << 4
            | is_rx << 5,
            msg.dlc,
            index,
            len(data),
            data,
        )
        head += 1
        self._head = head
        words[_HEAD] = head

    def _wait_for_space(self) -> bool:
        """A full ring: lockstep waits until the writer frees a slot (True), or until it
        fails or dies (False: the frame is dropped); realtime never waits (False)."""
        if not self.lossless:
            return False
        words, full = self._ring.words, self._head - self.capacity
        while words[_TAIL] <= full:
            if words[_STATE] == _FAILED or not self._process.is_alive():
                return False
            time.sleep(_FULL_WAIT_S)
        return True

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

    def close(self) -> None:
        """Stop the writer process, wait for it to write what the ring holds and close the
        file (``WRITER_JOIN_S``, then it is terminated), note a writer that failed or died in
        ``writer_error``, free the ring (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop_event.set()
        process = self._process
        process.join(WRITER_JOIN_S)
        if process.is_alive():
            process.terminate()
            process.join(1.0)
            self.writer_error = (
                f"trace writer still writing after {WRITER_JOIN_S:g} s: stopped, "
                "the trace misses its last frames"
            )
        ring = self._ring
        self.written = ring.words[_TAIL]
        state = ring.words[_STATE]
        if state == _FAILED:
            self.writer_error = ring.error()
        elif state != _FINISHED and self.writer_error is None:
            self.writer_error = (
                f"trace writer process ended early (exit code {process.exitcode}): "
                f"{self.written} of {self.frames} frames written"
            )
        ring.release()
        self._shm.close()
        self._shm.unlink()

    def summary(self) -> dict[str, Any]:
        """What went into the trace: file, format, frames handed to it, frames dropped on a
        full ring, frames written (after ``close()``), the writer's error or None."""
        return {
            "file": str(self.path),
            "format": SUFFIXES[self.path.suffix.lower()],
            "frames": self.frames,
            "dropped": self.dropped,
            "written": self.written,
            "writer_error": self.writer_error,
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
        self._index = log.register(channel)
        self._periodic = False  # a kernel-produced SYNC: logged from its echo

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.bus.send(msg, timeout)
        self.log.record_at(msg, False, self._index)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        msg = self.bus.recv(timeout)
        if msg is not None:
            if msg.is_rx:
                self.log.record_at(msg, True, self._index)
            elif self._periodic and msg.arbitration_id == codec.SYNC_COB_ID:
                self.log.record_at(msg, False, self._index)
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
