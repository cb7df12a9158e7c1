"""``safehrc sim`` on our ``lockstep`` bus (frames shared, never copied) and on python-can's
``virtual`` bus (every frame deep-copied per receiver): the same run, bit for bit — every
telemetry and ground-truth array, the events and the metrics, timing left out — for the
3-DoF showcase (one bus: contact, dropped TPDOs, CDI) and the 7-DoF arm on several buses."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.evaluation.simulate import run_simulation
from safehrc.sim_plant.scenario import load_scenario

TIMING = {"compute_us", "stages_us", "loop", "lockstep", "channels", "wall_s"}


def _scrub(value: object) -> object:
    if isinstance(value, dict):
        return {k: _scrub(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list | tuple):
        return [_scrub(v) for v in value]
    return value


@pytest.mark.parametrize(
    ("config_name", "scenario_name", "seconds"),
    [("planar3", "showcase", 4.6), ("lwr4plus", "control-lwr4plus-plane", 4.0)],
)
def test_lockstep_bus_run_equals_the_virtual_bus_run(
    config_name: str, scenario_name: str, seconds: float
) -> None:
    config = load_config(PROJECT_ROOT / "config" / f"{config_name}.yaml")
    scenario = load_scenario(
        PROJECT_ROOT / "config/scenarios" / f"{scenario_name}.yaml",
        config.dof,
        [j.node_id for j in config.joints],
    )
    scenario = dataclasses.replace(scenario, duration_s=seconds)
    ours = run_simulation(config, scenario, None, plots=False, interface="lockstep")
    theirs = run_simulation(config, scenario, None, plots=False, interface="virtual")
    assert ours.metrics["faults"] == [] and ours.metrics["cycles"] == round(seconds * 1000)
    assert ours.telemetry.keys() == theirs.telemetry.keys()
    for key, array in ours.telemetry.items():
        if key in TIMING:
            continue
        other = theirs.telemetry[key]
        assert array.dtype == other.dtype and array.tobytes() == other.tobytes(), key
    assert ours.truth.keys() == theirs.truth.keys()
    for key, value in ours.truth.items():
        if key == "events":
            assert value == theirs.truth[key]
            continue
        assert np.asarray(value).tobytes() == np.asarray(theirs.truth[key]).tobytes(), key
    assert _scrub(ours.events) == _scrub(theirs.events)  # flight records carry compute_us
    dump = json.dumps(_scrub(ours.metrics), sort_keys=True, default=str)
    assert dump == json.dumps(_scrub(theirs.metrics), sort_keys=True, default=str)
