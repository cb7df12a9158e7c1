"""The CDI's compiled (numba) kernels: the features of ``features.IncrementalFeatures``, the
online diagnoser of ``diagnoser.OnlineDiagnoser`` and the whole per-cycle step of
``online.OnlineCdi`` over one preallocated arena (``compiled.CycleArena``).

Features: the same arithmetic as ``features.batch_features`` (module doc there), one loop per
joint instead of ~40 numpy calls. Summation is sequential here and pairwise in numpy: results
agree to rounding (tests/unit/diagnosis/test_diagnosis_features.py checks 1e-9 relative).

Diagnoser and cycle: the same operations in the same order as the Python reference
(``OnlineDiagnoser.update``, ``ForwardPass.proba``, ``OnlineCdi`` with backend ``"numpy"``), so
they give the same bits (tests/unit/diagnosis/test_compiled_cdi.py). Products stay ``np.dot``
(here the same OpenBLAS call as numpy's); scalars use libm (``math.exp`` as Python's).
What numba cannot reproduce stays a numpy call between two kernels: the array ``np.exp`` of
the logistic (numpy's own SIMD kernel), ``np.tanh``, ``np.maximum`` and the exact rfft that
re-synchronises the sliding DFT. A kernel that needs one returns a negative code
(``RESYNC``, ``ACTIVATE - k``) and the caller resumes after it (``compiled.CycleArena.step``).

Why compiled: at n = 3 and l = 300 the cost of the numpy versions is the per-call overhead of
their ufuncs and Python loops, not arithmetic; and a numba call's own cost grows with each
array argument, hence one arena of three buffers instead of ~30 arrays (figures:
docs/results.md, docs/cdi.md).
``cache=True`` keeps the machine code in ``__pycache__`` (or ``NUMBA_CACHE_DIR``); every kernel
is called once at construction so that none compiles inside a cycle. numba checks a cached
kernel against its own source file only, which is why every kernel the cycle calls lives in
this one module.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from safehrc.codes import COLLISION, CONTACT, FREE

_TINY = 1e-20
LOG_DBL_MAX = math.log(1.7976931348623157e308)
"""709.782712893384: e^x is finite for x ≤ this double and overflows above it (numpy too)."""

# ---------------------------------------------------------------- arena layout
# int64 buffer ``i``: this header, then the sections whose offsets it holds. Offsets H_RING …
# H_PROBA index the float64 buffer ``f``, H_C and H_TWIDDLE the complex128 buffer ``z``, the
# others ``i`` itself.
H_N = 0  # joints n
H_WINDOW = 1  # window l
H_BINS = 2  # spectrum bins m = l/2 + 1
H_NFEAT = 3  # selected features d
H_POS = 4  # next write in [0, l)            } IncrementalFeatures._counters = i[H_POS:H_POS + 3]
H_COUNT = 5  # samples pushed, up to l        }
H_SINCE = 6  # cycles since the exact rfft    }
H_RESYNC = 7  # exact rfft every this many cycles
H_SLIDE = 8  # 1: update the sliding DFT in the push
H_MEDIAN = 9  # 1: keep the sorted window (median selected)
H_SPECTRUM = 10  # 1: a spectral feature is selected
H_EXACT = 11  # 1: an exact rfft every cycle (spectrum "rfft")
H_LOW10 = 12  # low-band bins below 10 Hz
H_LOW20 = 13  # and below 20 Hz
H_GATE = 14  # 1: detection gate on
H_GATE_WIDTH = 15  # its samples
H_ACT = 16  # hidden activation: ACT_*
H_MEMBERS = 17  # ensemble members K
H_LAYERS = 18  # layers of the network
H_RING = 19  # f: ring (n, 2l)
H_ORDERED = 20  # f: sorted window (n, l)
H_TABLE = 21  # f: feature table (18, n)
H_VALUES = 22  # f: selected features (d,)
H_X = 23  # f: this cycle's τ̂_d (n,)
H_SCALE = 24  # f: spectrum amplitude scale (m,)
H_FREQ = 25  # f: bin frequencies (m,) [Hz]
H_LEVEL = 26  # f: detection gate levels (n,) [N·m]
H_P = 27  # f: ForwardPass.p (3,)
H_PROBA = 28  # f: OnlineCdi.proba (3,)
H_DF = 29  # f: bin width (1,) [Hz]
H_C = 30  # z: scaled spectrum (n, m)
H_TWIDDLE = 31  # z: e^{j2πk/l} (m,)
H_INDEX = 32  # i: feature table index of each selected feature (d,)
H_DFLOAT = 33  # f: the diagnoser's float section (its offset, then its length)
H_DFLOAT_LEN = 34
H_DINT = 35  # i: the diagnoser's int section
H_DINT_LEN = 36
H_LAYER = 40  # layer k at H_LAYER + L_STRIDE k: L_* offsets and sizes
L_STRIDE = 6
L_W = 0  # f: weights (rows, cols)
L_ROWS = 1
L_COLS = 2
L_B = 3  # f: bias (cols,)
L_H = 4  # f: ForwardPass._h[k] (cols,)
L_MASK = 5  # i: 1 where the logistic's e^{-x} would overflow (cols,)

ACT_IDENTITY = 0
ACT_LOGISTIC = 1
ACT_TANH = 2
ACT_RELU = 3

RESYNC = -1
"""Return code: put the exact rfft of the window into z[H_C], then ``cycle_resynced``."""
ACTIVATE = -2
"""Return code ``ACTIVATE - k``: apply the numpy activation to layer k, then
``cycle_resume(…, k)``."""
# A finished cycle returns κ* | r_k << 2 | gated << 4 | invalid input << 5.
GATED_BIT = 16
INVALID_BIT = 32

# diagnoser sections (``compiled.CompiledDiagnoser``): int64 ``it`` and float64 ``fl``
D_S = 0  # s
D_RULE = 1  # RULE_*
D_COLLISION_VOTES = 2
D_CONTACT_VOTES = 3
D_LAST_MS = 4  # last whole ms of the bias table (l T in ms)
D_POS = 5  # next write in the ring
D_FREE_RUN = 6  # free predictions in a row
D_RUN = 7  # cycles since the run started; -1 = no run
D_DECISION = 8  # κ*
D_RING = 9  # ring (s,), then the series oldest first (s,)
RULE_BAYES = 0
RULE_VOTE = 1
DF_PERIOD_MS = 0
DF_LAG = 1  # onset lags [ms]: collision, contact
DF_MIN_CONFIDENCE = 3
DF_CONFIDENCE = 4  # ι
DF_BIAS_MS = 5  # cycles·T since the run started; -1 = none
DF_POSTERIOR = 6  # (3,)
DF_PRIOR = 9  # (3,)
DF_FREE_ROW = 12  # p(r | free) (3,)
DF_STEADY = 15  # p(r | C) at b = l, (3, 3) row-major
DF_CONTACT_HOLD = 24  # [ms]: no contact decision while the run is younger
DF_BY_MS = 25  # p(r | C, b) for every whole ms b in [0, l], (l + 1, 3, 3)


@njit(cache=True, nogil=True)
def push_sample(
    ring: np.ndarray,
    pos: int,
    window: int,
    x: np.ndarray,
    c: np.ndarray,
    scale: np.ndarray,
    twiddle: np.ndarray,
    sliding: bool,
    ordered: np.ndarray,
    keep_ordered: bool,
) -> None:  # pragma: no cover - compiled
    """Write sample x (n,) at ring[:, pos] and ring[:, pos + l]; with ``sliding`` update the
    scaled spectrum first: C_k ← (C_k + s_k (x − x_oldest)) e^{j2πk/l}; with ``keep_ordered``
    replace the oldest sample by x in each joint's sorted copy of the window (``ordered``)."""
    n, m = c.shape
    for j in range(n):
        xj = x[j]
        if sliding:
            dj = xj - ring[j, pos]
            for k in range(m):
                c[j, k] = (c[j, k] + scale[k] * dj) * twiddle[k]
        if keep_ordered:
            replace_sorted(ordered[j], ring[j, pos], xj)
        ring[j, pos] = xj
        ring[j, pos + window] = xj


@njit(cache=True, nogil=True)
def _key(x: float) -> float:  # pragma: no cover - compiled
    """Sort key: NaN sorts as +inf, so insertions and removals agree on its place."""
    return x if x == x else np.inf


@njit(cache=True, nogil=True)
def replace_sorted(a: np.ndarray, old: float, new: float) -> None:  # pragma: no cover
    """In the ascending array a (which holds ``old``), replace one ``old`` by ``new`` and keep
    it sorted: a binary search and a shift of the elements between — O(log l + distance)
    instead of the O(l log l) sort of the window each cycle."""
    o = _key(old)
    nw = _key(new)
    i = np.searchsorted(a, o)
    last = a.shape[0] - 1
    if nw >= o:
        while i < last and a[i + 1] < nw:
            a[i] = a[i + 1]
            i += 1
    else:
        while i > 0 and a[i - 1] > nw:
            a[i] = a[i - 1]
            i -= 1
    a[i] = nw


@njit(cache=True, nogil=True)
def window_features(
    ring: np.ndarray,
    pos: int,
    window: int,
    c: np.ndarray,
    freq: np.ndarray,
    df: float,
    low10: int,
    low20: int,
    need_median: bool,
    need_spectrum: bool,
    ordered: np.ndarray,
    table: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """All 18 features of each joint's window ring[j, pos:pos+l] (and of the scaled spectrum
    c) into table (18, n); the median (from ``ordered``, the sorted window that
    ``push_sample`` keeps) and the spectral rows only when asked for."""
    n = ring.shape[0]
    half = window // 2
    inv_l = 1.0 / window
    for j in range(n):
        s1 = 0.0
        for i in range(window):
            s1 += ring[j, pos + i]
        mean = s1 * inv_l
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        amax = 0.0
        amin = np.inf
        h1 = 0.0
        h2 = 0.0
        for i in range(window):
            x = ring[j, pos + i]
            d = x - mean
            d2 = d * d
            s2 += d2
            s3 += d2 * d
            s4 += d2 * d2
            a = abs(x)
            if a > amax:
                amax = a
            if a < amin:
                amin = a
            if i < half:
                h1 += x * x
            else:
                h2 += x * x
        var = s2 * inv_l
        table[0, j] = mean
        table[1, j] = var
        if var >= _TINY:
            table[2, j] = (s3 * inv_l) / (var * math.sqrt(var))
            table[3, j] = (s4 * inv_l) / (var * var) - 3.0
        else:
            table[2, j] = 0.0
            table[3, j] = 0.0
        if need_median:
            table[4, j] = 0.5 * (ordered[j, half - 1] + ordered[j, half])
        table[5, j] = amax - amin
        table[6, j] = amax - mean
        table[7, j] = 0.5 * math.log10((h2 + _TINY) / (h1 + _TINY))
        if need_spectrum:
            m = c.shape[1]
            peak = 1
            a_peak = -1.0
            a_sum = 0.0
            f_sum = 0.0
            total = 0.0
            lo10 = 0.0
            lo20 = 0.0
            for k in range(m):
                z = c[j, k]
                a = math.hypot(z.real, z.imag)
                if k >= 1 and a > a_peak:
                    a_peak = a
                    peak = k
                a_sum += a
                f_sum += freq[k] * a
                p = a * a
                total += p
                if k < low10:
                    lo10 += p
                if k < low20:
                    lo20 += p
            f_mean = f_sum / a_sum if a_sum > 0 else 0.0
            near = int(np.rint(f_mean / df))
            if near > m - 1:
                near = m - 1
            e_rms = math.sqrt(total / m)
            zp = c[j, peak]
            zn = c[j, near]
            table[8, j] = peak * df
            table[9, j] = a_peak
            table[10, j] = math.atan2(zp.imag, zp.real)
            table[11, j] = f_mean
            table[12, j] = math.hypot(zn.real, zn.imag)
            table[13, j] = math.atan2(zn.imag, zn.real)
            table[14, j] = a_peak / e_rms if e_rms >= _TINY else 0.0
            table[15, j] = e_rms
            table[16, j] = 0.5 * math.log10((total - lo10 + _TINY) / (lo10 + _TINY))
            table[17, j] = 0.5 * math.log10((total - lo20 + _TINY) / (lo20 + _TINY))


# ---------------------------------------------------------------- online diagnoser
@njit(cache=True, nogil=True)
def diagnose(fl: np.ndarray, it: np.ndarray, prediction: int) -> int:  # pragma: no cover
    """``OnlineDiagnoser.update`` over the sections ``fl`` / ``it`` (D_*, DF_*): add the
    prediction r (class code) to the ring, estimate the run's bias, the posterior
    (4.4)–(4.5) and κ* (4.6) or Algorithm 1's vote, a contact held free while the run is
    younger than fl[DF_CONTACT_HOLD]; returns κ* (ι at fl[DF_CONFIDENCE])."""
    s = it[D_S]
    pos = it[D_POS]
    it[D_RING + pos] = prediction
    pos = (pos + 1) % s
    it[D_POS] = pos
    if prediction == FREE:
        it[D_FREE_RUN] += 1
    else:
        it[D_FREE_RUN] = 0
    run = it[D_RUN]
    if run >= 0:
        run = -1 if it[D_FREE_RUN] >= s else run + 1
    elif prediction != FREE:
        run = 0
    it[D_RUN] = run
    series = D_RING + s
    for j in range(s):
        it[series + j] = it[D_RING + (pos + j) % s]
    period = fl[DF_PERIOD_MS]
    if run >= 0:
        bias = run * period
        fl[DF_BIAS_MS] = bias
        last = it[D_LAST_MS]
        for c in (COLLISION, CONTACT):
            newest = bias + fl[DF_LAG + c]
            p = fl[DF_PRIOR + c]
            for j in range(s):
                r = it[series + j]
                b = int(np.rint(newest - (s - 1 - j) * period))  # Python's round: half even
                if b < 0:  # before the hypothesised onset
                    p *= fl[DF_FREE_ROW + r]
                else:
                    p *= fl[DF_BY_MS + 9 * (b if b < last else last) + 3 * c + r]
            fl[DF_POSTERIOR + c] = p
        p = fl[DF_PRIOR + FREE]
        for j in range(s):
            p *= fl[DF_FREE_ROW + it[series + j]]
        fl[DF_POSTERIOR + FREE] = p
    else:
        fl[DF_BIAS_MS] = -1.0
        for c in range(3):
            p = fl[DF_PRIOR + c]
            for j in range(s):
                p *= fl[DF_STEADY + 3 * c + it[series + j]]
            fl[DF_POSTERIOR + c] = p
    total = fl[DF_POSTERIOR] + fl[DF_POSTERIOR + 1] + fl[DF_POSTERIOR + 2]
    for c in range(3):
        fl[DF_POSTERIOR + c] /= total
    if it[D_RULE] == RULE_VOTE:
        n_collision = 0
        n_contact = 0
        for j in range(s):
            r = it[series + j]
            if r == COLLISION:
                n_collision += 1
            elif r == CONTACT:
                n_contact += 1
        if n_collision >= it[D_COLLISION_VOTES]:
            kappa = COLLISION
        elif n_contact >= it[D_CONTACT_VOTES]:
            kappa = CONTACT
        else:
            kappa = FREE
    else:
        kappa = 0
        for c in (1, 2):
            if fl[DF_POSTERIOR + c] > fl[DF_POSTERIOR + kappa]:
                kappa = c
        if kappa != FREE and fl[DF_POSTERIOR + kappa] < fl[DF_MIN_CONFIDENCE]:
            kappa = FREE
    if kappa == CONTACT and fl[DF_BIAS_MS] >= 0.0 and fl[DF_BIAS_MS] < fl[DF_CONTACT_HOLD]:
        kappa = FREE  # the run is too young to rule out a collision
    it[D_DECISION] = kappa
    fl[DF_CONFIDENCE] = fl[DF_POSTERIOR + kappa]
    return kappa


# ---------------------------------------------------------------- the cycle
@njit(cache=True, nogil=True)
def _matrix(buf: np.ndarray, offset: int, rows: int, cols: int) -> np.ndarray:  # pragma: no cover
    """The (rows, cols) C-ordered section of a flat arena buffer at ``offset`` (a view)."""
    return buf[offset : offset + rows * cols].reshape(rows, cols)


@njit(cache=True, nogil=True)
def _conclude(
    f: np.ndarray, i: np.ndarray, prediction: int, gated: bool, invalid: bool
) -> int:  # pragma: no cover
    """The diagnoser on this cycle's prediction; the packed result of a finished cycle."""
    fo = i[H_DFLOAT]
    io = i[H_DINT]
    kappa = diagnose(f[fo : fo + i[H_DFLOAT_LEN]], i[io : io + i[H_DINT_LEN]], prediction)
    return kappa | (prediction << 2) | (GATED_BIT if gated else 0) | (INVALID_BIT if invalid else 0)


@njit(cache=True, nogil=True)
def cycle_start(f: np.ndarray, z: np.ndarray, i: np.ndarray) -> int:  # pragma: no cover
    """``OnlineCdi.update`` from the sample at f[H_X]: push it (``push_sample``), then the
    detection gate on the newest H_GATE_WIDTH samples (quiet when every |τ̂_d| ≤ its joint's
    level; NaN is not quiet); a full, open window goes on to ``cycle_classify``. Returns a
    finished cycle's packed result, or RESYNC."""
    n = i[H_N]
    window = i[H_WINDOW]
    m = i[H_BINS]
    ring = _matrix(f, i[H_RING], n, 2 * window)
    c = _matrix(z, i[H_C], n, m)
    ordered = _matrix(f, i[H_ORDERED], n, window)
    x = f[i[H_X] : i[H_X] + n]
    scale = f[i[H_SCALE] : i[H_SCALE] + m]
    twiddle = z[i[H_TWIDDLE] : i[H_TWIDDLE] + m]
    pos = i[H_POS]
    push_sample(ring, pos, window, x, c, scale, twiddle, i[H_SLIDE] != 0, ordered, i[H_MEDIAN] != 0)
    pos = pos + 1 if pos + 1 < window else 0
    i[H_POS] = pos
    if i[H_COUNT] < window:
        i[H_COUNT] += 1
    i[H_SINCE] += 1
    if i[H_COUNT] < window:
        return _conclude(f, i, FREE, False, False)
    if i[H_GATE] != 0:
        quiet = True
        level = f[i[H_LEVEL] : i[H_LEVEL] + n]
        end = pos + window
        for j in range(n):
            for t in range(end - i[H_GATE_WIDTH], end):
                if not abs(ring[j, t]) <= level[j]:
                    quiet = False
                    break
            if not quiet:
                break
        if quiet:
            return _conclude(f, i, FREE, True, False)
    if i[H_SPECTRUM] != 0 and (i[H_EXACT] != 0 or i[H_SINCE] >= i[H_RESYNC]):
        return RESYNC
    return cycle_classify(f, z, i)


@njit(cache=True, nogil=True)
def cycle_resynced(f: np.ndarray, z: np.ndarray, i: np.ndarray) -> int:  # pragma: no cover
    """After the exact rfft: C ← C s (``IncrementalFeatures.resync_spectrum``'s scaling, as
    numpy's complex product with s + 0j), the count since restarted, ``cycle_classify``."""
    n = i[H_N]
    m = i[H_BINS]
    c = _matrix(z, i[H_C], n, m)
    scale = f[i[H_SCALE] : i[H_SCALE] + m]
    for j in range(n):
        for q in range(m):
            c[j, q] = c[j, q] * complex(scale[q], 0.0)
    i[H_SINCE] = 0
    return cycle_classify(f, z, i)


@njit(cache=True, nogil=True)
def cycle_classify(f: np.ndarray, z: np.ndarray, i: np.ndarray) -> int:  # pragma: no cover
    """The selected features of the window (``window_features``, gathered by H_INDEX), the
    first layer x W0' + b0' (the scaler folded in, ``ForwardPass``), then ``_forward``."""
    n = i[H_N]
    window = i[H_WINDOW]
    m = i[H_BINS]
    table = _matrix(f, i[H_TABLE], 18, n)
    window_features(
        _matrix(f, i[H_RING], n, 2 * window),
        i[H_POS],
        window,
        _matrix(z, i[H_C], n, m),
        f[i[H_FREQ] : i[H_FREQ] + m],
        f[i[H_DF]],
        i[H_LOW10],
        i[H_LOW20],
        i[H_MEDIAN] != 0,
        i[H_SPECTRUM] != 0,
        _matrix(f, i[H_ORDERED], n, window),
        table,
    )
    d = i[H_NFEAT]
    values = f[i[H_VALUES] : i[H_VALUES] + d]
    at = i[H_INDEX]
    for k in range(d):
        q = i[at + k]
        values[k] = table[q // n, q % n]
    _affine(f, i, values, 0)
    return _forward(f, i, 0)


@njit(cache=True, nogil=True)
def _affine(f: np.ndarray, i: np.ndarray, x: np.ndarray, k: int) -> None:  # pragma: no cover
    """Layer k's pre-activation h_k = x W_k + b_k (``np.dot``, then the bias added)."""
    at = H_LAYER + L_STRIDE * k
    cols = i[at + L_COLS]
    h = f[i[at + L_H] : i[at + L_H] + cols]
    np.dot(x, _matrix(f, i[at + L_W], i[at + L_ROWS], cols), h)
    b = f[i[at + L_B] : i[at + L_B] + cols]
    for j in range(cols):
        h[j] += b[j]


@njit(cache=True, nogil=True)
def _forward(f: np.ndarray, i: np.ndarray, k: int) -> int:  # pragma: no cover
    """From layer k's pre-activation on: the activation and the next layers while they need
    no numpy call, then the output. The logistic 1/(1 + e^{−h}) is split around numpy's
    exp: here h ← −h, except where −h > LOG_DBL_MAX (e^{−h} would overflow to +inf and make
    the unit exactly 0): those take 0 and are marked, and ``cycle_resume`` sets them to 0."""
    last = i[H_LAYERS] - 1
    act = i[H_ACT]
    while k < last:
        if act != ACT_IDENTITY:
            if act == ACT_LOGISTIC:
                at = H_LAYER + L_STRIDE * k
                cols = i[at + L_COLS]
                h = f[i[at + L_H] : i[at + L_H] + cols]
                mask = i[i[at + L_MASK] : i[at + L_MASK] + cols]
                for j in range(cols):
                    t = -h[j]
                    if t > LOG_DBL_MAX:
                        mask[j] = 1
                        h[j] = 0.0
                    else:
                        mask[j] = 0
                        h[j] = t
            return ACTIVATE - k
        at = H_LAYER + L_STRIDE * k
        h = f[i[at + L_H] : i[at + L_H] + i[at + L_COLS]]
        k += 1
        _affine(f, i, h, k)
    return _output(f, i, k)


@njit(cache=True, nogil=True)
def cycle_resume(f: np.ndarray, z: np.ndarray, i: np.ndarray, k: int) -> int:  # pragma: no cover
    """After numpy's activation of layer k: the logistic's 1/(1 + e^{−h}) (0 where marked),
    the next layer, and on (``_forward``)."""
    at = H_LAYER + L_STRIDE * k
    cols = i[at + L_COLS]
    h = f[i[at + L_H] : i[at + L_H] + cols]
    if i[H_ACT] == ACT_LOGISTIC:
        mask = i[i[at + L_MASK] : i[at + L_MASK] + cols]
        for j in range(cols):
            h[j] = 0.0 if mask[j] != 0 else 1.0 / (h[j] + 1.0)
    _affine(f, i, h, k + 1)
    return _forward(f, i, k + 1)


@njit(cache=True, nogil=True)
def _output(f: np.ndarray, i: np.ndarray, k: int) -> int:  # pragma: no cover
    """p(r | window) from the last layer's K × 3 logits: each member's softmax (the max
    subtracted, as sklearn), their mean; r_k = argmax (ties to the lower code), FREE with the
    invalid-input flag when p holds a NaN; then ``_conclude``."""
    at = H_LAYER + L_STRIDE * k
    logits = f[i[at + L_H] : i[at + L_H] + i[at + L_COLS]]
    p = f[i[H_P] : i[H_P] + 3]
    members = i[H_MEMBERS]
    p0 = 0.0
    p1 = 0.0
    p2 = 0.0
    for q in range(0, 3 * members, 3):
        a = logits[q]
        b = logits[q + 1]
        c = logits[q + 2]
        top = a  # Python's max(a, b, c)
        if b > top:
            top = b
        if c > top:
            top = c
        ea = math.exp(a - top)
        eb = math.exp(b - top)
        ec = math.exp(c - top)
        total = ea + eb + ec
        if members == 1:
            p0 = ea / total
            p1 = eb / total
            p2 = ec / total
        else:
            p0 += ea / total
            p1 += eb / total
            p2 += ec / total
    if members > 1:
        p0 /= members
        p1 /= members
        p2 /= members
    p[0] = p0
    p[1] = p1
    p[2] = p2
    proba = f[i[H_PROBA] : i[H_PROBA] + 3]
    proba[0] = p0
    proba[1] = p1
    proba[2] = p2
    if math.isnan(p0 + p1 + p2):
        return _conclude(f, i, FREE, False, True)
    if p0 >= p1 and p0 >= p2:
        return _conclude(f, i, COLLISION, False, False)
    if p1 >= p2:
        return _conclude(f, i, CONTACT, False, False)
    return _conclude(f, i, FREE, False, False)
