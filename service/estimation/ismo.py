"""Discrete-time integral sliding mode observer (ISMO), SPEC §2, dissertation Sec. 3.3, at T = 1 ms.

Encoders only: x1 = q is measured, x2 = q̇ never is. e1 = x̂1 − x1, d = M⁻¹ τ_d.

    x̂1' = x̂2 − Γ1 e1 + v1                                                      (3.6)
    x̂2' = M̂⁻¹(x1) (τ_c − Ĉ(x1, x̂2) x̂2 − Ĝ(x1) − F̂(x̂2)) + d̂ + Γ2 v1 + v2       (3.6) + d̂
    v1  = −α_s e1/(‖e1‖ + δ_e) − (ϱ_s + ‖x̂2‖) s/(‖s‖ + δ_s)                     (3.39)
    v2  = ε_s v1/(‖v1‖ + δ_u)                                                   (3.39)
    s   = e1 + σ,  σ' = α_s e1/(‖e1‖ + δ_e) + Γ1 e1,  σ(0) = −e1(0)              (3.8)
    d̂'  = (v_eq − d̂)/τ_f,  v_eq = d̂ + Γ2 v1 + v2,   τ̂_d = M̂(x1) d̂              (3.15)

Three design decisions (docs/observer.md, with their figures from ``safehrc bench
observer``); each has a config value that restores the dissertation's choice:

1. **Discretisation: the s-loop is implicit** (Acary & Brogliato's implicit treatment of the
   set-valued term). Under forward Euler the s-loop s_k = s_{k−1} + T(e2 − ϱ̄ s/(‖s‖+δ_s))
   has the linear gain k = ϱ̄/δ_s (ϱ̄ = ϱ_s + ‖x̂2‖) and diverges for T k > 2, which Tab. 3.5's
   k = 2400 s⁻¹ exceeds at T = 1 ms: it chatters at the sampling rate (SPEC erratum 4;
   tests/test_observer_stability.py). Implicitly, with the encoder reading q_k of the
   period's end,

       s_k = z − T ϱ̄ s_k/(‖s_k‖ + δ_s),   z = x̂1_{k−1} + T x̂2_{k−1} − q_k + σ_{k−1},

   has the closed-form solution s_k = z r/‖z‖ with r the positive root of
   r² + (δ_s + T ϱ̄ − ‖z‖) r − ‖z‖ δ_s = 0 — for δ_s → 0 exactly the implicit sign
   (r = max(0, ‖z‖ − T ϱ̄)): s is held on the manifold without chattering for any gain. Then
   v1 = −α_s e1/(‖e1‖+δ_e) − (z − s_k)/T, and the rest of (3.6) is explicit Euler. The
   measurement q_k thus acts in the step it arrives in (Euler uses it one step later).
   Internal Euler substeps would converge too, but each costs one model evaluation in the
   cycle's compute budget. ``discretization: euler`` keeps the dissertation's scheme.

2. **The equivalent control is the whole injection into the x̂2 channel, not v2 alone.** In
   ideal sliding v1 → 0 and Γ2 v1 + v2 = v2 = d. With boundary layers v1 does not vanish: at
   steady state ė2 = 0 forces Γ2 v1 + v2 = d exactly, while v2 alone carries only the share
   (ε_s/δ_u)/(Γ2 + ε_s/δ_u) of d: v2 alone is biased by the rest. (The author's code,
   `zhang-zengjie/smc-for-robot` ContinuousObserver/sim_manipulator.m, also filters
   M(Γ2 v1 + v2).) ``equivalent_control: v2`` keeps the dissertation's choice.

3. **d̂ is fed back into the x̂2 channel** (the observer's model includes its own external
   torque estimate). Without it the velocity error under a disturbance is e2 ≈ −d/l with
   l = Γ2 + ε_s/δ_u; with it the steady state needs no injection, e2 → 0, and (3.15) becomes
   the integrator d̂ += A (Γ2 v1 + v2) of the whole channel's equivalent control. In the
   linear regime the observer is then a 4th-order observer whose s-loop (gain k = ϱ̄/δ_s)
   low-passes the velocity innovation: a moderate k (the default δ_s) rather than
   near-ideal sliding keeps quantisation noise out of τ̂ at the same delay.
   ``feedback: false`` keeps the dissertation's structure.

**Step tracking** (optional, ``step_band_rad_s2`` > 0): a second, fast first-order filter
(``step_tau_s``) of the same v_eq runs beside d̂; when it leaves d̂ by more than the band on
a joint, the output follows it at the band's edge, τ̂_d = M̂ (d̂ + dz(d̂_fast − d̂, band)),
dz the per-joint dead zone. Inside the band (quantisation noise) the output is the low-noise
d̂; a disturbance step leaves the band within a few ms. The dead zone acts on the output
only: d̂ and the loop stay linear (fed back, the dead zone destabilises the loop). The price
is overshoot on an ideal step: v_eq leads d (it also corrects the velocity error the step
built up). ``step_lead`` < 1 feeds only that share of Γ2 v1 + v2 into the fast filter,
trading delay for overshoot. Smooth disturbances (half sines, ramps) never leave the band:
no overshoot there.

**Step capture** (``step_capture_band_rad_s2`` > 0, beyond the step band): at the band's edge
the output trails the fast filter by the whole band (M̂ times it). When the fast filter leaves
d̂ by more than the capture band, the change is a step, not noise: the band halves each period
while it stays beyond (the output closes on the fast filter in a few periods, without a jump
of the whole band), and it returns with ``step_capture_tau_s`` once the fast filter is back
inside the capture band (to the band within rounding, ≈ 1e-15). Until a first capture nothing
changes, bit for bit; after it, only within that rounding. The capture band sits above the
largest |d̂_fast − d̂| that fast free motion reaches (``cdi-free-fast``), so free motion never
triggers it; capturing at the step band itself would fire in free motion and feed τ̂_d jumps
to the CDI's detection gate.

**Reversal restart** (``step_reversal_s`` > 0): for that long after a joint's x̂2 changes sign,
its fast filter restarts from d̂ every period (the output is d̂): the plant's Coulomb friction,
absent from F̂, flips there at the motion's peak acceleration, a step the step stage would
pass with its overshoot. A lead beyond the capture band is a step (an impact that reverses
the joint): the restart ends. Off, nothing changes, bit for bit.

**Output smoothing** (``smooth_band_rad_s2`` > 0; on by default, with the trend): the output
then passes a slow filter (``smooth_tau_s``) held on a leash of ±band around it per joint:
while the estimate only wanders by quantisation noise the output is the slow filter's, and
when it moves (a ramp, a step) the output follows at most the band behind. In free motion
quantisation noise is the whole error, which the leash removes; the band trades that against
lag on moving disturbances. With ``smooth_trend_tau_s`` > 0 the slow filter is Holt's linear
(level + trend) smoothing instead of a first-order lag: a ramp is followed without the lag, so
the leash can be wider (stable for level and trend gains in (0, 1): Holt's condition 0 < a·b <
4 − 2a). It runs inline in the loop, with no trend arithmetic when it is off (a function call
per joint would cost the cycle more than the filter). The smoothed output is what the CDI
model is trained on (docs/cdi.md): its detection gate sits on τ̂_d's model-error peaks in fast
free motion, which the smoother changes. Both output filters leave x̂2, d̂ and the loop
untouched.

**Stability rule** (``stability_radius``): linearised about zero error the four error states
per joint (e1, σ, e2, d̃) evolve as ξ_k = Φ ξ_{k−1} with a = α_s/δ_e, k = ϱ̄/δ_s,
l = Γ2 + ε_s/δ_u and A = 1 − exp(−T/τ_f) (``error_transition``). A gain set is stable at
period T when the spectral radius of Φ is < 1 at every corner of the sector the boundary
layers span — k ∈ [ϱ_s/δ_s, (ϱ_s + v̄)/δ_s] (v̄ the velocity bound), a ∈ {α_s/δ_e, 0},
l ∈ {Γ2 + ε_s/δ_u, Γ2} (away from zero the secant gains of x/(‖x‖+δ) only shrink). Closed
forms for the implicit scheme when k T ≫ 1: T (Γ1 + α_s/δ_e) < 2 and (1 − A) T l < 2: the
implicit scheme lifts the upper limit on ϱ_s/δ_s, which forward Euler has at roughly
T ϱ̄/δ_s < 2. A lower limit stays in both (the s-loop pole must be faster than the velocity
loop, k ≳ l/2: with the defaults δ_s ≤ 2.5 rad) — a property of the loop, not of T. The
saturation of the boundary layers turns a linear instability into a bounded limit cycle
(chattering at the sampling rate), not divergence. Checked against simulation over a grid of
gains and periods (tests/test_observer_stability.py); ``require_stable`` raises ConfigError
(key ``observer.ismo``) for a gain set that fails the rule when the observer is built
(``estimation.make_observer``).

**Backends.** ``backend="jit"`` (the default) runs the per-joint arithmetic as numba kernels
over one preallocated state (``estimation.ismo_jit``, compiled at construction), allocating
nothing per call; ``backend="python"`` is the reference, the same arithmetic on Python floats.
Both give the same results bit for bit (tests/unit/estimation/test_ismo_backends.py).

Pure step over preallocated arrays; no I/O, clock or logging. Shapes: n = dof, all vectors
(n,); units [rad], [rad/s], [rad/s²], [N·m].
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from safehrc.config import IsmoConfig
from safehrc.errors import ConfigError
from safehrc.models.base import FloatArray, RobotModel
from safehrc.models.friction import FrictionModel

if TYPE_CHECKING:
    from safehrc.estimation.ismo_jit import CompiledIsmo

Vector = list[float] | FloatArray
"""A per-joint state: Python floats (the reference path) or a row of the compiled state."""

IsmoGains = IsmoConfig
"""The gains are the config section itself (``observer.ismo``, declared in safehrc.config)."""

RESYNC_MAX_BAND_ACCEL = 4.0
"""[rad/s²] The gap after held encoders is read as news only when the noise band's width of it
stands for at most this acceleration, 2 band/(N (N − 1) T²) (``_resynchronise``): with the
planar3 arm's encoders (band = two counts of 2000 × 1:100, 63 µrad) from 6 held periods on,
with finer ones sooner (1:160: from 4). Over shorter holds the gap is mostly quantisation, and
reading it as an acceleration amplifies that noise into τ̂_d; the update absorbs it instead.
The value puts the switch near the hold length from which reading the gap beats leaving it
to the update (docs/observer.md, held readings)."""


def thesis_gains(**changes: object) -> IsmoConfig:
    """Tab. 3.5 as printed (δ_a read as δ_e) in the dissertation's scheme: forward Euler, v2
    alone, no feedback, no step tracking, x̂(0) = 0; τ_f (not given) 5 ms. ``changes``
    override fields (e.g. ``discretization="implicit"``)."""
    base: dict[str, Any] = {
        "epsilon_s": 190.0, "rho_s": 240.0, "alpha_s": 10.0, "gamma1": 112.0, "gamma2": 175.0,
        "delta_e": 0.2, "delta_s": 0.1, "delta_u": 0.3, "tau_f_s": 0.005,
        "discretization": "euler", "equivalent_control": "v2", "feedback": False,
        "step_band_rad_s2": 0.0, "step_capture_band_rad_s2": 0.0, "smooth_band_rad_s2": 0.0,
        "initial": "zero",
    }  # fmt: skip
    base.update(changes)
    return dataclasses.replace(IsmoConfig(), **base)


def implicit_boundary_layer(z_norm: float, t_rho: float, delta: float) -> float:
    """‖s‖ = r ≥ 0 solving r + t_rho r/(r + δ) = ‖z‖ (module docstring, decision 1).

    The root of r² + (δ + Tϱ̄ − ‖z‖) r − ‖z‖ δ = 0, computed without cancellation; δ = 0
    gives the implicit sign, max(0, ‖z‖ − Tϱ̄).
    """
    if z_norm <= 0.0:
        return 0.0
    b = delta + t_rho - z_norm
    c = z_norm * delta
    if b <= 0.0:
        return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))
    return 2.0 * c / (b + math.sqrt(b * b + 4.0 * c))  # same root, stable for b > 0


def error_transition(
    gains: IsmoConfig, period_s: float, k: float, a: float | None = None, l: float | None = None
) -> FloatArray:
    """Φ of the linearised per-joint error ξ = (e1, σ, e2, d̃): ξ_k = Φ ξ_{k−1}, (4, 4).

    ``k`` = ϱ̄/δ_s [1/s], ``a`` = α_s/δ_e and ``l`` = Γ2 + ε_s/δ_u [1/s] (defaults: the
    slopes at zero). Plant as the observer's model with constant d; T = ``period_s``.
    """
    T = period_s
    a = gains.alpha_s / gains.delta_e if a is None else a
    l = gains.gamma2 + gains.epsilon_s / gains.delta_u if l is None else l
    g1 = gains.gamma1
    A = 1.0 - math.exp(-T / gains.tau_f_s)
    fb = 1.0 if gains.feedback else 0.0
    # z = s_{k−1} + T e2 = e1 + σ + T e2; v1 = −a e1 − c_z z with c_z the s-loop's gain
    if gains.discretization == "implicit":
        c_z = k / (1.0 + T * k)  # (z − s_k)/T with s_k = z/(1 + T k)
        v1 = np.array([-a - c_z, -c_z, -c_z * T, 0.0])
    else:
        v1 = np.array([-a - k, -k, 0.0, 0.0])  # v1 = −a e1 − k s_{k−1}
    phi = np.zeros((4, 4))
    phi[0] = np.array([1.0 - T * g1, 0.0, T, 0.0]) + T * v1  # e1 += T(e2 − Γ1 e1 + v1)
    phi[1] = np.array([T * (a + g1), 1.0, 0.0, 0.0])  # σ += T(a e1 + Γ1 e1)
    phi[2] = np.array([0.0, 0.0, 1.0, T * fb]) + T * l * v1  # e2 += T(fb d̃ + l v1)
    # d̃ += A (v_eq − d̂): v_eq − d̂ = l v1 with feedback; without it d̃ += A(l v1 − d̂)
    phi[3] = np.array([0.0, 0.0, 0.0, 1.0 - A * (1.0 - fb)]) + A * l * v1
    return phi


def stability_radius(
    gains: IsmoConfig, period_s: float, velocity_bound_rad_s: float | None = None
) -> float:
    """max spectral radius of Φ over the sector corners (module docstring, stability rule).

    < 1: the gain set is stable at ``period_s``; ≥ 1: it is not. Without feedback the d̂
    filter is a stable first-order lag outside the loop and is left out of the check.
    """
    v_bar = gains.velocity_bound_rad_s if velocity_bound_rad_s is None else velocity_bound_rad_s
    k_lo = gains.rho_s / gains.delta_s
    k_hi = (gains.rho_s + v_bar) / gains.delta_s
    a_hi = gains.alpha_s / gains.delta_e
    l_lo = gains.gamma2
    l_hi = gains.gamma2 + gains.epsilon_s / gains.delta_u
    worst = 0.0
    for k in (k_lo, k_hi):
        for a in (a_hi, 0.0):
            for l in (l_hi, l_lo):
                phi = error_transition(gains, period_s, k, a, l)
                if not gains.feedback:
                    phi = phi[:3, :3]
                worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(phi)))))
    return worst


def require_stable(gains: IsmoConfig, period_s: float, source: str = "<config>") -> None:
    """Raise ConfigError (key ``observer.ismo`` of ``source``) unless the gains pass the
    stability rule at ``period_s`` (``stability_radius`` < 1)."""
    radius = stability_radius(gains, period_s, gains.velocity_bound_rad_s)
    if radius >= 1.0:
        raise ConfigError(
            source,
            "observer.ismo",
            f"gains stable at T = {period_s * 1e3:g} ms (spectral radius < 1, "
            "estimation.ismo stability rule)",
            f"spectral radius {radius:.3f}",
        )


class IntegralSlidingModeObserver:
    """Pure step ``update(q, tau_applied, news=None)`` → ``dq_hat`` = x̂2 [rad/s],
    ``tau_ext_hat`` = τ̂_d [N·m] (n,) at the time of q; ``sliding_norm`` = ‖s‖ [rad] (module
    docstring); ``predict(tau_applied)`` for a period without encoders.

    ``model`` is the daemon's M̂, Ĉ, Ĝ (its workspace is used only inside ``update`` and
    ``predict``); ``friction`` the optional F̂ (tanh-smoothed); ``period_s`` T [s];
    ``gap_band_rad`` (n,) [rad] the noise band of the gap the encoders' return leaves after
    held periods (``_resynchronise``; None: the gap is never read, as in replays).
    ``backend`` "jit" (compiled kernels, ``estimation.ismo_jit``) or "python" (the reference:
    Python floats; on a 3-vector one numpy call costs more than the arithmetic it does), the
    same results bit for bit (module docstring). The jit path's inputs are C-contiguous
    float64 (n,) arrays and ``news`` bool, the types it compiles at construction.
    """

    x1_hat: Vector  # x̂1 [rad]
    sigma: Vector  # ∫(α_s e1/(‖e1‖+δ_e) + Γ1 e1) − e1(0): s = e1 + σ
    s: Vector
    d_hat: Vector  # d̂ of (3.15) [rad/s²]
    d_fast: Vector
    step_width: Vector  # the step stage's band now [rad/s²]
    step_hold: Vector  # periods left of the step stage's restart after a reversal
    d_out: Vector  # the output d̂ (after the output filters)
    d_slope: Vector  # the smoother's trend [rad/s² per period]
    _x2: Vector  # x̂2 [rad/s] (the compiled path: ``dq_hat`` itself)

    def __init__(
        self,
        model: RobotModel,
        period_s: float,
        gains: IsmoConfig | None = None,
        friction: FrictionModel | None = None,
        gap_band_rad: FloatArray | None = None,
        backend: str = "jit",
    ) -> None:
        if backend not in ("jit", "python"):
            raise ValueError(f"backend must be 'jit' or 'python', got {backend!r}")
        g = gains or IsmoConfig()
        n = model.dof
        self.model = model
        self.gains = g
        self.friction = friction
        self.period_s = float(period_s)
        self.dof = n
        self.implicit = g.discretization == "implicit"
        self.whole_injection = g.equivalent_control == "injection"
        self.feedback = g.feedback
        self.filter_gain = 1.0 - math.exp(-self.period_s / g.tau_f_s)  # exact (3.15)
        self.step_band = float(g.step_band_rad_s2)
        self.step_gain = 1.0 - math.exp(-self.period_s / g.step_tau_s)
        self._c_fast = float(g.step_lead)
        self.capture_band = float(g.step_capture_band_rad_s2) if self.step_band > 0 else 0.0
        self.capture_gain = 1.0 - math.exp(-self.period_s / g.step_capture_tau_s)
        self.reversal_periods = float(round(g.step_reversal_s / self.period_s))
        self.smooth_band = float(g.smooth_band_rad_s2)
        self.smooth_gain = 1.0 - math.exp(-self.period_s / g.smooth_tau_s)
        trend = g.smooth_trend_tau_s
        self.trend_gain = 1.0 - math.exp(-self.period_s / trend) if trend > 0 else 0.0
        # no band given (replays, which never predict): the gap is never read
        band = np.full(n, np.inf) if gap_band_rad is None else np.broadcast_to(gap_band_rad, (n,))
        self.gap_band: list[float] = [float(b) for b in band]
        self.dq_hat = np.zeros(n)  # x̂2 (the controller's q̇)
        self.tau_ext_hat = np.zeros(n)
        self.sliding_norm = 0.0  # ‖s‖ [rad]
        self._tau = np.zeros(n)
        self._f = np.zeros(n)
        self._out = np.zeros(n)
        self._q_prev = np.zeros(n)
        self._compiled: CompiledIsmo | None = None
        if backend == "jit":
            self._compiled = self._compile(np.array(self.gap_band))
        self.reset()

    def _compile(self, gap_band: FloatArray) -> CompiledIsmo:
        """The compiled path (its kernels compiled or loaded now); the observer's arrays become
        rows of its state."""
        from safehrc.estimation import ismo_jit as k

        g = self.gains
        scalars = {
            k.T: self.period_s, k.ALPHA: g.alpha_s, k.DELTA_E: g.delta_e, k.RHO_S: g.rho_s,
            k.DELTA_S: g.delta_s, k.EPSILON: g.epsilon_s, k.DELTA_U: g.delta_u,
            k.GAMMA1: g.gamma1, k.GAMMA2: g.gamma2, k.IMPLICIT: float(self.implicit),
            k.WHOLE: float(self.whole_injection), k.FB: float(bool(self.feedback)),
            k.A_F: self.filter_gain, k.A_S: self.step_gain, k.BAND: self.step_band,
            k.C_FAST: self._c_fast, k.CAPTURE: self.capture_band, k.A_C: self.capture_gain,
            k.A_O: self.smooth_gain, k.BAND_O: self.smooth_band, k.A_B: self.trend_gain,
            k.RESYNC_MAX: RESYNC_MAX_BAND_ACCEL, k.REVERSAL: self.reversal_periods,
        }  # fmt: skip
        compiled = k.CompiledIsmo(self.model, self.friction, scalars, gap_band)
        row = compiled.row
        self.x1_hat, self.sigma, self.s = row(k.X1), row(k.SIGMA), row(k.S)
        self.d_hat, self.d_fast, self.d_out = row(k.D_HAT), row(k.D_FAST), row(k.D_OUT)
        self.step_width, self.d_slope, self.step_hold = row(k.WIDTH), row(k.SLOPE), row(k.HOLD)
        self.dq_hat = self._x2 = compiled.dq_hat
        self.tau_ext_hat = compiled.tau_ext_hat
        self._q_prev = compiled.q_prev
        return compiled

    def reset(self) -> None:
        """Back to the state before the first update (the next q starts it again)."""
        self.sliding_norm = 0.0
        self._cycles = 0
        self._predicted = 0  # periods carried on the model alone since the last measurement
        if self._compiled is not None:
            self._compiled.reset(self.step_band)
            return
        n = self.dof
        self.x1_hat = [0.0] * n
        self.sigma = [0.0] * n
        self.s = [0.0] * n
        self.d_hat = [0.0] * n
        self.d_fast = [0.0] * n
        self.step_width = [self.step_band] * n
        self.step_hold = [0.0] * n
        self.d_out = [0.0] * n
        self.d_slope = [0.0] * n
        self._x2 = [0.0] * n
        self._qp: list[float] = [0.0] * n
        self.dq_hat.fill(0.0)
        self.tau_ext_hat.fill(0.0)
        self._stale: set[int] = set()  # joints fed an old sample (``news`` False)
        self._rejoining: set[int] = set()  # joints whose readings came back last cycle

    def _start(self, q: FloatArray) -> bool:
        """First samples: x̂1(0) = q(0) ('measured', then x̂2 from the first difference) or 0."""
        self._cycles += 1
        if self._compiled is not None:
            return self._compiled.start(q, self._cycles, self.gains.initial == "measured")
        ql = q.tolist()
        if self._cycles == 1:
            if self.gains.initial == "measured":
                self.x1_hat = list(ql)
            self.sigma = [qi - xi for qi, xi in zip(ql, self.x1_hat, strict=True)]  # s(0) = 0
        elif self.gains.initial == "measured":
            self._x2 = [(a - b) / self.period_s for a, b in zip(ql, self._qp, strict=True)]
            self.dq_hat[:] = self._x2
            self.x1_hat = list(ql)
            self.sigma = [0.0] * self.dof
        else:
            return False
        self._qp = ql
        self._q_prev[:] = q
        return True

    def update(
        self, q: FloatArray, tau_applied: FloatArray, news: np.ndarray | None = None
    ) -> None:
        """Advance from the previous encoder time to this one, over which ``tau_applied``
        [N·m] acted; ``q`` [rad] this cycle's encoders (module docstring, in that order).
        ``news`` (n,) bool: which joints' q is this cycle's reading (None: all;
        ``_track_news``, ``_resynchronise``)."""
        if self._cycles < 2 and self._start(q):
            return
        if self._compiled is not None:
            self.sliding_norm = self._compiled.update(q, tau_applied, news, self._predicted)
            self._predicted = 0
        else:
            self._update_floats(q, tau_applied, news)

    def _update_floats(
        self, q: FloatArray, tau_applied: FloatArray, news: np.ndarray | None
    ) -> None:
        """``update`` on Python floats (the reference path). A method of its own: its list
        comprehensions make cells of its locals, which every call would allocate."""
        g = self.gains
        T = self.period_s
        rng = range(self.dof)
        ql = q.tolist()
        if news is not None or self._stale or self._rejoining:
            self._track_news(ql, news)
        if self._predicted:
            self._resynchronise(ql)
        qp, x1, x2, sigma = self._qp, self.x1_hat, self._x2, self.sigma
        e1 = [x1[i] - qp[i] for i in rng]
        ce = g.alpha_s / (math.hypot(*e1) + g.delta_e)
        pe = [ce * e for e in e1]  # α_s e1/(‖e1‖ + δ_e)
        rho = g.rho_s + math.hypot(*x2)  # ϱ̄ = ϱ_s + ‖x̂2‖
        if self.implicit:
            # z = x̂1 + T x̂2 − q_k + σ; s_k = z r/‖z‖; v1 = −pe − (z − s_k)/T
            z = [x1[i] + T * x2[i] - ql[i] + sigma[i] for i in rng]
            z_norm = math.hypot(*z)
            r = implicit_boundary_layer(z_norm, T * rho, g.delta_s)
            shrink = r / z_norm if z_norm > 0.0 else 0.0
            self.s = [shrink * zi for zi in z]
            cz = (shrink - 1.0) / T
            v1 = [cz * z[i] - pe[i] for i in rng]
            self.sliding_norm = r
        else:
            self.s = [e1[i] + sigma[i] for i in rng]  # s_{k−1}
            s_norm = math.hypot(*self.s)
            cs = rho / (s_norm + g.delta_s)
            v1 = [-cs * self.s[i] - pe[i] for i in rng]
            self.sliding_norm = s_norm
        cu = g.epsilon_s / (math.hypot(*v1) + g.delta_u)  # v2 = cu v1 (3.39)
        ci = g.gamma2 + cu  # Γ2 v1 + v2 = ci v1
        cv = ci if self.whole_injection else cu
        # model acceleration M̂⁻¹(τ_c − Ĉ x̂2 − Ĝ − F̂) at the period's start (explicit Euler)
        tau = self._tau
        tau[:] = tau_applied
        if self.friction is not None:
            tau -= self.friction.torque(self.dq_hat, out=self._f)
        acc = self.model.forward_dynamics(self._q_prev, self.dq_hat, tau).tolist()
        fb = 1.0 if self.feedback else 0.0
        a_f, a_s, band = self.filter_gain, self.step_gain, self.step_band
        capture_band, a_c, width = self.capture_band, self.capture_gain, self.step_width
        a_o, band_o, a_b = self.smooth_gain, self.smooth_band, self.trend_gain
        reversal, hold = self.reversal_periods, self.step_hold
        d_hat, d_fast, d_out, slope = self.d_hat, self.d_fast, self.d_out, self.d_slope
        out = [0.0] * self.dof
        for i in rng:
            sigma[i] += T * (pe[i] + g.gamma1 * e1[i])  # (3.8)
            x1[i] += T * (x2[i] - g.gamma1 * e1[i] + v1[i])  # (3.6)
            forward = x2[i] > 0.0
            x2[i] += T * (acc[i] + ci * v1[i] + fb * d_hat[i])  # (3.6) + d̂
            if reversal != 0.0 and (x2[i] > 0.0) != forward:
                hold[i] = reversal
            d_prev = fb * d_hat[i]
            veq = cv * v1[i] + d_prev
            d_hat[i] += a_f * (veq - d_hat[i])  # (3.15)
            o = d_hat[i]
            if band > 0.0:
                d_fast[i] += a_s * (d_prev + self._c_fast * cv * v1[i] - d_fast[i])
                if hold[i] > 0.0:  # restart after a velocity reversal, unless a step is on
                    if abs(d_fast[i] - o) > capture_band:
                        hold[i] = 0.0
                    else:
                        hold[i] -= 1.0
                        d_fast[i] = o
                dev = d_fast[i] - o
                w = band
                if capture_band:  # beyond the capture band it is a step: close on it
                    w = width[i]
                    w = w * 0.5 if abs(dev) > capture_band else w + a_c * (band - w)
                    width[i] = w
                if dev > w:
                    o += dev - w
                elif dev < -w:
                    o += dev + w
            if band_o > 0.0:  # slow filter (Holt's with a trend) on a leash of ±band_o
                prev = d_out[i]
                y = prev + slope[i] if a_b else prev  # without a trend the slope stays 0
                y += a_o * (o - y)
                o = o - band_o if y < o - band_o else (o + band_o if y > o + band_o else y)
                if a_b:
                    slope[i] += a_b * (o - prev - slope[i])
                d_out[i] = o
            out[i] = o
        self.dq_hat[:] = x2
        self._out[:] = out
        np.dot(self.model.mass_matrix(q), self._out, out=self.tau_ext_hat)  # τ̂_d = M̂(x1) d̂
        self._qp = ql
        self._q_prev[:] = q

    def predict(self, tau_applied: FloatArray) -> FloatArray:
        """A period without this cycle's encoders: x̂ follows the model alone — x̂1 += T x̂2,
        x̂2 += T (M̂⁻¹(τ − Ĉ x̂2 − Ĝ − F̂) + d̂) — with no injection, σ and d̂ (so τ̂_d)
        held. Returns x̂1 [rad] (n,), the position the cycle uses for a held encoder; the next
        ``update`` compares its measurement with it, and reads a gap left by a long hold as an
        acceleration error (``_resynchronise``). (A position extrapolated at constant
        velocity drifts as the arm accelerates, and the injection would read that as a
        disturbance; the model's prediction does not.)"""
        if self._compiled is not None:
            self._compiled.predict(tau_applied)
            self._predicted += 1
            return self._q_prev
        T = self.period_s
        tau = self._tau
        tau[:] = tau_applied
        if self.friction is not None:
            tau -= self.friction.torque(self.dq_hat, out=self._f)
        acc = self.model.forward_dynamics(self._q_prev, self.dq_hat, tau).tolist()
        fb = 1.0 if self.feedback else 0.0
        x1, x2, d_hat = self.x1_hat, self._x2, self.d_hat
        for i in range(self.dof):
            x1[i] += T * x2[i]
            x2[i] += T * (acc[i] + fb * d_hat[i])
        self.dq_hat[:] = x2
        self._qp = list(x1)
        self._q_prev[:] = x1
        self._predicted += 1
        return self._q_prev

    def _track_news(self, q: list[float], news: np.ndarray | None) -> None:
        """A joint whose sample stops being this cycle's reading is put on it at rest (x̂2 = 0;
        d̂ and σ kept): the daemon feeds a joint's newest, old sample once its hold budget is
        spent (and in FAULT), a constant q that the observer, moving at x̂2, would read as a
        sudden stop and turn into a τ̂_d spike. When
        readings come back the arm has moved unseen over an unknown span, not an acceleration
        to read either: the joint starts again as the observer starts (``_start``) — on the
        first sample, then x̂2 from the first difference."""
        x1, x2, qp = self.x1_hat, self._x2, self._qp
        for i in range(self.dof):
            fresh = news is None or bool(news[i])
            if i in self._rejoining:  # the second reading: the velocity from the difference
                self._rejoining.discard(i)
                x2[i] = (q[i] - qp[i]) / self.period_s
                x1[i] = qp[i]  # x̂1 + T x̂2 on this reading, e1 = 0
            elif fresh == (i in self._stale):  # entering (not fresh) or leaving staleness
                self._stale.symmetric_difference_update((i,))
                if fresh:
                    self._rejoining.add(i)
                x1[i] = qp[i] = q[i]  # on the sample, e1 = 0
                x2[i] = 0.0
            else:
                continue
            self._q_prev[i] = x1[i]
            self.dq_hat[i] = x2[i]

    def _resynchronise(self, q: list[float]) -> None:
        """The first encoders after ``predict``-ed periods: explain the gap between the model's
        position and the measurement, and move the state to it, before the update runs.

        From the last measured step (x̂2 then the velocity over the period ahead) the model ran
        N − 1 predicted periods with d̂ held; an acceleration error a, constant over them, left
        x̂2 behind by −a j T after j of them and the position x̂1 + T x̂2 the update compares
        with q by e = −a T² N (N − 1)/2 (Euler is exact for constant acceleration). The
        observer reads a = −2 e/(N (N − 1) T²) as news about the disturbance — d̂ (and its
        output filters) += a, x̂2 += a (N − 1) T — and puts x̂1 + T x̂2 on the measurement, so
        the update starts with no innovation from the gap. Only the gap beyond
        ``gap_band_rad`` is read (quantisation and the observer's own position error would
        otherwise read as rad/s² — one count over two periods is 31 rad/s²); the rest is
        absorbed into x̂1. Holds too short for the band (``RESYNC_MAX_BAND_ACCEL``) are left
        to the update. (Through the injection the s-loop would close the gap within a few
        periods, and the equivalent control would read the acceleration that takes as a
        disturbance: a τ̂_d spike on the encoder's return that the CDI can take for a
        collision.) A joint whose sample is not this cycle's (``news`` False) has a gap that is
        the distance travelled, not news: ``_track_news`` has already put it on its sample at
        rest, where the gap is zero and nothing is read. Without
        ``feedback`` d̂ is not in the model and the injection carries the disturbance: no gap
        is read there."""
        if self._compiled is not None:
            self._compiled.resynchronise(np.asarray(q, dtype=np.float64), self._predicted)
            self._predicted = 0
            return
        n = self._predicted + 1
        self._predicted = 0
        T = self.period_s
        gain = 2.0 / (n * (n - 1) * T * T)
        lag = (n - 1) * T
        x1, x2 = self.x1_hat, self._x2
        for i, band in enumerate(self.gap_band):
            if not self.feedback or gain * band > RESYNC_MAX_BAND_ACCEL:
                continue  # no d̂ in the model, or too short a hold (mostly noise): the update's
            gap = x1[i] + T * x2[i] - q[i]
            beyond = gap - band if gap > band else (gap + band if gap < -band else 0.0)
            a = -gain * beyond
            x2[i] += a * lag
            x1[i] = q[i] - T * x2[i]  # x̂1 + T x̂2 on the measurement
            self.d_hat[i] += a
            self.d_fast[i] += a
            self.d_out[i] += a
        self._qp = list(x1)  # the corrected x̂1 is the previous period's 'measurement': e1 = 0
        self._q_prev[:] = x1
        self.dq_hat[:] = x2
