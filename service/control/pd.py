"""Computed-torque PD, the dissertation's baseline controller (3.44), SPEC §2.

    τ_c = M̂(q) (q̈_r + K_D (q̇_r − q̇) + K_P (q_r − q)) + Ĉ(q, q̇) q̇ + Ĝ(q)

with q̇ from the estimator (encoders only). K_P = kp I, K_D = kd I (defaults 200, 36).
"""

from __future__ import annotations

import numpy as np

from safehrc.models.base import RobotModel
from safehrc.models.friction import FrictionModel


def computed_torque(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    acc: np.ndarray,
    out: np.ndarray,
    friction: FrictionModel | None = None,
    friction_out: np.ndarray | None = None,
    tau_ext: np.ndarray | None = None,
) -> np.ndarray:
    """τ = M̂(q) a + Ĉ(q, q̇) q̇ + Ĝ(q) [+ F̂(q̇)] [− τ̂_d] into ``out`` (n,): the inverse-dynamics
    step every controller here shares ((3.44), (5.28)); the commanded acceleration ``acc`` is
    the controller's own."""
    np.dot(model.mass_matrix(q), acc, out=out)
    out += model.coriolis_vector(q, dq)
    out += model.gravity(q)
    if friction is not None:
        out += friction.torque(dq, out=friction_out)
    if tau_ext is not None:
        out -= tau_ext
    return out


class ComputedTorquePD:
    """Pure step: ``torque(q, dq, q_r, dq_r, ddq_r) -> τ_c`` [N·m] (n,), preallocated output."""

    def __init__(self, model: RobotModel, kp: float, kd: float) -> None:
        self.model = model
        self.kp = float(kp)
        self.kd = float(kd)
        n = model.dof
        self._acc = np.zeros(n)
        self.tau = np.zeros(n)

    def torque(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        q_r: np.ndarray,
        dq_r: np.ndarray,
        ddq_r: np.ndarray,
        tau_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        """(3.44); ``tau_ext`` is accepted for the common interface and not used."""
        acc = self._acc
        np.subtract(q_r, q, out=acc)
        acc *= self.kp
        acc += self.kd * (dq_r - dq)
        acc += ddq_r
        return computed_torque(self.model, q, dq, acc, self.tau)

    def reset(self) -> None:
        """Nothing to reset: the PD has no state."""
