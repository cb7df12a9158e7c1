"""The simulated joint torque sensors (sim_plant/torque_sensor.py): the reading's noise, zero
offset, drift, the analog input's range and converter, and the drive's TPDO that carries it."""

from __future__ import annotations

import numpy as np
import pytest

from safehrc.drivers.codec import encode_sdo_download_request
from safehrc.drivers.od import load_od
from safehrc.drivers.units import JointScaling
from safehrc.errors import ConfigError
from safehrc.sim_plant.drive import SimulatedDrive
from safehrc.sim_plant.scenario import load_scenario
from safehrc.sim_plant.torque_sensor import (
    ADC_STEP_V,
    INPUT_RANGE_V,
    TorqueSensors,
    TorqueSensorSpec,
    transmitted_torque,
)

GAINS = (10.0, -5.0, 2.0)  # N·m/V: full scales 100, 50, 20 N·m


def _decode(sensors: TorqueSensors) -> np.ndarray:
    return sensors.millivolts * 1e-3 * sensors.gain


def test_an_ideal_sensor_reads_the_torque_to_the_converters_step() -> None:
    sensors = TorqueSensors(TorqueSensorSpec(noise_fs=0, bias_fs=0, drift_fs_per_h=0), GAINS, 0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        tau = rng.uniform(-15.0, 15.0, 3)
        sensors.sample(tau, 1.0)
        step_nm = ADC_STEP_V * np.abs(sensors.gain)
        # the 12-bit step, then whole mV: within half a step plus half a mV
        assert np.all(np.abs(_decode(sensors) - tau) <= step_nm / 2 + 0.5e-3 * np.abs(sensors.gain))
    sensors.sample(np.array([150.0, 150.0, -150.0]), 0.0)  # beyond every full scale
    assert sensors.millivolts.tolist() == [9995, -10000, -10000]  # the input's ±10 V, 12 bits
    assert INPUT_RANGE_V == 10.0


def test_noise_offset_and_drift_are_the_specified_ones() -> None:
    spec = TorqueSensorSpec(noise_fs=2e-3, bias_fs=5e-3, drift_fs_per_h=0.36, seed=4)
    sensors = TorqueSensors(spec, GAINS, scenario_seed=11)
    full_scale = INPUT_RANGE_V * np.abs(np.array(GAINS))
    assert np.all(np.abs(sensors.bias_nm) <= spec.bias_fs * full_scale)
    assert np.all(np.abs(sensors.drift_nm_per_s) <= spec.drift_fs_per_h * full_scale / 3600)
    assert np.allclose(sensors.noise_nm, spec.noise_fs * full_scale)
    tau = np.array([3.0, -1.0, 0.5])
    rows = 20_000
    t = np.arange(rows) * 1e-3
    errors = np.empty((rows, 3))
    for k in range(rows):
        sensors.sample(tau, t[k])
        errors[k] = _decode(sensors) - tau
    # error = b + ḃ t + σ w (+ the converter's step): fit offset and slope per joint
    for j in range(3):
        slope, offset = np.polyfit(t, errors[:, j], 1)
        residual = errors[:, j] - (offset + slope * t)
        quantisation = ADC_STEP_V * abs(GAINS[j]) / np.sqrt(12)
        sigma = np.hypot(sensors.noise_nm[j], quantisation)
        assert abs(offset - sensors.bias_nm[j]) < 4 * sigma / np.sqrt(rows) * 2
        assert abs(slope - sensors.drift_nm_per_s[j]) < 0.01 * full_scale[j] / 3600 + 1e-6
        assert residual.std() == pytest.approx(sigma, rel=0.05)


def test_the_same_seeds_give_the_same_readings() -> None:
    spec = TorqueSensorSpec(seed=3)
    a, b = TorqueSensors(spec, GAINS, 7), TorqueSensors(spec, GAINS, 7)
    c = TorqueSensors(spec, GAINS, 8)
    for k in range(50):
        tau = np.full(3, 0.1 * k)
        assert a.sample(tau, k * 1e-3).tolist() == b.sample(tau, k * 1e-3).tolist()
        c.sample(tau, k * 1e-3)
    assert not np.array_equal(a.bias_nm, c.bias_nm)


def test_transmitted_torque_is_the_drive_torque_less_the_drive_trains_friction() -> None:
    out = np.zeros(2)
    transmitted_torque(np.array([5.0, -2.0]), np.array([0.5, -0.25]), out)
    assert out.tolist() == [4.5, -1.75]


def test_the_drive_sends_the_analog_input_in_its_tpdo_once_mapped() -> None:
    drive = SimulatedDrive(1, JointScaling(2000, 100, 0.513), load_od(1))
    drive.boot()
    # TPDO1 mapped over SDO as the master does it: statusword, position, analog input 1
    objects = drive.objects
    for index, sub, value, size in (
        (0x1800, 1, 0x80000181, 4),
        (0x1A00, 0, 0, 1),
        (0x1A00, 1, 0x60410010, 4),
        (0x1A00, 2, 0x60640020, 4),
        (0x1A00, 3, 0x31600110, 4),
        (0x1A00, 0, 3, 1),
        (0x1800, 2, 1, 1),
        (0x1800, 1, 0x181, 4),
    ):
        request = encode_sdo_download_request(index, sub, value.to_bytes(size, "little"))
        (answer,) = drive.handle(0x601, request)
        assert answer[1][0] == 0x60, (hex(index), sub, answer[1].hex())  # download confirmed
    drive.handle(0x000, bytes([0x01, 0]))  # NMT start
    objects.set_analog_input(1, -1234)
    drive.on_sync()
    tpdo1 = [data for cob, data in drive.latch_position(0.0) if cob == 0x181]
    assert len(tpdo1) == 1 and len(tpdo1[0]) == 8
    assert tpdo1[0][6:] == (-1234).to_bytes(2, "little", signed=True)
    objects.set_analog_input(1, 99_999)  # the INTEGER16 saturates
    assert drive.value(0x3160, 1) == 0x7FFF


def test_scenario_keys_are_declared_and_checked(tmp_path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nduration_s: 1\nplant: {torque_sensor: {noise_fs: 0.001, seed: 2}}\n")
    spec = load_scenario(path, 3).plant.torque_sensor
    assert (spec.noise_fs, spec.bias_fs, spec.seed) == (0.001, TorqueSensorSpec().bias_fs, 2)
    path.write_text("name: s\nduration_s: 1\nplant: {torque_sensor: {noise_fs: -1}}\n")
    with pytest.raises(ConfigError, match=r"plant\.torque_sensor\.noise_fs"):
        load_scenario(path, 3)
    path.write_text("name: s\nduration_s: 1\nplant: {torque_sensor: {gain: 1}}\n")
    with pytest.raises(ConfigError, match=r"plant\.torque_sensor\.gain"):
        load_scenario(path, 3)
