#!/usr/bin/env python3
"""What ``--can-log`` costs (docs/traces.md): lockstep speed and realtime missed deadlines,
each with and without a trace, interleaved in one run on this machine.

    .venv/bin/python scripts/can-log-bench.py [--config C] [--pairs N] [--seconds S] [--json F]

Lockstep: the ``bench loop`` workload (``safehrc sim``, 6 s of the Sec. 3.4 sinusoid on
planar3) N times each way, alternating; the median loop speed [× real time] of each and their
ratio. Realtime: ``safehrc plant`` + ``safehrc run`` in a private network namespace over
udp_multicast (``safehrc bench loop``'s two-process run) for S seconds, N times each way,
alternating; missed deadlines (overruns + skipped slots) of every run, frames the trace held
and dropped. The runs without a trace give the noise floor.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from safehrc.bench.common import bench_workload, two_process_run
from safehrc.bench.loop import LOCKSTEP_SCENARIO
from safehrc.config import PROJECT_ROOT, load_config
from safehrc.evaluation.simulate import run_simulation
from safehrc.sim_plant.scenario import load_scenario


def lockstep(config, pairs: int, tmp: Path) -> dict:
    config, path = bench_workload(config, tmp, planar3_scenario=LOCKSTEP_SCENARIO)
    scenario = load_scenario(path, config.dof, [j.node_id for j in config.joints])
    run_simulation(config, scenario, None, plots=False)  # warm-up: kernels, caches
    speed: dict[str, list[float]] = {"without": [], "with": []}
    for i in range(pairs):
        for name in ("without", "with") if i % 2 == 0 else ("with", "without"):
            trace = tmp / f"lockstep-{i}.blf" if name == "with" else None
            result = run_simulation(config, scenario, None, plots=False, can_log=trace)
            speed[name].append(result.metrics["lockstep"]["loop_realtime_factor"])
    median = {k: statistics.median(v) for k, v in speed.items()}
    return {
        "scenario": scenario.name,
        "loop_realtime_factor": speed,
        "median": median,
        "slowdown_pct": round(100 * (1 - median["with"] / median["without"]), 1),
    }


def realtime(config, pairs: int, seconds: float, tmp: Path) -> dict:
    runs: dict[str, list[dict]] = {"without": [], "with": []}
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    for i in range(pairs):
        for name in ("without", "with") if i % 2 == 0 else ("with", "without"):
            work = tmp / f"rt-{name}-{i}"
            work.mkdir()
            args = ("--can-log", str(work / "run.blf")) if name == "with" else ()
            summary = two_process_run(config, seconds, work, log, daemon_args=args)
            loop = summary["loop"]
            runs[name].append(
                {
                    "cycles": loop["cycles"],
                    "missed": loop["overruns"] + loop["skipped_slots"],
                    "compute_us_p99": loop["compute_us"]["p99"],
                    "can_log": summary.get("can_log"),
                }
            )
    return {"seconds": seconds, "runs": runs}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(PROJECT_ROOT / "config/planar3.yaml"))
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    config = load_config(args.config)
    with tempfile.TemporaryDirectory(prefix="safehrc-can-log-") as tmp:
        figures = {"lockstep": lockstep(config, args.pairs, Path(tmp))}
        print(json.dumps(figures["lockstep"]), flush=True)
        if not args.skip_realtime:
            figures["realtime"] = realtime(config, args.pairs, args.seconds, Path(tmp))
    text = json.dumps(figures, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
