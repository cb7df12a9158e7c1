"""Run plans of a CDI data set: what each lockstep run of ``safehrc train dataset`` does.

The dissertation recorded pHRI on a moving KUKA LWR4+ (Sec. 4.2.2: reciprocating sinusoidal
joint trajectories in both directions, collisions and contacts exerted by hand during the
motion). A plan draws the same in simulation: one sinusoidal task segment of a trajectory
family (cycled over the runs: ``slow``, ``medium``, ``fast`` — amplitude set so the inverse
dynamics peaks at 50–75 % of the drives' torque limit — and ``hold``, almost at rest), random
offsets, per-joint amplitudes of either sign (both directions), random phase; the plant with a
little friction and inertia error (so τ̂_d drifts with the motion, as the dissertation's
signals did); the ``interactions`` generator (``sim_plant.interactions``) drawing collisions
and contacts at a rate per minute from a per-run seed. All of it is a function of the seed,
the stream and the run index (numpy ``Generator``s), recorded in the data set's ``meta``.

``corner_plans`` adds ``fast`` runs at the corners of the plant-variation box: uniform draws
put few runs where model error in τ̂_d is largest — fast motion, friction near its maximum on
every joint, inertia error near ±3 % — and that is where free motion comes closest to the
detection gate.

The plant-variation box: with no friction in the observer's model (F̂ empty, the planar arm),
Coulomb 0–0.3 N·m and viscous 0–0.2 N·m·s per joint, all of it model error; with F̂ (a geared
arm whose drives' friction is known, the 7-DoF), ``FRICTION_SCALE`` × F̂ per joint. Inertia
scale 0.97–1.03 either way.

Spatial arms (``Workspace``): the planar draw's offsets and its |Σ q| bound are the planar
arm's constraint; a spatial arm's runs move around the config's start pose instead, inside
the URDF's position limits (``POSITION_MARGIN_RAD``), ``VELOCITY_SHARE`` of its velocity
limits, and the config's Cartesian keep-out planes with ``CLEARANCE_M`` to spare over their
margin (checked by forward kinematics over a period; the draw shrinks toward the start pose
until it fits).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from safehrc.config import DaemonConfig

if TYPE_CHECKING:
    pass


FAMILIES = ("slow", "medium", "fast", "hold")

MAX_OMEGA_RAD_S = 14.0
"""Fastest task sinusoid of the ``fast`` family (≈ 2.2 Hz)."""

TRAIN_STREAM, EVAL_STREAM, CORNER_STREAM = 0, 1, 2
"""Second word of every per-run seed: training and evaluation runs never share draws."""

CORNER_RUNS = 0
"""Extra training runs at the corners of the plant-variation box (``corner_plans``) by
default: none, as in the shipped model's data set (what corner runs changed: docs/cdi.md)."""

CORNER_TARGET = (0.65, 0.75)
"""Torque peak / limit of the corner runs' ``fast`` trajectories (the box's top: 0.75)."""

FREE_FRICTION_BOX = ((0.0, 0.3), (0.0, 0.2))
"""Coulomb [N·m] and viscous [N·m·s] friction ranges per joint without F̂ (module doc)."""

FRICTION_SCALE = (0.8, 1.2)
"""The plant's friction / F̂ per joint with F̂ (module doc): ±20 %, what a harmonic drive's
friction moves with temperature and load over a working day."""

CORNER_SCALES = ((1.15, 1.2), (0.8, 0.85))
"""Corner runs' friction / F̂ with F̂: near the box's top and bottom in turn."""

CORNER_FREE_BOX = ((0.25, 0.3), (0.15, 0.2))
"""Corner runs' Coulomb and viscous friction without F̂: the top of ``FREE_FRICTION_BOX``."""

POSITION_MARGIN_RAD = 0.15
"""Spatial runs keep this far inside the URDF's position limits."""

VELOCITY_SHARE = 0.8
"""Spatial runs' joint speeds stay below this share of the URDF's velocity limits."""

CLEARANCE_M = 0.05
"""Spatial runs keep this far outside each Cartesian plane's safe set (its margin included)."""

OFFSET_SPAN_RAD = 0.5
"""Spatial runs' offsets: the start pose ± this per joint (before fitting the workspace)."""

FAMILY_RANGES = {
    "slow": ((0.4, 1.2), (0.2, 0.8)),
    "medium": ((1.2, 2.5), (0.15, 0.6)),
    "fast": ((2.5, 5.0), (0.3, 0.8)),
    "hold": ((0.2, 0.5), (0.0, 0.08)),
}
"""Per family: ω range [rad/s] and amplitude range [rad] of the task sinusoid."""


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """One simulation of the data set: what ``meta.runs`` records about it."""

    index: int
    seed: int
    family: str
    duration_s: float
    trajectory: dict[str, Any]
    plant: dict[str, Any]
    generator: dict[str, Any]

    def describe(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def plan_runs(
    config: DaemonConfig,
    seed: int,
    runs: int,
    run_s: float,
    rate_per_min: float,
    collision_share: float,
    stream: int,
    *,
    families: Sequence[str] = FAMILIES,
) -> list[RunPlan]:
    """Draw every run's trajectory, plant variation and generator seed (module docstring)."""
    from safehrc.models.loader import robot_model

    model = robot_model(config)
    limits = np.array([j.torque_limit_nm for j in config.joints], dtype=float)
    space = workspace(config, model)
    coulomb, viscous = friction_box(config, FRICTION_SCALE)
    plans = []
    for r in range(runs):
        rng = np.random.default_rng([seed, stream, r])
        family = families[r % len(families)]
        if space is None:
            trajectory = draw_trajectory(rng, family, model, limits)
        else:
            trajectory = draw_spatial_trajectory(rng, family, model, limits, space)
        plant = draw_plant(rng, config.dof, coulomb, viscous, (0.97, 1.03))
        generator = _generator(rng, rate_per_min, collision_share)
        plans.append(
            RunPlan(
                r,
                int(seed * 100_000 + stream * 50_000 + r),
                family,
                run_s,
                trajectory,
                plant,
                generator,
            )
        )
    return plans


Range = tuple[Any, Any]
"""(low, high): floats, or (n,) arrays for per-joint ranges."""


def friction_box(
    config: DaemonConfig,
    scale: tuple[float, float],
    free_box: tuple[Range, Range] = FREE_FRICTION_BOX,
) -> tuple[Range, Range]:
    """The plant's Coulomb [N·m] and viscous [N·m·s] friction ranges (module doc): the
    absolute ``free_box`` without F̂, ``scale`` × F̂ per joint with it."""
    friction = config.observer.friction
    if not friction.coulomb_nm and not friction.viscous_nms:
        return free_box
    n = config.dof
    c = np.asarray(friction.coulomb_nm or (0.0,) * n, dtype=float)
    v = np.asarray(friction.viscous_nms or (0.0,) * n, dtype=float)
    return (scale[0] * c, scale[1] * c), (scale[0] * v, scale[1] * v)


def draw_plant(
    rng: np.random.Generator,
    n: int,
    coulomb_nm: Range,
    viscous_nms: Range,
    inertia_scale: tuple[float, float],
) -> dict[str, Any]:
    """A run's plant variation, uniform in the given ranges (per joint for the friction; one
    inertia scale), rounded as recorded in the data set's meta; draws in this order."""
    return {
        "coulomb_nm": [round(float(v), 4) for v in rng.uniform(*coulomb_nm, n)],
        "viscous_nms": [round(float(v), 4) for v in rng.uniform(*viscous_nms, n)],
        "inertia_scale": round(float(rng.uniform(*inertia_scale)), 4),
    }


def corner_plans(
    config: DaemonConfig,
    seed: int,
    runs: int,
    run_s: float,
    rate_per_min: float,
    collision_share: float,
    first_index: int,
) -> list[RunPlan]:
    """``runs`` ``fast`` runs at the corners of ``plan_runs``' plant-variation box, indexed
    from ``first_index`` on: Coulomb friction 0.25–0.3 N·m and viscous 0.15–0.2 N·m·s on
    every joint (the box: 0–0.3, 0–0.2; with F̂: ``CORNER_SCALES`` × F̂), inertia scale
    0.97–0.975 or 1.025–1.03 in turn, the
    trajectory's torque peak at ``CORNER_TARGET`` of the limit; interactions as in every run.
    Draws from their own seed stream (``CORNER_STREAM``), so adding them changes no other run.
    """
    from safehrc.models.loader import robot_model

    model = robot_model(config)
    limits = np.array([j.torque_limit_nm for j in config.joints], dtype=float)
    n = config.dof
    space = workspace(config, model)
    plans = []
    for k in range(runs):
        rng = np.random.default_rng([seed, CORNER_STREAM, k])
        if space is None:
            trajectory = draw_trajectory(rng, "fast", model, limits, target=CORNER_TARGET)
        else:
            trajectory = draw_spatial_trajectory(
                rng, "fast", model, limits, space, target=CORNER_TARGET
            )
        low, high = (0.97, 0.975) if k % 2 == 0 else (1.025, 1.03)
        coulomb, viscous = friction_box(config, CORNER_SCALES[k % 2], CORNER_FREE_BOX)
        plant = draw_plant(rng, n, coulomb, viscous, (low, high))
        generator = _generator(rng, rate_per_min, collision_share)
        index = first_index + k
        plans.append(
            RunPlan(
                index,
                int(seed * 100_000 + 90_000 + k),  # clear of the 0/50 000 streams' run seeds
                "fast",
                run_s,
                trajectory,
                plant,
                generator,
            )
        )
    return plans


def _generator(
    rng: np.random.Generator, rate_per_min: float, collision_share: float
) -> dict[str, Any]:
    return {
        "kind": "interactions",
        "rate_per_min": rate_per_min,
        "collision_share": collision_share,
        "seed": int(rng.integers(0, 2**31 - 1)),
        "start_s": 1.5,
        "min_gap_s": 0.4,
    }


def draw_trajectory(
    rng: np.random.Generator,
    family: str,
    model: Any,
    torque_limit_nm: np.ndarray,
    *,
    target: tuple[float, float] = (0.5, 0.75),
) -> dict[str, Any]:
    """One task segment q_d = offset + amplitude sin(ω t + phase) of ``family``.

    Offsets in ±0.8 rad, amplitudes of random sign per joint; |Σ q| stays ≤ 2.6 rad (inside
    planar3.yaml's ±3 rad constraint with its margin). ``fast``: ω raised (up to
    ``MAX_OMEGA_RAD_S``) until the peak of the inverse dynamics over a period is 50–75 % of the
    torque limit (``target``).
    """
    n = len(torque_limit_nm)
    omega_range, amp_range = FAMILY_RANGES[family]
    omega = float(rng.uniform(*omega_range))
    amplitude = rng.uniform(*amp_range, n) * np.where(rng.random(n) < 0.5, -1.0, 1.0)
    offset = rng.uniform(-0.8, 0.8, n)
    phase = float(rng.uniform(0.0, 2.0 * math.pi))
    reach = abs(offset.sum()) + np.abs(amplitude).sum()
    if reach > 2.6:
        offset *= max(0.0, 2.6 - np.abs(amplitude).sum()) / max(abs(offset.sum()), 1e-9)
        offset = np.clip(offset, -0.8, 0.8)
    goal = None
    if family == "fast":
        goal = float(rng.uniform(*target))
        for _ in range(8):  # M q̈ + C q̇ ∝ ω² (G adds a constant): fixed-point steps on ω
            peak = float(
                np.max(_peak_ratio(model, offset, amplitude, omega, phase, torque_limit_nm))
            )
            omega = min(MAX_OMEGA_RAD_S, omega * math.sqrt(goal / max(peak, 1e-9)))
    return _segment(family, offset, amplitude, omega, phase, goal, model, torque_limit_nm)


def _segment(
    family: str,
    offset: np.ndarray,
    amplitude: np.ndarray,
    omega: float,
    phase: float,
    goal: float | None,
    model: Any,
    torque_limit_nm: np.ndarray,
) -> dict[str, Any]:
    """A drawn segment as the data set's meta records it (rounded), with its torque peaks."""
    peak_ratio = _peak_ratio(model, offset, amplitude, omega, phase, torque_limit_nm)
    return {
        "family": family,
        "offset": [round(float(v), 5) for v in offset],
        "amplitude": [round(float(v), 5) for v in amplitude],
        "omega_rad_s": round(omega, 5),
        "phase_rad": round(phase, 5),
        "torque_peak_ratio": [round(float(v), 3) for v in peak_ratio],
        "torque_target_ratio": goal,
    }


def _peak_ratio(
    model: Any,
    offset: np.ndarray,
    amplitude: np.ndarray,
    omega: float,
    phase: float,
    limit: np.ndarray,
) -> np.ndarray:
    """max over a period of |M q̈_d + C q̇_d + G| / limit, per joint."""
    peak = np.zeros(len(limit))
    for s in np.linspace(0.0, 2.0 * math.pi, 240, endpoint=False):
        arg = s + phase
        q = offset + amplitude * math.sin(arg)
        dq = amplitude * omega * math.cos(arg)
        ddq = -amplitude * omega * omega * math.sin(arg)
        tau = np.asarray(model.inverse_dynamics(q, dq, ddq))
        peak = np.maximum(peak, np.abs(tau))
    return np.asarray(peak / limit)


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Where a spatial arm's data runs move (module doc). Shapes (n,) [rad], [rad/s];
    ``planes``: (frame, unit normal into the keep-out zone, the plane's offset less its margin
    and ``CLEARANCE_M``) — a point p is clear when normalᵀ p ≤ that offset."""

    center: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray
    planes: tuple[tuple[str, np.ndarray, float], ...]

    def clear(self, model: Any, q: np.ndarray) -> bool:
        """Whether pose ``q`` is inside the position limits and clear of every plane."""
        if np.any(q < self.lower) or np.any(q > self.upper):
            return False
        return all(
            float(normal @ model.forward_kinematics(q, frame)) <= offset
            for frame, normal, offset in self.planes
        )


def workspace(config: DaemonConfig, model: Any) -> Workspace | None:
    """The spatial arm's ``Workspace`` from the URDF's limits and the config's start pose and
    Cartesian constraints; ``None`` for a planar arm (its runs keep the planar draw)."""
    if getattr(model, "planar", True) or not hasattr(model, "pin_model"):
        return None
    pin_model = model.pin_model
    center = np.array(config.task.segments[0].offset, dtype=float)
    planes = tuple(
        (c.link, np.array(c.normal, dtype=float), float(c.offset) - c.margin - CLEARANCE_M)
        for c in config.constraints.cartesian
    )
    space = Workspace(
        center=center,
        lower=np.array(pin_model.lowerPositionLimit, dtype=float) + POSITION_MARGIN_RAD,
        upper=np.array(pin_model.upperPositionLimit, dtype=float) - POSITION_MARGIN_RAD,
        speed=VELOCITY_SHARE * np.array(pin_model.velocityLimit, dtype=float),
        planes=planes,
    )
    if not space.clear(model, center):
        raise ValueError("the config's start pose (task.segments[0].offset) is not clear")
    return space


PERIOD_SAMPLES = 240
"""Points per period where trajectories are checked (torque peak, workspace)."""


def draw_spatial_trajectory(
    rng: np.random.Generator,
    family: str,
    model: Any,
    torque_limit_nm: np.ndarray,
    space: Workspace,
    *,
    target: tuple[float, float] = (0.5, 0.75),
) -> dict[str, Any]:
    """One task segment q_d = offset + amplitude sin(ω t + phase) of ``family`` for a spatial
    arm: offsets around ``space.center``, amplitudes of random sign per joint, |amplitude| ω
    within ``space.speed``; ``fast``: ω raised (up to ``MAX_OMEGA_RAD_S``, the amplitudes
    shrinking with the speed bound) toward a torque peak of ``target`` × the limit. Then
    offsets and amplitudes shrink toward the centre (× 0.8 a step) until every point of a
    period is clear (``Workspace.clear``)."""
    n = len(torque_limit_nm)
    omega_range, amp_range = FAMILY_RANGES[family]
    omega = float(rng.uniform(*omega_range))
    amplitude = rng.uniform(*amp_range, n) * np.where(rng.random(n) < 0.5, -1.0, 1.0)
    offset = space.center + rng.uniform(-OFFSET_SPAN_RAD, OFFSET_SPAN_RAD, n)
    phase = float(rng.uniform(0.0, 2.0 * math.pi))

    def within_speed(a: np.ndarray, w: float) -> np.ndarray:
        return np.asarray(np.clip(a, -space.speed / w, space.speed / w))

    amplitude = within_speed(amplitude, omega)
    goal = None
    if family == "fast":
        goal = float(rng.uniform(*target))
        drawn = amplitude.copy()
        for _ in range(8):  # as draw_trajectory's fixed point, the speed bound applied
            peak = float(
                np.max(_peak_ratio(model, offset, amplitude, omega, phase, torque_limit_nm))
            )
            omega = min(MAX_OMEGA_RAD_S, omega * math.sqrt(goal / max(peak, 1e-9)))
            amplitude = within_speed(drawn, omega)
    for _ in range(40):
        if _period_clear(model, space, offset, amplitude, omega, phase):
            break
        offset = space.center + 0.8 * (offset - space.center)
        amplitude = 0.8 * amplitude
    else:
        offset, amplitude = space.center.copy(), np.zeros(n)
    return _segment(family, offset, amplitude, omega, phase, goal, model, torque_limit_nm)


def _period_clear(
    model: Any,
    space: Workspace,
    offset: np.ndarray,
    amplitude: np.ndarray,
    omega: float,
    phase: float,
) -> bool:
    """Whether every sampled pose of a period is clear (the speed bound holds by the draw)."""
    for s in np.linspace(0.0, 2.0 * math.pi, PERIOD_SAMPLES, endpoint=False):
        if not space.clear(model, offset + amplitude * math.sin(s + phase)):
            return False
    return True
