"""Estimators of joint velocity and external torque from encoders only.

Every estimator is a pure step over a preallocated state with one interface, so the cycle does
not care which one runs (``observer.kind``):

    update(q, tau_applied, news=None)  q [rad] (n,) of this cycle's encoders; tau_applied [N·m]
                                       (n,) the joint torque the drives applied over the period
                                       that ended at this cycle's SYNC; news (n,) bool which
                                       joints' q is this cycle's reading (None: all; False: an
                                       old sample fed once the hold budget is spent)
    predict(tau_applied) -> q̂          a cycle without every encoder (a TPDO held): advance on
                                       the model alone, τ̂_d held; q̂ [rad] (n,) the predicted
                                       position (for the held joints)
    dq_hat       [rad/s] (n,)          velocity estimate (the controller's q̇)
    tau_ext_hat  [N·m] (n,)            external torque estimate τ̂_d (zeros if not estimated)

Kinds: ``ismo`` (``estimation.ismo``, SPEC §2), ``momentum`` (``estimation.momentum``, the
baseline; its q̇ from a filtered difference or an ISMO), ``finite_difference``
(``estimation.velocity``, q̂̇ only). Beside the estimator, with joint torque sensors: the
sensor signal's observer (``make_sensor_observer``), τ_ext from the sensors' τ_J.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

import numpy as np

from safehrc.config import DaemonConfig, FrictionEstimateConfig, ObserverConfig
from safehrc.models.base import RobotModel
from safehrc.models.friction import friction_estimate


class Estimator(Protocol):
    dq_hat: np.ndarray
    tau_ext_hat: np.ndarray

    def update(
        self, q: np.ndarray, tau_applied: np.ndarray, news: np.ndarray | None = None
    ) -> object: ...
    def predict(self, tau_applied: np.ndarray) -> np.ndarray: ...


GAP_BAND_COUNTS = 2.0
"""Of the gap between the model's position and the encoder's return after held TPDOs, this many
encoder counts are noise (quantisation and the observer's own position error): absorbed into
x̂1, never read as an acceleration; only the rest is (the ISMO's ``_resynchronise``)."""


def make_sensor_observer(config: DaemonConfig, model: RobotModel) -> Estimator | None:
    """The sensor signal's observer when the drives map joint torque sensors
    (``drives.torque_sensor``), else None: the ISMO of ``observer.ismo`` on the daemon's model,
    fed the sensors' τ_J as its torque input and no F̂ — the drive train's friction acts before
    the sensors — so that its τ̂_d is τ_ext = M̂ q̈ + Ĉ q̇ + Ĝ − τ_J (docs/cdi.md, "Joint torque
    sensor"), the CDI's input with ``cdi.signal: sensor``."""
    if not config.drives.torque_sensor.enabled:
        return None
    observer = replace(config.observer, kind="ismo", friction=FrictionEstimateConfig())
    return make_observer(
        observer, model, config.period_s, _gap_band(config), source=config.source or "<config>"
    )


def make_estimator(config: DaemonConfig, model: RobotModel) -> Estimator:
    """The estimator that ``observer.kind`` names, on the daemon's model (M̂, Ĉ, Ĝ), told
    the joints' encoder resolution."""
    return make_observer(
        config.observer,
        model,
        config.period_s,
        _gap_band(config),
        source=config.source or "<config>",
    )


def _gap_band(config: DaemonConfig) -> np.ndarray:
    """``GAP_BAND_COUNTS`` encoder counts per joint [rad]: one count = 2π/(counts_per_rev ·
    gear_ratio), as drivers.units.JointScaling has it (the algorithms import no drivers)."""
    count = [2 * np.pi / (j.counts_per_rev * j.gear_ratio) for j in config.joints]
    return GAP_BAND_COUNTS * np.array(count)


def make_observer(
    observer: ObserverConfig,
    model: RobotModel,
    period_s: float,
    gap_band_rad: np.ndarray | None = None,
    *,
    source: str = "<config>",
) -> Estimator:
    """``make_estimator`` from the observer section alone (benchmarks replay with it);
    ``gap_band_rad`` (n,) [rad] the noise band of the position gap after held encoders (None:
    the gap is never read — replays hold no encoders). Raises ConfigError (key
    ``observer.ismo`` of ``source``) when the ISMO's gains fail the stability rule at T."""
    from safehrc.estimation.ismo import IntegralSlidingModeObserver, require_stable
    from safehrc.estimation.momentum import MomentumObserver, VelocitySource
    from safehrc.estimation.velocity import FilteredDifference

    kind = observer.kind
    if kind == "ismo" or (kind == "momentum" and observer.momentum.velocity == "ismo"):
        require_stable(observer.ismo, period_s, source)
    friction = friction_estimate(observer)
    if kind == "finite_difference":
        return FilteredDifference(model.dof, period_s, observer.velocity_filter_s)
    if kind == "ismo":
        return IntegralSlidingModeObserver(model, period_s, observer.ismo, friction, gap_band_rad)
    if kind == "momentum":
        velocity: VelocitySource
        if observer.momentum.velocity == "ismo":
            velocity = IntegralSlidingModeObserver(
                model, period_s, observer.ismo, friction, gap_band_rad
            )
        else:
            velocity = FilteredDifference(model.dof, period_s, observer.velocity_filter_s)
        return MomentumObserver(model, period_s, observer.momentum.k_o, velocity, friction)
    raise ValueError(f"unknown observer kind {kind!r}")  # the config's Literal rules this out
