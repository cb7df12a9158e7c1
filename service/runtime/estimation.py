"""What the cycle feeds its estimators: the encoders and torques of each cycle, held TPDOs and
the start on two readings (``runtime.daemon``'s estimate stage).

Two estimators can run side by side on the same encoders: the daemon's (``observer.kind``:
q̂̇ for control, τ̂_d from the drives' applied torque τ_c) and, when the drives map joint torque
sensors (``drives.torque_sensor``), the sensor signal's observer: an ISMO on the same
encoders with the sensors' τ_J as its torque input and no friction model
(``estimation.make_sensor_observer``), whose τ̂_d is τ_ext = M̂ q̈ + Ĉ q̇ + Ĝ − τ_J. Both are
fed alike every cycle (updated, or predicted through a held TPDO), so their estimates describe
the same instants.
"""

from __future__ import annotations

import numpy as np

from safehrc.drivers.link import DriveLink
from safehrc.estimation import Estimator


class EstimatorFeed:
    """The estimate stage (module docstring). ``estimator`` is the daemon's; ``sensor`` the
    sensor signal's observer or None; ``hold_cycles`` the TPDO hold budget [cycles].

    ``started``: both run (from two consecutive cycles with every TPDO); ``cycles``: cycles
    fed since the start's first reading (the CDI's warm-up counts them)."""

    def __init__(
        self, estimator: Estimator, sensor: Estimator | None, link: DriveLink, hold_cycles: int
    ) -> None:
        self.estimator = estimator
        self.sensor = sensor
        self.link = link
        self.hold_cycles = hold_cycles
        self.started = False
        self.cycles = 0
        self._first: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (q, τ_c, τ_J)
        self._q_used = np.zeros(link.n)

    def step(self, q_held: np.ndarray, tau_applied: np.ndarray, in_fault: bool) -> np.ndarray:
        """Run the estimators; return the joint angles [rad] (n,) the cycle uses.

        With every encoder of this cycle: the measurement, and the estimators' ``update``. A
        joint without this cycle's TPDO (held within the budget; beyond it the cycle is in
        FAULT) takes the estimator's ``predict``-ed position instead — the model carried one
        period on, τ̂_d held — so that neither the observer nor the controller sees the arm
        stop dead, and the encoder's return is a small correction. (Extrapolating at constant
        velocity drifts as the arm accelerates, and the observer reads the drift as a τ̂_d
        spike; the observer's prediction does not drift so.) While one joint is held every
        joint is predicted (the observers couple the joints), so a fresh encoder waits too —
        for at most the hold budget. The sensor signal's observer is fed the sensors' newest
        readings alike (a held TPDO holds its τ_J too).
        """
        estimator, sensor, link = self.estimator, self.sensor, self.link
        self.cycles += 1
        everyone = bool(link.fresh.all())
        if not self.started:
            self._start(q_held, tau_applied, everyone)
            return q_held
        if (
            everyone
            # Beyond the budget (this cycle faults) and in FAULT the arm is quick-stopped:
            # the model carried on alone would drift without bound (τ = 0, d̂ held) and an
            # operator reset would resume from there; the newest samples stay near the arm.
            or in_fault
            or int(link.missing_streak.max()) > self.hold_cycles
        ):
            # a joint without this cycle's TPDO gives its newest, old sample: not news
            news = None if everyone else link.fresh
            estimator.update(q_held, tau_applied, news)
            if sensor is not None:
                sensor.update(q_held, link.tau_sensor, news)
            return q_held
        predicted = estimator.predict(tau_applied)
        if sensor is not None:
            sensor.predict(link.tau_sensor)
        np.copyto(self._q_used, q_held)
        np.copyto(self._q_used, predicted, where=~link.fresh)
        return self._q_used

    def _start(self, q: np.ndarray, tau_applied: np.ndarray, everyone: bool) -> None:
        """Start on two readings one period apart — every drive's TPDO in this cycle and in the
        one before: x̂(0) and the first difference. A cycle without them starts the wait
        again; the drives are not NOMINAL before (``Daemon._step_enabling``).

        Both readings must be fresh: a held sample taken for the second one gives x̂2 = 0 for
        a moving arm, and the gap the encoders' return then leaves reads as a large
        disturbance."""
        if not everyone:
            self._first = None
            self.cycles = 0  # the CDI's warm-up counts from the start's readings
            return
        tau_joint = self.link.tau_sensor
        if self._first is None:
            self._first = (q.copy(), tau_applied.copy(), tau_joint.copy())
            return
        q0, tau0, joint0 = self._first
        self.estimator.update(q0, tau0)
        self.estimator.update(q, tau_applied)
        if self.sensor is not None:
            self.sensor.update(q0, joint0)
            self.sensor.update(q, tau_joint)
        self._first = None
        self.started = True
