"""Compiled (numba) path of ``ismo.IntegralSlidingModeObserver``: its per-joint arithmetic
(``update``, ``predict``, ``_track_news``, ``_resynchronise``, ``_start``) as kernels over one
preallocated state matrix, the same operations in the same order as the Python-float path
(``backend="python"``, the reference), so that the results are bit for bit the same
(tests/unit/estimation/test_ismo_backends.py).

Why: on n = 3…7 joints the Python path's cost is the interpreter's (lists, ``tolist``,
``math.hypot(*v)``), not arithmetic (docs/observer.md, compute; figures in docs/results.md).

What stays outside the kernels, and why:

* F̂ (``FrictionModel.torque``): numpy's array ``tanh`` is its own SIMD kernel, which the C
  library's scalar ``tanh`` in a loop does not reproduce; it is computed as before, into a row
  of the state, and the kernel reads it.
* A general model's M̂⁻¹(τ − Ĉ x̂2 − Ĝ) and M̂(q) (Pinocchio for the 7-DoF arm, which numba
  cannot call), and the product M̂ d̂ with it (``np.dot``, as before). For ``Planar3Model`` the
  closed form is compiled (``models.planar3_jit``) and the product is ``np.dot`` inside the
  kernel, which calls the same BLAS as numpy's: one kernel call per period without F̂.

The state: rows (``ROWS``, n) of one float64 matrix ``st``, row views of which are the
observer's public arrays (``dq_hat`` = x̂2, ``tau_ext_hat``, ``x1_hat`` …); flags (stale,
rejoining) are 0/1 rows. The constants and the step's scalars: ``SCALARS`` slots of one float64
vector ``sc``. Multi-argument ``math.hypot`` is CPython 3.11's ``vector_norm`` (replicated
here to the bit; 3.12 changed it — fma products, a rescaled recursion below the normal range —
and the test compares the replica with the running interpreter's).

``cache=True`` keeps the machine code in ``__pycache__`` (or ``NUMBA_CACHE_DIR``);
``CompiledIsmo`` calls every kernel it uses at construction, so that nothing compiles inside
the cycle. Inputs are C-contiguous float64 (n,) arrays (``news`` bool), the types compiled at
construction. Numba wraps each array argument of a call in one small record of its own (no
array); the kernels allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from safehrc.models.base import FloatArray, RobotModel
from safehrc.models.friction import FrictionModel
from safehrc.models.planar3 import Planar3Model
from safehrc.models.planar3_jit import coefficients
from safehrc.models.planar3_jit import forward_dynamics as planar3_acceleration
from safehrc.models.planar3_jit import mass_matrix as planar3_mass_matrix

# rows of the state matrix
X1, SIGMA, S, D_HAT, D_FAST, WIDTH, D_OUT, SLOPE, X2, Q_PREV, TAU_EXT = range(11)
STALE, REJOIN, GAP, E1, PE, V1, Z, OUT, TAU, FRIC, ACC, HOLD = range(11, 23)
ROWS = 23
# slots of the scalar vector: gains and derived constants, flags (0/1), the step's scalars
T, ALPHA, DELTA_E, RHO_S, DELTA_S, EPSILON, DELTA_U, GAMMA1, GAMMA2 = range(9)
IMPLICIT, WHOLE, FB, A_F, A_S, BAND, C_FAST, CAPTURE, A_C, A_O, BAND_O, A_B = range(9, 21)
RESYNC_MAX, FRICTION, CLOSED, CI, CV, REVERSAL, COEF = range(21, 28)
SCALARS = COEF + 6  # the closed form's (a1, a2, a3, b1, b2, b3) last


@njit(cache=True, nogil=True)
def _dl_mul(x: float, y: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """Dekker's exact product (CPython 3.11 ``dl_mul``, Veltkamp split): x y = hi + lo."""
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True, nogil=True)
def vector_norm(v: np.ndarray) -> float:  # pragma: no cover - compiled
    """``math.hypot(*v)`` of CPython 3.11 (Modules/mathmodule.c ``math_hypot`` and
    ``vector_norm``): scaled by a power of two, squares as exact double-length products,
    compensated sums, one differential correction; below the normal range divided by the
    maximum instead. inf before NaN, as there."""
    n = v.shape[0]
    mx = 0.0
    found_nan = False
    for i in range(n):
        x = abs(v[i])
        found_nan |= x != x
        if x > mx:
            mx = x
    if math.isinf(mx):
        return mx
    if found_nan:
        return math.nan
    if mx == 0.0 or n <= 1:
        return mx
    max_e = math.frexp(mx)[1]
    if max_e < -1023:  # ldexp(1, −max_e) would overflow
        csum = 1.0
        frac = 0.0
        for i in range(n):
            x = abs(v[i]) / mx
            x = x * x
            old = csum
            csum += x
            frac += (old - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -max_e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for i in range(n):
        x = abs(v[i]) * scale
        hi, lo = _dl_mul(x, x)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@njit(cache=True, nogil=True)
def implicit_boundary_layer(z_norm: float, t_rho: float, delta: float) -> float:  # pragma: no cover
    """``ismo.implicit_boundary_layer``, compiled."""
    if z_norm <= 0.0:
        return 0.0
    b = delta + t_rho - z_norm
    c = z_norm * delta
    if b <= 0.0:
        return 0.5 * (-b + math.sqrt(b * b + 4.0 * c))
    return 2.0 * c / (b + math.sqrt(b * b + 4.0 * c))


@njit(cache=True, nogil=True)
def track_news(
    q: np.ndarray, news: np.ndarray, st: np.ndarray, t: float
) -> None:  # pragma: no cover
    """``IntegralSlidingModeObserver._track_news`` (a no-op when every joint is fresh and none
    stale or rejoining)."""
    x1, x2, qp = st[X1], st[X2], st[Q_PREV]
    for i in range(q.shape[0]):
        fresh = news[i]
        stale = st[STALE, i] != 0.0
        if st[REJOIN, i] != 0.0:  # the second reading: the velocity from the difference
            st[REJOIN, i] = 0.0
            x2[i] = (q[i] - qp[i]) / t
            x1[i] = qp[i]
        elif fresh == stale:  # entering (not fresh) or leaving staleness
            st[STALE, i] = 0.0 if stale else 1.0
            if fresh:
                st[REJOIN, i] = 1.0
            x1[i] = q[i]
            qp[i] = q[i]
            x2[i] = 0.0


@njit(cache=True, nogil=True)
def resynchronise_step(
    q: np.ndarray, predicted: int, st: np.ndarray, sc: np.ndarray
) -> None:  # pragma: no cover
    """``IntegralSlidingModeObserver._resynchronise`` after ``predicted`` periods."""
    n = predicted + 1
    t = sc[T]
    gain = 2.0 / (n * (n - 1) * t * t)
    lag = (n - 1) * t
    x1, x2, qp = st[X1], st[X2], st[Q_PREV]
    for i in range(q.shape[0]):
        band = st[GAP, i]
        if sc[FB] == 0.0 or gain * band > sc[RESYNC_MAX]:
            continue
        gap = x1[i] + t * x2[i] - q[i]
        beyond = gap - band if gap > band else (gap + band if gap < -band else 0.0)
        a = -gain * beyond
        x2[i] += a * lag
        x1[i] = q[i] - t * x2[i]
        st[D_HAT, i] += a
        st[D_FAST, i] += a
        st[D_OUT, i] += a
    for i in range(q.shape[0]):
        qp[i] = x1[i]


@njit(cache=True, nogil=True)
def prepare(
    q: np.ndarray, news: np.ndarray, predicted: int, st: np.ndarray, sc: np.ndarray
) -> float:  # pragma: no cover - compiled
    """``update`` up to the model: news, resynchronisation, then e1, α_s e1/(‖e1‖+δ_e), s and
    v1 (3.39) into their rows and Γ2 + ε_s/(‖v1‖+δ_u), the equivalent control's factor, into
    ``sc``. Returns ‖s‖ [rad]."""
    n = q.shape[0]
    t = sc[T]
    track_news(q, news, st, t)
    if predicted:
        resynchronise_step(q, predicted, st, sc)
    x1, x2, qp, sigma = st[X1], st[X2], st[Q_PREV], st[SIGMA]
    e1, pe, v1, s, z = st[E1], st[PE], st[V1], st[S], st[Z]
    for i in range(n):
        e1[i] = x1[i] - qp[i]
    ce = sc[ALPHA] / (vector_norm(e1) + sc[DELTA_E])
    for i in range(n):
        pe[i] = ce * e1[i]  # α_s e1/(‖e1‖ + δ_e)
    rho = sc[RHO_S] + vector_norm(x2)  # ϱ̄ = ϱ_s + ‖x̂2‖
    if sc[IMPLICIT] != 0.0:
        for i in range(n):
            z[i] = x1[i] + t * x2[i] - q[i] + sigma[i]
        z_norm = vector_norm(z)
        r = implicit_boundary_layer(z_norm, t * rho, sc[DELTA_S])
        shrink = r / z_norm if z_norm > 0.0 else 0.0
        cz = (shrink - 1.0) / t
        for i in range(n):
            s[i] = shrink * z[i]
            v1[i] = cz * z[i] - pe[i]
        norm = r
    else:
        for i in range(n):
            s[i] = e1[i] + sigma[i]  # s_{k−1}
        norm = vector_norm(s)
        cs = rho / (norm + sc[DELTA_S])
        for i in range(n):
            v1[i] = -cs * s[i] - pe[i]
    cu = sc[EPSILON] / (vector_norm(v1) + sc[DELTA_U])  # v2 = cu v1 (3.39)
    ci = sc[GAMMA2] + cu  # Γ2 v1 + v2 = ci v1
    sc[CI] = ci
    sc[CV] = ci if sc[WHOLE] != 0.0 else cu
    return norm


@njit(cache=True, nogil=True)
def _closed_form_acceleration(
    tau_applied: np.ndarray, st: np.ndarray, sc: np.ndarray
) -> None:  # pragma: no cover
    """M̂⁻¹(τ − F̂ − Ĉ x̂2) of the closed form at (x̂1 of the period's start, x̂2) into ACC."""
    tau = st[TAU]
    for i in range(tau.shape[0]):
        tau[i] = tau_applied[i] - st[FRIC, i] if sc[FRICTION] != 0.0 else tau_applied[i]
    planar3_acceleration(sc[COEF:], st[Q_PREV], st[X2], tau, st[ACC])


@njit(cache=True, nogil=True)
def finish(
    q: np.ndarray, tau_applied: np.ndarray, st: np.ndarray, sc: np.ndarray, m: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``update`` from the model on: the closed form's acceleration (else ACC holds the
    model's), σ (3.8), x̂ (3.6) + d̂, d̂ (3.15), the step stage (restarted after a reversal
    of x̂2), the output smoother; with the
    closed form τ̂_d = M̂(q) d̂_out, and x̂1 of the period's start := q."""
    closed = sc[CLOSED] != 0.0
    if closed:
        _closed_form_acceleration(tau_applied, st, sc)
    t, g1, ci, cv, fb = sc[T], sc[GAMMA1], sc[CI], sc[CV], sc[FB]
    a_f, a_s, band, c_fast = sc[A_F], sc[A_S], sc[BAND], sc[C_FAST]
    capture_band, a_c, a_o, band_o, a_b = sc[CAPTURE], sc[A_C], sc[A_O], sc[BAND_O], sc[A_B]
    reversal, hold = sc[REVERSAL], st[HOLD]
    x1, x2, sigma, acc = st[X1], st[X2], st[SIGMA], st[ACC]
    e1, pe, v1, out = st[E1], st[PE], st[V1], st[OUT]
    d_hat, d_fast, d_out, slope, width = st[D_HAT], st[D_FAST], st[D_OUT], st[SLOPE], st[WIDTH]
    for i in range(q.shape[0]):
        sigma[i] += t * (pe[i] + g1 * e1[i])  # (3.8)
        x1[i] += t * (x2[i] - g1 * e1[i] + v1[i])  # (3.6)
        forward = x2[i] > 0.0
        x2[i] += t * (acc[i] + ci * v1[i] + fb * d_hat[i])  # (3.6) + d̂
        if reversal != 0.0 and (x2[i] > 0.0) != forward:
            hold[i] = reversal
        d_prev = fb * d_hat[i]
        veq = cv * v1[i] + d_prev
        d_hat[i] += a_f * (veq - d_hat[i])  # (3.15)
        o = d_hat[i]
        if band > 0.0:
            d_fast[i] += a_s * (d_prev + c_fast * cv * v1[i] - d_fast[i])
            if hold[i] > 0.0:  # restart after a velocity reversal, unless a step is on
                if abs(d_fast[i] - o) > capture_band:
                    hold[i] = 0.0
                else:
                    hold[i] -= 1.0
                    d_fast[i] = o
            dev = d_fast[i] - o
            w = band
            if capture_band != 0.0:
                w = width[i]
                w = w * 0.5 if abs(dev) > capture_band else w + a_c * (band - w)
                width[i] = w
            if dev > w:
                o += dev - w
            elif dev < -w:
                o += dev + w
        if band_o > 0.0:
            prev = d_out[i]
            y = prev + slope[i] if a_b != 0.0 else prev
            y += a_o * (o - y)
            o = o - band_o if y < o - band_o else (o + band_o if y > o + band_o else y)
            if a_b != 0.0:
                slope[i] += a_b * (o - prev - slope[i])
            d_out[i] = o
        out[i] = o
    if closed:
        planar3_mass_matrix(sc[COEF:], q, m)
        np.dot(m, out, st[TAU_EXT])  # τ̂_d = M̂(x1) d̂
    qp = st[Q_PREV]
    for i in range(q.shape[0]):
        qp[i] = q[i]


@njit(cache=True, nogil=True)
def update_step(
    q: np.ndarray,
    tau_applied: np.ndarray,
    news: np.ndarray,
    predicted: int,
    st: np.ndarray,
    sc: np.ndarray,
    m: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """The whole ``update`` for the closed form without F̂: ``prepare`` then ``finish``."""
    norm = prepare(q, news, predicted, st, sc)
    finish(q, tau_applied, st, sc, m)
    return norm


@njit(cache=True, nogil=True)
def predict_step(
    tau_applied: np.ndarray, st: np.ndarray, sc: np.ndarray
) -> None:  # pragma: no cover
    """``predict``: x̂1 += T x̂2, x̂2 += T (acceleration + d̂) (the closed form's, else ACC's),
    x̂1 of the period's start := x̂1."""
    if sc[CLOSED] != 0.0:
        _closed_form_acceleration(tau_applied, st, sc)
    t, fb = sc[T], sc[FB]
    x1, x2, qp, acc, d_hat = st[X1], st[X2], st[Q_PREV], st[ACC], st[D_HAT]
    for i in range(x1.shape[0]):
        x1[i] += t * x2[i]
        x2[i] += t * (acc[i] + fb * d_hat[i])
        qp[i] = x1[i]


class CompiledIsmo:
    """The compiled path's state and calls for one observer (``ismo`` builds it with the
    constants in ``scalars``, slot → value; ``gap_band`` (n,) [rad]). The observer's
    arrays are rows of ``st``; ``update``/``predict`` take its inputs and run the kernels,
    with F̂ and a general model's terms in between (module docstring)."""

    def __init__(
        self,
        model: RobotModel,
        friction: FrictionModel | None,
        scalars: dict[int, float],
        gap_band: FloatArray,
    ) -> None:
        n = model.dof
        self.model = model
        self.friction = friction
        self.closed = type(model) is Planar3Model
        self.st = np.zeros((ROWS, n))
        self.sc = np.zeros(SCALARS)
        for slot, value in scalars.items():
            self.sc[slot] = value
        self.sc[FRICTION] = 1.0 if friction is not None else 0.0
        self.sc[CLOSED] = 1.0 if self.closed else 0.0
        if isinstance(model, Planar3Model):
            self.sc[COEF:] = coefficients(model)
        self.st[GAP] = gap_band
        self.m = np.zeros((n, n))  # the closed form's M̂(q)
        self.fresh = np.ones(n, dtype=bool)  # ``news`` None: every joint fresh
        self.one_call = self.closed and friction is None
        self.q_prev = self.row(Q_PREV)  # x̂1 of the period's start (the last measurement)
        self.dq_hat = self.row(X2)
        self.tau_ext_hat = self.row(TAU_EXT)
        self.tau, self.f = self.row(TAU), self.row(FRIC)  # τ − F̂ and F̂ [N·m]
        self.acc, self.out = self.row(ACC), self.row(OUT)  # a general model's q̈; d̂_out
        self._compile(n)

    def _compile(self, n: int) -> None:
        """Call every kernel this observer uses once, on a copy of the state (compiled now or
        loaded from the cache, never in a cycle)."""
        st, sc, m = self.st.copy(), self.sc.copy(), self.m.copy()
        sc[DELTA_E] = sc[DELTA_U] = sc[DELTA_S] = 1.0  # no division by zero on zeros
        z, q = np.zeros(n), np.ones(n)
        prepare(q, self.fresh, 1, st, sc)
        finish(q, z, st, sc, m)
        update_step(q, z, self.fresh, 1, st, sc, m)
        predict_step(z, st, sc)
        resynchronise_step(q, 1, st, sc)

    def reset(self, step_band: float) -> None:
        """The state before the first update; the gap band and x̂1 of the period's start kept
        (as the Python path keeps its array: the first sample sets it)."""
        st = self.st
        for index in range(ROWS):
            if index not in (GAP, Q_PREV):
                st[index] = step_band if index == WIDTH else 0.0

    def row(self, index: int) -> FloatArray:
        """Row ``index`` of the state (a view), (n,)."""
        return self.st[index]

    def start(self, q: FloatArray, cycle: int, measured: bool) -> bool:
        """``_start`` of the ``cycle``-th sample (1 or 2); False: the update runs."""
        st = self.st
        if cycle == 1:
            if measured:
                st[X1] = q
            np.subtract(q, st[X1], out=st[SIGMA])  # s(0) = 0
        elif measured:
            np.subtract(q, st[Q_PREV], out=self.dq_hat)
            self.dq_hat /= self.sc[T]
            st[X1] = q
            st[SIGMA] = 0.0
        else:
            return False
        self.q_prev[:] = q
        return True

    def update(
        self, q: FloatArray, tau_applied: FloatArray, news: np.ndarray | None, predicted: int
    ) -> float:
        """One ``update`` after ``predicted`` periods of ``predict``; returns ‖s‖ [rad]."""
        fresh = self.fresh if news is None else news
        if self.one_call:
            return update_step(q, tau_applied, fresh, predicted, self.st, self.sc, self.m)
        norm: float = prepare(q, fresh, predicted, self.st, self.sc)
        if self.friction is not None:
            self.friction.torque(self.dq_hat, out=self.f)
        if not self.closed:
            self._model_acceleration(tau_applied)
        finish(q, tau_applied, self.st, self.sc, self.m)
        if not self.closed:
            np.dot(self.model.mass_matrix(q), self.out, out=self.tau_ext_hat)
        return norm

    def predict(self, tau_applied: FloatArray) -> None:
        """One ``predict``."""
        if self.friction is not None:
            self.friction.torque(self.dq_hat, out=self.f)
        if not self.closed:
            self._model_acceleration(tau_applied)
        predict_step(tau_applied, self.st, self.sc)

    def resynchronise(self, q: FloatArray, predicted: int) -> None:
        """``_resynchronise`` alone (the update runs it itself)."""
        resynchronise_step(q, predicted, self.st, self.sc)

    def _model_acceleration(self, tau_applied: FloatArray) -> None:
        """A general model's M̂⁻¹(τ − F̂ − Ĉ x̂2 − Ĝ) into ACC (as the Python path has it)."""
        tau = self.tau
        tau[:] = tau_applied
        if self.friction is not None:
            tau -= self.f
        np.copyto(self.acc, self.model.forward_dynamics(self.q_prev, self.dq_hat, tau))
