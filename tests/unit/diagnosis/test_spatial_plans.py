"""Data-set plans for a spatial arm: inside the URDF's limits, clear of the keep-out plane,
friction around the drives' F̂ — and the planar arm's draw untouched by any of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.diagnosis.training.plans import (
    CLEARANCE_M,
    CORNER_SCALES,
    FRICTION_SCALE,
    corner_plans,
    plan_runs,
    workspace,
)
from safehrc.evaluation.cdi_streams import corner_free_scenarios
from safehrc.models.loader import robot_model


@pytest.fixture(scope="module")
def arm7():
    config = load_config(PROJECT_ROOT / "config" / "lwr4plus.yaml")
    return config, robot_model(config)


def _poses(trajectory: dict, samples: int = 90):
    offset = np.array(trajectory["offset"])
    amplitude = np.array(trajectory["amplitude"])
    for s in np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False):
        yield offset + amplitude * math.sin(s + trajectory["phase_rad"])


def test_spatial_runs_stay_inside_the_urdf_limits_and_above_the_table(arm7) -> None:
    config, model = arm7
    pin_model = model.pin_model
    lower, upper = np.array(pin_model.lowerPositionLimit), np.array(pin_model.upperPositionLimit)
    speed = np.array(pin_model.velocityLimit)
    plane = config.constraints.cartesian[0]
    plans = plan_runs(config, 0, 12, 60.0, 30.0, 0.5, 0)
    plans += corner_plans(config, 0, 4, 60.0, 30.0, 0.5, 12)
    moving = 0
    for plan in plans:
        t = plan.trajectory
        assert np.all(np.abs(t["amplitude"]) * t["omega_rad_s"] <= speed + 1e-6), plan.index
        moving += float(np.max(np.abs(t["amplitude"]))) > 0.05
        for q in _poses(t):
            assert np.all(q > lower) and np.all(q < upper), (plan.index, q)
            z = float(np.dot(plane.normal, model.forward_kinematics(q, plane.link)))
            assert z <= plane.offset - plane.margin - CLEARANCE_M + 1e-4, (plan.index, q)
    assert moving >= 10, "the draw shrank nearly every run to the start pose"


def test_spatial_plant_friction_varies_around_the_drives_nominal_friction(arm7) -> None:
    config, _ = arm7
    nominal_c = np.array(config.observer.friction.coulomb_nm)
    nominal_v = np.array(config.observer.friction.viscous_nms)
    for plan in plan_runs(config, 0, 8, 60.0, 30.0, 0.5, 0):
        c = np.array(plan.plant["coulomb_nm"]) / nominal_c
        v = np.array(plan.plant["viscous_nms"]) / nominal_v
        for ratio in (c, v):
            assert np.all(ratio >= FRICTION_SCALE[0] - 1e-3) and np.all(
                ratio <= FRICTION_SCALE[1] + 1e-3
            )
    for k, plan in enumerate(corner_plans(config, 0, 4, 60.0, 30.0, 0.5, 8)):
        lo, hi = CORNER_SCALES[k % 2]
        ratio = np.array(plan.plant["coulomb_nm"]) / nominal_c
        assert np.all(ratio >= lo - 1e-3) and np.all(ratio <= hi + 1e-3), k


def test_the_planar_arm_keeps_its_planar_draw() -> None:
    config = load_config(PROJECT_ROOT / "config" / "planar3.yaml")
    assert workspace(config, robot_model(config)) is None
    for plan in plan_runs(config, 0, 8, 60.0, 30.0, 0.5, 0):
        assert all(0.0 <= c <= 0.3 for c in plan.plant["coulomb_nm"])
        assert (
            abs(sum(plan.trajectory["offset"])) + sum(map(abs, plan.trajectory["amplitude"]))
            <= 2.6 + 1e-4
        )


def test_corner_free_runs_have_no_interactions(arm7) -> None:
    config, _ = arm7
    scenarios = corner_free_scenarios(config, 30_000, 4.0)
    assert len(scenarios) == 2
    assert all(s.disturbances == () for s in scenarios)
    assert all(s.plant.model_error.inertia_scale != 1.0 for s in scenarios)


def test_a_start_pose_inside_the_keep_out_zone_is_refused(arm7) -> None:
    import dataclasses

    config, model = arm7
    segment = dataclasses.replace(config.task.segments[0], offset=(0, 1.6, 0, -0.3, 0, 0.8, 0))
    bad = dataclasses.replace(config, task=dataclasses.replace(config.task, segments=(segment,)))
    with pytest.raises(ValueError, match="start pose"):
        workspace(bad, model)
