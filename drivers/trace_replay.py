"""A recorded bus trace played back to the drive link, one cycle per SYNC (``safehrc replay``).

``read_trace`` reads a trace with python-can's readers (``can.LogReader`` by suffix).
``TraceCycles`` cuts it as the daemon's cycle cuts the bus: a cycle opens with the master's
SYNC (one per bus, sent back to back; a run of SYNC frames is one cycle), and every frame until
the next SYNC is that cycle's; frames before the first SYNC are the setup (NMT, SDO), which the
replay skips as the daemon drains them. Each cycle's frames are routed by COB-ID, whatever the
direction or channel the trace gives them (a ``candump`` log marks neither): the master's RPDOs
give the torque that was applied, every other frame (TPDOs, heartbeats, EMCY, SDO answers,
foreign frames) goes to the bus of its node's channel, where ``DriveLink.collect`` reads it as
it reads a live bus.

``ReplayLink`` is the ``DriveLink`` of the config over ``PlaybackBus`` es: the same decode,
accounting and CiA 402 state tracking; ``write`` sends nothing and takes the cycle's target
torque from the recorded RPDOs (a drive without one this cycle keeps its last target, as a
drive does), so ``applied_torque_nm`` is the torque the recorded master sent.

A trace of another arm is refused (``TraceError``): no SYNC, none of the config's TPDOs, or
TPDOs/RPDOs of another length than the config's PDO layout. Gaps are counted: cycles without a
drive's TPDO (the link's ``tpdo_missing``) or RPDO (``rpdo_missing``), and SYNC intervals
longer than 1.5 periods (``sync_gaps``, from the trace's timestamps).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path

import can
import numpy as np

from safehrc.drivers import codec
from safehrc.drivers.can_log import SUFFIXES
from safehrc.drivers.link import DriveLink
from safehrc.drivers.spec import LinkSpec
from safehrc.errors import ConfigError


class TraceError(ConfigError):
    """A trace that cannot be replayed on this config (unreadable, another arm's)."""


def read_trace(path: Path) -> list[can.Message]:
    """Every frame of a trace file, in file order (TraceError if unreadable)."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise TraceError(str(path), "", f"a trace file ending in {', '.join(SUFFIXES)}", suffix)
    if not path.is_file():
        raise TraceError(str(path), "", "an existing trace file", "no such file")
    try:
        return list(can.LogReader(str(path)))
    except (OSError, ValueError, ImportError, can.CanError) as exc:
        raise TraceError(str(path), "", "a trace python-can reads", str(exc)) from None


class PlaybackBus(can.BusABC):
    """A bus whose ``recv`` returns the frames queued by ``TraceCycles.play``; ``send`` drops."""

    def __init__(self, channel: str) -> None:
        super().__init__(channel=channel)
        self.channel_info = f"trace playback {channel}"
        self.queue: deque[can.Message] = deque()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass  # the recorded master sent its own frames

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self.queue.popleft() if self.queue else None), False


class TraceCycles:
    """A trace cut into the daemon's cycles and checked against the config's drives."""

    def __init__(self, messages: Sequence[can.Message], link: DriveLink, source: str) -> None:
        spec = link.spec
        self.source = source
        self.period_s = spec.period_s
        self.tpdo_size = {layout.cob_id: layout.size for layout in link.tpdo}
        self.rpdo_joint = {layout.cob_id: j for j, layout in enumerate(link.rpdo)}
        self.rpdo_size = {layout.cob_id: layout.size for layout in link.rpdo}
        channel_of_node = {d.node_id: d.channel for d in spec.drives}
        first_channel = spec.drives[0].channel
        self.setup_frames = 0
        self.cycles: list[tuple[list[tuple[str, can.Message]], dict[int, bytes]]] = []
        self.sync_times: list[float] = []
        own = {codec.NMT_COB_ID, codec.HEARTBEAT_BASE + spec.reactions.master_node_id}
        seen_tpdo: set[int] = set()
        other_tpdo: set[int] = set()
        after_sync = False
        for msg in messages:
            cob = msg.arbitration_id
            if msg.is_extended_id or msg.is_error_frame:
                cob = -1
            if cob == codec.SYNC_COB_ID:
                if not after_sync:
                    self.cycles.append(([], {}))
                    self.sync_times.append(float(msg.timestamp))
                after_sync = True
                continue
            after_sync = False
            if not self.cycles:
                self.setup_frames += 1
                continue
            frames, rpdos = self.cycles[-1]
            if cob in self.rpdo_joint:
                self._check_size(cob, msg, self.rpdo_size[cob], "RPDO")
                rpdos[self.rpdo_joint[cob]] = bytes(msg.data)
                continue
            if cob in own:
                continue
            kind, node_id, _ = codec.classify(cob) if cob >= 0 else (codec.FrameKind.UNKNOWN, 0, 0)
            if cob in self.tpdo_size:
                self._check_size(cob, msg, self.tpdo_size[cob], "TPDO")
                seen_tpdo.add(cob)
            elif kind is codec.FrameKind.TPDO:
                other_tpdo.add(node_id)
            frames.append((channel_of_node.get(node_id, first_channel), msg))
        if not self.cycles:
            raise TraceError(
                source, "", "a CANopen master's trace with SYNC (0x080) frames", "no SYNC"
            )
        missing = sorted(set(self.tpdo_size) - seen_tpdo)
        if missing:
            nodes = [cob - 0x180 for cob in missing]
            found = f"TPDOs of nodes {sorted(other_tpdo)}" if other_tpdo else "none"
            raise TraceError(
                source,
                "",
                f"TPDO1 of the config's nodes {nodes} (another arm's trace, or other node IDs?)",
                found,
            )

    def _check_size(self, cob: int, msg: can.Message, size: int, what: str) -> None:
        if len(msg.data) != size:
            raise TraceError(
                self.source,
                "",
                f"{what} 0x{cob:03X} of {size} data bytes (the config's PDO layout)",
                f"{len(msg.data)} bytes",
            )

    def sync_gaps(self) -> int:
        """SYNC intervals longer than 1.5 periods (by the trace's timestamps)."""
        if len(self.sync_times) < 2:
            return 0
        gaps = np.diff(np.asarray(self.sync_times))
        return int(np.count_nonzero(gaps > 1.5 * self.period_s))

    def play(self, k: int, buses: Mapping[str, PlaybackBus]) -> dict[int, bytes]:
        """Queue cycle ``k``'s frames (0-based) on their buses; its RPDO payloads by joint."""
        frames, rpdos = self.cycles[k]
        for channel, msg in frames:
            buses[channel].queue.append(msg)
        return rpdos


class ReplayLink(DriveLink):
    """The config's ``DriveLink`` fed by a trace (module docstring)."""

    def __init__(self, spec: LinkSpec, messages: Sequence[can.Message], source: str) -> None:
        self.playback = {ch: PlaybackBus(ch) for ch in spec.channels()}
        super().__init__(spec, self.playback)
        try:
            self.trace = TraceCycles(messages, self, source)
        except BaseException:
            self.close()
            raise
        self.rpdo_missing = [0] * self.n
        """Cycles without the drive's RPDO in the trace (its last target held)."""
        self._rpdos: dict[int, bytes] = {}
        self._played = 0  # cycles of the trace on the buses (the trace is the clock's plant)

    def configure(self) -> None:
        """Nothing to set up: the recorded master did."""

    def start(self) -> None:
        pass

    def stop_nmt(self) -> None:
        pass

    def pump(self) -> int:
        """The lockstep clock's plant step after the SYNC: the trace's next cycle onto the
        buses (``runtime.clock.LockstepClock``); returns its frames."""
        self._rpdos = self.trace.play(self._played, self.playback)
        self._played += 1
        return sum(len(bus.queue) for bus in self.playback.values())

    def serve(self, timeout: float) -> int:
        return self.pump()

    def write(self, tau_nm: np.ndarray) -> None:
        """The recorded RPDOs' controlword and target torque; the daemon's ``tau_nm`` is not
        sent (nothing is)."""
        for j in range(self.n):
            data = self._rpdos.get(j)
            if data is None:
                self.rpdo_missing[j] += 1
                continue
            controlword, permille = self.rpdo[j].struct.unpack_from(data)
            self.controlword[j] = controlword
            self.torque_permille[j] = permille

    def close(self) -> None:
        for bus in self.playback.values():
            bus.shutdown()
