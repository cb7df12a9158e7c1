"""Simulated joint torque sensors: strain gauges on the link side of each gear, read by the
drive's analog input (``drivers.torque_sensor`` has the master's side and the wiring).

What the sensor measures. With a rigid joint the drive train (motor, gear) and the link are
coupled through the sensor's flexure, so the torque across it is the torque the drive train
delivers to the link: the motor's joint torque minus the losses before the sensor — the
friction of (3.1) (motor bearings and gear: the plant's F(q̇), the holding brake's torque
included, both on the motor side) and the rotor's inertial torque (none in a plant without
rotor inertia). On the link side it balances the rigid-body dynamics:

    τ_J = τ_c − F(q̇) = M(q) q̈ + C(q, q̇) q̇ + G(q) − τ_d                 (from (3.1))

so τ_ext = M q̈ + C q̇ + G − τ_J needs no friction model — what makes a torque sensor's
external torque better than the motor side's (Haddadin et al., T-RO 2017, Sec. IV). A sample
is the mean of τ_J over the period that ended at the SYNC (``transmitted_torque``: the drive
torque held over the period minus the mean friction the integrator reports), as an
anti-aliased reading; the first SYNC reads the static torque G(q(0)).

The reading (``TorqueSensors.sample``), per joint j and sample k at time t_k:

    τ_meas = τ_J + b_j + ḃ_j t_k + σ w_k,   w_k ~ N(0, 1) i.i.d.
    U = τ_meas / g_j, clipped to the input's ±10 V, quantised by its 12-bit converter
    (20 V / 4096 = 4.88 mV), reported in whole mV (EPOS4 0x3160:01, INTEGER16)

with g_j the amplifier's calibration [N·m/V] (the config's ``drives.torque_sensor.nm_per_volt``:
full scale FS_j = 10 V · |g_j|), the zero offset b_j and the drift rate ḃ_j drawn once per run
uniformly within ±``bias_fs`` FS_j and ±``drift_fs_per_h`` FS_j per hour, and σ =
``noise_fs`` FS_j. Defaults and their sources: docs/cdi.md, "Joint torque sensor".
Deterministic: one generator seeded from the scenario's seed and the sensor's own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from safehrc.schema import param

INPUT_RANGE_V: Final = 10.0
"""The analog input's range ±10 V (EPOS4 hardware reference: differential, 12-bit)."""
ADC_STEP_V: Final = 2.0 * INPUT_RANGE_V / 4096
"""One step of the input's 12-bit converter [V]."""
_SEED_TAG: Final = 0x4A5453  # "JTS": a stream of its own beside the world's generators


@dataclass(frozen=True)
class TorqueSensorSpec:
    """The joint torque sensors' errors, as fractions of each sensor's full scale (module
    docstring); used when the daemon config maps the sensors (``drives.torque_sensor``)."""

    noise_fs: float = param(
        2e-4, ge=0, le=0.1, doc="σ of the white noise per sample, a fraction of full scale"
    )
    bias_fs: float = param(
        1e-3, ge=0, le=0.1, doc="zero offsets drawn within ± this fraction of full scale"
    )
    drift_fs_per_h: float = param(
        1e-3, ge=0, le=1.0, units="1/h", doc="zero drift rates drawn within ± this, per hour"
    )
    seed: int = param(0, ge=0, doc="the sensors' generator seed (with the scenario's seed)")


def transmitted_torque(
    tau_applied: np.ndarray, friction: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """Mean τ_J over a period [N·m] (n,): the drive torque held over it minus the mean
    friction (and brake) torque of the drive train (module docstring)."""
    np.subtract(tau_applied, friction, out=out)
    return out


class TorqueSensors:
    """The n sensors of an arm and their drives' analog inputs (module docstring).

    ``nm_per_volt`` (n,) the amplifiers' calibration [N·m/V]; ``period_s`` [s]; after
    ``sample``: ``millivolts`` (n,) int64, the inputs' values, and ``error_nm`` (n,) the
    reading's error before the converter, b + ḃ t + σ w [N·m].
    """

    def __init__(
        self,
        spec: TorqueSensorSpec,
        nm_per_volt: Sequence[float],
        scenario_seed: int,
    ) -> None:
        gain = np.asarray(nm_per_volt, dtype=np.float64)
        n = gain.size
        full_scale = INPUT_RANGE_V * np.abs(gain)
        self._rng = np.random.default_rng([scenario_seed, spec.seed, _SEED_TAG])
        self.gain = gain
        self.bias_nm = self._rng.uniform(-1.0, 1.0, n) * spec.bias_fs * full_scale
        self.drift_nm_per_s = (
            self._rng.uniform(-1.0, 1.0, n) * spec.drift_fs_per_h * full_scale / 3600.0
        )
        self.noise_nm = spec.noise_fs * full_scale
        self.millivolts = np.zeros(n, dtype=np.int64)
        self.error_nm = np.zeros(n)
        self._volts = np.zeros(n)

    def sample(self, tau_joint: np.ndarray, t: float) -> np.ndarray:
        """The inputs' values [mV] (n,) for the transmitted torque ``tau_joint`` [N·m] (n,) at
        time ``t`` [s] (``millivolts``, overwritten)."""
        error = self.error_nm
        np.multiply(self._rng.standard_normal(self.gain.size), self.noise_nm, out=error)
        error += self.bias_nm
        error += self.drift_nm_per_s * t
        volts = self._volts
        np.add(tau_joint, error, out=volts)
        volts /= self.gain
        np.clip(volts, -INPUT_RANGE_V, INPUT_RANGE_V, out=volts)
        codes = np.clip(np.rint(volts / ADC_STEP_V), -2048, 2047)
        np.rint(codes * ADC_STEP_V * 1e3, out=volts)
        self.millivolts[:] = volts
        return self.millivolts
