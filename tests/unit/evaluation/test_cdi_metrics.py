"""CDI event metrics (metrics.cdi_metrics) and the threshold baseline of ``safehrc bench cdi``."""

from __future__ import annotations

import numpy as np

from safehrc.bench.cdi import aggregate
from safehrc.bench.cdi_baseline import threshold_decisions
from safehrc.evaluation.cdi_metrics import cdi_metrics

T = 0.001
COLLISION, CONTACT, FREE = 0, 1, 2


def _timeline(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(seconds / T)) * T
    return t, np.full(t.shape, FREE, dtype=np.int8)


def test_events_are_judged_by_their_first_non_free_decision_before_the_end() -> None:
    t, d = _timeline(10.0)
    events = [
        {"kind": "collision", "onset_s": 1.0, "end_s": 1.1},  # right at 14 ms
        {"kind": "contact", "onset_s": 3.0, "end_s": 3.8},  # first says collision: wrong
        {"kind": "contact", "onset_s": 5.0, "end_s": 5.5},  # decided after its end: missed
        {"kind": "collision", "onset_s": 7.0, "end_s": 7.1},  # never decided
    ]
    d[(t >= 1.014) & (t < 1.2)] = COLLISION
    d[(t >= 3.02) & (t < 3.05)] = COLLISION
    d[(t >= 3.05) & (t < 3.9)] = CONTACT
    d[(t >= 5.55) & (t < 5.7)] = CONTACT  # inside the after-window: late, not a false alarm
    d[(t >= 9.0) & (t < 9.1)] = CONTACT  # a false alarm
    d[(t >= 9.5) & (t < 9.6)] = COLLISION  # another
    m = cdi_metrics(t, d, events, T)
    assert [e["decision"] for e in m["events"]] == ["collision", "collision", "free", "free"]
    assert m["events"][0]["delay_ms"] == 14.0
    assert m["event_accuracy"] == 0.25
    assert m["by_class"] == {
        "collision": {"events": 2, "correct": 1},
        "contact": {"events": 2, "correct": 0},
    }
    assert m["false_alarms"] == 2
    busy = 0.1 + 0.8 + 0.5 + 0.1 + 4 * 0.3
    assert abs(m["free_minutes"] - (10.0 - busy) / 60) < 1e-3
    pooled = aggregate([m, m], T)
    assert pooled["events"] == 8 and pooled["correct"] == 2 and pooled["false_alarms"] == 4
    assert pooled["by_class"]["contact"]["as_collision"] == 2
    assert pooled["by_class"]["collision"]["delay_ms_median"] == 14.0  # per class, correct only
    assert pooled["by_class"]["contact"]["delay_ms_median"] is None


def test_threshold_baseline_needs_the_dwell_for_contact_and_not_for_collision() -> None:
    r = np.zeros((100, 2))
    r[10:40, 1] = 2.0  # contact level for 30 cycles
    r[60:62, 0] = -9.0  # a collision spike
    d = threshold_decisions(r, np.array([1.0, 1.0]), np.array([5.0, 5.0]), dwell_cycles=20)
    assert (d[:29] == FREE).all() and (d[29:40] == CONTACT).all() and (d[40:60] == FREE).all()
    assert (d[60:62] == COLLISION).all() and (d[62:] == FREE).all()
    assert (threshold_decisions(r, np.ones(2), 5 * np.ones(2), 0)[10:40] == CONTACT).all()


def test_the_baseline_tuned_within_an_alarm_budget_keeps_it():
    """Free motion with short bumps (0.6 N·m, 30 ms, every 4 s) and weak contacts (0.45 N·m,
    0.8 s): catching the contacts needs a level below the bumps — false alarms. Tuned for
    accuracy alone the baseline takes them; within a budget of 0 alarms it may not."""
    from safehrc.bench.cdi_baseline import tune_baseline
    from safehrc.evaluation.cdi_metrics import cdi_metrics

    period = 1e-3
    t = np.arange(0.0, 60.0, period)
    rng = np.random.default_rng(3)
    r = 0.05 * rng.standard_normal(len(t))
    events = []
    for k, start in enumerate(np.arange(2.0, 58.0, 4.0)):
        if k % 2:
            r[(t >= start) & (t < start + 0.03)] += 0.6  # a bump of free motion
        else:
            r[(t >= start) & (t < start + 0.8)] += 0.45  # a weak intentional contact
            events.append({"kind": "contact", "onset_s": float(start), "end_s": start + 0.8})
    run = {"t": t, "residual": r[:, None], "events": events}

    def alarms(base):
        m = cdi_metrics(t, base.decide(run["residual"], period), events, period)
        return m["false_alarms"], sum(e["decision"] == e["truth"] for e in m["events"])

    free, free_score = tune_baseline([run], period)
    held, held_score = tune_baseline([run], period, alarm_budget=0.0)
    assert alarms(held)[0] == 0
    assert alarms(free)[0] > 0 and free_score > held_score


def test_the_gate_opens_where_the_runtime_starts_classifying() -> None:
    """bench cdi's delay split: gate_openings gives, per event, the first cycle the runtime's
    detection gate lets through (OnlineCdi.gated False), and delay_split divides each correct
    event's delay there."""
    from safehrc.config import PROJECT_ROOT
    from safehrc.diagnosis.classifier import read_npz
    from safehrc.diagnosis.online import OnlineCdi
    from safehrc.evaluation.cdi_delays import delay_split, gate_openings

    model = PROJECT_ROOT / "config/cdi_model.npz"
    gate = read_npz(model)[1]["gate"]
    level = np.asarray(gate["level_nm"])
    t = np.arange(3000) * T
    tau = np.zeros((len(t), 3))
    tau[1000:1003, 1] = 1.5 * level[1]  # 3 samples above on joint 2
    tau[1530:1600, 0] = np.linspace(0.0, 2.0 * level[0], 70)  # a ramp crossing the level
    tau[2000:2100, 2] = 0.9 * level[2]  # below, a whole event
    events = [
        {"kind": "collision", "onset_s": 0.995, "end_s": 1.1},  # opens at 1.000 s
        {"kind": "collision", "onset_s": 1.010, "end_s": 1.1},  # still open from the spike
        {"kind": "contact", "onset_s": 1.030, "end_s": 1.9},  # closed at onset, opens mid-ramp
        {"kind": "contact", "onset_s": 1.990, "end_s": 2.2},  # never opens
        {"kind": "collision", "onset_s": 1.021, "end_s": 1.025},  # the spike's last open row
        {"kind": "collision", "onset_s": 1.022, "end_s": 1.025},  # 20 rows on: closed
    ]
    opened = gate_openings(t, tau, events, gate)
    first_above = 1530 + int(np.argmax(np.linspace(0.0, 2.0 * level[0], 70) > level[0]))
    assert opened[0] == t[1000] and opened[1] == t[1010] and opened[3] is None
    assert opened[2] == t[first_above]
    assert opened[4] == t[1021] and opened[5] is None  # the window is exactly 20 rows
    tau_nan = tau.copy()
    tau_nan[2050, 2] = np.nan  # not quiet, as the runtime says
    assert gate_openings(t, tau_nan, events, gate)[3] == t[2050]
    assert gate_openings(t, tau, events, None) == [None] * 6
    # the same rows as the runtime's gate (once its window is full)
    rt = OnlineCdi.load(model, 3, T)
    runtime_open = np.zeros(len(t), dtype=bool)
    for k in range(len(t)):
        rt.update(tau[k])
        runtime_open[k] = rt.features.full and not rt.gated
    for event, at in zip(events, opened, strict=True):
        during = np.flatnonzero((t >= event["onset_s"]) & (t <= event["end_s"]))
        hits = during[runtime_open[during]]
        assert (float(t[hits[0]]) if hits.size else None) == at
    # the split of a correct event's delay: 5 ms to the gate + the rest
    d = np.full(t.shape, FREE, dtype=np.int8)
    d[1004:1025] = COLLISION
    d[int(first_above) + 2 : 1900] = CONTACT
    record = {"gate_open_s": opened[:1] + opened[2:3]}
    metrics = cdi_metrics(t, d, [events[0], events[2]], T)
    split = delay_split([record], [metrics])
    assert split["collision"]["events"] == 1
    assert split["collision"]["to_gate"]["median"] == 5.0
    assert split["collision"]["gate_to_decision"]["median"] == 4.0
    assert split["contact"]["gate_to_decision"]["median"] == 2.0


def test_the_ideal_sensor_bound_is_when_the_true_torque_reaches_each_level() -> None:
    """bench cdi's ideal_delays: per level, onset → the first row where some joint's true
    external torque reaches it (a raised-cosine rise of 200 ms to 4 N·m reaches 1 N·m at
    200/π · acos(0.5) ≈ 66.7 ms), the share within 40 ms, and events that never reach it."""
    from safehrc.evaluation.cdi_delays import (
        IDEAL_LEVELS_NM,
        gate_openings,
        ideal_delays,
        threshold_gate,
    )

    t = np.arange(4000) * T
    tau = np.zeros((len(t), 2))
    rise = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, 201) / 200))
    tau[1001:1201, 1] = -4.0 * rise  # a contact from 1.000 s, sign does not matter
    tau[3001:3004, 0] = 0.3  # a collision that never reaches 0.5 N·m
    events = [
        {"kind": "contact", "onset_s": 1.0, "end_s": 1.5},
        {"kind": "collision", "onset_s": 3.0, "end_s": 3.05},
    ]
    reach = {lv: gate_openings(t, tau, events, threshold_gate([lv, lv])) for lv in IDEAL_LEVELS_NM}
    out = ideal_delays([{"events": events, "ideal_reach_s": reach}])
    expected = {lv: 1 + int(np.argmax(4.0 * rise >= lv)) for lv in IDEAL_LEVELS_NM}
    assert expected[1.0] == 67
    for lv in IDEAL_LEVELS_NM:
        contact = out[f"{lv:g}"]["contact"]
        assert contact["median_ms"] == expected[lv] and contact["never"] == 0
        assert contact["within_40ms"] == (1.0 if expected[lv] <= 40 else 0.0)
    assert out["0.25"]["collision"]["median_ms"] == 1.0
    assert out["0.5"]["collision"] == {
        "events": 1, "never": 1, "median_ms": None, "p95_ms": None,
        "within_20ms": 0.0, "within_40ms": 0.0,
    }  # fmt: skip


def test_a_contact_s_delay_counts_from_its_true_torque_crossing_the_gate() -> None:
    """bench cdi's crossing_delays: a correct event's decision time minus the first row where
    its true |τ_d| exceeds the gate's level on some joint (the per-joint levels), beside the
    delay from onset; events decided before the crossing count negative, events that never
    cross are only counted, wrong ones are left out."""
    from safehrc.evaluation.cdi_delays import crossing_delays, gate_openings, threshold_gate

    t, d = _timeline(8.0)
    level = [2.0, 1.5]
    tau = np.zeros((len(t), 2))
    ramp = np.linspace(0.0, 4.0, 401)  # 0.01 N·m a row
    tau[1000:1401, 1] = ramp  # crosses 1.5 N·m on joint 2 at row 1000 + 151
    tau[3000:3401, 0] = -ramp  # crosses 2.0 N·m on joint 1 at row 3000 + 201
    tau[3000:3401, 1] = 1.4  # below joint 2's level, above joint 1's: per-joint levels
    tau[5000:5400, 0] = 1.9  # never crosses
    tau[7000:7100, 0] = 5.0  # a collision, crossing at once
    events = [
        {"kind": "contact", "onset_s": 1.0, "end_s": 1.8},
        {"kind": "contact", "onset_s": 3.0, "end_s": 3.8},
        {"kind": "contact", "onset_s": 5.0, "end_s": 5.8},
        {"kind": "contact", "onset_s": 6.0, "end_s": 6.8},  # decided collision: not counted
        {"kind": "collision", "onset_s": 7.0, "end_s": 7.1},
    ]
    d[1161:1900] = CONTACT  # 10 ms after the crossing, 161 ms after onset
    d[3190:3900] = CONTACT  # 11 ms before the crossing (the observer's overshoot)
    d[5300:5900] = CONTACT
    d[6100:6200] = COLLISION
    d[7008:7200] = COLLISION
    crossed = gate_openings(t, tau, events, threshold_gate(level))
    assert crossed[:3] == [t[1151], t[3201], None]
    metrics = cdi_metrics(t, d, events, T)
    out = crossing_delays([{"true_cross_s": crossed}], [metrics])
    contact = out["contact"]
    assert contact["events"] == 2 and contact["never"] == 1
    assert contact["from_crossing_ms"]["median"] == -0.5  # (10 − 11) / 2
    assert contact["from_onset_ms"]["median"] == 175.5  # (161 + 190) / 2
    assert out["collision"]["events"] == 1
    assert out["collision"]["from_crossing_ms"] == {"median": 8.0, "p95": 8.0}


def test_strong_collisions_are_those_whose_true_peak_reaches_the_level_on_a_joint() -> None:
    """bench cdi's strong_collisions: collisions with some joint's peak_abs_nm ≥ 4 N·m, the
    share decided collision and their delays; weaker collisions and contacts are left out."""
    from safehrc.evaluation.cdi_delays import strong_collisions

    t, d = _timeline(6.0)
    truth = [
        {"kind": "collision", "onset_s": 1.0, "end_s": 1.1, "peak_abs_nm": [0.5, 4.0, 0.0]},
        {"kind": "collision", "onset_s": 2.0, "end_s": 2.1, "peak_abs_nm": [11.0, 0.0, 2.0]},
        {"kind": "collision", "onset_s": 3.0, "end_s": 3.1, "peak_abs_nm": [3.9, 3.9, 3.9]},
        {"kind": "contact", "onset_s": 4.0, "end_s": 4.8, "peak_abs_nm": [9.0, 0.0, 0.0]},
        {"kind": "collision", "onset_s": 5.0, "end_s": 5.1, "peak_abs_nm": [6.0, 0.0, 0.0]},
    ]
    d[1006:1200] = COLLISION
    d[2004:2010] = CONTACT  # an early contact decision: the dangerous mistake
    d[2010:2200] = COLLISION
    d[3005:3200] = CONTACT  # weak: not counted
    d[4100:4900] = CONTACT
    d[5012:5200] = COLLISION
    metrics = cdi_metrics(t, d, truth, T)
    out = strong_collisions([{"events": truth}], [metrics])
    assert out["events"] == 3 and out["as_collision"] == 2 and out["as_contact"] == 1
    assert out["missed"] == 0 and out["collision_share"] == round(2 / 3, 4)
    assert out["delay_ms_median"] == 9.0 and out["delay_ms_p95"] == 11.7


def test_the_reactions_stop_a_collision_first_decided_contact_within_the_upgrade_window() -> None:
    """bench cdi's reaction_stops: an event stops the arm at its first decision if that is
    collision, or at a collision decision within collision_upgrade_s of a first contact one
    (the arm went COMPLIANT, then STOPPED); a later one, or none, does not stop it."""
    from safehrc.evaluation.cdi_delays import reaction_stops, stop_time

    t, d = _timeline(6.0)
    events = [
        {"kind": "collision", "onset_s": 1.0, "end_s": 1.1, "peak_abs_nm": [6.0, 0.0]},
        {"kind": "collision", "onset_s": 2.0, "end_s": 2.1, "peak_abs_nm": [0.0, 11.0]},
        {"kind": "collision", "onset_s": 3.0, "end_s": 3.1, "peak_abs_nm": [5.0, 0.0]},
        {"kind": "collision", "onset_s": 4.0, "end_s": 4.1, "peak_abs_nm": [2.0, 0.0]},
        {"kind": "contact", "onset_s": 5.0, "end_s": 5.8, "peak_abs_nm": [8.0, 0.0]},
    ]
    d[1007:1100] = COLLISION  # stopped at once, 7 ms
    d[2004:2010] = CONTACT  # K K K K K K, then C: stopped 6 ms after going compliant
    d[2010:2100] = COLLISION
    d[3005:3025] = CONTACT  # the collision decision comes 20 ms after: too late for 15 ms
    d[3025:3100] = COLLISION
    d[4050:4100] = CONTACT  # a weak collision decided contact, never stopped
    d[5100:5110] = CONTACT  # a contact that flickers to collision: the arm stops
    d[5110:5120] = COLLISION
    d[5120:5800] = CONTACT
    assert stop_time(t, d, events[1], 0.015) == t[2010]
    assert stop_time(t, d, events[2], 0.015) is None
    assert stop_time(t, d, events[2], 0.021) == t[3025]
    out = reaction_stops([{"t": t, "decision": d, "events": events}], 0.015)
    assert out["collision"] == {
        "events": 4, "stopped": 2, "share": 0.5, "delay_ms_median": 8.5, "delay_ms_p95": 9.85,
    }  # fmt: skip
    assert out["strong_collision"]["events"] == 3 and out["strong_collision"]["stopped"] == 2
    assert out["contact"]["stopped"] == 1 and out["contact"]["delay_ms_median"] == 110.0
