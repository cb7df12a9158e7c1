"""The ``safehrc`` command line (DESIGN.md, Contracts: CLI).

Exit codes (README.md, docs/faults.md):
  0  success (``run``: stopped by SIGTERM/SIGINT after ramping torque to zero)
  1  a fault stopped ``run`` (the arm was put in a safe state first; see events)
  2  bad input: unknown key, wrong type or length, missing file, invalid value, bus load > 100 %
  3  setup failed: a bus could not be opened, a drive did not answer or refused its setup
Bad input is one line on stderr naming the file, the key path and what was expected; never a
traceback.
"""

from __future__ import annotations

import argparse
import functools
import json
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from safehrc.config import PROJECT_ROOT, DaemonConfig, load_config
from safehrc.errors import ConfigError, SafehrcError
from safehrc.evaluation.cluster import cluster_option

EXIT_OK, EXIT_FAULT, EXIT_USAGE, EXIT_SETUP = 0, 1, 2, 3
DEFAULT_CONFIG = "config/planar3.yaml"


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line and exit code 2 (argparse's own code)."""

    def error(self, message: str) -> Any:
        self.exit(EXIT_USAGE, f"safehrc: error: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.handler(args))
    except ConfigError as exc:
        print(f"safehrc: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SafehrcError as exc:
        print(f"safehrc: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_SETUP
    except KeyboardInterrupt:
        return EXIT_OK


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (else a usage error, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="safehrc", description="collision-handling safety layer (1 kHz)")
    sub = parser.add_subparsers(parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("sim", help="the daemon against the embedded simulated plant (lockstep)")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--scenario", required=True)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--mcap", default=None, metavar="FILE", help="also write the run as MCAP")
    _can_log_option(p)
    p.set_defaults(handler=_cmd_sim)

    p = sub.add_parser("run", help="the realtime daemon (what systemd starts)")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--out", default=None, help="write summary.json and events.jsonl here")
    p.add_argument(
        "--latch-file",
        default=None,
        help="keep STOPPED/FAULT across restarts in this file (the service: "
        "/var/lib/safehrc/latch.json); a latched or unclean previous run starts in FAULT",
    )
    _can_log_option(p)
    p.set_defaults(handler=_cmd_run)

    p = sub.add_parser("plant", help="the simulated drives + plant as a realtime process")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--scenario", required=True)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--out", default=None, help="write the ground truth (truth.npz) here")
    p.add_argument(
        "--priority",
        type=int,
        default=None,
        help="run at SCHED_FIFO with this priority (it stands in for drive firmware, which "
        "answers every SYNC at once; keep it below the daemon's)",
    )
    _can_log_option(p)
    p.set_defaults(handler=_cmd_plant)

    p = sub.add_parser("trace", help="print a recorded CAN trace decoded as CANopen")
    p.add_argument("trace", help="the trace file (.asc, .blf, .log, .mf4)")
    p.add_argument("--config", default=DEFAULT_CONFIG, help="the arm whose drives are on it")
    p.add_argument("--limit", type=int, default=None, help="print at most this many frames")
    p.set_defaults(handler=_cmd_trace)

    p = sub.add_parser(
        "replay", help="the daemon's decode, estimator, CDI and reactions over a recorded trace"
    )
    p.add_argument("trace", help="the trace file (.asc, .blf, .log, .mf4)")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--out", default=None, help="write metrics.json, events.jsonl, telemetry.npz")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(handler=_cmd_replay)

    p = sub.add_parser(
        "bench",
        help="benchmarks: loop, soak, telemetry, observer, control, cdi; all (every one, then "
        "generated results tables); table (the tables again from saved JSON)",
    )
    p.add_argument(
        "name",
        choices=["loop", "soak", "telemetry", "observer", "control", "cdi", "all", "table"],
    )
    p.add_argument("--minutes", type=float, default=None, help="soak: duration (default 10)")
    p.add_argument(
        "--bare-minutes",
        type=_positive_float,
        default=None,
        help="soak: the bare sleep loop's duration (default: --minutes; shorter = rates compared)",
    )
    p.add_argument(
        "--out", default="runs/bench", help="all/table: the JSON and logs (default runs/bench)"
    )
    p.add_argument("--only", default=None, help="all: a comma-separated subset, e.g. loop,soak")
    p.add_argument(
        "--readme", default="README.md", help="all/table: the README to update ('-': print)"
    )
    p.add_argument(
        "--results",
        default="docs/results.md",
        help="all/table: the results page to update ('-': print)",
    )
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument(
        "--seconds", type=float, default=None, help="loop/telemetry: 60 s; observer: scenario cap"
    )
    p.add_argument("--json", default=None, help="write the figures as JSON here")
    p.add_argument(
        "--signal",
        choices=("estimate", "sensor"),
        default=None,
        help="cdi: the CDI's input (default the config's cdi.signal; sensor needs "
        "drives.torque_sensor)",
    )
    p.add_argument("--model", default=None, help="cdi: the model file (default cdi.model)")
    p.add_argument("--jobs", type=int, default=None, help="cdi: worker processes (default ≤ 2)")
    p.add_argument(
        "--cluster",
        type=cluster_option,
        default=None,
        help="cdi: local (a Dask LocalCluster of --jobs workers; the default when Dask is "
        "installed), pool (a process pool of --jobs, no Dask; the default without it) or "
        "tcp://HOST:PORT (a running Dask scheduler)",
    )
    p.set_defaults(handler=_cmd_bench)

    from safehrc.evaluation import (
        report_html,  # matplotlib is imported only when a page is rendered
    )

    p = sub.add_parser("report", help="one self-contained HTML page from `sim` run directories")
    report_html.add_arguments(p)
    p.set_defaults(handler=report_html.main)

    _add_train_commands(sub)
    _add_telemetry_commands(sub)

    p = sub.add_parser(
        "kernels", help="compile the config's numba kernels into the cache (make install runs it)"
    )
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.set_defaults(handler=_cmd_kernels)

    p = sub.add_parser("docs", help="generated documentation pages")
    p.add_argument("page", choices=("config",), help="config: docs/configuration.md")
    p.add_argument("--out", default="docs/configuration.md", help="the file to write ('-': print)")
    p.set_defaults(handler=_cmd_docs)
    return parser


def _can_log_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--can-log",
        default=None,
        metavar="FILE",
        help="write every frame sent and received to FILE (python-can's writers by suffix: "
        ".asc, .blf, .log = candump -L, .mf4 with asammdf)",
    )


def _can_log_path(args: argparse.Namespace) -> Path | None:
    """``--can-log FILE`` checked before anything runs (a bad suffix is exit 2)."""
    if args.can_log is None:
        return None
    from safehrc.drivers.can_log import check_log_path

    return check_log_path(args.can_log)


def _cmd_trace(args: argparse.Namespace) -> int:
    import os

    from safehrc.evaluation.replay import print_trace

    try:
        print_trace(Path(args.trace), _config(args.config), limit=args.limit)
        sys.stdout.flush()
    except BrokenPipeError:  # `safehrc trace F | head`: the reader has all it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_OK


def _cmd_replay(args: argparse.Namespace) -> int:
    from safehrc.evaluation.replay import replay_trace

    out = Path(args.out) if args.out else None
    result = replay_trace(Path(args.trace), _config(args.config), out, plots=not args.no_plots)
    m = result.metrics
    print(
        f"{args.trace}: {m['cycles']} cycles ({m['duration_s']} s) replayed; "
        f"CDI decisions {len(m['cdi']['decisions'])}, mode changes "
        f"{len(m['reaction']['mode_changes'])}, faults {len(m['faults'])}; gaps: "
        f"{m['trace']['gaps']['tpdo_missing']} TPDOs, {m['trace']['gaps']['rpdo_missing']} RPDOs"
    )
    if out is not None:
        print(f"report: {out.resolve()} (metrics.json, events.jsonl, telemetry.npz)")
    return EXIT_OK


def _cmd_kernels(args: argparse.Namespace) -> int:
    """``safehrc kernels``: build the algorithms of a config once, so that their kernels are
    in numba's cache (``NUMBA_CACHE_DIR``) before the service's first start."""
    import time

    from safehrc.runtime import kernels

    config = _config(args.config)
    start = time.perf_counter()
    report = kernels.warm(config)
    print(f"{report.describe()} in {time.perf_counter() - start:.1f} s")
    return EXIT_OK


def _cmd_docs(args: argparse.Namespace) -> int:
    """``safehrc docs config``: the configuration reference from the declarations."""
    from safehrc.config.reference import markdown

    text = markdown()
    if args.out == "-":
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    return EXIT_OK


def _add_train_commands(sub: Any) -> None:
    """``safehrc train dataset|fit``: the CDI pipeline (the modules declare their options)."""
    from safehrc.diagnosis.training import cli as train_fit
    from safehrc.evaluation import cdi_streams

    p = sub.add_parser("train", help="CDI: data set, feature selection, validation, export")
    tsub = p.add_subparsers(parser_class=_Parser, metavar="STEP")
    q = tsub.add_parser("dataset", help="labelled τ̂_d windows from lockstep runs")
    q.add_argument("--config", default=DEFAULT_CONFIG)
    cdi_streams.add_arguments(q)
    q.set_defaults(handler=lambda a: cdi_streams.main(_config(a.config), a))
    q = tsub.add_parser("fit", help="selection, model grid with CV, test, export the model")
    train_fit.add_arguments(q)
    q.set_defaults(handler=train_fit.main)


def _config(path: str) -> DaemonConfig:
    return load_config(_existing(path))


def _existing(path: str) -> str:
    """A path as given, or relative to the repository (so defaults work from anywhere)."""
    if Path(path).exists() or Path(path).is_absolute():
        return path
    candidate = PROJECT_ROOT / path
    return str(candidate) if candidate.exists() else path


def _scenario(path: str, config: DaemonConfig) -> Any:
    from safehrc.sim_plant.scenario import load_scenario

    return load_scenario(_existing(path), config.dof, [j.node_id for j in config.joints])


def _cmd_sim(args: argparse.Namespace) -> int:
    from safehrc.evaluation.simulate import run_simulation

    config = _config(args.config)
    scenario = _scenario(args.scenario, config)
    out = Path(args.out)
    can_log = _can_log_path(args)
    with _progress(scenario.name) as progress:
        result = run_simulation(
            config,
            scenario,
            out,
            seed=args.seed,
            plots=not args.no_plots,
            progress=progress,
            log=lambda m: print(m, file=sys.stderr),
            can_log=can_log,
        )
    m = result.metrics
    rmse = ", ".join(f"{v:.2e}" for v in m["control"]["tracking_rmse_rad"])
    print(
        f"{scenario.name}: {m['cycles']} cycles in {result.wall_s:.1f} s "
        f"({m['lockstep']['realtime_factor']}x real time); tracking RMSE [{rmse}] rad; "
        f"faults {len(m['faults'])}; bus load {m['bus']['load_pct']:.1f} %"
    )
    print(f"report: {out.resolve()} (metrics.json, events.jsonl, telemetry.npz, *.png)")
    if can_log is not None:
        print(f"can log: {can_log.resolve()} ({m['can_log']['frames']} frames)")
    if args.mcap:
        _write_sim_mcap(args.mcap, config, scenario, result)
    return EXIT_OK


class _progress:
    """A progress bar on a terminal (rich), nothing otherwise."""

    def __init__(self, label: str) -> None:
        self.label = label
        self._bar: Any = None

    def __enter__(self) -> Any:
        if not sys.stderr.isatty():
            return None
        from rich.progress import Progress

        self._bar = Progress(transient=True)
        self._bar.start()
        task = self._bar.add_task(self.label, total=1)

        def update(done: int, total: int) -> None:
            self._bar.update(task, completed=done, total=total)

        return update

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


def _stop_on_signals() -> threading.Event:
    """SIGTERM/SIGINT set the stop event (graceful ramp); a second one raises (quick stop)."""
    stop = threading.Event()

    def handler(signum: int, _frame: FrameType | None) -> None:
        if stop.is_set():
            raise KeyboardInterrupt  # second signal: leave now; the finally-path zeroes torque
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


def _cmd_run(args: argparse.Namespace) -> int:
    from safehrc.runtime.run import run_daemon
    from safehrc.telemetry import telemetry_service

    config = _config(args.config)
    can_log = _can_log_path(args)
    log = functools.partial(print, file=sys.stderr, flush=True)
    telemetry = telemetry_service(config, log=log)  # an insecure secret fails here, exit 2
    stop = _stop_on_signals()
    result = run_daemon(
        config,
        stop,
        duration_s=args.duration,
        out_dir=Path(args.out) if args.out else None,
        log=log,
        latch_file=Path(args.latch_file) if args.latch_file else None,
        telemetry=telemetry,
        can_log=can_log,
    )
    print(json.dumps(result["loop"]["compute_us"]), file=sys.stderr)
    return EXIT_FAULT if result["mode"] == "FAULT" else EXIT_OK


def _cmd_plant(args: argparse.Namespace) -> int:
    from safehrc.sim_plant.process import run_plant

    config = _config(args.config)
    scenario = _scenario(args.scenario, config)
    can_log = _can_log_path(args)
    if args.priority is not None:
        from safehrc.runtime.realtime import sched_fifo

        report = sched_fifo(args.priority)
        print(f"plant (realtime) SCHED_FIFO {'ok' if report.ok else 'REFUSED'} ({report.detail})",
              file=sys.stderr, flush=True)  # fmt: skip
    stop = _stop_on_signals()
    run_plant(
        config,
        scenario,
        stop,
        duration_s=args.duration,
        out_dir=Path(args.out) if args.out else None,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        can_log=can_log,
    )
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    from safehrc.bench.loop import bench_loop

    if args.name in ("all", "table"):
        return _cmd_bench_all(args)
    config = _config(args.config)
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if args.name == "observer":
        from safehrc.bench.observer import bench_observer

        out_dir = Path(args.json).parent / "bench-observer" if args.json else None
        figures = bench_observer(config, seconds=args.seconds, log=log, out_dir=out_dir)
    elif args.name in ("control", "cdi"):
        import importlib

        bench_module = importlib.import_module(f"safehrc.bench.{args.name}")
        out_dir = Path(args.json).parent / f"bench-{args.name}" if args.json else None
        run = getattr(bench_module, f"bench_{args.name}")
        if args.name == "cdi" and (args.signal or args.model):
            config = bench_module.with_signal(config, args.signal, args.model)
        extra: dict[str, Any] = {}
        if args.name == "cdi":
            if args.jobs is not None and args.jobs < 1:
                raise ConfigError("<command line>", "--jobs", "at least 1", args.jobs)
            extra = {"jobs": args.jobs, "cluster": args.cluster}
        figures = run(config, seconds=args.seconds, log=log, out_dir=out_dir, **extra)
    elif args.name == "soak":
        from safehrc.bench.soak import bench_soak

        minutes = 10.0 if args.minutes is None else args.minutes
        bare = None if args.bare_minutes is None else args.bare_minutes * 60.0
        figures = bench_soak(config, seconds=minutes * 60.0, log=log, bare_seconds=bare)
    else:
        if args.name == "telemetry":
            from safehrc.bench.telemetry import bench_telemetry

            bench = bench_telemetry
        else:
            bench = bench_loop
        seconds = 60.0 if args.seconds is None else args.seconds
        figures = bench(config, seconds=seconds, log=log)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n", encoding="utf-8")
    return EXIT_OK


def _cmd_bench_all(args: argparse.Namespace) -> int:
    from safehrc.bench import suite as bench_all

    out = Path(args.out)
    readme = None if args.readme == "-" else Path(args.readme)
    results = None if args.results == "-" else Path(args.results)
    for path, option in ((readme, "--readme"), (results, "--results")):
        if path is not None and not path.exists():
            raise ConfigError(str(path), "", f"an existing file ({option})")
    if args.name == "all":
        _config(args.config)  # a bad config is exit 2 now, not six failed benchmarks later
        only = [n.strip() for n in args.only.split(",")] if args.only else None
        soak = 10.0 if args.minutes is None else args.minutes
        log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
        record: dict[str, Any] | None = bench_all.run_all(
            out, config=args.config, soak_minutes=soak, only=only, log=log
        )
    else:
        record_file = out / "all.json"
        record = json.loads(record_file.read_text()) if record_file.exists() else None
    figures = bench_all.load_figures(out)
    if not figures:
        raise ConfigError(
            str(out), "", "a directory with benchmark JSON (--out; run `safehrc bench all`)"
        )
    blocks = (
        (readme, bench_all.render_summary(figures), None),
        (results, bench_all.render(figures, record), bench_all.RESULTS),
    )
    for path, text, name in blocks:
        if path is None:
            print(text)
        else:
            bench_all.update_block(path, text, name)
            print(f"{path}: results tables regenerated from {out}", file=sys.stderr)
    failed = [n for n, r in (record or {}).get("runs", {}).items() if r["exit_code"] != 0]
    if args.name == "all" and failed:
        print(f"safehrc: bench all: failed: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAULT
    return EXIT_OK


# ------------------------------------------------------------------ telemetry (Zenoh)
def _add_telemetry_commands(sub: Any) -> None:
    p = sub.add_parser("monitor", help="live view of running daemons over Zenoh")
    _zenoh_options(p)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument(
        "--send",
        choices=["reset", "pause", "resume"],
        default=None,
        help="send one authenticated operator command to --prefix, print the answer, exit "
        "(0 executed, 1 not)",
    )
    p.add_argument("--secret-file", default=None, help="HMAC secret for --send (mode 0600)")
    p.set_defaults(handler=_cmd_monitor)

    p = sub.add_parser("record", help="record daemons' telemetry over Zenoh into MCAP")
    p.add_argument("--out", required=True, help="the MCAP file to write")
    _zenoh_options(p)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument(
        "--profile",
        choices=("json", "ros2"),
        default="json",
        help="json: safehrc's JSON schemas; ros2: ROS 2 messages (CDR, ros2msg) that ros2 bag "
        "play and Foxglove open",
    )
    p.set_defaults(handler=_cmd_record)


def _zenoh_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint of a daemon or router (repeatable; default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--mode", choices=["peer", "client"], default="peer")
    p.add_argument("--zenoh-config", default=None, help="Zenoh JSON5 file (TLS, user/password)")
    p.add_argument(
        "--prefix",
        action="append",
        default=None,
        help="daemon key prefix, wildcards allowed (repeatable; default: every daemon)",
    )


def _zenoh_config(args: argparse.Namespace) -> Any:
    from safehrc.telemetry.session import build_zenoh_config

    connect = args.connect if args.connect is not None else []
    if not connect and not args.listen:
        connect = ["tcp/127.0.0.1:7447"]
    if args.zenoh_config is not None and not Path(args.zenoh_config).is_file():
        raise ConfigError(args.zenoh_config, "", "an existing Zenoh JSON5 file", "no such file")
    return build_zenoh_config(
        mode=args.mode, listen=args.listen, connect=connect, config_file=args.zenoh_config
    )


def _cmd_monitor(args: argparse.Namespace) -> int:
    prefixes = args.prefix or ["**"]
    zconf = _zenoh_config(args)
    if args.send is not None:
        return _send_command(args, prefixes, zconf)
    from safehrc.telemetry.monitor import run_monitor

    stop = _stop_on_signals()
    run_monitor(zconf, prefixes, duration_s=args.duration, live=sys.stdout.isatty(), stop=stop)
    return EXIT_OK


def _send_command(args: argparse.Namespace, prefixes: list[str], zconf: Any) -> int:
    import zenoh

    from safehrc.telemetry.auth import load_secret
    from safehrc.telemetry.commands import send_command

    if len(prefixes) != 1 or any(c in prefixes[0] for c in "*$?#"):
        raise ConfigError("--prefix", "", "one daemon key prefix without wildcards", prefixes)
    if args.secret_file is None:
        raise ConfigError("--secret-file", "", "the HMAC secret file for --send", "nothing")
    secret = load_secret(args.secret_file, "--secret-file")
    name, cmd_args = ("mode", {"task": args.send}) if args.send != "reset" else ("reset", {})
    session = zenoh.open(zconf)
    try:
        answer = send_command(session, prefixes[0], name, cmd_args, secret=secret)
    finally:
        session.close()
    print(json.dumps(answer))
    return EXIT_OK if answer.get("ok") else EXIT_FAULT


def _cmd_record(args: argparse.Namespace) -> int:
    from safehrc.telemetry.mcap_recorder import run_record

    stop = _stop_on_signals()
    result = run_record(
        _zenoh_config(args),
        args.out,
        args.prefix or ["**"],
        stop=stop,
        duration_s=args.duration,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        profile=args.profile,
    )
    print(json.dumps(result))
    return EXIT_OK


def _write_sim_mcap(path: str, config: DaemonConfig, scenario: Any, result: Any) -> None:
    from safehrc.telemetry.mcap_recorder import write_sim_mcap
    from safehrc.telemetry.session import key_prefix

    meta = {
        "scenario": scenario.name,
        "config_file": config.source,
        "seed": scenario.seed,
        "joints": [j.name for j in config.joints],
    }
    counts = write_sim_mcap(
        path, key_prefix(config), result.telemetry, result.truth, result.events, meta
    )
    print(f"mcap: {Path(path).resolve()} ({sum(counts.values())} messages)")


if __name__ == "__main__":
    sys.exit(main())
