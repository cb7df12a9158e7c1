"""The configuration's sections: every key declared once, with its type, default, unit, bounds
and meaning (``schema.param``), in frozen dataclasses (DESIGN.md, "Daemon config").
docs/configuration.md is generated from these declarations (``safehrc docs config``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from safehrc.codes import FaultKind
from safehrc.config.algorithms import (
    ConstraintsConfig,
    ControllerConfig,
    ObserverConfig,
)
from safehrc.schema import param

PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""Repository root (service/..): relative paths in shipped configs resolve against it."""


@dataclass(frozen=True)
class UrdfRobot:
    urdf: str = param(doc="path to a URDF file, relative to the config file's directory")


@dataclass(frozen=True)
class BusConfig:
    interface: str = param(
        "virtual",
        doc="python-can interface: socketcan, virtual, udp_multicast; lockstep (in-process, "
        "frames shared: safehrc sim)",
    )
    channel: str = param("safehrc", doc="python-can channel, e.g. can0, vcan0")
    bitrate: int = param(
        1_000_000,
        units="bit/s",
        gt=0,
        le=1_000_000,
        doc="arbitration bit rate (classic CAN: 1 Mbit/s)",
    )
    fd: bool = param(False, doc="CAN FD frames")
    data_bitrate: int = param(5_000_000, units="bit/s", gt=0, doc="CAN FD data phase")
    receive_own_messages: bool = param(
        True, doc="own SYNC echoes delimit cycles in the receive stream (late vs lost frames)"
    )


@dataclass(frozen=True)
class JointConfig:
    name: str = param(doc="joint name")
    node_id: int = param(ge=1, le=127, doc="CANopen node id of the joint's drive")
    counts_per_rev: int = param(gt=0, units="counts/rev", doc="encoder counts per motor rev")
    gear_ratio: float = param(gt=0, doc="motor revolutions per joint revolution")
    rated_torque_nm: float = param(gt=0, units="N·m", doc="motor rated torque (0x6076)")
    torque_limit_nm: float = param(gt=0, units="N·m", doc="joint-side torque limit (0x6072)")
    rotor_inertia_kgm2: float = param(
        0.0,
        units="kg·m²",
        ge=0,
        le=0.01,
        doc="motor-side inertia of the drive train (rotor + gear input, from the datasheets); "
        "the model's armature is rotor_inertia_kgm2 × gear_ratio² on M's diagonal",
    )
    sign: int = param(
        1,
        check=lambda v: None if v in (1, -1) else "1 or -1",
        doc="direction of the joint angle against the encoder count",
    )
    offset_rad: float = param(0.0, units="rad", doc="joint angle at encoder count 0")
    channel: str | None = param(None, doc="CAN channel of this drive if not bus.channel")


@dataclass(frozen=True)
class LoopConfig:
    rate_hz: float = param(
        1000.0, units="Hz", gt=0, le=4000, doc="cycle rate: one SYNC per 1/rate_hz"
    )
    clock: Literal["realtime", "lockstep"] = param(
        "realtime",
        doc="realtime: absolute deadlines on CLOCK_MONOTONIC; lockstep: the simulated drives "
        "advance one period per SYNC (safehrc sim sets it)",
    )
    sync: Literal["loop", "periodic"] = param(
        "loop",
        doc="loop: SYNC sent by the cycle at absolute deadlines; periodic: python-can's "
        "send_periodic (the kernel broadcast manager on SocketCAN), cycle paced by its echo",
    )
    read_deadline_us: float = param(
        700.0, units="µs", gt=0, doc="TPDOs later than this after SYNC are late (held)"
    )
    spin_us: float = param(
        0.0,
        units="µs",
        ge=0,
        doc="sync: loop: sleep to this long before each deadline, then busy-wait to it (wake "
        "latency ≈ 0 for that share of a core; 0 = sleep all the way)",
    )
    read_poll: bool = param(
        False,
        doc="busy-poll the bus for the TPDOs up to read_deadline_us instead of blocking in the "
        "socket (the cycle's CPU stays awake between SYNC and the last TPDO; sync: periodic "
        "still blocks for the SYNC echo)",
    )
    duration_s: float | None = param(None, units="s", gt=0, doc="stop after this (run only)")


@dataclass(frozen=True)
class RealtimeConfig:
    priority: int = param(80, ge=1, le=99, doc="SCHED_FIFO priority of the cycle")
    cpu_affinity: tuple[int, ...] = param((), ge=0, doc="CPUs for the cycle; empty = no change")
    lock_memory: bool = param(True, doc="mlockall(MCL_CURRENT|MCL_FUTURE)")
    freeze_gc: bool = param(True, doc="gc.freeze() and gc.disable() while ACTIVE")
    enforce: bool = param(False, doc="a refused realtime setting is fatal")


def _one_of(*allowed: int) -> Callable[[int], str | None]:
    return lambda v: None if v in allowed else "one of " + ", ".join(map(str, allowed))


@dataclass(frozen=True)
class DriveReactionsConfig:
    """What every drive does on its own when the master cannot act on it (docs/faults.md,
    "Drive-side reactions"): written over SDO at setup and read back; a drive without one of
    these objects is refused."""

    quick_stop_option: int = param(
        2,
        check=_one_of(1, 2, 5, 6),
        doc="0x605A: 2 = quick stop ramp (0x6085), then power off and the holding brake; 6 = "
        "the ramp, then hold rest in QUICK STOP ACTIVE; 1, 5 = the same on the slow down ramp",
    )
    quick_stop_deceleration_rad_s2: float = param(
        10.0,
        gt=0,
        le=1000,
        units="rad/s²",
        doc="0x6085 at the joint (the drive takes rpm/s at the motor: × gear ratio)",
    )
    fault_reaction_option: int = param(
        2,
        check=_one_of(0, 1, 2),
        doc="0x605E: 2 = the quick stop ramp, then FAULT; 1 = the slow down ramp; 0 = power off "
        "at once (the joint is free until its brake grips)",
    )
    abort_connection_option: int = param(
        3,
        check=_one_of(1, 2, 3),
        doc="0x6007, when the drive's link to the master goes (NMT state, heartbeat consumer): "
        "3 = quick stop; 2 = disable voltage; 1 = fault (0x605E)",
    )
    master_node_id: int = param(
        127, ge=1, le=127, doc="node id in the master's heartbeat (0x700 + id), unique on a bus"
    )
    master_heartbeat_ms: int = param(
        100,
        ge=0,
        le=65535,
        units="ms",
        doc="the master's producer heartbeat, sent by the cycle; 0 = none (no drive watches it)",
    )
    consumer_heartbeat_ms: int = param(
        300,
        ge=0,
        le=65535,
        units="ms",
        doc="0x1016:01 on every drive: no master heartbeat for this long ⇒ the drive's own "
        "reaction (0x6007); above master_heartbeat_ms; 0 = not watched",
    )
    brake_engage_ms: int | None = param(
        None, ge=0, le=5000, units="ms", doc="0x3158:01, holding brake rise time; null = as set"
    )
    brake_release_ms: int | None = param(
        None, ge=0, le=5000, units="ms", doc="0x3158:02, holding brake fall time; null = as set"
    )


@dataclass(frozen=True)
class TorqueSensorConfig:
    """Joint torque sensors on each drive's analog input, mapped into TPDO1 (``drivers.
    torque_sensor``; docs/cdi.md, "Joint torque sensor")."""

    enabled: bool = param(False, doc="map and read the sensors (TPDO1: 8 bytes, not 6)")
    index: int = param(0x3160, ge=0x1000, le=0xFFFF, doc="object of the input's value [mV]")
    subindex: int = param(1, ge=0, le=255, doc="its sub-index (EPOS4 0x3160:01: input 1)")
    nm_per_volt: tuple[float, ...] = param(
        (), units="N·m/V", doc="per joint: the amplifier's calibration, signed by the wiring"
    )


@dataclass(frozen=True)
class DrivesConfig:
    dcf: str = param("vendor/maxon/epos4_50_15_node1.dcf", doc="object dictionary (EDS/DCF)")
    heartbeat_ms: int = param(100, ge=0, le=65535, units="ms", doc="producer heartbeat 0x1017")
    sdo_timeout_s: float = param(0.5, units="s", gt=0, doc="per SDO request at setup")
    enable_timeout_s: float = param(1.0, units="s", gt=0, doc="to reach OPERATION ENABLED")
    reactions: DriveReactionsConfig = param(DriveReactionsConfig())
    torque_sensor: TorqueSensorConfig = param(TorqueSensorConfig())


@dataclass(frozen=True)
class Segment:
    """q_d = offset + amplitude · sin(omega (t − t_ref) + phase) on [from_s, to_s)."""

    from_s: float = param(ge=0, units="s", doc="start of the segment (task time)")
    to_s: float = param(gt=0, units="s", doc="end of the segment, after from_s")
    offset: tuple[float, ...] = param(units="rad", doc="per joint")
    amplitude: tuple[float, ...] = param(units="rad", doc="per joint")
    omega_rad_s: float = param(0.0, units="rad/s", doc="angular frequency of the sinusoid")
    phase_rad: float = param(0.0, units="rad", doc="phase at t_ref_s")
    t_ref_s: float = param(0.0, units="s", doc="time origin of the sinusoid")


@dataclass(frozen=True)
class TaskConfig:
    segments: tuple[Segment, ...] = param(
        (), doc="in time order, without overlap; the last one holds after its end"
    )


def _fault_kinds(value: tuple[str, ...]) -> str | None:
    known = {kind.value for kind in FaultKind}
    unknown = [v for v in value if v not in known]
    return f"fault kinds among {', '.join(sorted(known))}" if unknown else None


@dataclass(frozen=True)
class StopConfig:
    """The controlled stop of the safe state (IEC 60204-1 category 1; docs/faults.md, "Stop
    categories"): the joints the master still controls decelerate to rest on the observer's
    q̂̇, then torque off and the holding brakes."""

    deceleration_rad_s2: float = param(
        10.0, gt=0, le=1000, units="rad/s²", doc="the stop ramp's deceleration of the fastest joint"
    )
    bandwidth_rad_s: float = param(
        40.0,
        gt=0,
        le=500,
        units="rad/s",
        doc="ω of the stop's computed-torque PD on its ramp: K_P = ω², K_D = 2ω",
    )
    max_time_s: float = param(
        0.25, gt=0, le=5, units="s", doc="not at rest by then: torque off and the brakes anyway"
    )
    rest_velocity_rad_s: float = param(
        0.005, gt=0, units="rad/s", doc="rest: |q̂̇| below this on every controlled joint"
    )
    rest_s: float = param(0.01, ge=0, units="s", doc="for this long, after the ramp")
    drive_stop_on: tuple[str, ...] = param(
        (),
        check=_fault_kinds,
        doc="fault kinds met by every drive's own quick stop (0x605A) instead of a controlled stop",
    )


@dataclass(frozen=True)
class SupervisorConfig:
    tpdo_hold_cycles: int = param(3, ge=0, doc="cycles a missing TPDO is held before a fault")
    overrun_limit: int = param(20, ge=1, doc="consecutive overruns before a safe stop")
    heartbeat_timeout_ms: int = param(
        0, ge=0, units="ms", doc="no heartbeat for this long ⇒ fault; 0 = 3 × drives.heartbeat_ms"
    )
    error_frame_limit: int = param(
        10, ge=1, doc="CAN error frames within error_window_ms before a fault (bus-off: at once)"
    )
    error_window_ms: int = param(100, ge=1, units="ms", doc="window of error_frame_limit")
    constraint_tolerance_rad: float | None = param(
        0.0,
        ge=0,
        units="rad",
        doc="measured ωᵀq + ω̄ above this ⇒ fault (the hard constraint H, beyond the margin δ); "
        "null = not supervised",
    )
    watch_files: bool = param(
        True, doc="config, model and DCF files changed under the running daemon ⇒ fault"
    )
    stop: StopConfig = param(StopConfig())


@dataclass(frozen=True)
class ReactionConfig:
    """What the CDI's decisions do (SPEC §3 reaction modes; ``control/reaction.py``)."""

    collision: Literal["stop", "report"] = param(
        "stop", doc="stop: hold the position at detection, latched until a reset; report: record"
    )
    contact: Literal["compliant", "report"] = param(
        "compliant", doc="compliant: admittance (3.50) on τ̂_d, task paused; report: record"
    )
    admittance_kp: float = param(50.0, gt=0, units="N·m/rad", doc="K_p of (3.50)")
    admittance_kd: float = param(50.0, gt=0, units="N·m·s/rad", doc="K_d of (3.50)")
    release_s: float = param(0.3, gt=0, units="s", doc="free this long ⇒ return from COMPLIANT")
    collision_upgrade_s: float = param(
        0.2,
        ge=0,
        units="s",
        doc="a collision decision within this time of becoming COMPLIANT stops the arm; later "
        "ones in the same contact do not (an event is identified at its onset)",
    )
    return_s: float = param(1.0, gt=0, units="s", doc="minimum-jerk return to the task")


@dataclass(frozen=True)
class CdiConfig:
    """Online CDI (SPEC §3; ``diagnosis.online.OnlineCdi``): model file and diagnoser rule."""

    enabled: bool = param(
        False, doc="run the CDI every cycle on τ̂_d (a model is robot-specific: off unless asked)"
    )
    model: str = param(
        "config/cdi_model.npz",
        doc="model file of safehrc train fit, relative to the config file or the repo",
    )
    rule: Literal["bayes", "vote"] = param(
        "bayes", doc="bayes: argmax of the posterior (4.6); vote: Algorithm 1"
    )
    s: int = param(5, ge=1, le=50, doc="predictions in the diagnoser's window R")
    collision_votes: int = param(4, ge=1, doc="vote: collisions among s that decide collision")
    contact_votes: int = param(2, ge=1, doc="vote: contacts among s that decide contact")
    min_confidence: float = param(
        0.0, ge=0, le=1, doc="bayes: a collision/contact below this posterior stays free"
    )
    contact_hold_ms: float = param(
        0.0,
        ge=0,
        le=100,
        units="ms",
        doc="no contact decision while the run of non-free predictions is younger than this; a "
        "collision may be decided at once (a collision's first predictions often read contact, "
        "and a collision decided as contact leaves a person pushed by a compliant arm, while a "
        "contact decided late only waits)",
    )
    gate: bool = param(
        True,
        doc="classify only windows whose recent |τ̂_d| peak exceeds free motion's level (the "
        "model file's gate); below it the prediction is free",
    )
    signal: Literal["estimate", "sensor"] = param(
        "estimate",
        doc="the CDI's input: estimate = the observer's τ̂_d; sensor = τ_ext from the joint "
        "torque sensors (drives.torque_sensor: the ISMO on τ_J); the model's must match",
    )


# ---------------------------------------------------------------- telemetry (Zenoh)
_KEY_CHUNK = re.compile(r"^[A-Za-z0-9_.~+=:@%-]+$")

_ENDPOINT = re.compile(r"^[a-z][a-z0-9-]*/[^\s]+$")


def _check_key_prefix(value: str) -> str | None:
    """A Zenoh key expression without wildcards: chunks separated by '/', none empty."""
    chunks = value.split("/")
    if all(_KEY_CHUNK.match(c) for c in chunks):
        return None
    return "a Zenoh key without wildcards, e.g. safehrc/planar3 (chunks of [A-Za-z0-9_.~+=:@%-])"


def _check_endpoints(value: tuple[str, ...]) -> str | None:
    for endpoint in value:
        if not _ENDPOINT.match(endpoint):
            return f"Zenoh endpoints like tcp/127.0.0.1:7447 (got {endpoint!r})"
    return None


@dataclass(frozen=True)
class ZenohConfig:
    """The daemon's Zenoh session; TLS and user/password go in ``config_file`` (Zenoh's own)."""

    mode: Literal["peer", "client"] = param(
        "peer", doc="peer: listen/connect directly; client: through a zenohd router (connect)"
    )
    listen: tuple[str, ...] = param(
        ("tcp/127.0.0.1:7447",), check=_check_endpoints, doc="endpoints to listen on (peer)"
    )
    connect: tuple[str, ...] = param((), check=_check_endpoints, doc="routers/peers to reach")
    multicast_scouting: bool = param(False, doc="Zenoh multicast scouting (off: no multicast)")
    config_file: str | None = param(
        None,
        doc="Zenoh JSON5 config beneath these keys (TLS certificates, user/password auth); "
        "mode, endpoints and scouting above always override it",
    )


_ROS_NAMESPACE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


def _check_ros_namespace(value: str) -> str | None:
    """A fully qualified ROS 2 namespace: '/'-separated tokens of [A-Za-z0-9_], none empty
    and none starting with a digit (rcl's rules)."""
    if _ROS_NAMESPACE.match(value):
        return None
    return "a ROS 2 namespace like /safehrc/planar3 (tokens of [A-Za-z0-9_], not digit-first)"


@dataclass(frozen=True)
class Ros2Config:
    """ROS 2 topics as ROS 2's Zenoh middleware (rmw_zenoh) keys them, from the telemetry
    thread (docs/telemetry.md): ``ros2 topic echo`` sees them through the same router."""

    enabled: bool = param(False, doc="publish joint_states, external_torque and /diagnostics")
    domain_id: int = param(0, ge=0, le=232, doc="ROS_DOMAIN_ID of the topics' keys")
    namespace: str | None = param(
        None, check=_check_ros_namespace, doc="the node's namespace; default /safehrc/<robot>"
    )
    rate_hz: float = param(
        100.0,
        units="Hz",
        ge=1,
        le=1000,
        doc="joint_states / external_torque rate: every round(loop.rate_hz / rate_hz)-th cycle",
    )


@dataclass(frozen=True)
class CommandsConfig:
    """Operator commands under <key_prefix>/cmd/* (HMAC-SHA256, timestamp + nonce)."""

    secret_file: str | None = param(
        None,
        doc="HMAC key file, readable only by the service user (mode 0600/0400); "
        "none = every command is rejected",
    )
    max_skew_s: float = param(
        5.0, units="s", gt=0, le=300, doc="accepted |daemon wall clock − command timestamp|"
    )
    nonce_cache: int = param(
        4096, ge=16, le=1_000_000, doc="nonces remembered within the time window (replay)"
    )
    timeout_s: float = param(
        1.0, units="s", gt=0, le=60, doc="a command the cycle has not executed by then: timeout"
    )


@dataclass(frozen=True)
class TelemetryConfig:
    """Zenoh telemetry (DESIGN.md, key space): off the cycle, never a fault when lost."""

    enabled: bool = param(True, doc="publish state/cdi/events, answer status and commands")
    key_prefix: str | None = param(
        None, check=_check_key_prefix, doc="key space prefix; default safehrc/<robot>"
    )
    batch: int = param(10, ge=1, le=1000, doc="state samples per Zenoh message")
    ring_capacity: int = param(
        4096,
        ge=16,
        le=1 << 20,
        doc="samples the publisher may fall behind the cycle (drop-oldest): the flight "
        "recorder, which it reads, holds at least this many",
    )
    thread_priority: int = param(
        1,
        ge=0,
        le=98,
        doc="SCHED_FIFO priority of the telemetry thread, below realtime.priority (0 = "
        "SCHED_OTHER): not preempted by ordinary processes while it holds the GIL",
    )
    zenoh: ZenohConfig = param(ZenohConfig())
    commands: CommandsConfig = param(CommandsConfig())
    ros2: Ros2Config = param(Ros2Config())


@dataclass(frozen=True)
class DaemonConfig:
    robot: str | UrdfRobot = param("planar3", doc="built-in model name or {urdf: path}")
    bus: BusConfig = param(BusConfig())
    joints: tuple[JointConfig, ...] = param((), doc="one per drive, in joint order")
    loop: LoopConfig = param(LoopConfig())
    realtime: RealtimeConfig = param(RealtimeConfig())
    drives: DrivesConfig = param(DrivesConfig())
    observer: ObserverConfig = param(ObserverConfig())
    controller: ControllerConfig = param(ControllerConfig())
    constraints: ConstraintsConfig = param(ConstraintsConfig())
    task: TaskConfig = param(TaskConfig())
    supervisor: SupervisorConfig = param(SupervisorConfig())
    reaction: ReactionConfig = param(ReactionConfig())
    cdi: CdiConfig = param(CdiConfig())
    telemetry: TelemetryConfig = param(TelemetryConfig())
    source: str = param("", doc="(set by the loader) the file this came from")

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def period_s(self) -> float:
        return 1.0 / self.loop.rate_hz

    @property
    def base_dir(self) -> Path:
        """Directory that relative paths in this config resolve against."""
        return Path(self.source).resolve().parent if self.source else PROJECT_ROOT

    def resolve(self, relative: str) -> Path:
        """A path from this config: absolute, else relative to the config, else to the repo."""
        path = Path(relative)
        if path.is_absolute():
            return path
        for base in (self.base_dir, PROJECT_ROOT):
            if (base / path).exists():
                return base / path
        return self.base_dir / path

    def channels(self) -> tuple[str, ...]:
        """The distinct CAN channels, in joint order of first use."""
        seen: dict[str, None] = {}
        for joint in self.joints:
            seen.setdefault(joint.channel or self.bus.channel, None)
        return tuple(seen)
