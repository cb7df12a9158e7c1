"""The drive link's counters (``drivers.link``): per drive, per link, and the EMCYs heard."""

from __future__ import annotations

from dataclasses import dataclass, field

from safehrc.drivers import codec


@dataclass
class DriveStats:
    """Counters per drive, updated by the cycle (never reset while running)."""

    tpdo_fresh: int = 0  # cycles whose TPDO answered that cycle's SYNC
    tpdo_missing: int = 0  # cycles without it by the read deadline (the observer predicts)
    tpdo_late: int = 0  # TPDOs that answered an older SYNC (arrived after its cycle)
    tpdo_lost: int = 0  # SYNCs never answered (lockstep, where that is certain)
    tpdo_unexpected: int = 0  # more TPDOs than SYNCs (a duplicate, or a foreign sender)
    emcy: int = 0
    heartbeats: int = 0


@dataclass(frozen=True)
class EmcyEvent:
    cycle: int
    node_id: int
    emcy: codec.Emcy


@dataclass
class LinkStats:
    frames_in: int = 0
    foreign_frames: int = 0  # frames that are not ours (other nodes, unknown COB-IDs)
    own_echo: int = 0  # our own RPDOs/NMT coming back (buses that loop back what we send)
    error_frames: int = 0
    bus_off: int = 0  # error frames with the bus-off class (CAN_ERR_BUSOFF, linux/can/error.h)
    sync_sent: int = 0
    sync_echo_missing: int = 0
    drives: list[DriveStats] = field(default_factory=list)
