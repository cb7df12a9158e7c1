"""The daemon's configuration (DESIGN.md, "Daemon config"), declared once, loaded, frozen.

The sections are declared in ``config.sections``. ``load_config(path)`` returns a frozen
``DaemonConfig``; any bad input raises ``ConfigError``
naming the file, the key path and what was expected. Cross-field rules (one vector entry per
joint, node ids unique per bus, segment times ordered) are checked here too, so nothing later in
the pipeline has to re-validate.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from safehrc.config.algorithms import (
    CartesianConstraint,
    CbfConfig,
    ConstraintsConfig,
    ControllerConfig,
    ControllerKind,
    FrictionEstimateConfig,
    IsmoConfig,
    LinearConstraint,
    MomentumConfig,
    ObserverConfig,
    SlidingModeConfig,
    SuperTwistingConfig,
)
from safehrc.config.sections import (
    PROJECT_ROOT,
    BusConfig,
    CdiConfig,
    CommandsConfig,
    DaemonConfig,
    DriveReactionsConfig,
    DrivesConfig,
    JointConfig,
    LoopConfig,
    ReactionConfig,
    RealtimeConfig,
    Ros2Config,
    Segment,
    StopConfig,
    SupervisorConfig,
    TaskConfig,
    TelemetryConfig,
    TorqueSensorConfig,
    UrdfRobot,
    ZenohConfig,
)
from safehrc.errors import ConfigError
from safehrc.schema import build, load_yaml, require_length

__all__ = [
    "PROJECT_ROOT",
    "BusConfig",
    "CartesianConstraint",
    "CbfConfig",
    "CdiConfig",
    "CommandsConfig",
    "ConstraintsConfig",
    "ControllerConfig",
    "ControllerKind",
    "DaemonConfig",
    "DriveReactionsConfig",
    "DrivesConfig",
    "FrictionEstimateConfig",
    "IsmoConfig",
    "JointConfig",
    "LinearConstraint",
    "LoopConfig",
    "MomentumConfig",
    "ObserverConfig",
    "ReactionConfig",
    "RealtimeConfig",
    "Ros2Config",
    "Segment",
    "SlidingModeConfig",
    "StopConfig",
    "SuperTwistingConfig",
    "SupervisorConfig",
    "TaskConfig",
    "TelemetryConfig",
    "TorqueSensorConfig",
    "UrdfRobot",
    "ZenohConfig",
    "load_config",
    "validate_config",
]


def load_config(file: str | Path) -> DaemonConfig:
    """Load, validate and freeze a daemon config (raises ConfigError on any bad input)."""
    name = str(file)
    raw = load_yaml(file)
    if isinstance(raw, dict) and "source" in raw:
        raise ConfigError(name, "source", "no 'source' key (it is set by the loader)", "source")
    config = build(DaemonConfig, raw, name)
    config = replace(config, source=name)
    validate_config(config)
    return config


def validate_config(config: DaemonConfig) -> None:
    """Cross-field rules that a single field's declaration cannot express."""
    file = config.source or "<config>"
    n = config.dof
    if n == 0:
        raise ConfigError(file, "joints", "at least one joint", "an empty list")
    seen: dict[tuple[str, int], int] = {}
    names: set[str] = set()
    for i, joint in enumerate(config.joints):
        key = (joint.channel or config.bus.channel, joint.node_id)
        if key in seen:
            raise ConfigError(
                file,
                f"joints[{i}].node_id",
                f"a node id unique on channel {key[0]} (joints[{seen[key]}] has {joint.node_id})",
                joint.node_id,
            )
        seen[key] = i
        if joint.name in names:
            raise ConfigError(file, f"joints[{i}].name", "a unique joint name", joint.name)
        names.add(joint.name)
    validate_task(config.task, n, file, "task")
    validate_observer(config.observer, n, file)
    validate_constraints(config, n, file)
    if config.loop.spin_us * 1e-6 >= config.period_s:
        raise ConfigError(
            file,
            "loop.spin_us",
            f"a spin shorter than the period ({config.period_s * 1e6:g} µs)",
            config.loop.spin_us,
        )
    if config.loop.read_deadline_us * 1e-6 >= config.period_s:
        raise ConfigError(
            file,
            "loop.read_deadline_us",
            f"a deadline shorter than the period ({config.period_s * 1e6:g} µs)",
            config.loop.read_deadline_us,
        )
    if isinstance(config.robot, UrdfRobot) and not config.resolve(config.robot.urdf).is_file():
        raise ConfigError(file, "robot.urdf", "an existing URDF file", config.robot.urdf)
    if not config.resolve(config.drives.dcf).is_file():
        raise ConfigError(file, "drives.dcf", "an existing EDS/DCF file", config.drives.dcf)
    validate_telemetry(config, file)
    validate_cdi(config, file)
    validate_reactions(config, file)


def validate_reactions(config: DaemonConfig, file: str) -> None:
    """The controlled stop's PD well inside the rate (ω T ≤ 0.2); the master's heartbeat: a
    node id of no drive, and watched for longer than its period."""
    bandwidth = config.supervisor.stop.bandwidth_rad_s
    if bandwidth * config.period_s > 0.2:
        raise ConfigError(
            file,
            "supervisor.stop.bandwidth_rad_s",
            f"at most 0.2 / T = {0.2 / config.period_s:g} rad/s at loop.rate_hz",
            bandwidth,
        )
    reactions = config.drives.reactions
    key = "drives.reactions"
    if not reactions.master_heartbeat_ms:
        return
    for i, joint in enumerate(config.joints):
        if joint.node_id == reactions.master_node_id:
            raise ConfigError(
                file,
                f"{key}.master_node_id",
                f"a node id no drive has (joints[{i}] has {joint.node_id})",
                reactions.master_node_id,
            )
    consumer = reactions.consumer_heartbeat_ms
    if consumer and consumer <= reactions.master_heartbeat_ms:
        raise ConfigError(
            file,
            f"{key}.consumer_heartbeat_ms",
            f"more than master_heartbeat_ms ({reactions.master_heartbeat_ms} ms), or 0",
            consumer,
        )


def validate_constraints(config: DaemonConfig, n: int, file: str) -> None:
    """ω one per joint and non-zero; Cartesian normals of unit length; gains consistent."""
    for i, c in enumerate(config.constraints.linear):
        require_length(file, f"constraints.linear[{i}].omega", c.omega, n)
        if not any(abs(w) > 0 for w in c.omega):
            raise ConfigError(file, f"constraints.linear[{i}].omega", "a non-zero vector", c.omega)
    for i, cc in enumerate(config.constraints.cartesian):
        require_length(file, f"constraints.cartesian[{i}].normal", cc.normal, 3)
        norm = math.sqrt(sum(v * v for v in cc.normal))
        if abs(norm - 1.0) > 1e-6:
            raise ConfigError(
                file, f"constraints.cartesian[{i}].normal", "a unit vector", list(cc.normal)
            )
    st = config.controller.super_twisting
    if st.gamma_min > st.gamma_max:
        raise ConfigError(
            file,
            "controller.super_twisting.gamma_min",
            f"a value ≤ gamma_max ({st.gamma_max:g})",
            st.gamma_min,
        )
    if not st.gamma_min <= st.gamma_initial <= st.gamma_max:
        raise ConfigError(
            file,
            "controller.super_twisting.gamma_initial",
            f"a value in [gamma_min, gamma_max] = [{st.gamma_min:g}, {st.gamma_max:g}]",
            st.gamma_initial,
        )


def validate_cdi(config: DaemonConfig, file: str) -> None:
    """Votes fit in s; the sensor signal has its sensors, each with a gain; the model file
    exists (when enabled). Whether it fits the robot, the rate and the signal is checked where
    it is loaded (``diagnosis.online.OnlineCdi``); whether the drives can map the sensors,
    where the drivers' spec is built (``runtime.drives``)."""
    cdi = config.cdi
    for key in ("collision_votes", "contact_votes"):
        if getattr(cdi, key) > cdi.s:
            raise ConfigError(file, f"cdi.{key}", f"at most s = {cdi.s}", getattr(cdi, key))
    sensor = config.drives.torque_sensor
    if sensor.enabled:
        require_length(file, "drives.torque_sensor.nm_per_volt", sensor.nm_per_volt, config.dof)
        for i, gain in enumerate(sensor.nm_per_volt):
            if not (math.isfinite(gain) and gain != 0.0):
                raise ConfigError(
                    file, f"drives.torque_sensor.nm_per_volt[{i}]", "a finite non-zero gain", gain
                )
    if cdi.signal == "sensor" and not sensor.enabled:
        raise ConfigError(
            file, "cdi.signal", "estimate, or drives.torque_sensor.enabled: true", cdi.signal
        )
    if not cdi.enabled:
        return
    if not config.resolve(cdi.model).is_file():
        raise ConfigError(
            file, "cdi.model", "an existing CDI model file (safehrc train fit)", cdi.model
        )


def validate_telemetry(config: DaemonConfig, file: str) -> None:
    """Ring larger than a batch; the ROS 2 topics on telemetry and no faster than the cycle; the
    Zenoh config file exists (the secret is checked at start)."""
    tel = config.telemetry
    if tel.ring_capacity < 2 * tel.batch:
        raise ConfigError(
            file,
            "telemetry.ring_capacity",
            f"at least two batches ({2 * tel.batch} samples)",
            tel.ring_capacity,
        )
    if tel.thread_priority >= config.realtime.priority:
        raise ConfigError(
            file,
            "telemetry.thread_priority",
            f"a priority below the cycle's (realtime.priority {config.realtime.priority})",
            tel.thread_priority,
        )
    if tel.ros2.enabled and not tel.enabled:
        raise ConfigError(
            file,
            "telemetry.ros2.enabled",
            "telemetry.enabled true (the ROS 2 topics are its)",
            True,
        )
    if tel.ros2.enabled and tel.ros2.rate_hz > config.loop.rate_hz:
        raise ConfigError(
            file,
            "telemetry.ros2.rate_hz",
            f"at most the cycle's rate (loop.rate_hz {config.loop.rate_hz:g})",
            tel.ros2.rate_hz,
        )
    zfile = tel.zenoh.config_file
    if zfile is not None and not config.resolve(zfile).is_file():
        raise ConfigError(
            file, "telemetry.zenoh.config_file", "an existing Zenoh JSON5 file", zfile
        )


def validate_observer(observer: ObserverConfig, n: int, file: str) -> None:
    """F̂ vectors one per joint; the step capture beyond the step band. Whether the ISMO's
    gains are stable at T is checked where it is built (``estimation.ismo``)."""
    friction = observer.friction
    for key in ("coulomb_nm", "viscous_nms"):
        vector = getattr(friction, key)
        if vector:
            require_length(file, f"observer.friction.{key}", vector, n)
    if bool(friction.coulomb_nm) != bool(friction.viscous_nms):
        raise ConfigError(
            file, "observer.friction", "both coulomb_nm and viscous_nms, or neither", friction
        )
    uses_ismo = observer.kind == "ismo" or (
        observer.kind == "momentum" and observer.momentum.velocity == "ismo"
    )
    ismo = observer.ismo
    if uses_ismo and 0.0 < ismo.step_capture_band_rad_s2 < ismo.step_band_rad_s2:
        raise ConfigError(
            file,
            "observer.ismo.step_capture_band_rad_s2",
            f"0 (off) or at least step_band_rad_s2 ({ismo.step_band_rad_s2:g})",
            ismo.step_capture_band_rad_s2,
        )


def validate_task(task: TaskConfig, n: int, file: str, path: str) -> None:
    """Segments: one value per joint, from_s < to_s, in time order without overlap."""
    previous_end = -math.inf
    for i, seg in enumerate(task.segments):
        key = f"{path}.segments[{i}]"
        require_length(file, f"{key}.offset", seg.offset, n)
        require_length(file, f"{key}.amplitude", seg.amplitude, n)
        if seg.to_s <= seg.from_s:
            raise ConfigError(
                file, f"{key}.to_s", f"a time after from_s ({seg.from_s:g} s)", seg.to_s
            )
        if seg.from_s < previous_end - 1e-12:
            raise ConfigError(
                file,
                f"{key}.from_s",
                f"a time ≥ the previous segment's end ({previous_end:g} s)",
                seg.from_s,
            )
        previous_end = seg.to_s
