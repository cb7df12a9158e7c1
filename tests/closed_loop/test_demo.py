"""The demo's runs (``make demo``) do what their scenarios promise: the contact turns the arm
compliant and it returns to the task, the collision stops and holds it until the operator's
authenticated reset, and the run ends without a fault — for the 3-DoF showcase and the 7-DoF
showcase beside its table plane, on either CDI signal."""

from __future__ import annotations

import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.evaluation.simulate import run_simulation
from safehrc.sim_plant.scenario import load_scenario

DEMOS = [
    ("planar3", "showcase"),
    ("lwr4plus", "showcase-lwr4plus"),
    ("lwr4plus-jts", "showcase-lwr4plus"),  # the same arm, the CDI on its torque sensors
]


@pytest.mark.parametrize(("config_name", "scenario_name"), DEMOS)
def test_the_demo_reacts_as_its_scenario_says(config_name: str, scenario_name: str) -> None:
    config = load_config(PROJECT_ROOT / "config" / f"{config_name}.yaml")
    scenario = load_scenario(
        PROJECT_ROOT / "config/scenarios" / f"{scenario_name}.yaml",
        config.dof,
        [j.node_id for j in config.joints],
    )
    result = run_simulation(config, scenario, None, plots=False)
    assert result.metrics["faults"] == []
    truth = list(result.truth["events"])
    contact = next(e for e in truth if e["kind"] == "contact")
    collision = next(e for e in truth if e["kind"] == "collision")
    reset_s = next(o.at_s for o in scenario.operator if o.command == "reset")
    modes = [(e["t_s"], e["from"], e["to"]) for e in result.events if e["kind"] == "mode"]
    reacting = [(t, a, b) for t, a, b in modes if b in ("COMPLIANT", "STOPPED", "NOMINAL")][1:]
    assert [(a, b) for _, a, b in reacting] == [
        ("NOMINAL", "COMPLIANT"),
        ("COMPLIANT", "NOMINAL"),
        ("NOMINAL", "STOPPED"),
        ("STOPPED", "NOMINAL"),
    ], modes
    (t_compliant, _, _), (t_back, _, _), (t_stop, _, _), (t_reset, _, _) = reacting
    assert contact["onset_s"] < t_compliant < contact["end_s"]  # identified while it lasts
    assert t_back > contact["end_s"]  # back to the task after the person let go
    assert collision["onset_s"] < t_stop < collision["onset_s"] + 0.03
    assert t_reset == pytest.approx(reset_s, abs=0.002)
    tel = result.telemetry
    t = np.asarray(tel["t"])
    held = (t > t_stop + 0.002) & (t < reset_s - 0.002)
    q_r = np.asarray(tel["q_r"])[held]
    assert held.any() and np.ptp(q_r, axis=0).max() < 1e-9  # one position, held
    t_truth = np.asarray(result.truth["t"])
    settled = (t_truth > reset_s - 0.2) & (t_truth < reset_s)
    q = np.asarray(result.truth["q"])[settled]
    assert np.abs(q - q_r[-1]).max() < 0.01  # and the arm is there
