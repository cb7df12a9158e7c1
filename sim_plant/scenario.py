"""Scenario files: what the world does to the simulated plant (DESIGN.md, "Scenario file").

A scenario is read only by the simulated plant and the test harness, never by the daemon. It
holds the plant (robot, initial state, friction, model error, integration substeps, brakes,
the joint torque sensors' errors), an optional task that overrides the daemon's desired
trajectory, the external disturbances whose joint torque τ_d is the ground truth of (3.1),
faults (lost TPDOs, drive faults) and scripted operator commands.

``load_scenario(path, dof, node_ids)`` returns a frozen ``Scenario`` or raises ``ConfigError``
naming the file, the key path and what was expected (the same declarative mechanism as the
daemon config, ``safehrc.schema``). Cross-field rules checked here: one vector entry per joint,
fault nodes among the configured drives, a kind's own keys only, event times inside the run.

Disturbance kinds: the torque pulses ``half_sine``, ``square``, ``triangle`` (``DisturbanceSpec``:
start_s, duration_s, joint_nm); the labelled pHRI events ``collision`` and ``contact``
(``InteractionSpec``: at_s, duration_s, and peak_nm per joint or link + force_n [+ point, frame];
optional shape keys — shape, rise_s, fall_s, frequency_hz, decay_s, rebound, tremor, skew); and
``interactions`` (``InteractionsSpec``: rate_per_min, collision_share, seed, start_s, end_s,
min_gap_s, cartesian_share, and [lo, hi] ranges of peaks, forces and durations; for spatial
arms shares of ISO/TS 15066's limits and of the joints' torque limits, ``contacts``), a random
labelled sequence. Each entry is built by the dataclass of its kind, so a key of another kind
is named in the error. A collision lasts at most 0.2 s, a contact at least 0.2 s (SPEC §3).
The generators and their motivation: ``interactions``; evaluation and labels: ``world``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from safehrc.config import PROJECT_ROOT, TaskConfig, UrdfRobot, validate_task
from safehrc.errors import ConfigError
from safehrc.schema import build, load_yaml, param, require_length
from safehrc.sim_plant.contacts import PARTNERS, partner_limit_n
from safehrc.sim_plant.torque_sensor import TorqueSensorSpec

PULSE_KINDS = ("half_sine", "square", "triangle")
"""Deterministic torque pulses (the observer experiments of Sec. 3.4/3.5); not labelled."""
INTERACTION_KINDS = ("collision", "contact")
"""An explicit, labelled pHRI event (``interactions``, the CDI's ground truth)."""
DISTURBANCE_KINDS = (*PULSE_KINDS, *INTERACTION_KINDS, "interactions")

FAULT_KINDS = (
    "drop_tpdo", "delay_tpdo", "drive_fault", "heartbeat_stop", "nmt_reset", "error_frames",
    "frame",
)  # fmt: skip

_FAULT_KEYS: dict[str, frozenset[str]] = {
    "drop_tpdo": frozenset({"kind", "node", "start_s", "duration_s"}),
    "delay_tpdo": frozenset({"kind", "node", "start_s", "duration_s", "cycles"}),
    "drive_fault": frozenset({"kind", "node", "at_s", "error_code"}),
    "heartbeat_stop": frozenset({"kind", "node", "at_s"}),
    "nmt_reset": frozenset({"kind", "node", "at_s"}),
    "error_frames": frozenset({"kind", "node", "start_s", "duration_s", "per_cycle", "bus_off"}),
    "frame": frozenset({"kind", "node", "start_s", "duration_s", "per_cycle", "cob_id", "data"}),
}
_AT_KINDS = ("drive_fault", "heartbeat_stop", "nmt_reset")
"""Fault kinds that happen at an instant (at_s); the others span [start_s, start_s + duration_s)."""

DEFAULT_DRIVE_FAULT_CODE = 0x2310
"""CiA 301/402 emergency error code 'continuous over-current (device output side)'."""


@dataclass(frozen=True)
class InitialState:
    """Plant state at t = 0; empty vectors mean zeros (one entry per joint once loaded)."""

    q: tuple[float, ...] = param((), units="rad", doc="q(0)")
    dq: tuple[float, ...] = param((), units="rad/s", doc="q̇(0)")


@dataclass(frozen=True)
class FrictionSpec:
    """Plant friction F(q̇) = F_c ∘ sgn(q̇) + F_v ∘ q̇ of (3.1), per joint; an empty vector is
    the robot's gear friction (its URDF's ``<dynamics friction damping>``; zeros without, e.g.
    planar3), resolved by the plant (``plant.plant_friction``).

    The Coulomb part is set-valued at q̇ = 0 (sticking); see ``safehrc.sim_plant.dynamics``.
    """

    coulomb_nm: tuple[float, ...] = param((), units="N·m", ge=0, doc="F_c per joint")
    viscous_nms: tuple[float, ...] = param((), units="N·m·s/rad", ge=0, doc="F_v per joint")


@dataclass(frozen=True)
class ModelErrorSpec:
    """How the plant differs from the daemon's model (SPEC notation: hats are the daemon's)."""

    inertia_scale: float = param(1.0, gt=0, doc="plant M(q) and C(q,q̇) = scale × the model's")


@dataclass(frozen=True)
class PlantSpec:
    robot: str | UrdfRobot | None = param(
        None,
        doc="built-in model name or {urdf: path relative to the scenario}; "
        "absent = the daemon config's robot",
    )
    initial: InitialState = param(InitialState())
    friction: FrictionSpec = param(FrictionSpec())
    model_error: ModelErrorSpec = param(ModelErrorSpec())
    substeps: int = param(10, ge=1, le=1000, doc="RK4 substeps per SYNC period")
    brake_nm: tuple[float, ...] = param(
        (),
        units="N·m",
        ge=0,
        doc="holding torque of each joint's brake at the joint, engaged while its drive "
        "produces no torque (0x3158 timing); empty = each joint's torque_limit_nm, 0 = none",
    )
    torque_sensor: TorqueSensorSpec = param(
        TorqueSensorSpec(), doc="joint torque sensors' errors (when the config maps them)"
    )


@dataclass(frozen=True)
class DisturbanceSpec:
    """An external joint torque pulse on (start_s, start_s + duration_s] (``world``)."""

    kind: Literal["half_sine", "square", "triangle"] = param()
    start_s: float = param(ge=0, units="s")
    duration_s: float = param(gt=0, units="s")
    joint_nm: tuple[float, ...] = param(units="N·m", doc="peak torque per joint")


def _range_check(lo_hi: tuple[float, ...]) -> str | None:
    return None if lo_hi[0] <= lo_hi[1] else "a range [lo, hi] with lo <= hi"


@dataclass(frozen=True)
class InteractionSpec:
    """An explicit accidental collision or intentional contact (``interactions`` module).

    It acts as joint torques ``peak_nm`` (signed peak per joint) or as a Cartesian force
    ``force_n`` [N] (base frame; 2 components for a planar arm, or 3) at the tip or middle of
    ``link`` (0-based, as ``RobotModel.forward_kinematics``): τ = J(q)ᵀ F w(t − at_s). Shape
    parameters left out get typical values.
    """

    kind: Literal["collision", "contact"] = param()
    at_s: float = param(ge=0, units="s", doc="onset")
    duration_s: float = param(gt=0, units="s", doc="collision <= 0.2 s, contact >= 0.2 s")
    peak_nm: tuple[float, ...] = param((), units="N·m", doc="signed peak torque per joint")
    link: int | None = param(None, ge=0, doc="Cartesian force at this link (0-based)")
    point: Literal["tip", "mid"] = param("tip", doc="where on the link the force acts")
    force_n: tuple[float, ...] = param((), units="N", doc="peak force (x, y[, z]) in ``frame``")
    frame: Literal["base", "link"] = param(
        "base",
        doc="force_n in the base frame, or the link's (planar: x along it, y its normal; "
        "with point_m: the link's body frame)",
    )
    point_m: tuple[float, ...] = param(
        (),
        units="m",
        doc="spatial arms: the point (x, y, z) in the link's body frame the force acts at "
        "(instead of point)",
    )
    region: str = param(
        "",
        check=lambda v: None if v in ("", *PARTNERS) else "one of " + ", ".join(PARTNERS),
        doc="what the arm meets (an ISO/TS 15066 body region, tool, fixture); a person's "
        "force within the region's limit",
    )
    shape: Literal["ringing", "impact", "plateau", "push"] | None = param(
        None, doc="collision: ringing (default) | impact; contact: plateau (default) | push"
    )
    rise_s: float | None = param(None, gt=0, units="s", doc="attack (collision) / ramp up")
    fall_s: float | None = param(None, gt=0, units="s", doc="impact fall / contact release")
    frequency_hz: float | None = param(None, gt=0, units="Hz", doc="ringing / tremor frequency")
    decay_s: float | None = param(None, gt=0, units="s", doc="ringing decay time constant")
    rebound: float = param(0.0, ge=-1, le=1, doc="impact: signed relative rebound amplitude")
    tremor: float = param(0.0, ge=0, le=0.5, doc="contact: relative tremor amplitude")
    skew: float = param(1.0, ge=0.5, le=2.0, doc="push: u = (τ/D)^skew")


@dataclass(frozen=True)
class InteractionsSpec:
    """A random, labelled sequence of collisions and contacts drawn from ``seed`` (and the
    scenario's seed) over [start_s, end_s] (``interactions.draw_interactions``)."""

    kind: Literal["interactions"] = param()
    rate_per_min: float = param(gt=0, le=120, units="1/min", doc="events per minute")
    collision_share: float = param(0.5, ge=0, le=1, doc="fraction of collisions")
    seed: int = param(0, ge=0, doc="generator seed (combined with the scenario's seed)")
    start_s: float = param(1.0, ge=0, units="s", doc="no event before (observer settling)")
    end_s: float | None = param(None, gt=0, units="s", doc="none after; None = scenario end")
    min_gap_s: float = param(0.5, ge=0, units="s", doc="free time between two events")
    cartesian_share: float = param(0.5, ge=0, le=1, doc="fraction acting as a force at a link")
    collision_peak_nm: tuple[float, ...] = param(
        (3.0, 20.0), length=2, gt=0, units="N·m", check=_range_check
    )
    contact_peak_nm: tuple[float, ...] = param(
        (2.0, 15.0), length=2, gt=0, units="N·m", check=_range_check
    )
    collision_duration_s: tuple[float, ...] = param(
        (0.04, 0.19), length=2, gt=0, le=0.2, units="s", check=_range_check
    )
    contact_duration_s: tuple[float, ...] = param(
        (0.3, 1.5), length=2, ge=0.2, units="s", check=_range_check
    )
    collision_force_n: tuple[float, ...] = param(
        (8.0, 35.0), length=2, gt=0, units="N", check=_range_check
    )
    contact_force_n: tuple[float, ...] = param(
        (5.0, 25.0), length=2, gt=0, units="N", check=_range_check
    )
    links: tuple[int, ...] = param(
        (), ge=0, doc="links that may be hit (empty = all; spatial: all but the first two)"
    )
    generator: Literal["auto", "planar", "spatial"] = param(
        "auto",
        doc="planar: forces in the arm's plane (the ranges above); spatial: 3-D forces at "
        "points on the links sized by ISO/TS 15066 (``contacts``); auto: by the arm",
    )
    collision_force_share: tuple[float, ...] = param(
        (0.15, 1.0),
        length=2,
        gt=0,
        le=1,
        check=_range_check,
        doc="spatial: |F| as a share of the region's transient limit (2 × Table A.2)",
    )
    contact_force_share: tuple[float, ...] = param(
        (0.1, 0.6),
        length=2,
        gt=0,
        le=1,
        check=_range_check,
        doc="spatial: |F| as a share of the region's quasi-static limit (Table A.2)",
    )
    collision_peak_share: tuple[float, ...] = param(
        (0.1, 0.5),
        length=2,
        gt=0,
        le=1,
        check=_range_check,
        doc="spatial, joint space: peak as a share of each joint's torque limit",
    )
    contact_peak_share: tuple[float, ...] = param(
        (0.05, 0.35),
        length=2,
        gt=0,
        le=1,
        check=_range_check,
        doc="spatial, joint space: peak as a share of each joint's torque limit",
    )
    capacity_share: float = param(
        0.5, gt=0, le=1, doc="spatial: a force loads no joint beyond this share of its limit"
    )
    regions: tuple[str, ...] = param(
        (),
        check=lambda v: next(
            (f"names among {', '.join(PARTNERS)}" for r in v if r not in PARTNERS), None
        ),
        doc="spatial: what may be met (empty = all; ``contacts.PARTNERS``)",
    )


AnyDisturbance = DisturbanceSpec | InteractionSpec | InteractionsSpec
_DISTURBANCE_CLASS: dict[str, type[Any]] = {
    **{k: DisturbanceSpec for k in PULSE_KINDS},
    **{k: InteractionSpec for k in INTERACTION_KINDS},
    "interactions": InteractionsSpec,
}


@dataclass(frozen=True)
class FaultSpec:
    """drop_tpdo: node's TPDOs lost from start_s for duration_s (None = for good).
    delay_tpdo: node's TPDOs of that span go out ``cycles`` SYNCs late (after a newer SYNC, in
    order) — a drive that answers late; only meaningful with a realtime clock (lockstep
    takes a TPDO after its SYNC for that SYNC's, see drivers/link.py).
    drive_fault: node enters FAULT at at_s and sends EMCY error_code.
    heartbeat_stop: node's heartbeats stop at at_s (the drive runs on: a lost error control).
    nmt_reset: node resets its communication at at_s (as after a brown-out): boot-up, then
    PRE-OPERATIONAL, no PDOs.
    error_frames: per_cycle CAN error frames on node's bus each cycle of [start_s, +duration_s)
    (bus_off: with the bus-off class, as a controller reports it).
    frame: a raw frame (cob_id, data in hex) per_cycle times each cycle of that span on node's
    bus — malformed TPDOs (wrong DLC), unknown COB-IDs, frames of nodes we don't have."""

    kind: Literal[
        "drop_tpdo",
        "delay_tpdo",
        "drive_fault",
        "heartbeat_stop",
        "nmt_reset",
        "error_frames",
        "frame",
    ] = param()
    node: int = param(ge=1, le=127, doc="CANopen node id (error_frames, frame: its bus)")
    start_s: float | None = param(None, ge=0, units="s", doc="first cycle of a span")
    at_s: float | None = param(None, ge=0, units="s", doc="time of an instant fault")
    duration_s: float | None = param(None, gt=0, units="s", doc="a span's length; None = for good")
    error_code: int = param(
        DEFAULT_DRIVE_FAULT_CODE, ge=0, le=0xFFFF, doc="drive_fault: EMCY error code"
    )
    per_cycle: int = param(1, ge=1, le=64, doc="error_frames, frame: frames per cycle")
    bus_off: bool = param(False, doc="error_frames: with the bus-off error class")
    cob_id: int | None = param(None, ge=0, le=0x7FF, doc="frame: 11-bit COB-ID")
    data: str = param("", doc="frame: payload as hex, at most 8 bytes, e.g. '0102'")
    cycles: int = param(1, ge=1, le=1000, doc="delay_tpdo: how many SYNCs late")


@dataclass(frozen=True)
class OperatorCommand:
    """An operator command at at_s, as if sent over Zenoh (…/cmd/*)."""

    at_s: float = param(ge=0, units="s")
    command: Literal["reset"] = param()


@dataclass(frozen=True)
class Scenario:
    name: str = param(doc="scenario name (metrics.json 'scenario')")
    duration_s: float = param(gt=0, units="s")
    seed: int = param(0, ge=0, doc="seed of every random generator in the world")
    plant: PlantSpec = param(PlantSpec())
    task: TaskConfig | None = param(None, doc="overrides the daemon config's task")
    disturbances: tuple[AnyDisturbance, ...] = param(
        (), doc="pulses, collisions, contacts, random interactions (built per kind)"
    )
    faults: tuple[FaultSpec, ...] = param(())
    operator: tuple[OperatorCommand, ...] = param(())
    source: str = param("", doc="(set by the loader) the file this came from")

    def cycles(self, period_s: float) -> int:
        """SYNC periods that cover ``duration_s`` (6 s at 1 ms → 6000)."""
        return max(1, math.ceil(self.duration_s / period_s - 1e-9))

    @property
    def base_dir(self) -> Path:
        """Directory that relative paths in this scenario resolve against."""
        return Path(self.source).resolve().parent if self.source else PROJECT_ROOT


def load_scenario(path: str | Path, dof: int, node_ids: Sequence[int] | None = None) -> Scenario:
    """Load, validate and freeze a scenario for a robot of ``dof`` joints.

    ``node_ids`` are the configured drives' node ids (fault nodes must be among them; None
    skips that check). Empty initial-state vectors become zeros of length dof (empty friction
    vectors stay: the robot's gear friction, ``FrictionSpec``); a URDF path becomes absolute.
    Raises ``ConfigError`` (file, key path, expected) otherwise.
    """
    name = str(path)
    raw = load_yaml(path)
    if isinstance(raw, Mapping):
        if "source" in raw:
            raise ConfigError(name, "source", "no 'source' key (it is set by the loader)", "source")
        _check_kinds(raw, name)
        disturbances = raw.get("disturbances")
        if isinstance(disturbances, list):
            built = tuple(_build_disturbance(item, name, i) for i, item in enumerate(disturbances))
            rest = {k: v for k, v in raw.items() if k != "disturbances"}
            scenario = replace(build(Scenario, rest, name), disturbances=built, source=name)
            return _validate(scenario, dof, node_ids)
    scenario = build(Scenario, raw, name)
    scenario = replace(scenario, source=name)
    return _validate(scenario, dof, node_ids)


def _build_disturbance(item: Any, file: str, i: int) -> AnyDisturbance:
    """One ``disturbances`` entry, built by the dataclass of its kind (checked before)."""
    key = f"disturbances[{i}]"
    if not isinstance(item, Mapping):
        raise ConfigError(file, key, "a mapping", item)
    cls = _DISTURBANCE_CLASS[item["kind"]]
    built: AnyDisturbance = build(cls, item, file, key)
    return built


def _check_kinds(raw: Mapping[str, Any], file: str) -> None:
    """Name a wrong ``kind`` (or a key of another kind) before the generic key check does."""
    for section, kinds in (("disturbances", DISTURBANCE_KINDS), ("faults", FAULT_KINDS)):
        items = raw.get(section)
        if not isinstance(items, list):
            continue
        for i, item in enumerate(items):
            if not isinstance(item, Mapping):
                continue
            key = f"{section}[{i}]"
            if "kind" not in item:
                raise ConfigError(file, f"{key}.kind", "one of " + _quoted(kinds), "nothing")
            kind = item["kind"]
            if kind not in kinds:
                raise ConfigError(file, f"{key}.kind", "one of " + _quoted(kinds), kind)
            if section == "faults":
                allowed = _FAULT_KEYS[kind]
                for k in item:
                    if k not in allowed:
                        raise ConfigError(
                            file,
                            f"{key}.{k}",
                            f"one of the keys of a {kind} fault ({', '.join(sorted(allowed))})",
                            k,
                        )


def _validate(scenario: Scenario, dof: int, node_ids: Sequence[int] | None) -> Scenario:
    file = scenario.source or "<scenario>"
    plant = scenario.plant
    zeros = (0.0,) * dof
    vectors = {
        "plant.initial.q": plant.initial.q,
        "plant.initial.dq": plant.initial.dq,
        "plant.friction.coulomb_nm": plant.friction.coulomb_nm,
        "plant.friction.viscous_nms": plant.friction.viscous_nms,
        "plant.brake_nm": plant.brake_nm,
    }
    for key, vector in vectors.items():
        if vector:
            require_length(file, key, vector, dof)
    robot = plant.robot
    if isinstance(robot, UrdfRobot):
        robot = UrdfRobot(urdf=str(_resolve_urdf(scenario, robot.urdf, file)))
    plant = replace(
        plant,
        robot=robot,
        initial=replace(plant.initial, q=plant.initial.q or zeros, dq=plant.initial.dq or zeros),
    )
    if scenario.task is not None:
        validate_task(scenario.task, dof, file, "task")
    for i, dist in enumerate(scenario.disturbances):
        key = f"disturbances[{i}]"
        if isinstance(dist, DisturbanceSpec):
            require_length(file, f"{key}.joint_nm", dist.joint_nm, dof)
            _check_time(file, f"{key}.start_s", dist.start_s, scenario.duration_s)
        elif isinstance(dist, InteractionSpec):
            _check_interaction(file, key, dist, dof, scenario.duration_s)
        else:
            _check_interactions(file, key, dist, dof, scenario.duration_s)
    for i, fault in enumerate(scenario.faults):
        _check_fault(file, f"faults[{i}]", fault, node_ids, scenario.duration_s)
    for i, cmd in enumerate(scenario.operator):
        _check_time(file, f"operator[{i}].at_s", cmd.at_s, scenario.duration_s)
    return replace(scenario, plant=plant)


def _check_interaction(
    file: str, key: str, spec: InteractionSpec, dof: int, duration_s: float
) -> None:
    """Cross-field rules of an explicit collision/contact."""
    _check_time(file, f"{key}.at_s", spec.at_s, duration_s)
    if spec.kind == "collision" and spec.duration_s > 0.2:
        raise ConfigError(
            file, f"{key}.duration_s", "a collision's duration <= 0.2 s", spec.duration_s
        )
    if spec.kind == "contact" and spec.duration_s < 0.2:
        raise ConfigError(
            file, f"{key}.duration_s", "a contact's duration >= 0.2 s", spec.duration_s
        )
    shapes = ("ringing", "impact") if spec.kind == "collision" else ("plateau", "push")
    if spec.shape is not None and spec.shape not in shapes:
        raise ConfigError(
            file, f"{key}.shape", f"a {spec.kind} shape ({', '.join(shapes)})", spec.shape
        )
    if spec.link is None:
        if spec.force_n:
            raise ConfigError(file, f"{key}.link", "the link the force_n acts on", "nothing")
        if not spec.peak_nm:
            raise ConfigError(
                file, f"{key}.peak_nm", "peak_nm (per joint) or link + force_n", "nothing"
            )
        require_length(file, f"{key}.peak_nm", spec.peak_nm, dof)
    else:
        if spec.peak_nm:
            raise ConfigError(
                file, f"{key}.peak_nm", "either peak_nm or link + force_n, not both", "both"
            )
        if spec.link >= dof:
            raise ConfigError(file, f"{key}.link", f"a link index 0…{dof - 1}", spec.link)
        if len(spec.force_n) not in (2, 3):
            raise ConfigError(
                file, f"{key}.force_n", "a force of 2 (x, y) or 3 components [N]", spec.force_n
            )
        if spec.point_m:
            require_length(file, f"{key}.point_m", spec.point_m, 3)
            require_length(file, f"{key}.force_n", spec.force_n, 3)
    if spec.point_m and spec.link is None:
        raise ConfigError(file, f"{key}.link", "the link the point_m is on", "nothing")
    if spec.region and spec.region != "fixture":
        if spec.link is None:
            raise ConfigError(file, f"{key}.region", "a region for a force (link)", spec.region)
        limit = partner_limit_n(spec.region, spec.kind)
        magnitude = math.sqrt(sum(f * f for f in spec.force_n))
        if magnitude > limit:
            raise ConfigError(
                file,
                f"{key}.force_n",
                f"|F| <= {limit:g} N (ISO/TS 15066 Table A.2, {spec.region}, {spec.kind})",
                f"{magnitude:g} N",
            )
    for name in ("rise_s", "fall_s"):
        value = getattr(spec, name)
        if value is not None and value >= spec.duration_s:
            raise ConfigError(
                file,
                f"{key}.{name}",
                f"a time shorter than duration_s ({spec.duration_s:g} s)",
                value,
            )


def _check_interactions(
    file: str, key: str, spec: InteractionsSpec, dof: int, duration_s: float
) -> None:
    """Cross-field rules of a random interaction sequence."""
    _check_time(file, f"{key}.start_s", spec.start_s, duration_s)
    if spec.end_s is not None and spec.end_s <= spec.start_s:
        raise ConfigError(
            file, f"{key}.end_s", f"a time after start_s ({spec.start_s:g} s)", spec.end_s
        )
    for i, link in enumerate(spec.links):
        if link >= dof:
            raise ConfigError(file, f"{key}.links[{i}]", f"a link index 0…{dof - 1}", link)


def _check_fault(
    file: str, key: str, fault: FaultSpec, node_ids: Sequence[int] | None, duration_s: float
) -> None:
    if node_ids is not None and fault.node not in node_ids:
        known = ", ".join(str(n) for n in node_ids)
        raise ConfigError(
            file, f"{key}.node", f"a configured drive's node id ({known})", fault.node
        )
    if fault.kind in _AT_KINDS:
        if fault.at_s is None:
            raise ConfigError(file, f"{key}.at_s", f"a time [s] for {fault.kind}", "nothing")
        _check_time(file, f"{key}.at_s", fault.at_s, duration_s)
    else:
        if fault.start_s is None:
            raise ConfigError(
                file, f"{key}.start_s", f"a start time [s] for {fault.kind}", "nothing"
            )
        _check_time(file, f"{key}.start_s", fault.start_s, duration_s)
    if fault.kind == "frame":
        if fault.cob_id is None:
            raise ConfigError(file, f"{key}.cob_id", "an 11-bit COB-ID for a frame", "nothing")
        try:
            payload = bytes.fromhex(fault.data)
        except ValueError:
            payload = None
        if payload is None or len(payload) > 8:
            raise ConfigError(
                file, f"{key}.data", "hex of at most 8 bytes, e.g. '0102'", fault.data
            )


def _check_time(file: str, key: str, t: float, duration_s: float) -> None:
    if t > duration_s:
        raise ConfigError(file, key, f"a time within the scenario's duration ({duration_s:g} s)", t)


def _resolve_urdf(scenario: Scenario, urdf: str, file: str) -> Path:
    path = Path(urdf)
    candidates = [path] if path.is_absolute() else [scenario.base_dir / path, PROJECT_ROOT / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise ConfigError(file, "plant.robot.urdf", "an existing URDF file", urdf)


def _quoted(kinds: Sequence[str]) -> str:
    return ", ".join(repr(k) for k in kinds)
