"""The threshold baseline of ``safehrc bench cdi`` (its module doc): per-cycle decisions from
thresholds on the momentum-observer residual r, levels from free motion's q99.9 of |r_j| times
factors, factors and dwell tuned for event accuracy on tuning runs."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from safehrc.codes import COLLISION, CONTACT, FREE
from safehrc.evaluation.cdi_metrics import CDI_AFTER_S, cdi_metrics

CONTACT_FACTORS = (1.0, 1.25, 1.5, 2.0, 3.0)
COLLISION_FACTORS = (2.0, 3.0, 4.0, 6.0, 8.0, 12.0)
DWELL_MS = (0, 10, 20, 40, 80)


def threshold_decisions(
    r: np.ndarray, contact_nm: np.ndarray, collision_nm: np.ndarray, dwell_cycles: int
) -> np.ndarray:
    """Causal per-cycle decisions (rows,) of the threshold baseline on residuals r (rows, n)."""
    above = np.abs(r)
    collision = (above > collision_nm).any(axis=1)
    contact_raw = (above > contact_nm).any(axis=1)
    if dwell_cycles > 0:
        # run length of consecutive contact-level cycles, vectorised: index − last reset index
        idx = np.arange(len(contact_raw))
        resets = np.where(contact_raw, -1, idx)
        last_reset = np.maximum.accumulate(np.where(resets >= 0, resets, -1))
        run = idx - last_reset
        contact = contact_raw & (run >= dwell_cycles)
    else:
        contact = contact_raw
    out = np.full(len(r), FREE, dtype=np.int8)
    out[contact] = CONTACT
    out[collision] = COLLISION
    return out


FREE_LEVEL_QUANTILE = 0.999
SETTLED_S = 1.0
"""Rows before this are the observers' start-up (no event is drawn before 1.5 s)."""


def free_level(r: np.ndarray, t: np.ndarray, events: Sequence[dict[str, Any]]) -> np.ndarray:
    """The ``FREE_LEVEL_QUANTILE`` quantile of |r_j| over the free rows after start-up
    (outside every [onset, end + CDI_AFTER_S]), per joint — what free motion reaches."""
    free = t >= SETTLED_S
    for e in events:
        free &= ~((t >= e["onset_s"]) & (t <= e["end_s"] + CDI_AFTER_S))
    if not free.any():
        return np.zeros(r.shape[1])
    return np.quantile(np.abs(r[free]), FREE_LEVEL_QUANTILE, axis=0)


@dataclasses.dataclass(frozen=True)
class Baseline:
    contact_nm: tuple[float, ...]
    collision_nm: tuple[float, ...]
    dwell_ms: int
    contact_factor: float
    collision_factor: float

    def decide(self, r: np.ndarray, period_s: float) -> np.ndarray:
        return threshold_decisions(
            r,
            np.asarray(self.contact_nm),
            np.asarray(self.collision_nm),
            round(self.dwell_ms * 1e-3 / period_s),
        )


def tune_baseline(
    runs: Sequence[dict[str, Any]], period_s: float, alarm_budget: float | None = None
) -> tuple[Baseline, float]:
    """The grid's best factors and dwell for event accuracy on ``runs`` (ties: fewer alarms).

    ``alarm_budget`` [false alarms per 10 min of free motion]: only settings within it compete
    (a comparison at equal false alarms); when none is, the one with the fewest alarms."""
    peak = np.max([free_level(r["residual"], r["t"], r["events"]) for r in runs], axis=0)
    best: tuple[tuple[bool, float, int], float, Baseline] | None = None
    for fc, fk, dwell in itertools.product(CONTACT_FACTORS, COLLISION_FACTORS, DWELL_MS):
        if fk <= fc:
            continue
        base = Baseline(tuple(peak * fc), tuple(peak * fk), dwell, fc, fk)
        correct = total = alarms = 0
        free_minutes = 0.0
        for run in runs:
            m = cdi_metrics(
                run["t"], base.decide(run["residual"], period_s), run["events"], period_s
            )
            correct += sum(e["decision"] == e["truth"] for e in m["events"])
            total += len(m["events"])
            alarms += m["false_alarms"]
            free_minutes += m["free_minutes"]
        score = correct / max(1, total)
        rate = 10.0 * alarms / free_minutes if free_minutes else 0.0
        within = alarm_budget is None or rate <= alarm_budget
        key = (within, score if within else -rate, -alarms)
        if best is None or key > best[0]:
            best = (key, score, base)
    assert best is not None
    return best[2], best[1]
