"""Joint torque sensors in the closed loop, lockstep against the simulated plant: the drives'
TPDOs carry the sensors' reading of the transmitted torque (within the modelled noise, offset
and drift), the daemon's τ_ext from them follows the true external torque — friction and all —
and with ``cdi.signal: estimate`` nothing but the recorded sensor signals changes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.evaluation.signals import align
from safehrc.evaluation.simulate import SimResult, run_simulation
from safehrc.sim_plant.scenario import FrictionSpec, InteractionSpec, load_scenario
from safehrc.sim_plant.torque_sensor import ADC_STEP_V, TorqueSensors

PLAIN = load_config(PROJECT_ROOT / "config/planar3.yaml")
SENSOR = load_config(PROJECT_ROOT / "config/planar3-jts.yaml")
GAINS = SENSOR.drives.torque_sensor.nm_per_volt
BASE = load_scenario(PROJECT_ROOT / "config/scenarios/thesis-observer-sin-nodist.yaml", 3)
SCENARIO = dataclasses.replace(
    BASE,
    duration_s=6.0,
    seed=5,
    plant=dataclasses.replace(
        BASE.plant,
        friction=FrictionSpec(coulomb_nm=(0.4, 0.2, 0.1), viscous_nms=(0.2, 0.1, 0.05)),
        substeps=4,
    ),
    disturbances=(
        InteractionSpec(kind="collision", at_s=2.0, duration_s=0.1, peak_nm=(0.0, 8.0, 4.0)),
        InteractionSpec(kind="contact", at_s=3.5, duration_s=1.0, peak_nm=(3.0, 2.0, 1.0)),
    ),
)
REPORT = dataclasses.replace(
    SENSOR.reaction, collision="report", contact="report"
)  # the arm keeps its task: the events stay as scripted


def _run(config, **changes) -> SimResult:
    config = dataclasses.replace(config, reaction=REPORT, **changes)
    return run_simulation(config, SCENARIO, None, plots=False)


@pytest.fixture(scope="module")
def sensor_run() -> SimResult:
    return _run(SENSOR)


def _aligned(result: SimResult) -> tuple[dict, dict]:
    i_d, i_t = align(result.telemetry, result.truth, SENSOR.period_s)
    tel = {k: np.asarray(v)[i_d] for k, v in result.telemetry.items()}
    truth = {k: np.asarray(v)[i_t] for k, v in result.truth.items() if k != "events"}
    return tel, truth


def test_the_sensor_reads_the_transmitted_torque_within_its_errors(sensor_run: SimResult):
    tel, truth = _aligned(sensor_run)
    tau_joint = truth["tau_applied"] - truth["friction"]  # what reaches the link
    error = tel["tau_sensor"] - tau_joint
    spec = SCENARIO.plant.torque_sensor
    sensors = TorqueSensors(spec, GAINS, SCENARIO.seed)  # the plant's draws, same seeds
    expected = sensors.bias_nm + np.outer(tel["t"], sensors.drift_nm_per_s)
    late = tel["t"] > 0.01
    quantisation = ADC_STEP_V * np.abs(np.array(GAINS)) / np.sqrt(12)
    sigma = np.hypot(sensors.noise_nm, quantisation)
    residual = (error - expected)[late]
    assert np.all(np.abs(residual.mean(axis=0)) < 4 * sigma / np.sqrt(late.sum()) + 1e-3)
    np.testing.assert_allclose(residual.std(axis=0), sigma, rtol=0.05)
    assert np.abs(residual).max() < 6 * sigma.max()
    # the sensor sees the drive torque less the friction: far from τ_c where friction acts
    moving = late & (np.abs(truth["dq"]).min(axis=1) > 0.05)
    assert np.abs((tel["tau_sensor"] - truth["tau_applied"])[moving]).mean(axis=0)[0] > 0.3


def test_tau_ext_from_the_sensors_follows_the_external_torque(sensor_run: SimResult):
    tel, truth = _aligned(sensor_run)
    tau_ext = truth["tau_ext"]
    t = tel["t"]
    sensors = TorqueSensors(SCENARIO.plant.torque_sensor, GAINS, SCENARIO.seed)
    quiet = (t > 0.5) & ((t < 2.0) | ((t > 2.4) & (t < 3.5)) | (t > 4.8))
    from_sensor = tel["tau_ext_sensor"] - tau_ext
    estimate = tel["tau_ext_hat"] - tau_ext
    # free motion: τ_ext ≈ 0 up to the sensors' zero offset (τ_ext = M̂q̈ + Ĉq̇ − τ_J) and noise
    offset = from_sensor[quiet].mean(axis=0)
    np.testing.assert_allclose(offset, -sensors.bias_nm, atol=0.05)
    rms = np.sqrt(((from_sensor[quiet] + sensors.bias_nm) ** 2).mean(axis=0))
    assert np.all(rms < 0.15), rms
    # the estimate carries the unmodelled friction (no F̂ in planar3.yaml); the sensors do not
    rms_estimate = np.sqrt((estimate[quiet] ** 2).mean(axis=0))
    assert rms[0] < 0.5 * rms_estimate[0], (rms, rms_estimate)
    # the events: the peaks reached, and the contact's plateau held
    hit = (t > 2.0) & (t < 2.12)
    assert np.abs(tel["tau_ext_sensor"][hit, 1]).max() > 0.8 * np.abs(tau_ext[hit, 1]).max()
    plateau = (t > 3.9) & (t < 4.3)
    np.testing.assert_allclose(
        tel["tau_ext_sensor"][plateau].mean(axis=0) + sensors.bias_nm,
        tau_ext[plateau].mean(axis=0),
        atol=0.15,
    )


def test_the_cdi_on_the_sensor_signal_identifies_the_events(sensor_run: SimResult):
    """The shipped sensor model (config/cdi_model_sensor.npz) in the loop: both events, each
    decided while it lasts."""
    events = sensor_run.metrics["cdi"]["events"]
    assert [(e["truth"], e["decision"]) for e in events] == [
        ("collision", "collision"),
        ("contact", "contact"),
    ]
    assert sensor_run.metrics["cdi"]["false_alarms"] == 0


def test_the_estimate_signal_is_untouched_by_the_sensors(sensor_run: SimResult):
    """Mapping the sensors with ``cdi.signal: estimate`` adds two recorded signals and two TPDO
    bytes and changes nothing the daemon computes or the plant does."""
    estimate_cdi = dataclasses.replace(SENSOR.cdi, signal="estimate", model=PLAIN.cdi.model)
    with_sensors = _run(SENSOR, cdi=estimate_cdi)
    without = _run(PLAIN)
    extra = set(with_sensors.telemetry) - set(without.telemetry)
    assert extra == {"tau_sensor", "tau_ext_sensor"}
    for key, value in without.telemetry.items():
        if key == "compute_us":
            continue
        np.testing.assert_array_equal(with_sensors.telemetry[key], value, err_msg=key)
    for key, value in without.truth.items():
        if key != "events":
            np.testing.assert_array_equal(with_sensors.truth[key], value, err_msg=key)
    assert with_sensors.truth["events"] == without.truth["events"]
    assert with_sensors.metrics["bus"]["load_pct"] == 74.5
    assert without.metrics["bus"]["load_pct"] == 68.5
    # and the sensor signal itself is the one the sensor run recorded (the same plant)
    np.testing.assert_array_equal(
        with_sensors.telemetry["tau_sensor"], sensor_run.telemetry["tau_sensor"]
    )
