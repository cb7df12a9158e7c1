"""What the drivers need to know of the drives and buses they talk to, and nothing more.

The drivers are a leaf (as python-can's interfaces are): they import no configuration of the
daemon. The runtime builds a ``LinkSpec`` from its config (``safehrc.runtime.drives``); tests
and tools may build one directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class BusSpec:
    """python-can settings shared by every channel of the arm."""

    interface: str
    """python-can interface name: ``socketcan``, ``virtual``, ``udp_multicast``, ``lockstep``
    (ours: ``drivers.lockstep_bus``), …"""
    bitrate: int = 1_000_000
    """Arbitration bit rate [bit/s]."""
    fd: bool = False
    """CAN FD frames."""
    data_bitrate: int = 5_000_000
    """CAN FD data-phase bit rate [bit/s]."""
    receive_own_messages: bool = True
    """Own SYNC echoes cut the receive stream into cycles (late vs lost frames)."""


@dataclass(frozen=True)
class DriveSpec:
    """One joint's drive: its node, its channel and the joint's scaling."""

    name: str
    node_id: int
    channel: str
    counts_per_rev: int
    """Encoder counts per motor revolution."""
    gear_ratio: float
    """Motor revolutions per joint revolution."""
    rated_torque_nm: float
    """Motor rated torque 0x6076 [N·m]; joint torque = motor torque × gear ratio."""
    torque_limit_nm: float
    """Joint-side torque limit [N·m], set on the drive at setup."""
    sign: int = 1
    offset_rad: float = 0.0
    """Joint angle at encoder count 0 [rad]."""


@dataclass(frozen=True)
class ReactionSpec:
    """What every drive does on its own when the master cannot act, set up over SDO (CiA 402
    option codes, CiA 301 heartbeat consumer) and read back at setup."""

    quick_stop_option: int = 2
    """0x605A: 2 = quick stop ramp, then SWITCH ON DISABLED (power off: the brake)."""
    quick_stop_deceleration_rad_s2: float = 10.0
    """0x6085 at the joint [rad/s²]; the drive takes it in its acceleration unit at the motor."""
    fault_reaction_option: int = 2
    """0x605E: 2 = the quick stop ramp, then FAULT."""
    abort_connection_option: int = 3
    """0x6007: 3 = quick stop when the link to the master goes (NMT, heartbeat consumer)."""
    master_node_id: int = 127
    """The node id the master's heartbeat carries (0x700 + id)."""
    master_heartbeat_ms: int = 100
    """The master's producer heartbeat [ms], sent by the cycle; 0 = none (and no consumer)."""
    consumer_heartbeat_ms: int = 300
    """0x1016:01 on every drive: the master silent this long ⇒ the drive's own reaction."""
    brake_engage_ms: int | None = None
    """0x3158:01 (holding brake rise time) [ms]; None = as commissioned."""
    brake_release_ms: int | None = None
    """0x3158:02 (holding brake fall time) [ms]; None = as commissioned."""


@dataclass(frozen=True)
class TorqueSensorSpec:
    """Joint torque sensors wired to one analog input of every drive (``drivers.torque_sensor``):
    the object that carries the input's value, mapped into TPDO1 after the position, and each
    drive's calibration."""

    index: int = 0x3160
    """Object of the input's value (EPOS4: 0x3160 analog input properties)."""
    subindex: int = 1
    """Its sub-index (EPOS4: 1 = analog input 1 voltage, INTEGER16 [mV])."""
    nm_per_volt: tuple[float, ...] = ()
    """Per drive in joint order: joint torque [N·m] per volt at the input (the amplifier's
    calibration, its sign the wiring's)."""


@dataclass(frozen=True)
class LinkSpec:
    """The drives of one arm, in joint order, and how the link runs its cycle."""

    drives: tuple[DriveSpec, ...]
    bus: BusSpec
    period_s: float
    """Cycle period T [s]: one SYNC per period."""
    dcf: Path
    """Object dictionary (EDS/DCF) of the drives."""
    heartbeat_ms: int = 100
    """Producer heartbeat time 0x1017 set on every drive [ms]; 0 = none."""
    sdo_timeout_s: float = 0.5
    read_poll: bool = False
    """Busy-poll the bus for the TPDOs instead of blocking in the socket."""
    lockstep: bool = False
    """The simulated drives advance one period per SYNC (no SYNC echo needed)."""
    source: str = "<config>"
    """Where the spec came from, for error messages (a config file's path)."""
    reactions: ReactionSpec = ReactionSpec()
    """The drive-side half of the safe state (``drivers.setup``)."""
    torque_sensor: TorqueSensorSpec | None = None
    """The joint torque sensors in TPDO1; None = encoders only (TPDO1 as CST's)."""

    @property
    def n(self) -> int:
        return len(self.drives)

    def channels(self) -> tuple[str, ...]:
        """CAN channels in order of first use by the drives (one bus each)."""
        return tuple(dict.fromkeys(d.channel for d in self.drives))
