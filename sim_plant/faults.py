"""Scripted faults, indexed by SYNC cycle (deterministic: no clocks, no randomness).

Cycle k is the k-th SYNC; its TPDO carries q(k T). A time t_s maps to the first cycle whose
time is not before it: k = ⌈t_s / T⌉ (to within 1e-9 of a period, so 1.0 s at 1 ms is
cycle 1000, not 1001).

* ``drop_tpdo``: the node's TPDOs of cycles ⌈start/T⌉ … ⌈(start + duration)/T⌉ − 1 never
  reach the bus (the drive still latches; only the frames are lost). 2 ms from 1.0 s at 1 ms:
  cycles 1000 and 1001. ``duration_s`` None: lost from then on.
* ``delay_tpdo``: the node's TPDOs of the cycles of that span go out ``cycles`` SYNCs later,
  before that SYNC's own TPDOs (in order, as a drive that answers late would send them).
* ``drive_fault``: at cycle ⌈at/T⌉ the node's drive goes to FAULT and sends EMCY
  ``error_code``; the torque it applied over the period ending at that SYNC is kept, from the
  next period on it applies none (CiA 402 FAULT: power stage disabled).
* ``heartbeat_stop``: from cycle ⌈at/T⌉ on the node's heartbeat frames never reach the bus.
* ``nmt_reset``: at cycle ⌈at/T⌉ the node resets its communication (boot-up frame, then
  PRE-OPERATIONAL: no PDOs, communication objects back to their DCF values); the 402 side
  reacts as its abort connection option code 0x6007 says.
* ``error_frames`` / ``frame``: in each cycle of the span, ``per_cycle`` error frames (with the
  bus-off class if asked) or raw frames go out on the node's bus after the TPDOs — the
  frame-level injector (wrong DLC, unknown COB-IDs, foreign nodes, controller errors).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from safehrc.drivers.codec import CAN_ERR_BUSOFF, CAN_ERR_CRTL
from safehrc.sim_plant.scenario import FaultSpec

_FOREVER = math.inf


def cycle_at(t_s: float, period_s: float) -> int:
    """First SYNC cycle k with k T ≥ t_s (within round-off)."""
    return max(0, math.ceil(t_s / period_s - 1e-9))


@dataclass(frozen=True)
class InjectedFrame:
    """A frame the injector puts on ``node``'s bus (error frames: class bits in ``can_id``)."""

    node: int
    can_id: int
    data: bytes
    error: bool


class FaultSchedule:
    """Per-cycle questions about the scenario's faults (cheap: a few comparisons each)."""

    def __init__(self, specs: Sequence[FaultSpec], period_s: float) -> None:
        self.period_s = float(period_s)
        self._drops: dict[int, list[tuple[int, float]]] = {}
        self._delays: dict[int, list[tuple[int, float, int]]] = {}
        self._drive_faults: dict[int, list[tuple[int, int]]] = {}
        self._heartbeat_stop: dict[int, int] = {}
        self._nmt_resets: dict[int, list[int]] = {}
        self._injections: list[tuple[int, float, tuple[InjectedFrame, ...]]] = []
        for spec in specs:
            if spec.kind == "heartbeat_stop":
                assert spec.at_s is not None  # the scenario loader checked it
                first = cycle_at(spec.at_s, self.period_s)
                self._heartbeat_stop[spec.node] = min(
                    first, self._heartbeat_stop.get(spec.node, first)
                )
                continue
            if spec.kind == "nmt_reset":
                assert spec.at_s is not None
                self._nmt_resets.setdefault(cycle_at(spec.at_s, self.period_s), []).append(
                    spec.node
                )
                continue
            if spec.kind in ("error_frames", "frame"):
                assert spec.start_s is not None
                first = cycle_at(spec.start_s, self.period_s)
                end_inj: float = (
                    _FOREVER
                    if spec.duration_s is None
                    else cycle_at(spec.start_s + spec.duration_s, self.period_s)
                )
                self._injections.append((first, end_inj, (_frame_of(spec),) * spec.per_cycle))
                continue
            if spec.kind in ("drop_tpdo", "delay_tpdo"):
                if spec.start_s is None:
                    raise ValueError(f"{spec.kind} on node {spec.node} needs start_s")
                first = cycle_at(spec.start_s, self.period_s)
                end: float = (
                    _FOREVER
                    if spec.duration_s is None
                    else cycle_at(spec.start_s + spec.duration_s, self.period_s)
                )
                if spec.kind == "drop_tpdo":
                    self._drops.setdefault(spec.node, []).append((first, end))
                else:
                    self._delays.setdefault(spec.node, []).append((first, end, spec.cycles))
            else:
                if spec.at_s is None:
                    raise ValueError(f"drive_fault on node {spec.node} needs at_s")
                cycle = cycle_at(spec.at_s, self.period_s)
                self._drive_faults.setdefault(cycle, []).append((spec.node, spec.error_code))
        self._no_faults: list[tuple[int, int]] = []

    def tpdo_dropped(self, node: int, cycle: int) -> bool:
        """Whether node's TPDOs of this SYNC cycle are lost."""
        windows = self._drops.get(node)
        if windows is None:
            return False
        return any(first <= cycle < end for first, end in windows)

    def tpdo_delay(self, node: int, cycle: int) -> int:
        """How many SYNCs late node's TPDOs of this cycle go out (0: at once)."""
        windows = self._delays.get(node)
        if windows is None:
            return 0
        return max((d for first, end, d in windows if first <= cycle < end), default=0)

    def heartbeat_dropped(self, node: int, cycle: int) -> bool:
        """Whether node's heartbeat frames of this SYNC cycle are lost."""
        first = self._heartbeat_stop.get(node)
        return first is not None and cycle >= first

    def nmt_resets_at(self, cycle: int) -> list[int]:
        """Nodes that reset their communication at this SYNC cycle."""
        return self._nmt_resets.get(cycle, [])

    def injected_at(self, cycle: int) -> list[InjectedFrame]:
        """Frames to put on the buses in this SYNC cycle (after the TPDOs)."""
        out: list[InjectedFrame] = []
        for first, end, frames in self._injections:
            if first <= cycle < end:
                out.extend(frames)
        return out

    def drive_faults_at(self, cycle: int) -> list[tuple[int, int]]:
        """(node, EMCY error code) of every drive fault scheduled for this SYNC cycle."""
        return self._drive_faults.get(cycle, self._no_faults)

    def dropped_cycles(self, node: int, last_cycle: int) -> list[int]:
        """Every cycle ≤ last_cycle whose TPDOs of node are lost (for tests and reports)."""
        return [k for k in range(last_cycle + 1) if self.tpdo_dropped(node, k)]


def _frame_of(spec: FaultSpec) -> InjectedFrame:
    if spec.kind == "error_frames":
        # SocketCAN's error frame: class bits in the id, controller status in data[1]
        # (0x20 = CAN_ERR_CRTL_TX_PASSIVE); bus-off adds CAN_ERR_BUSOFF.
        can_id = CAN_ERR_CRTL | (CAN_ERR_BUSOFF if spec.bus_off else 0)
        return InjectedFrame(spec.node, can_id, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]), True)
    assert spec.cob_id is not None
    return InjectedFrame(spec.node, spec.cob_id, bytes.fromhex(spec.data), False)
