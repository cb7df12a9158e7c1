#!/usr/bin/env python3
"""The online diagnoser's settings on ``safehrc bench cdi``'s streams, without rerunning them.

``record`` runs the bench's streams once (the same scenarios, the config's model, reactions
set to report) and keeps per run what the diagnoser needs: the classifier's prediction r_k
every cycle, the recorded decisions, and the events with their true external torque.
``replay`` feeds the recorded predictions to ``diagnoser.OnlineDiagnoser`` with each setting
and prints bench cdi's figures for it. In report mode decisions never act on a run, so a
replay gives the figures a run with that setting would (with the config's own setting it
reproduces the recorded decisions, which the script checks). ``--config`` (both commands, the
same file): another daemon config, e.g. another observer setting, recorded and replayed with
the config's model.

    scripts/cdi-rule-replay.py record --out runs/rule tuning held_out second
    scripts/cdi-rule-replay.py replay --out runs/rule --sets tuning,second,held_out \
        --hold-ms 0,5,10

Streams: ``tuning`` and ``held_out`` are bench cdi's (seeds 10 000 and 20 000), ``second``
the 24-min stream of evaluation seed 50 000, ``tuning_free`` / ``free_motion`` the bench's
free-motion runs (seeds 40 000 / 30 000, each with the fast run).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config/planar3.yaml"
MINUTES = 24.0


def scenarios(name: str, config: Path) -> list[Any]:
    from safehrc.bench.cdi import FREE_MOTION_MINUTES, free_motion_scenarios, report_only
    from safehrc.config import load_config
    from safehrc.evaluation.cdi_streams import eval_scenarios

    cfg = report_only(load_config(config))
    quarter, third = max(2.0, MINUTES / 4), max(2.0, MINUTES / 3)
    streams = {
        "tuning": lambda: eval_scenarios(cfg, seed=10_000, minutes=quarter),
        "held_out": lambda: eval_scenarios(cfg, seed=20_000, minutes=MINUTES),
        "second": lambda: eval_scenarios(cfg, seed=50_000, minutes=MINUTES),
        "tuning_free": lambda: free_motion_scenarios(cfg, seed=40_000, minutes=quarter),
        "free_motion": lambda: free_motion_scenarios(
            cfg, seed=30_000, minutes=third, at_least=FREE_MOTION_MINUTES
        ),
    }
    return streams[name]()


def record_run(job: tuple[Any, Path, Path]) -> str:
    from safehrc.bench.cdi import report_only
    from safehrc.config import load_config
    from safehrc.evaluation.signals import align
    from safehrc.evaluation.simulate import run_simulation

    scenario, path, config = job
    cfg = report_only(load_config(config))
    result = run_simulation(cfg, scenario, None, plots=False)
    tel, truth = result.telemetry, result.truth
    i_d, i_t = align(tel, truth, cfg.period_s)
    np.savez_compressed(
        path,
        t=tel["t"][i_d],
        prediction=tel["cdi_prediction"][i_d],
        decision=tel["cdi_decision"][i_d],
        t_true=np.asarray(truth["t"])[i_t],
        tau_true=np.asarray(truth["tau_ext"])[i_t],
        events=json.dumps(list(truth.get("events", []))),
    )
    return path.name


def record(out: Path, names: list[str], jobs: int, config: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    work = [
        (s, out / f"{name}-{i:02d}.npz", config)
        for name in names
        for i, s in enumerate(scenarios(name, config))
        if not (out / f"{name}-{i:02d}.npz").exists()
    ]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for done in pool.map(record_run, work):
            print(done, flush=True)


def load_runs(out: Path, name: str, level: list[float]) -> list[dict[str, Any]]:
    from safehrc.evaluation.cdi_delays import gate_openings, threshold_gate

    runs = []
    for path in sorted(out.glob(f"{name}-*.npz")):
        z = np.load(path)
        events = json.loads(str(z["events"]))
        runs.append(
            {
                "t": z["t"],
                "prediction": z["prediction"].astype(np.int64),
                "recorded": z["decision"],
                "events": events,
                "true_cross_s": gate_openings(
                    z["t_true"], z["tau_true"], events, threshold_gate(level)
                ),
            }
        )
    if not runs:
        sys.exit(f"no recorded runs of {name!r} in {out}")
    return runs


def replay(out: Path, names: list[str], holds: list[float], config_path: Path) -> None:
    from safehrc.bench.cdi import aggregate
    from safehrc.config import load_config
    from safehrc.diagnosis.online import OnlineCdi
    from safehrc.evaluation.cdi_delays import crossing_delays, reaction_stops, strong_collisions
    from safehrc.evaluation.cdi_metrics import cdi_metrics

    config = load_config(config_path)
    period = config.period_s
    print(
        "stream | hold ms | events identified | collisions ok / as contact / missed | "
        "contacts ok / as collision / missed | ≥ 4 N·m first decided collision | ≥ 4 N·m "
        "stopped (p95 ms) | contacts stopped | contacts from gate crossing median / p95 ms | "
        "collision delay p95 ms | false alarms (free min)"
    )
    for name in names:
        runs = None
        for hold in holds:
            cdi_config = dataclasses.replace(config.cdi, contact_hold_ms=hold)
            cdi = OnlineCdi.load(
                config.resolve(cdi_config.model), config.dof, period, cdi_config, "numpy"
            )
            if runs is None:
                runs = load_runs(out, name, cdi.meta["gate"]["level_nm"])
            records, metrics = [], []
            for run in runs:
                cdi.diagnoser.reset()
                update = cdi.diagnoser.update
                decision = np.array([update(r) for r in run["prediction"].tolist()], np.int8)
                if cdi_config == config.cdi and not np.array_equal(decision, run["recorded"]):
                    sys.exit(f"{name}: the replay does not reproduce the recorded decisions")
                records.append({**run, "decision": decision})
                metrics.append(cdi_metrics(run["t"], decision, run["events"], period))
            a = aggregate(metrics, period)
            c, k = a["by_class"]["collision"], a["by_class"]["contact"]
            strong = strong_collisions(records, metrics)
            stops = reaction_stops(records, config.reaction.collision_upgrade_s)
            s = stops["strong_collision"]
            cross = crossing_delays(records, metrics)["contact"]["from_crossing_ms"]
            print(
                f"{name} | {hold:g} | {100 * (a['event_accuracy'] or 0):.2f} % ({a['events']}) | "
                f"{c['correct']} / {c['as_contact']} / {c['missed']} | "
                f"{k['correct']} / {k['as_collision']} / {k['missed']} | "
                f"{strong['as_collision']}/{strong['events']} | {s['stopped']}/{s['events']} "
                f"({s['delay_ms_p95']}) | {stops['contact']['stopped']} | "
                f"{cross['median']} / {cross['p95']} | {_ms(c['delay_ms_p95'])} | "
                f"{a['false_alarms']} ({a['free_minutes']})",
                flush=True,
            )


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="run the streams once, keep the predictions")
    rec.add_argument("--out", type=Path, required=True)
    rec.add_argument("--config", type=Path, default=CONFIG)
    rec.add_argument("--jobs", type=int, default=2)
    rec.add_argument("streams", nargs="+")
    rep = sub.add_parser("replay", help="the diagnoser's settings on the recorded predictions")
    rep.add_argument("--out", type=Path, required=True)
    rep.add_argument("--config", type=Path, default=CONFIG, help="the config recorded with")
    rep.add_argument("--sets", default="tuning,second,held_out")
    rep.add_argument("--hold-ms", default="0", help="cdi.contact_hold_ms values, comma-separated")
    args = parser.parse_args()
    if args.command == "record":
        record(args.out, args.streams, args.jobs, args.config)
    else:
        holds = [float(v) for v in args.hold_ms.split(",")]
        replay(args.out, args.sets.split(","), holds, args.config)


if __name__ == "__main__":
    main()
