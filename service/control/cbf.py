"""CBF-QP safety filter on the computed-torque PD (3.44): the usual robotics baseline.

Each constraint h_i(q) ≤ 0 (linear: ω_iᵀq + ω̄_i; Cartesian: nᵀp(q) − offset) has relative
degree 2; the exponential CBF (Nguyen & Sreenath 2016; Ames et al. 2019) of ψ = −(h + δ):

    ḧ_i + k1 ḣ_i + k0 (h_i + δ_i) ≤ 0,  ḣ = w q̇,  ḧ = w q̈ + ẇ q̇,  w = ∂h/∂q

with q̈ = a + M̂⁻¹ τ̂_d (τ̂_d only with ``feedforward_tau_ext``) for the torque
τ = M̂ a + Ĉq̇ + Ĝ + F̂. Per cycle the QP (solver: daqp, a dual active-set method)

    min_a ½ (a − a_pd)ᵀ M̂ (a − a_pd)       (= ½ ‖τ − τ_pd‖² in the M̂⁻¹ metric)
    s.t.  w_i a ≤ −k1 w_i q̇ − k0 (h_i + δ_i) − ẇ_i q̇ − w_i M̂⁻¹ τ̂_d,   −L ≤ M̂ a + n̂ ≤ L

with a_pd = q̈_r + K_D (q̇_r − q̇) + K_P (q_r − q). ẇ q̇ of a Cartesian row is the backward
difference of w over one period times q̇. If the QP with torque limits is infeasible, it is
solved without them (the drive clamps; the violation shows in the metrics), and if that fails
too the PD torque is sent (``failures`` counts both).

The filter acts on the measured state; the PD tracks q_d itself (no reference projection):
the CBF alone keeps the arm in S. Shapes as in ``pd``.
"""

from __future__ import annotations

import daqp
import numpy as np

from safehrc.config import CbfConfig, ConstraintsConfig
from safehrc.models.base import RobotModel
from safehrc.models.friction import FrictionModel


class CbfSafetyFilter:
    """Pure step ``torque(q, dq, q_r, dq_r, ddq_r, tau_ext=None) -> τ`` [N·m] (n,)."""

    def __init__(
        self,
        model: RobotModel,
        kp: float,
        kd: float,
        params: CbfConfig,
        constraints: ConstraintsConfig,
        period_s: float,
        torque_limit: np.ndarray,
        friction: FrictionModel | None = None,
    ) -> None:
        n = model.dof
        self.model = model
        self.kp = float(kp)
        self.kd = float(kd)
        self.params = params
        self.period_s = float(period_s)
        self.friction = friction
        self.limit = np.asarray(torque_limit, dtype=float)
        lin = constraints.linear
        cart = constraints.cartesian
        self.n_linear = len(lin)
        self._omega = np.array([c.omega for c in lin], dtype=float).reshape(-1, n)
        self._bias = np.array([c.bias for c in lin], dtype=float)
        self._links = [c.link for c in cart]
        self._normals = np.array([c.normal for c in cart], dtype=float).reshape(-1, 3)
        self._plane = np.array([c.offset for c in cart], dtype=float)
        margins = [c.margin for c in lin] + [c.margin for c in cart]
        self._margin = (
            np.array(margins, dtype=float) if params.use_margin else np.zeros(len(margins))
        )
        r = len(margins)
        self.r = r
        self._rows = np.zeros((r + n, n))  # barrier rows, then M̂ (torque limits)
        self._upper = np.zeros(r + n)
        self._lower = np.full(r + n, -1e30)
        self._prev_w = np.zeros((len(cart), n))
        self._have_prev = False
        self._h = np.zeros(r)
        self._acc_pd = np.zeros(n)
        self._bias_torque = np.zeros(n)
        self._f = np.zeros(n)
        self.tau = np.zeros(n)
        self.failures = 0
        self.active = np.zeros(r, dtype=bool)

    def reset(self) -> None:
        self._have_prev = False
        self.failures = 0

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
        r = self.r
        mass = np.array(self.model.mass_matrix(q))
        bias = self._bias_torque
        bias[:] = self.model.coriolis_vector(q, dq)
        bias += self.model.gravity(q)
        if self.friction is not None:
            bias += self.friction.torque(dq, out=self._f)
        acc = self._acc_pd  # (3.44)
        np.subtract(q_r, q, out=acc)
        acc *= self.kp
        acc += self.kd * (dq_r - dq)
        acc += ddq_r
        rows = self._rows
        nl = self.n_linear
        rows[:nl] = self._omega
        np.dot(self._omega, q, out=self._h[:nl])
        self._h[:nl] += self._bias
        drift = np.zeros(r)  # ẇ q̇
        for k in range(r - nl):
            i = nl + k
            jac = self.model.position_jacobian(q, self._links[k])
            np.dot(self._normals[k], jac, out=rows[i])
            pos = self.model.forward_kinematics(q, self._links[k])
            self._h[i] = float(self._normals[k] @ pos) - float(self._plane[k])
            if self._have_prev:
                drift[i] = float((rows[i] - self._prev_w[k]) @ dq) / self.period_s
            self._prev_w[k] = rows[i]
        self._have_prev = True
        w = rows[:r]
        upper = self._upper
        upper[:r] = -p.k1 * (w @ dq) - p.k0 * (self._h + self._margin) - drift
        if p.feedforward_tau_ext and tau_ext is not None:
            upper[:r] -= w @ np.linalg.solve(mass, tau_ext)
        rows[r:] = mass
        upper[r:] = self.limit - bias
        self._lower[r:] = -self.limit - bias
        f = -(mass @ acc)
        a = acc
        if r:
            x, _, flag, _ = daqp.solve(mass, f, rows, upper, self._lower)
            if flag < 1:
                x, _, flag, _ = daqp.solve(mass, f, rows[:r].copy(), upper[:r].copy())
            if flag >= 1:
                a = np.asarray(x)
            else:
                self.failures += 1
            self.active[:] = (w @ a) >= upper[:r] - 1e-9
        np.dot(mass, a, out=self.tau)
        self.tau += bias
        return self.tau
