"""Realtime process tests on a shared machine: tell a run the machine could not pace from a
failure of the property under test, and rerun it.

The process tests run ``safehrc run`` at 1 kHz against ``safehrc plant`` in a second process,
both SCHED_FIFO, on a shared 2-core VM whose host takes the CPU away now and then. In CI on
2026-12-21 a 6 s run missed 80 % of its deadlines (wake-up p99 4.9 ms) and the plant's TPDOs
came late for longer than the hold budget: the daemon faulted ``tpdo_timeout``, as it must. That
is the product doing its job, not a failure of what those tests check (tracking over the real
transport, signals, systemd notifications, the fault on a dead plant). :func:`lost_pace` says
when a run's fault is of that kind and the run's loop shows the machine's stalls;
:func:`paced_attempts` reruns such a run and skips — fails with ``SAFEHRC_REQUIRE_REALTIME=1``
— when no attempt kept pace. Any other outcome is the test's to judge, so a fault the
machine's pace does not explain still fails it. (CI sets ``SAFEHRC_REQUIRE_NETNS`` only: there
a machine that never keeps pace skips these tests; the lockstep and in-process suites, which
do not depend on it, cover the link's accounting, the faults and the estimator.)
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tests.transport import skip_or_fail

PACE_FAULTS = frozenset({"tpdo_timeout", "overrun_streak", "heartbeat_lost"})
"""Faults of the loop's timing: readings, deadlines or heartbeats not in time."""
MISSED_SHARE = 0.05
"""A run counts as one the machine did not pace only when its loop shows it: at least this
share of its deadlines missed (overruns + skipped slots), or a wake-up p99 of a period or more.
(This VM missed 8–19 % at 1 kHz with nothing beside it on 2026-12-21, 54–87 % under the
emulated host below, 80 % in the failed CI run; a quiet machine misses ≪ 1 %, README.)"""
HELD_SHARE = 0.5
"""A fault of another kind counts as the machine's pace when at least this share of its flight
record's cycles ran without every drive's current TPDO: the daemon was controlling on the
observer's prediction most of the time (measured under an emulated host that takes 3 of every
7–9 ms of both cores: 75 % of the TPDOs late, and one run with a 50-cycle hold budget drifted
on the prediction into ``constraint_violation`` with 80 % of its record held)."""
ATTEMPTS = 3
PERIOD_US = 1000.0  # the process tests run config/planar3.yaml's 1 kHz loop


def lost_pace(out_dir: Path) -> str | None:
    """Why the run whose ``summary.json`` / ``events.jsonl`` are in ``out_dir`` ended in a fault
    the machine's pace explains; None when it had no fault or one the pace does not explain."""
    summary = json.loads((out_dir / "summary.json").read_text())
    events = (out_dir / "events.jsonl").read_text().splitlines()
    faults = [e for e in map(json.loads, events) if e.get("kind") == "fault"]
    if not faults:
        return None
    first = faults[0]
    pace = loop_pace(summary)
    if pace is None:
        return None
    where = f"{first['fault']} at {first['t_s']:.3f} s: {first['message']} ({pace})"
    if first["fault"] in PACE_FAULTS:
        return where
    record = first.get("flight_record") or {}
    mask = np.asarray(record.get("fresh_mask", []), dtype=np.int64)
    every = (1 << len(summary["drives"])) - 1
    held = float(np.mean(mask != every)) if mask.size else 0.0
    if held >= HELD_SHARE:
        return f"{where}; {held:.0%} of its flight record on held readings"
    return None


def require_pace(out_dir: Path, context: object) -> str:
    """:func:`lost_pace` for a run that faulted: why the machine's pace explains the fault —
    else the test fails, showing ``context`` (the daemon's stderr, its faults)."""
    reason = lost_pace(out_dir)
    assert reason is not None, f"a fault the machine's pace does not explain: {context}"
    return reason


def loop_pace(summary: dict[str, Any]) -> str | None:
    """The loop's missed deadlines and wake-up p99 when they show that the machine did not
    pace the run (:data:`MISSED_SHARE`), else None."""
    loop = summary["loop"]
    missed = loop["overruns"] + loop["skipped_slots"]
    wake_p99 = loop["wake_latency_us"]["p99"]
    if missed < MISSED_SHARE * loop["cycles"] and wake_p99 < PERIOD_US:
        return None
    return f"{missed} of {loop['cycles']} deadlines missed, wake-up p99 {wake_p99:.0f} µs"


def paced_attempts(run: Callable[[Path], str | None], tmp_path: Path) -> Path:
    """Call ``run(out_dir)`` up to :data:`ATTEMPTS` times, each with a fresh directory, until it
    returns None (the run kept pace); return that directory. ``run`` returns why the machine
    did not keep pace (:func:`lost_pace`, or the test's own reason), and asserts everything
    that must hold even then."""
    reasons = []
    for k in range(ATTEMPTS):
        out = tmp_path / f"attempt-{k + 1}"
        out.mkdir()
        reason = run(out)
        if reason is None:
            return out
        print(f"attempt {k + 1}: the machine did not keep the 1 kHz pace: {reason}")
        reasons.append(reason)
    skip_or_fail(
        f"no realtime run of {ATTEMPTS} kept the 1 kHz pace on this machine: "
        + " | ".join(reasons),
        "SAFEHRC_REQUIRE_REALTIME",
    )
    raise AssertionError("unreachable")  # skip_or_fail raises
