"""Labelled windows of the CDI's input signal (``cdi.signal``: τ̂_d, or τ_ext from the joint
torque sensors), the arrays of a CDI data set (SPEC §3, Sec. 4.2.3).

Windows of L = 300 samples (1 kHz), oldest first, ending at row e: per event, with o the last
row at or before its onset, e = o + b for b in ``BIASES_MS`` (b = L is the training window);
free windows end anywhere ``free_stride_ms`` apart where no event lies inside the window and
the last event ended ≥ ``MARGIN_MS`` before it, sampled to as many as the run's collision +
contact b = L windows (ratio collision : contact : free ≈ 1 : 1 : 2); and the run's *hard*
free windows on the same grid (``hard`` = 1): the ``HARD_FREE_SHARE`` of candidates whose last
``HARD_FREE_PEAK_MS`` reach highest above the run's typical free level — fast moves against
model error and friction, the free windows the runtime's detection gate lets through to the
classifier. A window that is not all NOMINAL, or starts before ``WARMUP_S``, is dropped
(counted); so is every window of an event no joint felt (largest |τ_d| < ``MIN_PEAK_NM``), as
the dissertation dropped "unrecognizable pHRI waveforms" (Sec. 4.2.3).

Groups: one id per event (all its windows) and per free stretch between events; the 3:1
train/test split is drawn per class over groups (``split_groups``), so no group is split.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from safehrc.codes import Mode

if TYPE_CHECKING:
    pass


WINDOW = 300
"""Window length L [samples] (Sec. 4.2.3: l = 300 ms at 1 kHz)."""

BIASES_MS = tuple(range(2, 60, 2)) + tuple(range(60, WINDOW + 1, 10))
"""Biases b [ms] written for every event (b = L is the training window): every 2 ms up to
60 ms, where the runtime decides (within a few ms of the detection gate's opening: ``safehrc
bench cdi``'s delay split, docs/cdi.md), then every 10 ms."""

MARGIN_MS = 50
"""Free windows end at least this long after the last event's end (the observer's tail)."""

WARMUP_S = 0.0
"""No window starts before this. 0: free windows may hold the observer's start transient
(the daemon's CDI sees it too, from its first full window on); events start at 1.5 s."""

HARD_FREE_SHARE = 0.02
"""Share of a run's free candidates also taken as hard free windows (module doc, step 3)."""

HARD_FREE_PEAK_MS = 20
"""Recent span whose |τ̂_d| peak ranks the hard free windows (the detection gate's span,
``training.gate.GATE_WINDOW_MS``)."""

MIN_PEAK_NM = 1.0
"""Events whose largest joint torque stays below this are left out (the dissertation dropped
"unrecognizable pHRI waveforms", Sec. 4.2.3); their time stays excluded from free windows."""


def cut_windows(
    t: np.ndarray,
    tau_ext_hat: np.ndarray,
    mode: np.ndarray,
    events: Sequence[dict[str, Any]],
    period_s: float,
    rng: np.random.Generator,
    *,
    group_base: int = 0,
    free_stride_ms: int = 20,
    window: int = WINDOW,
    biases_ms: Sequence[int] = BIASES_MS,
    margin_ms: int = MARGIN_MS,
    warmup_s: float = WARMUP_S,
    min_peak_nm: float = MIN_PEAK_NM,
    hard_share: float = HARD_FREE_SHARE,
) -> dict[str, Any]:
    """Windows of one run (module docstring, step 3): arrays ``windows`` (N, L, n) float32,
    ``label`` int8, ``bias_ms`` int16, ``group`` int32, ``hard`` int8, and ``counts``."""
    from safehrc.codes import COLLISION, CONTACT, FREE

    rows = len(t)
    k0 = round(float(t[0]) / period_s) if rows else 0
    ms = period_s * 1e3
    bias_rows = [round(b / ms) for b in biases_ms]
    nominal = np.asarray(mode) == Mode.NOMINAL
    bad_prefix = np.concatenate([[0], np.cumsum(~nominal)])  # windows that leave NOMINAL
    first_start = math.ceil(warmup_s / period_s - 1e-9) - k0
    ends: list[int] = []
    labels: list[int] = []
    biases: list[int] = []
    groups: list[int] = []
    dropped = 0
    busy = np.zeros(rows + 1, dtype=bool)  # rows inside an event or its margin
    margin = round(margin_ms / ms)

    def ok(end: int) -> bool:
        start = end - window + 1
        return (
            start >= max(0, first_start) and end < rows and bad_prefix[end + 1] == bad_prefix[start]
        )

    weak = 0
    for i, event in enumerate(events):
        onset_row = math.floor(float(event["onset_s"]) / period_s + 1e-9) - k0
        end_row = math.ceil(float(event["end_s"]) / period_s - 1e-9) - k0
        busy[max(0, onset_row + 1) : max(0, min(rows, end_row + margin + 1))] = True
        if max(event.get("peak_abs_nm") or [math.inf]) < min_peak_nm:
            weak += 1  # no joint felt it: "unrecognizable pHRI waveforms" (Sec. 4.2.3)
            continue
        code = COLLISION if event["kind"] == "collision" else CONTACT
        for b, b_rows in zip(biases_ms, bias_rows, strict=True):
            end = onset_row + b_rows
            if not ok(end):
                dropped += 1
                continue
            ends.append(end)
            labels.append(code)
            biases.append(int(b))
            groups.append(group_base + i)
    n_event_full = sum(1 for b in biases if b == biases_ms[-1])
    # free windows: every window on the stride grid with no busy row inside, per stretch
    busy_prefix = np.concatenate([[0], np.cumsum(busy[:rows])])
    stride = max(1, round(free_stride_ms / ms))
    candidates = [
        end
        for end in range(window - 1, rows, stride)
        if ok(end) and busy_prefix[end + 1] == busy_prefix[end - window + 1]
    ]
    # stretch id of a row: how many busy → free transitions came before it
    leaving = busy[: max(0, rows - 1)] & ~busy[1:rows]
    stretch_of = np.concatenate([[0], np.cumsum(leaving)])
    if candidates and n_event_full:
        take = min(len(candidates), n_event_full)  # free = collision + contact: 1 : 1 : 2
        chosen = np.sort(rng.choice(len(candidates), size=take, replace=False))
        for c in chosen:
            end = candidates[int(c)]
            ends.append(end)
            labels.append(FREE)
            biases.append(-1)
            groups.append(group_base + 50_000 + int(stretch_of[end]))
    n_random = len(ends)
    taken = set(ends)  # a hard window is not also a random one
    rest = [c for c in candidates if c not in taken]
    for end in hard_free(tau_ext_hat, rest, hard_share if n_event_full else 0.0, ms):
        ends.append(end)
        labels.append(FREE)
        biases.append(-1)
        groups.append(group_base + 50_000 + int(stretch_of[end]))
    n = len(ends)
    dof = tau_ext_hat.shape[1]
    windows = np.empty((n, window, dof), dtype=np.float32)
    for j, end in enumerate(ends):
        windows[j] = tau_ext_hat[end - window + 1 : end + 1]
    label = np.asarray(labels, dtype=np.int8)
    bias = np.asarray(biases, dtype=np.int16)
    full = bias == biases_ms[-1]
    counts = {
        "collision": int(np.count_nonzero(full & (label == COLLISION))),
        "contact": int(np.count_nonzero(full & (label == CONTACT))),
        "free": int(np.count_nonzero(label == FREE)),
        "hard_free": n - n_random,
        "all_biases": n,
        "dropped": dropped,
        "weak_events": weak,
    }
    return {
        "windows": windows,
        "label": label,
        "bias_ms": bias,
        "group": np.asarray(groups, dtype=np.int32),
        "hard": (np.arange(n) >= n_random).astype(np.int8),
        "counts": counts,
    }


def hard_free(
    tau_ext_hat: np.ndarray, candidates: Sequence[int], share: float, period_ms: float
) -> list[int]:
    """The ``share`` of free window ends (``candidates``) whose last ``HARD_FREE_PEAK_MS`` of
    |τ̂_d| stand highest above the run's typical free level: score = max over joints of the
    recent peak over that joint's median recent peak among the candidates. Ascending ends."""
    take = math.ceil(share * len(candidates) - 1e-9)
    if take <= 0:
        return []
    width = max(1, round(HARD_FREE_PEAK_MS / period_ms))
    ends = np.asarray(candidates)
    recent = np.lib.stride_tricks.sliding_window_view(np.abs(tau_ext_hat), width, axis=0)
    peaks = recent[ends - width + 1].max(axis=-1)  # (candidates, joints)
    typical = np.median(peaks, axis=0)
    score = (peaks / np.maximum(typical, 1e-12)).max(axis=1)
    order = np.argsort(-score, kind="stable")[:take]
    return sorted(int(e) for e in ends[order])


def concatenate(parts: Sequence[dict[str, Any]], dof: int) -> dict[str, np.ndarray]:
    """The runs' window arrays end to end, in run order (empty, well-shaped arrays if none)."""
    keys = {
        "windows": (np.float32, (0, WINDOW, dof)),
        "label": (np.int8, (0,)),
        "bias_ms": (np.int16, (0,)),
        "group": (np.int32, (0,)),
        "hard": (np.int8, (0,)),
        "run": (np.int32, (0,)),
    }
    out = {}
    for key, (dtype, empty) in keys.items():
        arrays = [p[key] for p in parts if len(p[key])]
        out[key] = np.concatenate(arrays).astype(dtype) if arrays else np.zeros(empty, dtype)
    return out


def split_groups(
    label: np.ndarray, group: np.ndarray, seed: int, test_share: float = 0.25
) -> np.ndarray:
    """0 = train, 1 = test per window: per class, a ``test_share`` of its groups (shuffled by
    ``seed``) are test, so every group's windows stay on one side (contract: 3:1)."""
    split = np.zeros(label.shape, dtype=np.int8)
    rng = np.random.default_rng([seed, 3])
    for code in np.unique(label):
        groups = np.unique(group[label == code])
        order = rng.permutation(len(groups))
        n_test = round(test_share * len(groups))
        test = groups[order[:n_test]]
        split[np.isin(group, test) & (label == code)] = 1
    return split


def window_counts(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Training (b = L and free) windows per class and split, and groups per class."""
    from safehrc.codes import CLASSES

    label, bias, split = arrays["label"], arrays["bias_ms"], arrays["split"]
    full = (bias == WINDOW) | (bias < 0)
    out: dict[str, Any] = {}
    for code, name in enumerate(CLASSES):
        sel = full & (label == code)
        out[name] = {
            "train": int(np.count_nonzero(sel & (split == 0))),
            "test": int(np.count_nonzero(sel & (split == 1))),
            "groups": len(np.unique(arrays["group"][label == code])),
        }
    out["windows_all_biases"] = len(label)
    return out
