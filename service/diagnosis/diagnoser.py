"""The online diagnoser (SPEC §3; dissertation Sec. 4.4): a decision κ* and a confidence ι from
the classifier's last s predictions R = (r_1 … r_s), every cycle.

Posterior, (4.4)–(4.5):   p(C | R, b) ∝ p(C) Π_j p(r_j | C, b_j),   κ* = argmax_C (4.6),
ι = p(κ* | R, b). The likelihoods p(r | C, b) are rows of confusion matrices measured at the
biases b of the data set (``meta.biases_ms``: every 2 ms to 60, then every 10 to 300; model
file ``meta.diagnoser``; measured by the training on held-out predictions — never the
dissertation's Tab. 4.3, SPEC erratum 5).

Rule ``"vote"`` is Algorithm 1 (s = 5): collision if ≥ 4 of the s predictions are collision,
else contact if ≥ 2 are contact, else free; its ι is the same posterior of the chosen class.

Contact hold (``contact_hold_ms``, either rule): while the current run of non-free predictions
is younger than the hold, a contact decision stays free and a collision is decided as soon as
the rule gives it. The two mistakes do not cost the same: a collision decided as contact leaves
a person pushed by a compliant arm, a contact decided as collision stops the arm, and a contact
decided a few ms later only waits — and a collision's first predictions often read contact.

The bias b at runtime (the dissertation treats it as a given parameter) is *estimated*: a run
starts at the first non-free prediction after the window R was all free, and ends when R is all
free again (s free predictions in a row). While a run is on, the hypothesis "C began lag_C
before the run started" gives each element its bias

    b_j(C) = (cycles since the run started) · T + lag_C − (s − j) · T,

with lag_C the median bias at which the classifier first leaves "free" on held-out events of
class C (measured by the training: collisions show much sooner than contacts — one common lag
would make the first collision predictions look like a contact's, see the tests).
Elements with b_j(C) < 0 predate the hypothesised onset and take the free row p(r | free);
others read the matrix at the nearest grid point (clipped to [b_min, l]). With no run on, the
likelihoods at b = l are used. Class codes as ``safehrc.codes`` (collision 0, contact 1,
free 2).

Pure Python floats over a preallocated ring: no array is allocated per cycle (its cost:
``safehrc bench cdi``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from safehrc.codes import COLLISION, CONTACT, FREE

N_CLASSES = 3
Rule = Literal["bayes", "vote"]


@dataclass(frozen=True)
class DiagnoserModel:
    """What the diagnoser needs from the model file (``meta["diagnoser"]``)."""

    bias_ms: tuple[float, ...]
    """Grid of biases [ms], ascending; the last is the window length l."""
    likelihood: tuple[tuple[tuple[float, ...], ...], ...]
    """likelihood[i][C][r] = p(r | C, b = bias_ms[i]); rows sum to 1, entries > 0."""
    prior: tuple[float, ...]
    """p(C), (3,), sums to 1."""
    onset_lag_ms: tuple[float, float] = (0.0, 0.0)
    """lag_C for collision and contact: median bias of the first non-free prediction on
    held-out events of that class [ms]."""

    def check(self) -> str | None:
        """An "expected …" text if inconsistent, else None."""
        if not self.bias_ms or list(self.bias_ms) != sorted(self.bias_ms):
            return "an ascending, non-empty bias_ms grid"
        if len(self.likelihood) != len(self.bias_ms):
            return f"one likelihood matrix per bias ({len(self.bias_ms)})"
        for m in self.likelihood:
            if len(m) != N_CLASSES or any(len(row) != N_CLASSES for row in m):
                return "3 × 3 likelihood matrices"
            for row in m:
                if min(row) <= 0 or abs(sum(row) - 1.0) > 1e-6:
                    return "likelihood rows of positive probabilities summing to 1"
        if len(self.prior) != N_CLASSES or min(self.prior) <= 0 or abs(sum(self.prior) - 1) > 1e-6:
            return "a prior of 3 positive probabilities summing to 1"
        lags = self.onset_lag_ms
        if len(lags) != 2 or not all(math.isfinite(v) and v >= 0 for v in lags):
            return "onset_lag_ms: two lags ≥ 0 (collision, contact)"
        return None


def likelihood_from_counts(counts: NDArray[np.integer], alpha: float = 1.0) -> NDArray[np.float64]:
    """p(r | C) from a confusion count matrix counts[C, r] with Laplace smoothing ``alpha``
    (no likelihood is exactly 0, so one odd prediction cannot veto a class forever)."""
    c = np.asarray(counts, dtype=np.float64) + alpha
    return c / c.sum(axis=-1, keepdims=True)


def vote(predictions: Sequence[int], collision_votes: int = 4, contact_votes: int = 2) -> int:
    """Algorithm 1: collision if ≥ 4 collision, else contact if ≥ 2 contact, else free."""
    n_col = sum(1 for r in predictions if r == COLLISION)
    if n_col >= collision_votes:
        return COLLISION
    if sum(1 for r in predictions if r == CONTACT) >= contact_votes:
        return CONTACT
    return FREE


def posterior(
    predictions: Sequence[int],
    likelihoods: Sequence[Sequence[Sequence[float]]],
    prior: Sequence[float],
) -> list[float]:
    """(4.4)–(4.5): p(C | R) for predictions r_j with per-element likelihood matrices
    likelihoods[j][C][r]. Returns 3 probabilities."""
    post = [float(p) for p in prior]
    for r, lik in zip(predictions, likelihoods, strict=True):
        for c in range(N_CLASSES):
            post[c] *= lik[c][r]
    total = sum(post)
    return [p / total for p in post]


def rule_confidences(
    likelihood: Sequence[Sequence[float]],
    prior: Sequence[float],
    s: int = 5,
    collision_votes: int = 4,
    contact_votes: int = 2,
) -> dict[str, float]:
    """The dissertation's check of Algorithm 1 (Sec. 4.4.3) done exactly on our own matrix:
    with i.i.d. predictions at one bias, p(C = κ | Algorithm 1 says κ) for each κ, by summing
    p(R | C) over all 3^s series R (not (4.7)'s closed forms, see SPEC erratum 5)."""
    joint = np.zeros((N_CLASSES, N_CLASSES))  # joint[κ, C] = p(C) p(rule gives κ | C)
    for series in itertools.product(range(N_CLASSES), repeat=s):
        kappa = vote(series, collision_votes, contact_votes)
        for c in range(N_CLASSES):
            p = prior[c]
            for r in series:
                p *= likelihood[c][r]
            joint[kappa, c] += p
    names = ("collision", "contact", "free")
    out: dict[str, float] = {}
    for k, name in enumerate(names):
        total = joint[k].sum()
        out[name] = float(joint[k, k] / total) if total > 0 else float("nan")
    return out


class OnlineDiagnoser:
    """κ* and ι every cycle from the classifier's predictions (module doc)."""

    def __init__(
        self,
        model: DiagnoserModel,
        period_s: float,
        window: int,
        s: int = 5,
        rule: Rule = "bayes",
        collision_votes: int = 4,
        contact_votes: int = 2,
        min_confidence: float = 0.0,
        contact_hold_ms: float = 0.0,
    ) -> None:
        problem = model.check()
        if problem:
            raise ValueError(f"diagnoser model: expected {problem}")
        if s < 1:
            raise ValueError("s must be ≥ 1")
        self.model = model
        self.s = s
        self.rule: Rule = rule
        self.collision_votes = collision_votes
        self.contact_votes = contact_votes
        self.min_confidence = min_confidence
        self.contact_hold_ms = contact_hold_ms
        self.period_ms = period_s * 1e3
        self.window_ms = window * self.period_ms
        self._lik = [[list(row) for row in m] for m in model.likelihood]
        # nearest grid matrix for every whole ms of bias in [0, l] (clipped outside)
        self._by_ms = [self._lik[self._grid_index(b)] for b in range(int(self.window_ms) + 1)]
        self._last_ms = len(self._by_ms) - 1
        self._steady = self._by_ms[-1]
        self._free_row = self._steady[FREE]  # p(r | free), the same at every b
        self._prior = [float(p) for p in model.prior]
        self._ring = [FREE] * s  # oldest first after rotation in _series
        self._pos = 0
        self._free_run = s
        self._run_cycles = -1  # cycles since the run started; -1 = no run
        self._series = [FREE] * s
        self.decision = FREE
        self.confidence = 1.0
        self.posterior = [0.0, 0.0, 1.0]
        self.bias_ms = -1.0  # cycles·T since the current run started; -1 = no run
        self.reset()

    def _grid_index(self, bias_ms: float) -> int:
        grid = self.model.bias_ms
        best = 0
        for i, b in enumerate(grid):
            if abs(b - bias_ms) < abs(grid[best] - bias_ms):
                best = i
        return best

    def reset(self) -> None:
        """Forget the predictions (an operator reset, or the window restarting)."""
        for i in range(self.s):
            self._ring[i] = FREE
        self._pos = 0
        self._free_run = self.s
        self._run_cycles = -1
        self.bias_ms = -1.0
        self.decision = FREE
        self.posterior = posterior([FREE] * self.s, [self._steady] * self.s, self._prior)
        self.confidence = self.posterior[FREE]

    def update(self, prediction: int) -> int:
        """Add this cycle's prediction r (class code); returns and stores κ* (and ι)."""
        s = self.s
        self._ring[self._pos] = prediction
        self._pos = (self._pos + 1) % s
        if prediction == FREE:
            self._free_run += 1
        else:
            self._free_run = 0
        if self._run_cycles >= 0:
            self._run_cycles = -1 if self._free_run >= s else self._run_cycles + 1
        elif prediction != FREE:
            self._run_cycles = 0
        series = self._series
        for j in range(s):
            series[j] = self._ring[(self._pos + j) % s]
        post = self.posterior
        if self._run_cycles >= 0:
            self.bias_ms = self._run_cycles * self.period_ms
            by_ms, last, free_row = self._by_ms, self._last_ms, self._free_row
            for c in (COLLISION, CONTACT):
                newest = self.bias_ms + self.model.onset_lag_ms[c]
                p = self._prior[c]
                for j in range(s):
                    b = round(newest - (s - 1 - j) * self.period_ms)
                    if b < 0:  # before the hypothesised onset
                        p *= free_row[series[j]]
                    else:
                        p *= by_ms[b if b < last else last][c][series[j]]
                post[c] = p
            p = self._prior[FREE]
            for j in range(s):
                p *= free_row[series[j]]
            post[FREE] = p
        else:
            self.bias_ms = -1.0
            steady = self._steady
            for c in range(N_CLASSES):
                p = self._prior[c]
                row = steady[c]
                for j in range(s):
                    p *= row[series[j]]
                post[c] = p
        total = post[0] + post[1] + post[2]
        for c in range(N_CLASSES):
            post[c] /= total
        if self.rule == "vote":
            kappa = vote(series, self.collision_votes, self.contact_votes)
        else:
            kappa = 0
            for c in (1, 2):
                if post[c] > post[kappa]:
                    kappa = c
            if kappa != FREE and post[kappa] < self.min_confidence:
                kappa = FREE
        if kappa == CONTACT and 0.0 <= self.bias_ms < self.contact_hold_ms:
            kappa = FREE  # the run is too young to rule out a collision
        self.decision = kappa
        self.confidence = post[kappa]
        return kappa
