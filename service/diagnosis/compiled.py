"""The compiled CDI cycle (``OnlineCdi`` backend ``"jit"``): its state in one preallocated
arena and the glue around the kernels of ``kernels``.

``CompiledDiagnoser`` is ``diagnoser.OnlineDiagnoser`` with its state in two arrays (int64 and
float64 sections, layout ``kernels.D_*`` / ``kernels.DF_*``) and ``update`` one kernel call.

``CycleArena`` packs everything one cycle reads or writes — the features' ring, sorted window,
spectrum, table and counters, the forward pass's folded weights, biases and hidden units, the
detection gate's levels, the probabilities, the diagnoser's sections — into three buffers
(float64, complex128, int64) and points the owners' attributes at their sections, so that
``IncrementalFeatures``, ``ForwardPass`` and ``CompiledDiagnoser`` read and write the same
memory as the kernels (their methods keep working on it). ``step`` runs one cycle: two kernel
calls and numpy's exp in between for the shipped logistic MLP, nothing allocated. Every kernel
runs once at construction, on a copy of the state that is then restored.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from safehrc.codes import FREE
from safehrc.diagnosis import kernels as k
from safehrc.diagnosis.classifier import ForwardPass
from safehrc.diagnosis.diagnoser import OnlineDiagnoser, Rule, posterior
from safehrc.diagnosis.features import IncrementalFeatures

_ALIGN = 8  # sections start every 8 elements (64 bytes of float64, on a 64-byte boundary)
_ACTIVATIONS = {
    "identity": k.ACT_IDENTITY,
    "logistic": k.ACT_LOGISTIC,
    "tanh": k.ACT_TANH,
    "relu": k.ACT_RELU,
}


class CompiledDiagnoser:
    """``OnlineDiagnoser`` (same constructor, same results bit for bit) over array state;
    ``decision``, ``confidence``, ``bias_ms`` and ``posterior`` read it."""

    def __init__(self, reference: OnlineDiagnoser) -> None:
        self.model = reference.model
        self.s = reference.s
        self.rule: Rule = reference.rule
        self.collision_votes = reference.collision_votes
        self.contact_votes = reference.contact_votes
        self.min_confidence = reference.min_confidence
        self.contact_hold_ms = reference.contact_hold_ms
        self.period_ms = reference.period_ms
        self.window_ms = reference.window_ms
        by_ms = np.array(reference._by_ms, dtype=np.float64)  # (l + 1, 3, 3)
        self._steady = [list(row) for row in reference._steady]
        self._prior = list(reference._prior)
        it = np.zeros(k.D_RING + 2 * self.s, dtype=np.int64)
        it[k.D_S] = self.s
        it[k.D_RULE] = k.RULE_VOTE if self.rule == "vote" else k.RULE_BAYES
        it[k.D_COLLISION_VOTES] = self.collision_votes
        it[k.D_CONTACT_VOTES] = self.contact_votes
        it[k.D_LAST_MS] = reference._last_ms
        fl = np.zeros(k.DF_BY_MS + by_ms.size)
        fl[k.DF_PERIOD_MS] = self.period_ms
        fl[k.DF_LAG : k.DF_LAG + 2] = self.model.onset_lag_ms
        fl[k.DF_MIN_CONFIDENCE] = self.min_confidence
        fl[k.DF_CONTACT_HOLD] = self.contact_hold_ms
        fl[k.DF_PRIOR : k.DF_PRIOR + 3] = self._prior
        fl[k.DF_FREE_ROW : k.DF_FREE_ROW + 3] = reference._free_row
        fl[k.DF_STEADY : k.DF_STEADY + 9] = np.ravel(self._steady)
        fl[k.DF_BY_MS :] = by_ms.ravel()
        self.ints: NDArray[np.int64] = it
        """The int64 section (``kernels.D_*``): knobs, counters, the ring and the series."""
        self.floats: NDArray[np.float64] = fl
        """The float64 section (``kernels.DF_*``): knobs, ι, b, the posterior, the tables."""
        self.reset()
        self.update(FREE)  # compile (or load from the cache) now, never inside a cycle
        self.reset()

    @property
    def decision(self) -> int:
        """κ*: the class code of the last update."""
        return int(self.ints[k.D_DECISION])

    @property
    def confidence(self) -> float:
        """ι = p(κ* | R, b), (4.6)."""
        return float(self.floats[k.DF_CONFIDENCE])

    @property
    def bias_ms(self) -> float:
        """Cycles·T since the current run started [ms]; −1 = no run."""
        return float(self.floats[k.DF_BIAS_MS])

    @property
    def posterior(self) -> list[float]:
        """p(C | R, b) for collision, contact, free (4.4)–(4.5)."""
        return [float(v) for v in self.floats[k.DF_POSTERIOR : k.DF_POSTERIOR + 3]]

    def reset(self) -> None:
        """``OnlineDiagnoser.reset``: forget the predictions."""
        s, it, fl = self.s, self.ints, self.floats
        it[k.D_RING : k.D_RING + 2 * s] = FREE
        it[k.D_POS] = 0
        it[k.D_FREE_RUN] = s
        it[k.D_RUN] = -1
        it[k.D_DECISION] = FREE
        fl[k.DF_BIAS_MS] = -1.0
        post = posterior([FREE] * s, [self._steady] * s, self._prior)
        fl[k.DF_POSTERIOR : k.DF_POSTERIOR + 3] = post
        fl[k.DF_CONFIDENCE] = post[FREE]

    def update(self, prediction: int) -> int:
        """Add this cycle's prediction r (class code); returns κ* (``kernels.diagnose``)."""
        return int(k.diagnose(self.floats, self.ints, prediction))


class _Buffer:
    """Sections of one dtype, each 64-byte aligned, in one buffer allocated by ``build``."""

    def __init__(self, dtype: type, header: int = 0) -> None:
        self.dtype = dtype
        self.size = -(-header // _ALIGN) * _ALIGN
        self._parts: list[tuple[int, NDArray[Any]]] = []
        self.data: NDArray[Any] = np.zeros(0, dtype=dtype)

    def add(self, array: NDArray[Any]) -> int:
        """Reserve a section for ``array`` (copied in by ``build``); returns its offset."""
        offset = self.size
        self._parts.append((offset, array))
        self.size += -(-max(array.size, 1) // _ALIGN) * _ALIGN
        return offset

    def build(self) -> NDArray[Any]:
        raw: NDArray[Any] = np.zeros(self.size + _ALIGN, dtype=self.dtype)
        shift = (-raw.ctypes.data % 64) // raw.itemsize  # malloc aligns to the itemsize
        self.data = raw[shift : shift + self.size]
        for offset, array in self._parts:
            self.data[offset : offset + array.size] = array.ravel()
        return self.data

    def view(self, offset: int, shape: tuple[int, ...]) -> NDArray[Any]:
        return self.data[offset : offset + math.prod(shape)].reshape(shape)


# where an array lives before it moves into the arena: an attribute of an object, or an item
# of a list (``ForwardPass._h`` and the layers' weights)
_Home = tuple[Any, str | int]


class CycleArena:
    """One cycle of the CDI over a single preallocated state (module doc)."""

    def __init__(
        self,
        features: IncrementalFeatures,
        forward: ForwardPass,
        diagnoser: CompiledDiagnoser,
        gate_level: NDArray[np.float64] | None,
        gate_width: int,
    ) -> None:
        feats, fwd = features, forward
        n, m = feats.n_joints, feats.spec.bins
        weights = [fwd._w0, *fwd.weights[1:]]  # the scaler folded into the first layer
        biases = [fwd._b0, *fwd.biases[1:]]
        f = _Buffer(np.float64)
        z = _Buffer(np.complex128)
        i = _Buffer(np.int64, header=k.H_LAYER + k.L_STRIDE * len(weights))
        header = np.zeros(i.size, dtype=np.int64)
        header[[k.H_N, k.H_WINDOW, k.H_BINS, k.H_NFEAT]] = n, feats.window, m, feats.values.size
        header[k.H_RESYNC] = feats._resync
        header[k.H_SLIDE] = feats._sliding and feats._need_spectrum
        header[k.H_MEDIAN] = feats._need_median
        header[k.H_SPECTRUM] = feats._need_spectrum
        header[k.H_EXACT] = not feats._sliding
        header[[k.H_LOW10, k.H_LOW20]] = feats.spec.low_bins
        header[k.H_GATE] = gate_level is not None
        header[k.H_GATE_WIDTH] = gate_width
        header[k.H_ACT] = _ACTIVATIONS[fwd.activation]
        header[k.H_MEMBERS] = fwd.members
        header[k.H_LAYERS] = len(weights)
        self.gate_level = gate_level if gate_level is not None else np.zeros(n)
        self.proba = np.array([0.0, 0.0, 1.0])
        """``OnlineCdi.proba``: p(r | window) of the last classified cycle."""
        self._df = np.array([feats.spec.df_hz])
        self._masks = [np.zeros(w.shape[1], dtype=np.int64) for w in weights]
        # the header slot of each section, its buffer and where the array lives now
        sections: list[tuple[int, _Buffer, _Home]] = [
            (k.H_RING, f, (feats, "_ring")),
            (k.H_ORDERED, f, (feats, "_ordered")),
            (k.H_TABLE, f, (feats, "_table")),
            (k.H_VALUES, f, (feats, "values")),
            (k.H_X, f, (feats, "_x")),
            (k.H_SCALE, f, (feats.spec, "scale")),
            (k.H_FREQ, f, (feats.spec, "freq_hz")),
            (k.H_LEVEL, f, (self, "gate_level")),
            (k.H_P, f, (fwd, "p")),
            (k.H_PROBA, f, (self, "proba")),
            (k.H_DF, f, (self, "_df")),
            (k.H_C, z, (feats, "_c")),
            (k.H_TWIDDLE, z, (feats, "_twiddle")),
            (k.H_INDEX, i, (feats, "_index")),
            (k.H_DFLOAT, f, (diagnoser, "floats")),
            (k.H_DINT, i, (diagnoser, "ints")),
        ]
        for q, w in enumerate(weights):
            at = k.H_LAYER + k.L_STRIDE * q
            header[at + k.L_ROWS], header[at + k.L_COLS] = w.shape
            sections += [
                (at + k.L_W, f, (weights, q)),
                (at + k.L_B, f, (biases, q)),
                (at + k.L_H, f, (fwd._h, q)),
                (at + k.L_MASK, i, (self._masks, q)),
            ]
        header[k.H_DFLOAT_LEN] = diagnoser.floats.size
        header[k.H_DINT_LEN] = diagnoser.ints.size
        shapes = []
        for slot, buf, home in sections:
            array = _get(home)
            header[slot] = buf.add(array)
            shapes.append(array.shape)
        self.f: NDArray[np.float64] = f.build()
        self.z: NDArray[np.complex128] = z.build()
        self.i: NDArray[np.int64] = i.build()
        self.i[: header.size] = header
        self.i[k.H_POS : k.H_POS + 3] = feats._counters
        for (slot, buf, home), shape in zip(sections, shapes, strict=True):
            _set(home, buf.view(int(header[slot]), shape))
        feats._counters = self.i[k.H_POS : k.H_POS + 3]
        feats._table_flat = feats._table.reshape(-1)
        fwd._w0, fwd._b0 = weights[0], biases[0]
        fwd.weights[1:], fwd.biases[1:] = weights[1:], biases[1:]
        self._x = feats._x
        self._c = feats._c
        self._window = feats.window_view
        self._activate: list[Callable[[], object]] = [
            _numpy_activation(fwd.activation, h) for h in fwd._h
        ]
        self._warm_up()

    def step(self, x: NDArray[np.floating]) -> int:
        """One cycle on τ̂_d = x (n,) [N·m]: κ* | r_k << 2 | gated << 4 | invalid << 5."""
        f, z, i = self.f, self.z, self.i
        np.copyto(self._x, x, casting="unsafe")
        r: int = k.cycle_start(f, z, i)
        while r < 0:
            if r == k.RESYNC:
                with np.errstate(all="ignore"):  # a non-finite τ̂_d in the window
                    np.fft.rfft(self._window(), axis=1, out=self._c)
                r = k.cycle_resynced(f, z, i)
            else:
                layer = k.ACTIVATE - r
                self._activate[layer]()
                r = k.cycle_resume(f, z, i, layer)
        return r

    def _warm_up(self) -> None:
        """Every kernel and numpy call of ``step`` once, then the state as it was."""
        saved = self.f.copy(), self.z.copy(), self.i.copy()
        f, z, i = self.f, self.z, self.i
        k.cycle_start(f, z, i)
        np.fft.rfft(self._window(), axis=1, out=self._c)
        k.cycle_resynced(f, z, i)
        for layer, activate in enumerate(self._activate[:-1]):
            activate()
            k.cycle_resume(f, z, i, layer)
        self.f[:], self.z[:], self.i[:] = saved


def _get(home: _Home) -> NDArray[Any]:
    owner, key = home
    return np.asarray(owner[key] if isinstance(key, int) else getattr(owner, key))


def _set(home: _Home, view: NDArray[Any]) -> None:
    owner, key = home
    if isinstance(key, int):
        owner[key] = view
    else:
        setattr(owner, key, view)


def _numpy_activation(activation: str, h: NDArray[np.float64]) -> Callable[[], object]:
    """The numpy part of layer h's activation, in place (``kernels._forward``): the logistic's
    e^{−h} (its argument made safe by the kernel), tanh and relu as ``classifier._activate``."""
    if activation == "logistic":
        return lambda: np.exp(h, out=h)
    if activation == "tanh":
        return lambda: np.tanh(h, out=h)
    if activation == "relu":
        return lambda: np.maximum(h, 0.0, out=h)
    return lambda: None
