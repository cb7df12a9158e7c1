"""Realtime process tests on a shared machine: tell a run the machine could not pace from a
failure of the property under test, and rerun it.

The process tests run ``safehrc run`` at 1 kHz against ``safehrc plant`` in a second process,
both SCHED_FIFO, on a shared 2-core VM whose host takes the CPU away now and then. In CI on
2026-12-21 a 6 s run missed 80 % of its deadlines (wake-up p99 4.9 ms) and the plant's TPDOs
came late for longer than the hold budget: the daemon faulted ``tpdo_timeout``, as it must. That
is the product doing its job, not a failure of what those tests check (tracking over the real
transport, signals, systemd notifications, the fault on a dead plant). :func:`lost_pace` says
when a run's fault is of that kind; :func:`paced_attempts` reruns such a run and skips — fails
with ``SAFEHRC_REQUIRE_REALTIME=1`` — when no attempt kept pace. Any other outcome is the
test's to judge, so a fault the machine's pace does not explain still fails it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tests.transport import skip_or_fail

PACE_FAULTS = frozenset({"tpdo_timeout", "overrun_streak", "heartbeat_lost"})
"""Faults of the loop's timing: readings, deadlines or heartbeats not in time."""
HELD_SHARE = 0.5
"""A fault of another kind counts as the machine's pace when at least this share of its flight
record's cycles ran without every drive's current TPDO: the daemon was controlling on the
observer's prediction most of the time (measured under an emulated host that takes 3 of every
7–9 ms of both cores: 75 % of the TPDOs late, and one run with a 50-cycle hold budget drifted
on the prediction into ``constraint_violation`` with 80 % of its record held)."""
ATTEMPTS = 3


def lost_pace(out_dir: Path) -> str | None:
    """Why the run whose ``summary.json`` / ``events.jsonl`` are in ``out_dir`` ended in a fault
    the machine's pace explains; None when it had no fault or one the pace does not explain."""
    summary = json.loads((out_dir / "summary.json").read_text())
    events = (out_dir / "events.jsonl").read_text().splitlines()
    faults = [e for e in map(json.loads, events) if e.get("kind") == "fault"]
    if not faults:
        return None
    first = faults[0]
    loop = summary["loop"]
    missed = loop["overruns"] + loop["skipped_slots"]
    pace = (
        f"{missed} of {loop['cycles']} deadlines missed, "
        f"wake-up p99 {loop['wake_latency_us']['p99']:.0f} µs"
    )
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
