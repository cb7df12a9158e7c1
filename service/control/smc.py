"""First-order sliding mode controller with a boundary layer (the chattering baseline).

    τ = M̂(q)(q̈_r − c ė − k sat(σ/φ)) + Ĉ(q, q̇) q̇ + Ĝ(q) + F̂(q̇) − τ̂_d,  σ = ė + c e

the classical boundary-layer SMC (Slotine & Li, Ch. 7) on the same σ (5.8) as the
super-twisting controller, so the two differ only in the switching part. sat(x) = clip(x, −1, 1).
Shapes as in ``super_twisting``.
"""

from __future__ import annotations

import numpy as np

from safehrc.config import SlidingModeConfig
from safehrc.control.pd import computed_torque
from safehrc.models.base import RobotModel
from safehrc.models.friction import FrictionModel


class SlidingModeController:
    """Pure step ``torque(q, dq, q_r, dq_r, ddq_r, tau_ext=None) -> τ`` [N·m] (n,)."""

    def __init__(
        self, model: RobotModel, params: SlidingModeConfig, friction: FrictionModel | None = None
    ) -> None:
        n = model.dof
        self.model = model
        self.params = params
        self.friction = friction
        self.sigma = np.zeros(n)
        self.tau = np.zeros(n)
        self._de = np.zeros(n)
        self._acc = np.zeros(n)
        self._f = np.zeros(n)

    def reset(self) -> None:
        self.sigma.fill(0.0)

    def torque(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        q_r: np.ndarray,
        dq_r: np.ndarray,
        ddq_r: np.ndarray,
        tau_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        p = self.params
        np.subtract(dq, dq_r, out=self._de)
        np.subtract(q, q_r, out=self.sigma)
        self.sigma *= p.c
        self.sigma += self._de
        np.divide(self.sigma, p.boundary_layer, out=self._acc)
        np.clip(self._acc, -1.0, 1.0, out=self._acc)
        self._acc *= -p.k
        self._acc -= p.c * self._de
        self._acc += ddq_r
        computed_torque(
            self.model,
            q,
            dq,
            self._acc,
            self.tau,
            self.friction,
            self._f,
            tau_ext if p.feedforward_tau_ext else None,
        )
        return self.tau
