"""``safehrc bench cdi``: the online CDI on held-out runs, against a threshold baseline.

Held-out means nothing of it was seen in training: new seeds, new trajectories and new draws
of the interaction generator (``evaluation.cdi_streams.eval_scenarios``); the runs depend on
the arm and the seeds alone, so the CDI on either signal (``cdi.signal``, ``--signal``:
the observer's τ̂_d or τ_ext from the joint torque sensors) meets the same events. Every run is
``safehrc sim``'s lockstep pipeline with the shipped model in the loop and
``reaction: {collision: report, contact: report}`` (classify and record, don't stop), so one
run holds many events. Figures (SPEC §3 and the CDI's goals):

* events identified correctly before they end (DESIGN.md: the first non-free decision during
  the event has its class), per class; detection delay median / p95 [ms];
* false alarms per 10 minutes of free motion — the interaction runs' free stretches and a
  separate free-motion run including fast motion near the torque limits;
* the delay split per class: onset → the detection gate's opening (τ̂_d above free motion's
  level: what the signal allows) and the opening → the decision (what the classifier and the
  diagnoser add), ``delay_split``; and what an ideal sensor would allow: the time until an
  event's *true* external torque first reaches a threshold (``IDEAL_LEVELS_NM``, no noise, no
  observer), ``ideal_delays``;
* the contacts' (and collisions') delay from the moment their true external torque crosses the
  gate's level, beside the delay from onset (``crossing_delays``: the part the product
  controls), and the collisions whose true peak reaches 4 N·m on some joint: the share decided
  collision and their delay (``strong_collisions``); and the events the reactions would stop
  the arm for: a first collision decision, or one within ``reaction.collision_upgrade_s`` of a
  first contact decision (``reaction_stops``);
* CDI compute per cycle [µs] (features + forward pass + diagnoser; the daemon's ``diagnose``
  stage and a replay of the step alone);
* the **baseline**: thresholds on the momentum-observer residual r (K_O = 100 s⁻¹, the way
  collaborative arms do it: Franka's contact/collision torque thresholds, KUKA's collision
  detection levels). Per cycle: collision if some |r_j| exceeds its collision level; contact
  if some |r_j| exceeded its contact level for a dwell time without a collision; free
  otherwise. Levels are free motion's q99.9 of |r_j| (after the observers' start-up) times
  factors, and factors and dwell are tuned for event accuracy on *tuning* runs (their own
  seeds), never on the held-out ones.
  The residual is replayed from each run's encoders and torques (``bench.observer.replay``),
  exactly what a momentum observer in the daemon would have computed.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from safehrc.bench.cdi_baseline import tune_baseline
from safehrc.bench.common import machine_info
from safehrc.config import DaemonConfig, MomentumConfig, ReactionConfig
from safehrc.evaluation.cdi_delays import (
    IDEAL_LEVELS_NM,
    crossing_delays,
    delay_split,
    gate_openings,
    ideal_delays,
    reaction_stops,
    strong_collisions,
    threshold_gate,
)
from safehrc.evaluation.cdi_metrics import cdi_metrics
from safehrc.evaluation.cluster import Progress, map_runs, resolve_where
from safehrc.evaluation.signals import align
from safehrc.runtime.flight_recorder import CDI_INPUTS

BASELINE_K_O = 100.0


# ------------------------------------------------------------------------------- runs
def report_only(config: DaemonConfig) -> DaemonConfig:
    """The config of an evaluation run: classify and record, never stop."""
    reaction = dataclasses.replace(ReactionConfig(), collision="report", contact="report")
    return dataclasses.replace(config, reaction=reaction)


def with_signal(
    config: DaemonConfig, signal: Literal["estimate", "sensor"] | None, model: str | None
) -> DaemonConfig:
    """The config with the CDI on ``signal`` (estimate | sensor; None: the config's) and its
    ``model`` file (None: the config's): the same held-out runs, the CDI fed either signal.
    ConfigError (exit 2) when the config has no joint torque sensors for ``sensor``."""
    from safehrc.config import validate_config

    cdi = dataclasses.replace(
        config.cdi,
        enabled=True,
        signal=signal or config.cdi.signal,
        model=model if model is not None else config.cdi.model,
    )
    changed = dataclasses.replace(config, cdi=cdi)
    validate_config(changed)
    return changed


def run_record(config: DaemonConfig, scenario: Any) -> dict[str, Any]:
    """One lockstep run: decisions, events, residual of the baseline, stage timing."""
    from safehrc.bench.observer import replay
    from safehrc.estimation import make_observer
    from safehrc.evaluation.simulate import run_simulation
    from safehrc.models.loader import robot_model

    result = run_simulation(config, scenario, None, plots=False)
    tel, truth = result.telemetry, result.truth
    i_d, i_t = align(tel, truth, config.period_s)
    tel = {k: v[i_d] for k, v in tel.items()}
    t_true, tau_true = np.asarray(truth["t"])[i_t], np.asarray(truth["tau_ext"])[i_t]
    model = robot_model(config)
    momentum = dataclasses.replace(
        config.observer,
        kind="momentum",
        momentum=dataclasses.replace(MomentumConfig(), k_o=BASELINE_K_O),
    )
    residual = replay(make_observer(momentum, model, config.period_s), tel).tau_ext_hat
    events = list(truth.get("events", []))
    gate = _gate(config)
    return {
        "name": scenario.name,
        "t": tel["t"],
        "decision": tel["cdi_decision"],
        "residual": residual,
        "events": events,
        "gate_open_s": gate_openings(tel["t"], tel[CDI_INPUTS[config.cdi.signal]], events, gate),
        "true_cross_s": gate_openings(
            t_true, tau_true, events, threshold_gate(gate["level_nm"]) if gate else None
        ),
        "ideal_reach_s": {
            level: gate_openings(t_true, tau_true, events, threshold_gate([level] * config.dof))
            for level in IDEAL_LEVELS_NM
        },
        "metrics": result.metrics,
    }


def _gate(config: DaemonConfig) -> dict[str, Any] | None:
    """The shipped model's detection gate (``online.OnlineCdi``), None when it is off."""
    from safehrc.diagnosis.classifier import read_npz

    if not config.cdi.enabled or not config.cdi.gate:
        return None
    _, meta = read_npz(config.resolve(config.cdi.model))
    gate: dict[str, Any] | None = meta.get("gate")
    return gate


def aggregate(per_run: Sequence[dict[str, Any]], period_s: float) -> dict[str, Any]:
    """Pooled figures over runs from each run's ``cdi_metrics``."""
    events = [e for m in per_run for e in m["events"]]
    correct = [e for e in events if e["decision"] == e["truth"]]
    delays = [e["delay_ms"] for e in correct]
    free_min = sum(m["free_minutes"] for m in per_run)
    alarms = sum(m["false_alarms"] for m in per_run)
    by_class: dict[str, dict[str, Any]] = {}
    for kind in ("collision", "contact"):
        mine = [e for e in events if e["truth"] == kind]
        mine_delays = [e["delay_ms"] for e in mine if e["decision"] == kind]
        by_class[kind] = {
            "events": len(mine),
            "correct": sum(e["decision"] == kind for e in mine),
            "as_collision": sum(e["decision"] == "collision" for e in mine),
            "as_contact": sum(e["decision"] == "contact" for e in mine),
            "missed": sum(e["decision"] == "free" for e in mine),
            "delay_ms_median": float(np.median(mine_delays)) if mine_delays else None,
            "delay_ms_p95": float(np.percentile(mine_delays, 95)) if mine_delays else None,
        }
    return {
        "events": len(events),
        "correct": len(correct),
        "event_accuracy": round(len(correct) / len(events), 4) if events else None,
        "by_class": by_class,
        "delay_ms_median": float(np.median(delays)) if delays else None,
        "delay_ms_p95": float(np.percentile(delays, 95)) if delays else None,
        "false_alarms": alarms,
        "free_minutes": round(free_min, 2),
        "false_alarms_per_10min": round(10.0 * alarms / free_min, 3) if free_min > 0 else None,
    }


FREE_FAST_MINUTES = 10.0
"""Simulated minutes of fast free motion near the torque limits in each free-motion set."""

FREE_MOTION_MINUTES = 30.0
"""The held-out free motion's least length: runs at the corners of the plant-variation box
fill it up (the encoder-only goal: no false alarm in ≥ 30 min of free motion, friction-heavy
fast runs at the box's corners included)."""


def alarms_by_run(
    runs: Sequence[dict[str, Any]], metrics: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The runs with false alarms: name, index in their set, alarms, free minutes — where the
    pooled rate comes from."""
    return [
        {"run": r["name"], "index": i, "false_alarms": m["false_alarms"],
         "free_minutes": m["free_minutes"]}
        for i, (r, m) in enumerate(zip(runs, metrics, strict=True))
        if m["false_alarms"]
    ]  # fmt: skip


def free_motion_scenarios(
    config: DaemonConfig, seed: int, minutes: float, *, at_least: float = 0.0
) -> list[Any]:
    """Held-out free motion: ``minutes`` of the evaluation stream's trajectories without
    interactions, then fast motion near the torque limits — the planar arm's
    ``config/scenarios/cdi-free-fast.yaml`` (``FREE_FAST_MINUTES``) — and runs at the corners
    of the plant-variation box (``cdi_streams.corner_free_scenarios``, seed ``seed``): at least
    ``FREE_FAST_MINUTES`` of them on a spatial arm, and as many as bring the set to
    ``at_least`` minutes."""
    from safehrc.config import PROJECT_ROOT
    from safehrc.diagnosis.training.plans import workspace
    from safehrc.evaluation.cdi_streams import corner_free_scenarios, eval_scenarios
    from safehrc.models.loader import robot_model
    from safehrc.sim_plant.scenario import load_scenario

    runs = [
        dataclasses.replace(s, name="cdi-free", disturbances=())
        for s in eval_scenarios(config, seed=seed, minutes=minutes)
    ]
    if workspace(config, robot_model(config)) is None:
        runs.append(
            load_scenario(
                PROJECT_ROOT / "config/scenarios/cdi-free-fast.yaml",
                config.dof,
                [j.node_id for j in config.joints],
            )
        )
        corners = 0.0
    else:
        corners = FREE_FAST_MINUTES
    so_far = sum(s.duration_s for s in runs) / 60.0
    corners = max(corners, at_least - so_far)
    if corners > 1e-9:
        runs.extend(corner_free_scenarios(config, seed, corners))
    return runs


def _record_job(job: tuple[str, DaemonConfig, Any]) -> dict[str, Any]:
    """One recorded run (a worker's unit of work): (set name, config, scenario)."""
    return run_record(job[1], job[2])


def bench_cdi(
    config: DaemonConfig,
    *,
    seconds: float | None = None,
    log: Callable[[str], None] = print,
    out_dir: Path | None = None,
    jobs: int | None = None,
    cluster: str | None = None,
) -> dict[str, Any]:
    """Run the held-out evaluation; ``seconds`` is the simulated time of held-out interaction
    runs (default 24 min ≈ 480 events); tuning and free-motion runs scale with it. The runs
    of all sets go through ``evaluation.cluster.map_runs`` at once: ``jobs`` worker processes
    (default up to 2), ``cluster`` as ``--cluster`` (None: ``resolve_where``)."""
    from safehrc.bench.cdi_compute import bench_cdi_compute
    from safehrc.evaluation.cdi_streams import eval_scenarios

    cfg = report_only(config)
    period = cfg.period_s
    minutes = 24.0 if seconds is None else seconds / 60.0
    wall0 = time.perf_counter()
    sets = {
        "tuning": eval_scenarios(cfg, seed=10_000, minutes=max(2.0, minutes / 4)),
        # free motion for tuning (fast motion near the torque limits too): where the false
        # alarms of a threshold come from, so the equal-alarm tuning can see them
        "tuning_free": free_motion_scenarios(cfg, seed=40_000, minutes=max(2.0, minutes / 4)),
        "held_out": eval_scenarios(cfg, seed=20_000, minutes=minutes),
        "free_motion": free_motion_scenarios(
            cfg, seed=30_000, minutes=max(2.0, minutes / 3), at_least=FREE_MOTION_MINUTES
        ),
    }
    workers = jobs or min(2, os.cpu_count() or 1)
    tasks = [(name, cfg, s) for name, scenarios in sets.items() for s in scenarios]

    def done(_index: int, record: dict[str, Any], progress: Progress) -> None:
        log(f"{record['name']}: {len(record['events'])} events; {progress.line()}")

    recorded = map_runs(
        _record_job,
        tasks,
        where=resolve_where(cluster, workers),
        jobs=workers,
        simulated_s=lambda task: task[2].duration_s,
        on_result=done,
        config=cfg,
        label="bench-cdi",
    )
    records: dict[str, list[dict[str, Any]]] = {name: [] for name in sets}
    for (name, _cfg, _scenario), record in zip(tasks, recorded, strict=True):
        records[name].append(record)
    held_out, free = records["held_out"], records["free_motion"]
    tuning = records["tuning"] + records["tuning_free"]
    baseline, tuned_accuracy = tune_baseline(tuning, period)
    # the same baseline tuned within the CDI's own false-alarm rate on the tuning runs: a
    # comparison of identification at equal false alarms
    budget = _alarm_rate([r["decision"] for r in tuning], tuning, period)
    equal, equal_accuracy = tune_baseline(tuning, period, alarm_budget=budget)
    equal_rate = _alarm_rate([equal.decide(r["residual"], period) for r in tuning], tuning, period)

    def pooled(decide: Callable[[dict[str, Any]], np.ndarray], runs: Sequence[Any]) -> Any:
        return aggregate(
            [cdi_metrics(r["t"], decide(r), r["events"], period) for r in runs], period
        )

    cdi_decide = lambda r: r["decision"]  # noqa: E731
    base_decide = lambda r: baseline.decide(r["residual"], period)  # noqa: E731
    compute = bench_cdi_compute(cfg)
    stage = [r["metrics"]["loop"]["stages_us"].get("diagnose", {}) for r in held_out]
    held_metrics = [cdi_metrics(r["t"], r["decision"], r["events"], period) for r in held_out]
    figures: dict[str, Any] = {
        "machine": machine_info(),
        "signal": cfg.cdi.signal,
        "model": str(cfg.resolve(cfg.cdi.model)),
        "model_offline": offline_figures(cfg.resolve(cfg.cdi.model)),
        "cdi": {
            "held_out": aggregate(held_metrics, period),
            "free_motion": pooled(cdi_decide, free),
            "delay_split": delay_split(held_out, held_metrics),
            "crossing_delays": crossing_delays(held_out, held_metrics),
            "strong_collisions": strong_collisions(held_out, held_metrics),
            "reaction_stops": reaction_stops(held_out, config.reaction.collision_upgrade_s),
            "ideal_delays": ideal_delays(held_out),
            "alarms_by_run": {
                "held_out": alarms_by_run(held_out, held_metrics),
                "free_motion": alarms_by_run(
                    free, [cdi_metrics(r["t"], r["decision"], r["events"], period) for r in free]
                ),
            },
        },
        "baseline": {
            "levels": dataclasses.asdict(baseline),
            "tuning_event_accuracy": round(tuned_accuracy, 4),
            "held_out": pooled(base_decide, held_out),
            "free_motion": pooled(base_decide, free),
        },
        "baseline_equal_alarms": {
            "levels": dataclasses.asdict(equal),
            "tuning_alarm_budget_per_10min": round(budget, 3),
            "tuning_alarms_per_10min": round(equal_rate, 3),
            "within_budget": equal_rate <= budget,
            "tuning_event_accuracy": round(equal_accuracy, 4),
            "held_out": pooled(lambda r: equal.decide(r["residual"], period), held_out),
            "free_motion": pooled(lambda r: equal.decide(r["residual"], period), free),
        },
        "compute_us": compute,
        "diagnose_stage_us_p99_max_over_runs": max(
            (s.get("p99", 0.0) for s in stage), default=None
        ),
        "runs": {name: [r["name"] for r in recs] for name, recs in records.items()},
        "simulated_minutes": {
            name: round(sum(float(r["t"][-1]) for r in recs) / 60.0, 2)
            for name, recs in records.items()
        },
        "wall_s": round(time.perf_counter() - wall0, 1),
    }
    figures["goals"] = evaluate_goals(figures)
    print_table(figures, log)
    if out_dir is not None:
        plot_events(held_out, period, out_dir)
    return figures


def plot_events(runs: Sequence[dict[str, Any]], period_s: float, out_dir: Path) -> list[Path]:
    """A 20 s excerpt of the first held-out run: τ̂_d with the truth labels and κ*."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    run = runs[0]
    t = run["t"]
    window = (t >= 10.0) & (t < 30.0)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(11, 5))
    ax1.plot(t[window], run["residual"][window], lw=0.6, alpha=0.4)
    ax1.set_ylabel("momentum residual r [N·m]")
    for e in run["events"]:
        if 10.0 <= e["onset_s"] < 30.0:
            color = "tab:red" if e["kind"] == "collision" else "tab:green"
            ax1.axvspan(e["onset_s"], e["end_s"], color=color, alpha=0.2)
            ax2.axvspan(e["onset_s"], e["end_s"], color=color, alpha=0.2)
    ax2.step(t[window], run["decision"][window], where="post", lw=0.8)
    ax2.set_yticks([0, 1, 2], ["collision", "contact", "free"])
    ax2.set_xlabel("t [s]")
    ax2.set_title("κ* (red: collision, green: contact — ground truth)")
    fig.tight_layout()
    path = out_dir / "cdi_events.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def _alarm_rate(
    decisions: Sequence[np.ndarray], runs: Sequence[dict[str, Any]], period_s: float
) -> float:
    """False alarms per 10 min of free motion of these decisions on these runs."""
    per_run = [
        cdi_metrics(r["t"], d, r["events"], period_s) for d, r in zip(decisions, runs, strict=True)
    ]
    minutes = sum(m["free_minutes"] for m in per_run)
    return 10.0 * sum(m["false_alarms"] for m in per_run) / minutes if minutes else 0.0


def offline_figures(model: Path) -> dict[str, Any]:
    """What ``safehrc train fit`` measured for the model (its metadata): CV and test accuracy."""
    from safehrc.diagnosis.classifier import read_npz

    _, meta = read_npz(model)
    keys = ("cv_accuracy", "test_accuracy", "window", "trained_by")
    return {k: meta[k] for k in keys if k in meta}


def _free_alarm_rate(figures: dict[str, Any], who: str) -> float | None:
    """False alarms per 10 min over the held-out runs' free stretches and the free runs."""
    sets = (figures[who]["held_out"], figures[who]["free_motion"])
    minutes = sum(s["free_minutes"] for s in sets)
    return round(10.0 * sum(s["false_alarms"] for s in sets) / minutes, 3) if minutes else None


def evaluate_goals(figures: dict[str, Any]) -> list[dict[str, Any]]:
    held = figures["cdi"]["held_out"]
    base = figures["baseline"]["held_out"]
    rate = _free_alarm_rate(figures, "cdi")
    goals = [
        ("≥ 400 held-out events", held["events"] >= 400, held["events"]),
        ("event accuracy ≥ 99.6 %", (held["event_accuracy"] or 0) >= 0.996, held["event_accuracy"]),
        ("median delay ≤ 20 ms", (held["delay_ms_median"] or 1e9) <= 20.0, held["delay_ms_median"]),
        ("p95 delay ≤ 40 ms", (held["delay_ms_p95"] or 1e9) <= 40.0, held["delay_ms_p95"]),
        ("≤ 1 false alarm / 10 min", rate is not None and rate <= 1.0, rate),
        (
            "CDI compute p99 ≤ 60 µs",
            figures["compute_us"]["update"]["p99_us"] <= 60.0,
            figures["compute_us"]["update"]["p99_us"],
        ),
        (
            "better than the threshold baseline",
            (held["event_accuracy"] or 0) > (base["event_accuracy"] or 0),
            {"cdi": held["event_accuracy"], "baseline": base["event_accuracy"]},
        ),
    ]
    goals.extend(encoder_goals(figures))
    if "baseline_equal_alarms" in figures:
        block = figures["baseline_equal_alarms"]
        eq = block["held_out"]
        goals.append(
            (
                "better than the threshold baseline tuned within the CDI's false-alarm rate",
                (held["event_accuracy"] or 0) > (eq["event_accuracy"] or 0),
                {
                    "cdi": held["event_accuracy"],
                    "baseline": eq["event_accuracy"],
                    "baseline_alarms_per_10min": _free_alarm_rate(figures, "baseline_equal_alarms"),
                    "cdi_alarms_per_10min": rate,
                    "budget_reached_on_tuning_runs": block.get("within_budget"),
                },
            )
        )
    return [{"goal": g, "met": bool(m), "value": v} for g, m, v in goals]


def encoder_goals(figures: dict[str, Any]) -> list[tuple[str, bool, Any]]:
    """The encoder-only CDI's goals where the figures hold them: identification, the strong
    collisions (``strong_collisions``), the collisions' delay, the contacts' delay from their
    true torque's gate crossing (``crossing_delays``), false alarms apart by kind of run."""
    cdi = figures["cdi"]
    strong, crossing = cdi.get("strong_collisions"), cdi.get("crossing_delays")
    stops = cdi.get("reaction_stops")
    if strong is None or crossing is None or stops is None:
        return []
    held, free = cdi["held_out"], cdi["free_motion"]
    p95 = held["by_class"]["collision"]["delay_ms_p95"]
    contact = crossing["contact"]["from_crossing_ms"]
    return [
        (
            "encoder-only: ≥ 97 % identified",
            (held["event_accuracy"] or 0) >= 0.97,
            held["event_accuracy"],
        ),
        (
            f"collisions ≥ {strong['peak_nm']:g} N·m: ≥ 99 % decided collision",
            (strong["collision_share"] or 0) >= 0.99,
            strong["collision_share"],
        ),
        ("collision delay p95 ≤ 15 ms", p95 is not None and p95 <= 15.0, p95),
        (
            f"collisions ≥ {strong['peak_nm']:g} N·m: ≥ 99 % stopped by the reactions",
            (stops["strong_collision"]["share"] or 0) >= 0.99,
            stops["strong_collision"]["share"],
        ),
        (
            "contacts from the true torque's gate crossing: median ≤ 20 ms, p95 ≤ 50 ms",
            (contact["median"] or 1e9) <= 20.0 and (contact["p95"] or 1e9) <= 50.0,
            contact,
        ),
        (
            f"no false alarm in ≥ {FREE_MOTION_MINUTES:g} min of free motion",
            free["false_alarms"] == 0 and free["free_minutes"] >= FREE_MOTION_MINUTES - 0.5,
            {"false_alarms": free["false_alarms"], "free_minutes": free["free_minutes"]},
        ),
        (
            "≤ 0.5 false alarms / 10 min in the interaction runs' free stretches",
            (held["false_alarms_per_10min"] or 0) <= 0.5,
            held["false_alarms_per_10min"],
        ),
    ]


def print_table(figures: dict[str, Any], log: Callable[[str], None]) -> None:
    log(f"CDI on the {figures.get('signal', 'estimate')} signal: {figures['model']}")
    rows = [("CDI", "cdi"), ("threshold baseline", "baseline")]
    if "baseline_equal_alarms" in figures:
        rows.append(("baseline, equal FA", "baseline_equal_alarms"))
    log(
        f"{'':20} {'events':>7} {'acc %':>7} {'coll ok':>8} {'cont ok':>8} {'med ms':>7} "
        f"{'p95 ms':>7} {'FA/10min':>9}"
    )
    for name, who in rows:
        h = figures[who]["held_out"]
        c, k = h["by_class"]["collision"], h["by_class"]["contact"]
        rate = _free_alarm_rate(figures, who)
        log(
            f"{name:20} {h['events']:>7} {100 * (h['event_accuracy'] or 0):>7.2f} "
            f"{c['correct']:>4}/{c['events']:<3} {k['correct']:>4}/{k['events']:<3} "
            f"{_fmt(h['delay_ms_median']):>7} {_fmt(h['delay_ms_p95']):>7} {_fmt(rate):>9}"
        )
        for kind, per in (("collisions", c), ("contacts", k)):
            log(
                f"{'':22}{kind}: as collision {per['as_collision']}, as contact "
                f"{per['as_contact']}, missed {per['missed']}; delay median "
                f"{_fmt(per.get('delay_ms_median'))} / p95 {_fmt(per.get('delay_ms_p95'))} ms"
            )
    for kind, per in figures["cdi"].get("delay_split", {}).items():
        a, b = per["to_gate"], per["gate_to_decision"]
        log(
            f"CDI {kind}s ({per['events']} correct): onset → gate open median {_fmt(a['median'])}"
            f" / p95 {_fmt(a['p95'])} ms, gate open → decision median {_fmt(b['median'])}"
            f" / p95 {_fmt(b['p95'])} ms"
        )
    for kind, per in figures["cdi"].get("crossing_delays", {}).items():
        a, b = per["from_crossing_ms"], per["from_onset_ms"]
        log(
            f"CDI {kind}s ({per['events']} correct, {per['never']} below the gate level): "
            f"true torque's gate crossing → decision median {_fmt(a['median'])} / p95 "
            f"{_fmt(a['p95'])} ms; onset → decision median {_fmt(b['median'])} / p95 "
            f"{_fmt(b['p95'])} ms"
        )
    strong = figures["cdi"].get("strong_collisions")
    if strong:
        log(
            f"CDI collisions ≥ {strong['peak_nm']:g} N·m ({strong['events']}): "
            f"{100 * (strong['collision_share'] or 0):.1f} % decided collision (as contact "
            f"{strong['as_contact']}, missed {strong['missed']}); delay median "
            f"{_fmt(strong['delay_ms_median'])} / p95 {_fmt(strong['delay_ms_p95'])} ms"
        )
    stops = figures["cdi"].get("reaction_stops")
    if stops:
        c, s, k = stops["collision"], stops["strong_collision"], stops["contact"]
        log(
            f"CDI as the reactions act (a collision decision within {stops['upgrade_s']:g} s of "
            f"a contact one stops the arm): collisions stopped {c['stopped']}/{c['events']}, "
            f"≥ {stops['peak_nm']:g} N·m {s['stopped']}/{s['events']} (delay median "
            f"{_fmt(s['delay_ms_median'])} / p95 {_fmt(s['delay_ms_p95'])} ms); contacts "
            f"stopped {k['stopped']}/{k['events']}"
        )
    for level, per in figures["cdi"].get("ideal_delays", {}).items():
        k = per["contact"]
        log(
            f"ideal sensor at {level} N·m: contacts reach it after median {_fmt(k['median_ms'])}"
            f" / p95 {_fmt(k['p95_ms'])} ms, {100 * (k['within_40ms'] or 0):.0f} % within 40 ms"
            f" ({k['never']} never)"
        )
    up = figures["compute_us"]["update"]
    log(f"CDI compute per cycle (features + forward + diagnoser): p50 {up['p50_us']:.1f} µs, "
        f"p99 {up['p99_us']:.1f} µs ({figures['compute_us']['policy']})")  # fmt: skip
    for g in figures["goals"]:
        log(f"  [{'met' if g['met'] else 'NOT met'}] {g['goal']}: {g['value']}")


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"
