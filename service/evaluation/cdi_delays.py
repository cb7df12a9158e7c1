"""Where an event's detection delay goes (``safehrc bench cdi``): onset → the detection gate's
opening → the decision, the same from the moment the event's *true* external torque crosses
the gate's level (what the observer and the classifier add on top of the event's own rise),
an ideal sensor's bound, the collisions strong enough that missing one matters, and which
events the reactions would stop the arm for.

Inputs are ``bench.cdi.run_record``'s per-run records (``events`` with ``peak_abs_nm``,
``gate_open_s``, ``true_cross_s``, ``ideal_reach_s``) beside each run's ``cdi_metrics``
(``evaluation.cdi_metrics``; the same events in the same order). Delays are in ms.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from safehrc.codes import COLLISION, FREE
from safehrc.diagnosis import gate_rows

IDEAL_LEVELS_NM = (0.25, 0.5, 1.0, 2.0)
"""Thresholds [N·m] of the ideal-sensor bound (``ideal_delays``): from far below the shipped
model's detection gate up to its level."""
STRONG_COLLISION_NM = 4.0
"""A collision whose true |τ_d| peak reaches this on some joint [N·m] must be stopped
(``strong_collisions``)."""


def threshold_gate(level_nm: Sequence[float]) -> dict[str, Any]:
    """A one-cycle "gate" at ``level_nm`` (one per joint): ``gate_openings`` then gives the
    first row at which some joint's signal exceeds its level."""
    return {"window_ms": 1e-9, "level_nm": [float(v) for v in level_nm]}


def gate_openings(
    t: np.ndarray,
    tau_ext_hat: np.ndarray,
    events: Sequence[dict[str, Any]],
    gate: dict[str, Any] | None,
) -> list[float | None]:
    """Per event, the first time in [onset, end] at which the runtime's detection gate is open
    (some joint's |τ̂_d| peak over the last ``gate["window_ms"]`` above its level, NaN counting
    as open; the cycle's own sample included, as ``OnlineCdi.update``) — None if it never
    opens, or without a gate. Rows are consecutive cycles of period t[1] − t[0]. The runtime
    also waits for a full feature window (after its start and after an operator reset); the
    bench's runs have neither near an event (events from 1.5 s on, reactions report)."""
    if gate is None or len(t) < 2:
        return [None] * len(events)
    width = gate_rows(gate["window_ms"], float(t[1] - t[0]))
    level = np.asarray(gate["level_nm"], dtype=np.float64)
    above = (~(np.abs(tau_ext_hat) <= level)).any(axis=1)  # the runtime's "not quiet"
    # open at row k when some row in (k − width, k] is above: a running count over the window
    count = np.convolve(above.astype(np.int64), np.ones(width, dtype=np.int64))[: len(t)]
    is_open = count > 0
    out: list[float | None] = []
    for event in events:
        during = np.flatnonzero((t >= float(event["onset_s"])) & (t <= float(event["end_s"])))
        hits = during[is_open[during]]
        out.append(float(t[hits[0]]) if hits.size else None)
    return out


def _stats(v: Sequence[float]) -> dict[str, float | None]:
    if not v:
        return {"median": None, "p95": None}
    return {"median": round(float(np.median(v)), 3), "p95": round(float(np.percentile(v, 95)), 3)}


def delay_split(
    records: Sequence[dict[str, Any]], per_run: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """Per class, over the correctly identified events: onset → gate opening and opening →
    decision [ms] (median / p95), from ``run_record``'s ``gate_open_s`` and ``cdi_metrics``."""
    split: dict[str, dict[str, list[float]]] = {
        k: {"to_gate": [], "gate_to_decision": []} for k in ("collision", "contact")
    }
    for record, metrics in zip(records, per_run, strict=True):
        for opened, e in zip(record["gate_open_s"], metrics["events"], strict=True):
            if opened is None or e["decision"] != e["truth"] or e["delay_ms"] is None:
                continue
            to_gate = (opened - e["t_s"]) * 1e3
            split[e["truth"]]["to_gate"].append(to_gate)
            split[e["truth"]]["gate_to_decision"].append(e["delay_ms"] - to_gate)
    return {
        kind: {"events": len(parts["to_gate"]), **{k: _stats(v) for k, v in parts.items()}}
        for kind, parts in split.items()
    }


def crossing_delays(
    records: Sequence[dict[str, Any]], per_run: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """Per class, over the correctly identified events whose true external torque crosses the
    detection gate's level (``run_record``'s ``true_cross_s``): the decision's delay from that
    crossing [ms] (median / p95; negative when the decision came first) beside its delay from
    onset over the same events. ``never``: correct events whose true torque stays below the
    level (decided on the observer's overshoot alone; in neither figure)."""
    out: dict[str, Any] = {}
    for kind in ("collision", "contact"):
        from_cross: list[float] = []
        from_onset: list[float] = []
        never = 0
        for record, metrics in zip(records, per_run, strict=True):
            for crossed, e in zip(record["true_cross_s"], metrics["events"], strict=True):
                if e["truth"] != kind or e["decision"] != kind or e["delay_ms"] is None:
                    continue
                if crossed is None:
                    never += 1
                    continue
                from_onset.append(e["delay_ms"])
                from_cross.append(e["delay_ms"] - (crossed - e["t_s"]) * 1e3)
        out[kind] = {
            "events": len(from_cross),
            "never": never,
            "from_crossing_ms": _stats(from_cross),
            "from_onset_ms": _stats(from_onset),
        }
    return out


def strong_collisions(
    records: Sequence[dict[str, Any]],
    per_run: Sequence[dict[str, Any]],
    peak_nm: float = STRONG_COLLISION_NM,
) -> dict[str, Any]:
    """The collisions whose true |τ_d| peak (``peak_abs_nm``) reaches ``peak_nm`` on some joint:
    how many, the share decided collision, as contact, missed, and the delay of those decided
    collision [ms] (median / p95)."""
    decided: list[str] = []
    delays: list[float] = []
    for record, metrics in zip(records, per_run, strict=True):
        for truth, e in zip(record["events"], metrics["events"], strict=True):
            if e["truth"] != "collision" or max(truth["peak_abs_nm"], default=0.0) < peak_nm:
                continue
            decided.append(e["decision"])
            if e["decision"] == "collision":
                delays.append(e["delay_ms"])
    n = len(decided)
    stats = _stats(delays)
    return {
        "peak_nm": peak_nm,
        "events": n,
        "as_collision": decided.count("collision"),
        "as_contact": decided.count("contact"),
        "missed": decided.count("free"),
        "collision_share": round(decided.count("collision") / n, 4) if n else None,
        "delay_ms_median": stats["median"],
        "delay_ms_p95": stats["p95"],
    }


def ideal_delays(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per threshold and class, over all events: onset → the true external torque first reaching
    the threshold on some joint [ms] (median / p95, the share of the events within 20 and 40 ms,
    how many never reach it), from ``run_record``'s ``ideal_reach_s`` — a bound no sensor with
    that threshold beats (a smooth contact needs this long to rise)."""

    def summary(delays: list[float], never: int) -> dict[str, Any]:
        n = len(delays) + never
        return {
            "events": n,
            "never": never,
            "median_ms": round(float(np.median(delays)), 3) if delays else None,
            "p95_ms": round(float(np.percentile(delays, 95)), 3) if delays else None,
            "within_20ms": round(sum(d <= 20.0 for d in delays) / n, 4) if n else None,
            "within_40ms": round(sum(d <= 40.0 for d in delays) / n, 4) if n else None,
        }

    out: dict[str, Any] = {}
    for level in IDEAL_LEVELS_NM:
        delays: dict[str, list[float]] = {"collision": [], "contact": []}
        never = {"collision": 0, "contact": 0}
        for record in records:
            reached_at = record["ideal_reach_s"][level]
            for reached, event in zip(reached_at, record["events"], strict=True):
                if reached is None:
                    never[event["kind"]] += 1
                else:
                    delays[event["kind"]].append((reached - float(event["onset_s"])) * 1e3)
        out[f"{level:g}"] = {kind: summary(v, never[kind]) for kind, v in delays.items()}
    return out


def stop_time(
    t: np.ndarray, decision: np.ndarray, event: dict[str, Any], upgrade_s: float
) -> float | None:
    """When the reactions (``control.reaction``) would stop the arm for this event: at its
    first non-free decision if that is collision, or at the first collision decision within
    ``upgrade_s`` of a first contact decision (``reaction.collision_upgrade_s``: the arm went
    COMPLIANT and is then stopped); None when they would not. Decisions as ``cdi_metrics``
    reads them (rows of ``t``, class codes)."""
    during = np.flatnonzero((t >= float(event["onset_s"])) & (t <= float(event["end_s"])))
    first = during[decision[during] != FREE]
    if not first.size:
        return None
    i0 = int(first[0])
    if decision[i0] == COLLISION:
        return float(t[i0])
    window = np.flatnonzero((t >= t[i0]) & (t < t[i0] + upgrade_s - 1e-9))
    hits = window[decision[window] == COLLISION]
    return float(t[hits[0]]) if hits.size else None


def reaction_stops(
    records: Sequence[dict[str, Any]],
    upgrade_s: float,
    peak_nm: float = STRONG_COLLISION_NM,
) -> dict[str, Any]:
    """Per class — and for the collisions whose true peak reaches ``peak_nm`` — how many events
    the reactions would stop the arm for (``stop_time``) and the delay from onset of those
    stops [ms] (median / p95). A stopped collision is the safe outcome even when its first
    decision was contact; a stopped contact only halts the arm. From ``run_record``'s ``t``,
    ``decision`` and ``events`` (report mode: the decisions never acted on the runs)."""
    groups: dict[str, list[float | None]] = {"collision": [], "strong_collision": [], "contact": []}
    for record in records:
        for event in record["events"]:
            stop = stop_time(record["t"], record["decision"], event, upgrade_s)
            delay = None if stop is None else (stop - float(event["onset_s"])) * 1e3
            groups[event["kind"]].append(delay)
            if event["kind"] == "collision" and max(event["peak_abs_nm"], default=0.0) >= peak_nm:
                groups["strong_collision"].append(delay)
    out: dict[str, Any] = {"upgrade_s": upgrade_s, "peak_nm": peak_nm}
    for name, delays in groups.items():
        stopped = [d for d in delays if d is not None]
        stats = _stats(stopped)
        out[name] = {
            "events": len(delays),
            "stopped": len(stopped),
            "share": round(len(stopped) / len(delays), 4) if delays else None,
            "delay_ms_median": stats["median"],
            "delay_ms_p95": stats["p95"],
        }
    return out
