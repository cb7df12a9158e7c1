"""Generalised momentum observer (De Luca; Haddadin et al., T-RO 2017), SPEC §2: the baseline.

    p = M̂(q) q̇,   r = K_O [ p − p(0) − ∫ (τ_c + Ĉᵀ(q, q̇) q̇ − Ĝ(q) − F̂(q̇) + r) dt ]
    ⇒ ṙ = K_O (τ_d − r) in the ideal case: r is τ_d through a first-order lag of bandwidth K_O.

Discretised exactly for that lag: with the residual of period (t_{k−1}, t_k]

    ρ_k = (p_k − p_{k−1})/T − τ_c − ½ (β_k + β_{k−1}),   β = Ĉᵀ(q, q̇) q̇ − Ĝ(q) − F̂(q̇)

(τ_c the torque applied over that period, β by the trapezoid rule), r_k = γ r_{k−1} +
(1 − γ) ρ_k with γ = exp(−K_O T); algebraically the integral form above with the integral
taken period by period. q̇ is not measured: it comes from a filtered encoder difference or
from the ISMO's x̂2 (``observer.momentum.velocity``), which is also this estimator's q̂̇.

Pure step, preallocated; shapes (n,), units [rad], [rad/s], [N·m].
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from safehrc.models.base import FloatArray, RobotModel
from safehrc.models.friction import FrictionModel


class VelocitySource(Protocol):
    """What the momentum observer needs of its velocity estimator: ``update``, ``predict``,
    ``dq_hat``."""

    dq_hat: np.ndarray

    def update(
        self, q: np.ndarray, tau_applied: np.ndarray, news: np.ndarray | None = None
    ) -> object: ...
    def predict(self, tau_applied: np.ndarray) -> np.ndarray: ...


class MomentumObserver:
    """Pure step ``update(q, tau_applied)`` → ``tau_ext_hat`` = r [N·m]; ``dq_hat`` [rad/s]
    is the velocity source's estimate (module docstring). K_O = ``k_o`` I [1/s], T [s]."""

    def __init__(
        self,
        model: RobotModel,
        period_s: float,
        k_o: float,
        velocity: VelocitySource,
        friction: FrictionModel | None = None,
    ) -> None:
        n = model.dof
        self.model = model
        self.period_s = float(period_s)
        self.k_o = float(k_o)
        self.gamma = math.exp(-self.k_o * self.period_s)
        self.velocity = velocity
        self.friction = friction
        self.dq_hat = velocity.dq_hat
        self.tau_ext_hat = np.zeros(n)
        self._p = np.zeros(n)
        self._p_prev = np.zeros(n)
        self._beta = np.zeros(n)
        self._beta_prev = np.zeros(n)
        self._rho = np.zeros(n)
        self._f = np.zeros(n)
        self._started = False

    def _momentum_terms(self, q: FloatArray, dq: FloatArray) -> None:
        """p = M̂ q̇ and β = Ĉᵀ q̇ − Ĝ − F̂ into the work arrays."""
        model = self.model
        np.dot(model.mass_matrix(q), dq, out=self._p)
        np.dot(dq, model.coriolis_matrix(q, dq), out=self._beta)  # (Ĉᵀ q̇)_i = Σ_j C_ji q̇_j
        self._beta -= model.gravity(q)
        if self.friction is not None:
            self._beta -= self.friction.torque(dq, out=self._f)

    def update(
        self, q: FloatArray, tau_applied: FloatArray, news: np.ndarray | None = None
    ) -> None:
        """One period: the velocity source first (told ``news``, the estimators' protocol),
        then r (allocation-free)."""
        self.velocity.update(q, tau_applied, news)
        self._momentum_terms(q, self.velocity.dq_hat)
        if not self._started:
            self._started = True
        else:
            rho = self._rho
            np.subtract(self._p, self._p_prev, out=rho)
            rho /= self.period_s
            rho -= tau_applied
            np.add(self._beta, self._beta_prev, out=self._f)
            self._f *= 0.5
            rho -= self._f
            self.tau_ext_hat *= self.gamma
            rho *= 1.0 - self.gamma
            self.tau_ext_hat += rho
        self._p, self._p_prev = self._p_prev, self._p
        self._beta, self._beta_prev = self._beta_prev, self._beta

    def predict(self, tau_applied: FloatArray) -> FloatArray:
        """A period without this cycle's encoders: the velocity source predicts (its
        ``predict``), r is held, and p, β move to the predicted state so that the next
        ``update``'s momentum difference starts from it. Returns the predicted q [rad] (n,)."""
        q = self.velocity.predict(tau_applied)
        self._momentum_terms(q, self.velocity.dq_hat)
        self._p, self._p_prev = self._p_prev, self._p
        self._beta, self._beta_prev = self._beta_prev, self._beta
        return q
