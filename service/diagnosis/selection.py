"""Feature selection (dissertation Sec. 4.3.2): Spearman dependence + ReliefF importance, on
training windows only.

- ``spearman``: rank correlation (4.3) between all 18 n features.
- ``relieff``: Kononenko's ReliefF (multi-class Relief): for m sampled windows, the k nearest
  hits and the k nearest misses of every other class (Manhattan distance on features scaled to
  [0, 1]); w_i −= mean |x_i − hit_i| / m, w_i += Σ_C p(C)/(1 − p(class)) mean |x_i − miss_i| / m.
  A small numpy implementation (skrebate's ReliefF builds the full N × N distance matrix).
- ``select_features``: as the dissertation did by inspection, done by rule — per feature kind
  (#1–#18) the importance averaged over joints and the dependence |ρ| averaged over the joints'
  diagonal blocks (Fig. 4.4: the blocks are alike); kinds greedily in decreasing importance,
  dropping a kind with importance ≤ 0 or |ρ| ≥ ρ_max to an already kept kind; joints whose mean
  importance is below half the best joint's are dropped (the dissertation dropped 4 of 7).
  X* = kept kinds × kept joints; X⁻ = kept kinds on the most important joint (its "minimum set").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from safehrc.diagnosis.features import FEATURE_NAMES, N_FEATURES

FloatArray = NDArray[np.float64]
JOINT_KEEP_RATIO = 0.5


def spearman(features: FloatArray) -> FloatArray:
    """(d, d) Spearman ρ between the columns (average ranks for ties); constant columns → 0."""
    from scipy.stats import rankdata

    ranks = rankdata(features, axis=0)
    ranks -= ranks.mean(axis=0)
    norm = np.sqrt((ranks * ranks).sum(axis=0))
    norm[norm == 0] = np.inf
    z = ranks / norm
    return z.T @ z


def relieff(
    features: FloatArray,
    label: NDArray[np.integer],
    n_neighbors: int = 10,
    n_samples: int = 1000,
    seed: int = 0,
) -> FloatArray:
    """ReliefF weights (d,) (module doc). Deterministic for a seed."""
    from scipy.spatial.distance import cdist

    x = np.asarray(features, dtype=np.float64)
    lo, hi = x.min(axis=0), x.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    x = (x - lo) / span
    n, d = x.shape
    classes = np.unique(label)
    prior = {int(c): float(np.mean(label == c)) for c in classes}
    members = {int(c): np.flatnonzero(label == c) for c in classes}
    rng = np.random.default_rng(seed)
    picks = np.sort(rng.choice(n, size=min(n_samples, n), replace=False))
    w = np.zeros(d)
    for start in range(0, picks.size, 64):
        chunk = picks[start : start + 64]
        dist = cdist(x[chunk], x, metric="cityblock")
        dist[np.arange(chunk.size), chunk] = np.inf  # never one's own neighbour
        for row, i in enumerate(chunk):
            ci = int(label[i])
            for c, idx in members.items():
                k = min(n_neighbors, idx.size - (1 if c == ci else 0))
                if k <= 0:
                    continue
                near = idx[np.argsort(dist[row, idx], kind="stable")[:k]]
                diff = np.abs(x[near] - x[i]).mean(axis=0)
                if c == ci:
                    w -= diff
                else:
                    w += prior[c] / (1.0 - prior[ci]) * diff
    return w / picks.size


@dataclass(frozen=True)
class Selection:
    """The outcome of ``select_features`` and what it was based on."""

    star: list[str]
    minus: list[str]
    star_kinds: list[str]
    star_joints: list[int]
    kind_importance: dict[str, float]
    joint_importance: list[float]
    kind_dependence: FloatArray
    weights: FloatArray
    dropped: dict[str, str]

    def report(self) -> dict[str, Any]:
        """JSON-able summary for the training report."""
        return {
            "star": self.star,
            "minus": self.minus,
            "star_kinds": self.star_kinds,
            "star_joints": [k + 1 for k in self.star_joints],
            "kind_importance": self.kind_importance,
            "joint_importance": self.joint_importance,
            "kind_dependence_abs_rho": np.round(self.kind_dependence, 3).tolist(),
            "relieff_weights": np.round(self.weights, 5).tolist(),
            "dropped": self.dropped,
        }


def select_features(
    features: FloatArray,
    label: NDArray[np.integer],
    names: Sequence[str],
    n_joints: int,
    seed: int = 0,
    rho_max: float = 0.9,
    relief_samples: int = 1000,
    relief_neighbors: int = 10,
) -> Selection:
    """X* and X⁻ from training windows (module doc). ``names`` as ``feature_names(n)``."""
    rho = np.abs(spearman(features))
    weights = relieff(features, label, relief_neighbors, relief_samples, seed)
    w = weights.reshape(n_joints, N_FEATURES)
    kind_importance = w.mean(axis=0)
    blocks = [
        rho[k * N_FEATURES : (k + 1) * N_FEATURES, k * N_FEATURES : (k + 1) * N_FEATURES]
        for k in range(n_joints)
    ]
    dependence = np.mean(blocks, axis=0)
    order = np.argsort(-kind_importance, kind="stable")
    kept: list[int] = []
    dropped: dict[str, str] = {}
    for i in order.tolist():
        name = FEATURE_NAMES[i]
        if kind_importance[i] <= 0:
            dropped[name] = f"ReliefF importance {kind_importance[i]:.4f} ≤ 0"
            continue
        twin = next((j for j in kept if dependence[i, j] >= rho_max), None)
        if twin is not None:
            dropped[name] = f"|ρ| = {dependence[i, twin]:.2f} to {FEATURE_NAMES[twin]}"
            continue
        kept.append(i)
    if not kept:
        kept = [int(order[0])]
    kept.sort()
    joint_importance = w.mean(axis=1)
    best_joint = int(np.argmax(joint_importance))
    joints = [
        k
        for k in range(n_joints)
        if joint_importance[k] >= JOINT_KEEP_RATIO * joint_importance[best_joint]
    ]
    kinds = [FEATURE_NAMES[i] for i in kept]
    star = [f"j{k + 1}.{kind}" for k in joints for kind in kinds]
    minus = [f"j{best_joint + 1}.{kind}" for kind in kinds]
    assert all(n in names for n in star)
    return Selection(
        star=star,
        minus=minus,
        star_kinds=kinds,
        star_joints=joints,
        kind_importance={FEATURE_NAMES[i]: float(kind_importance[i]) for i in range(N_FEATURES)},
        joint_importance=[float(v) for v in joint_importance],
        kind_dependence=dependence,
        weights=weights,
        dropped=dropped,
    )
