"""bench cdi's held-out free motion: long enough for the encoder-only goal, with the
friction-heavy corner runs in it, and no interaction anywhere."""

from __future__ import annotations

import pytest

from safehrc.bench.cdi import FREE_MOTION_MINUTES, free_motion_scenarios, report_only
from safehrc.config import PROJECT_ROOT, load_config


def _minutes(scenarios) -> float:
    return sum(s.duration_s for s in scenarios) / 60.0


@pytest.mark.parametrize("robot", ["planar3", "lwr4plus"])
def test_held_out_free_motion_reaches_its_length_with_corner_runs(robot: str) -> None:
    config = report_only(load_config(PROJECT_ROOT / "config" / f"{robot}.yaml"))
    scenarios = free_motion_scenarios(config, 30_000, 8.0, at_least=FREE_MOTION_MINUTES)
    assert _minutes(scenarios) >= FREE_MOTION_MINUTES
    assert any(s.name.startswith("cdi-free-corner") for s in scenarios)
    assert all(not s.disturbances for s in scenarios)


def test_the_planar_tuning_set_keeps_its_runs() -> None:
    config = report_only(load_config(PROJECT_ROOT / "config" / "planar3.yaml"))
    names = [s.name for s in free_motion_scenarios(config, 40_000, 6.0)]
    assert names == ["cdi-free"] * 3 + ["cdi-free-fast"]
