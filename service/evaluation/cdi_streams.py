"""The lockstep runs behind CDI data sets (``safehrc train dataset``) and held-out streams.

A data set is built in three steps:

1. Plans (``diagnosis.training.plans``): each run's trajectory, plant variation and
   interaction generator, drawn from the seed; ``--corner-runs`` more at the corners of the
   plant-variation box.
2. Each plan becomes a scenario (``plan_scenario``) and goes through ``run_simulation`` (the
   daemon's whole pipeline, lockstep, the observer in the loop) with ``reaction`` set to
   report (the arm keeps its task) and the CDI off (``passive_config``): the windows hold the
   signal ``cdi.signal`` names — the daemon's ``tau_ext_hat`` (estimate) or its τ_ext from the
   joint torque sensors, ``tau_ext_sensor`` (sensor) — never the ground truth.
3. Windows (``diagnosis.training.windows``): labelled, grouped, split 3:1 by group.

Beyond the contract's arrays, ``run`` (int32) holds each window's run index; ``meta.runs[i]``
lists that run's plan and its truth events (group id = run · 100000 + index in that list; free
stretches 50000 + k).

Same arguments ⇒ identical arrays (every step is deterministic; ``--jobs`` and ``--cluster``
only change who computes which run, on which machine: ``evaluation.cluster``).
``eval_scenarios(config, seed, minutes)`` gives held-out scenarios for ``safehrc bench cdi``
(another seed stream than any training run).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from safehrc import __version__
from safehrc.config import PROJECT_ROOT, DaemonConfig
from safehrc.diagnosis.training.plans import (
    CORNER_RUNS,
    EVAL_STREAM,
    TRAIN_STREAM,
    RunPlan,
    corner_plans,
    plan_runs,
)
from safehrc.diagnosis.training.windows import (
    BIASES_MS,
    HARD_FREE_PEAK_MS,
    HARD_FREE_SHARE,
    MARGIN_MS,
    MIN_PEAK_NM,
    WARMUP_S,
    WINDOW,
    concatenate,
    cut_windows,
    split_groups,
    window_counts,
)
from safehrc.evaluation.cluster import Progress, cluster_option, map_runs, resolve_where
from safehrc.runtime.flight_recorder import CDI_INPUTS

if TYPE_CHECKING:
    from safehrc.sim_plant.scenario import Scenario

DEFAULT_OUT = "runs/cdi/dataset.npz"
SMALL_OUT = "runs/cdi/dataset-small.npz"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``safehrc train dataset`` (``--config`` is the CLI's)."""
    parser.add_argument("--out", default=None, help=f"data set file (default {DEFAULT_OUT})")
    parser.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--runs", type=int, default=None, help="number of runs")
    size.add_argument(
        "--minutes", type=float, default=None, help="simulated minutes in all (default 85)"
    )
    parser.add_argument("--run-s", type=float, default=None, help="seconds per run (120)")
    parser.add_argument("--rate", type=float, default=30.0, help="events per minute (30)")
    parser.add_argument("--collision-share", type=float, default=0.5, help="(0.5)")
    parser.add_argument("--free-stride-ms", type=int, default=20, help="free window grid (20)")
    parser.add_argument(
        "--corner-runs",
        type=int,
        default=CORNER_RUNS,
        help=f"extra fast runs at the plant-variation box's corners (default {CORNER_RUNS})",
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="worker processes on this machine (default 1)"
    )
    parser.add_argument(
        "--cluster",
        type=cluster_option,
        default=None,
        help="local (a Dask LocalCluster of --jobs workers; the default when Dask is "
        "installed), pool (a process pool of --jobs, no Dask; the default without it) or "
        "tcp://HOST:PORT (a running Dask scheduler)",
    )
    parser.add_argument(
        "--small",
        action="store_true",
        help=f"quick preset: 4 simulated minutes in 40 s runs, out {SMALL_OUT}",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def main(config: DaemonConfig, args: argparse.Namespace) -> int:
    """Build the data set; returns the exit code (0, or 2 on bad options)."""
    from safehrc.errors import ConfigError

    small = bool(getattr(args, "small", False))
    run_s = args.run_s if args.run_s is not None else (40.0 if small else 120.0)
    if args.runs is not None:
        runs = args.runs
    else:
        minutes = args.minutes if args.minutes is not None else (4.0 if small else 85.0)
        runs = max(1, math.ceil(minutes * 60.0 / run_s - 1e-9))
    out = Path(args.out or (SMALL_OUT if small else DEFAULT_OUT))
    corner_runs = args.corner_runs
    checks = [
        ("--corner-runs", corner_runs >= 0, "0 or more", corner_runs),
        ("--runs", runs >= 1, "at least 1", runs),
        ("--run-s", run_s >= 5.0, "at least 5 s", run_s),
        ("--rate", 0 < args.rate <= 60, "0 < rate <= 60 per minute", args.rate),
        ("--jobs", args.jobs >= 1, "at least 1", args.jobs),
        ("--collision-share", 0 <= args.collision_share <= 1, "0…1", args.collision_share),
        ("--free-stride-ms", args.free_stride_ms >= 1, "at least 1 ms", args.free_stride_ms),
    ]
    for key, ok, expected, got in checks:
        if not ok:
            raise ConfigError("<command line>", key, expected, got)
    where = resolve_where(getattr(args, "cluster", None), args.jobs)
    log = (lambda _m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    created_by = f"safehrc {__version__} train dataset"  # the draws' options are in meta
    wall0 = time.perf_counter()
    dataset = build_dataset(
        config,
        seed=args.seed,
        runs=runs,
        run_s=run_s,
        rate_per_min=args.rate,
        collision_share=args.collision_share,
        free_stride_ms=args.free_stride_ms,
        corner_runs=corner_runs,
        jobs=args.jobs,
        where=where,
        log=log,
        created_by=created_by,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = dict(dataset)
    partial = out.with_name(out.name + ".partial.npz")  # readers never see a half file
    write_npz(partial, arrays)
    os.replace(partial, out)
    meta = json.loads(str(dataset["meta"]))
    log(f"wrote {out}: {json.dumps(meta['counts'])} in {time.perf_counter() - wall0:.0f} s")
    return 0


def build_dataset(
    config: DaemonConfig,
    *,
    seed: int,
    runs: int,
    run_s: float,
    rate_per_min: float = 30.0,
    collision_share: float = 0.5,
    free_stride_ms: int = 20,
    corner_runs: int = 0,
    jobs: int = 1,
    where: str | None = None,
    log: Any = None,
    created_by: str = "",
) -> dict[str, np.ndarray]:
    """The data set's arrays (module docstring; CDI contract), ``meta`` included; the runs go
    ``where`` (``evaluation.cluster.map_runs``; None: ``resolve_where`` of ``jobs``)."""
    source = config.source or ""
    config_sha256 = _sha256(source)  # now: the file the runs use (it may change meanwhile)
    plans = plan_runs(config, seed, runs, run_s, rate_per_min, collision_share, TRAIN_STREAM)
    plans += corner_plans(config, seed, corner_runs, run_s, rate_per_min, collision_share, runs)
    tasks = [(config, plan, seed, free_stride_ms) for plan in plans]
    parts = map_runs(
        _run_and_cut,
        tasks,
        where=where or resolve_where(None, jobs),
        jobs=jobs,
        simulated_s=lambda task: task[1].duration_s,
        on_result=lambda _i, part, progress: _progress(log, part, progress),
        config=config,
        label="dataset",
    )
    arrays = concatenate(parts, config.dof)
    arrays["split"] = split_groups(arrays["label"], arrays["group"], seed)
    counts = window_counts(arrays)
    meta = {
        "version": 1,
        "classes": _classes(),
        "window": WINDOW,
        "period_s": config.period_s,
        "joints": [j.name for j in config.joints],
        "config": source,
        "config_sha256": config_sha256,
        "controller": dataclasses.asdict(config.controller),
        "seed": seed,
        "biases_ms": list(BIASES_MS),
        "margin_ms": MARGIN_MS,
        "min_peak_nm": MIN_PEAK_NM,
        "hard_free_share": HARD_FREE_SHARE,
        "hard_free_peak_ms": HARD_FREE_PEAK_MS,
        "warmup_s": WARMUP_S,
        "free_stride_ms": free_stride_ms,
        "corner_runs": corner_runs,
        "rate_per_min": rate_per_min,
        "collision_share": collision_share,
        "runs": [{**p["plan"], "windows": p["counts"]} for p in parts],
        "counts": counts,
        "signal": config.cdi.signal,
        "signal_array": CDI_INPUTS[config.cdi.signal],
        "created_by": created_by,
    }
    arrays["meta"] = np.array(json.dumps(meta))
    return arrays


NPZ_TIME = (1980, 1, 1, 0, 0, 0)
"""The zip entries' time stamp in a data set file: the earliest zip allows, always."""


def write_npz(path: Path, arrays: dict[str, Any]) -> None:
    """``np.savez_compressed``'s file, byte for byte the same for the same arrays: its entries
    without the time of writing (``NPZ_TIME``), in the arrays' order. A data set is a pure
    function of (config, seed, options): built by any pool or cluster, the same file."""
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            entry = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_TIME)
            entry.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(entry, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


def _progress(log: Any, part: dict[str, Any], progress: Progress) -> None:
    if log is None:
        return
    plan = part["plan"]
    log(
        f"run {plan['index'] + 1} ({plan['family']}, {plan['duration_s']:g} s): "
        f"{part['counts']} windows, {part['wall_s']:.1f} s "
        f"({plan['duration_s'] / part['wall_s']:.1f}x real time; thread CPU "
        f"{part['cpu_s']:.1f} s, {plan['duration_s'] / max(part['cpu_s'], 1e-9):.1f}x); "
        f"{progress.line()} in {progress.wall_s:.0f} s"
    )


def _classes() -> list[str]:
    from safehrc.codes import CLASSES

    return list(CLASSES)


def _sha256(path: str) -> str:
    if not path or not Path(path).is_file():
        return ""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# -- runs -------------------------------------------------------------------------------------


def plan_scenario(plan: RunPlan, dof: int, name: str = "cdi-train") -> Scenario:
    """The scenario of one run (task, plant, interaction generator)."""
    from safehrc.config import Segment, TaskConfig
    from safehrc.sim_plant.scenario import (
        FrictionSpec,
        InitialState,
        InteractionsSpec,
        ModelErrorSpec,
        PlantSpec,
        Scenario,
    )

    tr = plan.trajectory
    offset = np.array(tr["offset"])
    amplitude = np.array(tr["amplitude"])
    omega, phase = float(tr["omega_rad_s"]), float(tr["phase_rad"])
    segment = Segment(
        from_s=0.0,
        to_s=plan.duration_s + 10.0,
        offset=tuple(float(v) for v in offset),
        amplitude=tuple(float(v) for v in amplitude),
        omega_rad_s=omega,
        phase_rad=phase,
        t_ref_s=0.0,
    )
    q0 = offset + amplitude * math.sin(phase)
    dq0 = amplitude * omega * math.cos(phase)
    g = plan.generator
    plant = PlantSpec(
        robot=None,
        initial=InitialState(q=tuple(float(v) for v in q0), dq=tuple(float(v) for v in dq0)),
        friction=FrictionSpec(
            coulomb_nm=tuple(plan.plant["coulomb_nm"]),
            viscous_nms=tuple(plan.plant["viscous_nms"]),
        ),
        model_error=ModelErrorSpec(inertia_scale=float(plan.plant["inertia_scale"])),
        substeps=1,
    )
    interactions = InteractionsSpec(
        kind="interactions",
        rate_per_min=float(g["rate_per_min"]),
        collision_share=float(g["collision_share"]),
        seed=int(g["seed"]),
        start_s=float(g["start_s"]),
        min_gap_s=float(g["min_gap_s"]),
    )
    return Scenario(
        name=f"{name}-{plan.index}",
        duration_s=plan.duration_s,
        seed=plan.seed,
        plant=plant,
        task=TaskConfig(segments=(segment,)),
        disturbances=(interactions,),
    )


def passive_config(config: DaemonConfig) -> DaemonConfig:
    """The config for data runs: reactions report only (the arm keeps its task), the CDI
    runtime, telemetry and the watched-files check off (the windows must not depend on who
    edits what while a long build runs)."""
    changes: dict[str, Any] = {}
    reaction = getattr(config, "reaction", None)
    if reaction is not None and dataclasses.is_dataclass(reaction):
        fields = {f.name for f in dataclasses.fields(reaction)}
        update = {k: "report" for k in ("collision", "contact") if k in fields}
        changes["reaction"] = dataclasses.replace(reaction, **update)  # type: ignore[type-var]
    cdi = getattr(config, "cdi", None)
    if (
        cdi is not None
        and dataclasses.is_dataclass(cdi)
        and "enabled" in {f.name for f in dataclasses.fields(cdi)}
    ):
        changes["cdi"] = dataclasses.replace(cdi, enabled=False)  # type: ignore[type-var]
    supervisor = getattr(config, "supervisor", None)
    if (
        supervisor is not None
        and dataclasses.is_dataclass(supervisor)
        and "watch_files" in {f.name for f in dataclasses.fields(supervisor)}
    ):  # an edit of the config file must not fault a data run
        changes["supervisor"] = dataclasses.replace(supervisor, watch_files=False)  # type: ignore[type-var]
    telemetry = getattr(config, "telemetry", None)
    if telemetry is not None and dataclasses.is_dataclass(telemetry):
        changes["telemetry"] = dataclasses.replace(telemetry, enabled=False)  # type: ignore[type-var]
    return dataclasses.replace(config, **changes) if changes else config


def _run_and_cut(task: tuple[DaemonConfig, RunPlan, int, int]) -> dict[str, Any]:
    """Simulate one run and cut its windows (a worker's unit of work)."""
    from safehrc.evaluation.simulate import run_simulation

    config, plan, seed, free_stride_ms = task
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    scenario = plan_scenario(plan, config.dof)
    result = run_simulation(passive_config(config), scenario, None, plots=False)
    tel = result.telemetry
    period = config.period_s
    rng = np.random.default_rng([seed, 2, plan.index])
    part = cut_windows(
        np.asarray(tel["t"]),
        np.asarray(tel[CDI_INPUTS[config.cdi.signal]]),
        np.asarray(tel["mode"]),
        list(result.truth["events"]),
        period,
        rng,
        group_base=plan.index * 100_000,
        free_stride_ms=free_stride_ms,
    )
    part["run"] = np.full(part["label"].shape, plan.index, dtype=np.int32)
    part["plan"] = plan.describe()
    part["plan"]["events"] = list(result.truth["events"])  # group = base + index here
    part["wall_s"] = time.perf_counter() - wall0
    part["cpu_s"] = time.thread_time() - cpu0
    return part


# -- windows ----------------------------------------------------------------------------------


# -- held-out evaluation ----------------------------------------------------------------------


def eval_scenarios(
    config: DaemonConfig,
    seed: int,
    minutes: float,
    *,
    run_s: float = 120.0,
    rate_per_min: float = 20.0,
    collision_share: float = 0.5,
) -> list[Scenario]:
    """Held-out scenarios for ``safehrc bench cdi``: ``minutes`` of simulated time in runs of
    ``run_s``, trajectories and generator draws from the evaluation seed stream (never used
    by ``build_dataset``, whatever the seed). The events come out of each run as
    ``SimResult.truth["events"]``; run them with the config's reactions set to report (or
    script operator resets)."""
    runs = max(1, math.ceil(minutes * 60.0 / run_s - 1e-9))
    plans = plan_runs(config, seed, runs, run_s, rate_per_min, collision_share, EVAL_STREAM)
    return [plan_scenario(p, config.dof, name="cdi-eval") for p in plans]


def corner_free_scenarios(
    config: DaemonConfig, seed: int, minutes: float, *, run_s: float = 120.0
) -> list[Scenario]:
    """Held-out free motion at the corners of the plant-variation box: ``corner_plans``'
    ``fast`` runs (friction at the box's edges, inertia error near ±3 %, torque peaks near
    ``CORNER_TARGET``) without interactions — where free motion comes closest to the
    detection gate. Seeds of the corner stream: pass a seed no data set uses."""
    runs = max(1, math.ceil(minutes * 60.0 / run_s - 1e-9))
    plans = corner_plans(config, seed, runs, run_s, 1.0, 0.5, 0)
    return [
        dataclasses.replace(plan_scenario(p, config.dof, name="cdi-free-corner"), disturbances=())
        for p in plans
    ]


def default_config_path() -> Path:
    return PROJECT_ROOT / "config" / "planar3.yaml"
