"""``safehrc bench telemetry``: what Zenoh telemetry costs the cycle and what arrives, one run.

1. The tap alone: ``TelemetryTap.on_cycle`` + ``hand_off`` (CDI change check, empty inbox
   check, the thread's wake-up write every 10th cycle) timed in a tight loop — the cycle's
   own telemetry work [µs]; the samples the thread reads from the flight recorder.
2. Realtime runs as ``bench loop`` does them (``safehrc plant`` + ``safehrc run`` over
   udp_multicast in a private network namespace, DESIGN.md Transports 2), the Zenoh traffic on
   that namespace's loopback only:
   * ``fast`` (``seconds``) — a subscriber process counting every state sample: received/sent;
   * ``BLOCKS`` blocks of ``off``, ``slow``, ``slow``, ``off`` (``seconds``/2 each, order
     A B B A so that a drift of background load weighs on both alike): telemetry off
     (``telemetry.enabled: false``) against telemetry on with a deliberately slow subscriber
     (a 2-deep FIFO drained every 50 ms, so that Zenoh's queues fill up and back-pressure
     reaches the daemon). Compared: the median over the runs of each side of the compute
     p99, and the missed deadlines (overruns + skipped slots) summed; the noise floor is the
     largest ratio between two telemetry-off runs' p99 (what identical runs differ by here).
   Reported per run: compute p50/p99/max, every stage's p99 (the record stage is where the
   tap runs), overruns, skipped slots, the final mode, faults, and the telemetry counters
   (samples, published, ring drops). A run that faulted measured another cycle (FAULT's):
   the goal is then not met, whatever the ratios.
   The runs hold a missing TPDO for up to 200 cycles (``supervisor.tpdo_hold_cycles``) and
   allow the bench loop's overrun streak, and the CDI's decisions are reported, not acted on
   (``reaction: report``), so that neither a loaded machine nor a false stop changes the work
   of a run: the cost measured is the cycle's.
Compute is reported as wall time and as the cycle thread's CPU time (``compute_cpu_us``); then
the sleep loop busy for the telemetry-off runs' median cycle, half a run long: the machine's
own missed deadlines for cycles that long (``busy_loop``). The workload fits the config's robot
(``common.bench_workload``).
Figures are of this run on this machine; the runs are sequential on a shared machine, so
compare them with that noise in mind.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from safehrc.bench.common import (
    LONG_HOLD_CYCLES,
    BenchError,
    bench_supervisor,
    bench_workload,
    busy_us,
    config_to_yaml,
    machine_info,
    multicast_config,
    private_netns,
    sleep_loop,
    under_policy,
    wait_for_line,
)
from safehrc.config import DaemonConfig
from safehrc.runtime.stats import Histogram
from safehrc.telemetry.ros2_node import decimation, node_namespace

SUBSCRIBER_PORT = 7447  # inside the private namespace: nothing else listens there
SLOW_MS = 50.0
BLOCKS = 2
"""A B B A blocks of telemetry off / slow subscriber runs (``seconds``/2 each)."""


def tap_cost(cycles: int = 200_000) -> dict[str, float]:
    """``TelemetryTap.on_cycle`` + ``hand_off`` [µs] over ``cycles`` calls (the CDI change
    check, the wake-up write every 10th, empty inbox): all the tap does in the cycle's thread.
    The sample itself is the flight recorder's, which the cycle writes with telemetry off too."""
    from collections import deque

    from safehrc.codes import FREE
    from safehrc.telemetry.publisher import TelemetryTap

    tap = TelemetryTap(deque(), wake_every=10)
    wake_r, wake_w = os.pipe()  # the thread's wake-up pipe: written every 10th cycle
    os.set_blocking(wake_w, False)
    tap.wake_fd = wake_w
    # what the tap reads from a Daemon: t and the CDI's decision (the shipped config runs the
    # CDI: its change check is part of the tap's cost)
    cdi = types.SimpleNamespace(decision=FREE, confidence=1.0)
    stub: Any = types.SimpleNamespace(t=0.0, cdi=cdi)
    hist = Histogram()
    clock = time.perf_counter_ns
    for k in range(cycles):
        stub.t = k * 1e-3
        t0 = clock()
        tap.on_cycle(stub)
        tap.hand_off()  # the wake-up write, every 10th cycle (before the cycle's sleep)
        hist.add((clock() - t0) / 1e3)
        if k % 2048 == 2047:  # the thread drains its wake-ups
            os.read(wake_r, 65536)
    os.close(wake_r)
    os.close(wake_w)
    return hist.summary()


def _run_config(config: DaemonConfig, telemetry: bool, ros2: bool = False) -> DaemonConfig:
    tel = config.telemetry
    zenoh = dataclasses.replace(
        tel.zenoh, mode="peer", listen=(), connect=(f"tcp/127.0.0.1:{SUBSCRIBER_PORT}",)
    )
    ros2_config = dataclasses.replace(tel.ros2, enabled=ros2)
    tel = dataclasses.replace(tel, enabled=telemetry, zenoh=zenoh, ros2=ros2_config)
    # Late TPDOs or an overrun burst on a loaded machine would fault the run (zero torque, no
    # controller), a false CDI stop would hold the arm: generous budgets and CDI decisions
    # that are recorded, not acted on, keep every run doing the same full work throughout.
    supervisor = bench_supervisor(config, hold_cycles=LONG_HOLD_CYCLES)
    reaction = dataclasses.replace(config.reaction, collision="report", contact="report")
    return dataclasses.replace(
        multicast_config(config), telemetry=tel, supervisor=supervisor, reaction=reaction
    )


def netns_run(
    config: DaemonConfig,
    seconds: float,
    workdir: Path,
    log: Callable[[str], None],
    *,
    telemetry: bool,
    subscriber: str | None,
    slow_ms: float = SLOW_MS,
) -> dict[str, Any]:
    """One realtime run (plant + daemon [+ subscriber]) in a private netns; the figures.
    ``subscriber`` fast, slow or ros2 (fast, and the daemon's ROS 2 topics on: the subscriber
    counts its joint_states too and notes when its liveliness tokens arrive)."""
    from safehrc.telemetry.session import key_prefix

    workdir.mkdir(parents=True, exist_ok=True)
    config, scenario = bench_workload(config, workdir)
    cfg = _run_config(config, telemetry, ros2=subscriber == "ros2")
    cfg_file = workdir / "bench-config.yaml"
    cfg_file.write_text(config_to_yaml(cfg), encoding="utf-8")
    exe = [sys.executable, "-m", "safehrc.cli"]
    counts_file = workdir / "subscriber.json"
    with private_netns() as ns:
        wrap = ["ip", "netns", "exec", ns]
        sub_proc: subprocess.Popen[str] | None = None
        if subscriber is not None:
            sub_cmd = [sys.executable, "-m", "safehrc.bench.telemetry", "--listen"]
            sub_cmd += [f"tcp/127.0.0.1:{SUBSCRIBER_PORT}", "--prefix", key_prefix(cfg)]
            sub_cmd += ["--out", str(counts_file)]
            if subscriber == "slow":
                sub_cmd += ["--slow-ms", str(slow_ms)]
            if subscriber == "ros2":
                sub_cmd += ["--ros2-config", str(workdir / "bench-config.yaml")]
            sub_proc = subprocess.Popen([*wrap, *sub_cmd], stderr=subprocess.PIPE, text=True)
            wait_for_line(sub_proc, "subscriber:", timeout_s=30, name="subscriber")
        plant_cmd = ["plant", "--config", str(cfg_file), "--scenario", str(scenario)]
        plant_cmd += ["--duration", str(seconds + 60), "--out", str(workdir)]
        plant_cmd += ["--priority", str(max(1, config.realtime.priority - 1))]  # as bench loop
        plant = subprocess.Popen([*wrap, *exe, *plant_cmd], stderr=subprocess.PIPE, text=True)
        try:
            wait_for_line(plant, "plant:", timeout_s=60)
            log(f"bench telemetry: {seconds:g} s realtime run, telemetry {_label(subscriber)}")
            run_cmd = ["run", "--config", str(cfg_file), "--duration", str(seconds)]
            run_cmd += ["--out", str(workdir)]
            spawned_unix = time.time()
            daemon = subprocess.run(
                [*wrap, *exe, *run_cmd], capture_output=True, text=True, timeout=seconds + 120
            )
        finally:
            plant.terminate()
            plant.wait(timeout=30)
            if sub_proc is not None:
                time.sleep(1.0)  # the last batches are on their way
                sub_proc.send_signal(signal.SIGTERM)
                try:
                    sub_proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    sub_proc.kill()
    summary_file = workdir / "summary.json"
    if daemon.returncode not in (0, 1) or not summary_file.exists():
        raise BenchError(f"safehrc run exited {daemon.returncode}: {daemon.stderr.strip()[-800:]}")
    summary = json.loads(summary_file.read_text())
    loop = summary["loop"]
    result: dict[str, Any] = {
        "compute_us": loop["compute_us"],
        "compute_cpu_us": loop["compute_cpu_us"],
        "cycle_end_us": loop["cycle_end_us"],
        "record_us": loop["stages_us"]["record"],
        "stages_p99_us": {k: v["p99"] for k, v in loop["stages_us"].items()},
        "wake_latency_us": loop["wake_latency_us"],
        "overruns": loop["overruns"],
        "skipped_slots": loop["skipped_slots"],
        "missed": loop["overruns"] + loop["skipped_slots"],
        "cycles": loop["cycles"],
        "mode": summary["mode"],
        "faults": summary.get("faults", []),
        "telemetry": summary.get("telemetry", {}),
    }
    if subscriber is not None:
        counts = json.loads(counts_file.read_text()) if counts_file.exists() else {}
        sent = int(result["telemetry"].get("samples", 0))
        received = int(counts.get("received", 0))
        result["subscriber"] = {
            **counts,
            "sent": sent,
            "received_pct": round(100.0 * received / sent, 3) if sent else 0.0,
        }
        if subscriber == "ros2":
            ros2 = result["telemetry"].get("ros2", {})
            got = int(counts.get("joint_states", 0))
            sent = int(ros2.get("joint_states", 0))
            first = counts.get("tokens_unix")
            result["ros2"] = {
                **ros2,
                "joint_states_received": got,
                "joint_states_sent": sent,
                "joint_states_at_rate": int(result["cycles"]) // decimation(cfg),
                "received_pct": round(100.0 * got / sent, 3) if sent else 0.0,
                "decode_errors": counts.get("ros2_decode_errors", 0),
                "tokens": counts.get("tokens", 0),
                "tokens_after_spawn_s": round(first - spawned_unix, 3) if first else None,
            }
    return result


def _label(subscriber: str | None) -> str:
    return "off" if subscriber is None else f"on, {subscriber} subscriber"


def bench_telemetry(
    config: DaemonConfig, *, seconds: float, log: Callable[[str], None]
) -> dict[str, Any]:
    """Run the telemetry benchmark; print a table; return the figures."""
    figures: dict[str, Any] = {
        "machine": machine_info(),
        "seconds": seconds,
        "rate_hz": config.loop.rate_hz,
        "batch": config.telemetry.batch,
        "slow_subscriber_ms_per_batch": SLOW_MS,
    }
    log("bench telemetry: the cycle's tap alone")
    figures["tap_us"] = tap_cost()
    # fast: received/sent over a whole run; then off and slow in blocks A B B A, half a run
    # each, so that a change of background load during the benchmark weighs on both alike.
    plan: list[tuple[str, float, bool, str | None]] = [
        ("fast", seconds, True, "fast"),
        ("ros2", seconds, True, "ros2"),
    ]
    for b in range(BLOCKS):
        k = 2 * b
        plan += [
            (f"off_{k + 1}", seconds / 2, False, None),
            (f"slow_{k + 1}", seconds / 2, True, "slow"),
            (f"slow_{k + 2}", seconds / 2, True, "slow"),
            (f"off_{k + 2}", seconds / 2, False, None),
        ]
    runs: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="safehrc-bench-telemetry-") as tmp:
        for name, length, on, subscriber in plan:
            runs[name] = netns_run(
                config, length, Path(tmp) / name, log, telemetry=on, subscriber=subscriber
            )
    figures["runs"] = runs
    # the machine's floor for cycles this long: the sleep loop busy for the telemetry-off
    # runs' median wake-up → RPDO time, half a run long (as one block's run)
    off = [r for name, r in runs.items() if name.startswith("off_")]
    busy = float(np.median([busy_us(r) for r in off]))
    log(f"bench telemetry: the sleep loop busy {busy:.0f} µs per cycle, {seconds / 2:g} s")
    figures["busy_loop"] = under_policy(
        config,
        lambda: sleep_loop(
            config.period_s, seconds / 2, busy_s=busy * 1e-6, spin_s=config.loop.spin_us * 1e-6
        ),
    )
    figures["slow_vs_off"] = compare_slow_off(runs)
    figures["received_pct"] = runs["fast"]["subscriber"]["received_pct"]
    figures["ros2"] = compare_ros2_off(runs)
    figures["goals"] = evaluate_goals(figures)
    _print_table(figures)
    return figures


def compare_slow_off(runs: dict[str, Any]) -> dict[str, Any]:
    """The slow-subscriber runs against the telemetry-off runs (names ``slow_*``, ``off_*``)."""
    off = [r for name, r in runs.items() if name.startswith("off_")]
    slow = [r for name, r in runs.items() if name.startswith("slow_")]

    def median(rs: list[dict[str, Any]], figure: str, key: str) -> float:
        return float(np.median([r[figure][key] for r in rs]))

    off_p99 = median(off, "compute_us", "p99")
    slow_p99 = median(slow, "compute_us", "p99")
    off_all = [r["compute_us"]["p99"] for r in off]
    return {
        "compute_p99_us": {"off": round(off_p99, 1), "slow": round(slow_p99, 1)},
        "compute_p99_ratio": _ratio(slow_p99, off_p99),
        "missed": {"off": sum(r["missed"] for r in off), "slow": sum(r["missed"] for r in slow)},
        "overruns": {
            "off": sum(r["overruns"] for r in off),
            "slow": sum(r["overruns"] for r in slow),
        },
        "stages_p99_us": {
            stage: {
                "off": median(off, "stages_p99_us", stage),
                "slow": median(slow, "stages_p99_us", stage),
            }
            for stage in off[0]["stages_p99_us"]
        },
        "noise_floor_p99_ratio": _ratio(max(off_all), min(off_all)),
        "faulted_runs": [name for name, r in runs.items() if r["faults"] or r["mode"] == "FAULT"],
    }


def compare_ros2_off(runs: dict[str, Any]) -> dict[str, Any]:
    """The ROS 2 run (telemetry and its ROS 2 topics on, a fast subscriber) against the
    telemetry-off runs: compute p99 against their median and their own spread (the noise
    floor), missed deadlines per second of run against theirs."""
    off = [r for name, r in runs.items() if name.startswith("off_")]
    run = runs["ros2"]
    off_p99 = [r["compute_us"]["p99"] for r in off]
    off_missed_per_cycle = sum(r["missed"] for r in off) / max(1, sum(r["cycles"] for r in off))
    return {
        **run["ros2"],
        "compute_p99_us": {"off": round(float(np.median(off_p99)), 1),
                           "ros2": run["compute_us"]["p99"]},
        "compute_p99_ratio": _ratio(run["compute_us"]["p99"], float(np.median(off_p99))),
        "noise_floor_p99_ratio": _ratio(max(off_p99), min(off_p99)),
        "missed_per_1000_cycles": {
            "off": round(1000.0 * off_missed_per_cycle, 3),
            "ros2": round(1000.0 * run["missed"] / max(1, run["cycles"]), 3),
        },
        "faulted": bool(run["faults"]) or run["mode"] == "FAULT",
    }  # fmt: skip


def evaluate_goals(f: dict[str, Any]) -> list[dict[str, Any]]:
    """The telemetry's goals, measured on this run."""
    s = f["slow_vs_off"]
    ratio = s["compute_p99_ratio"]
    off, slow = s["missed"]["off"], s["missed"]["slow"]
    faulted = s["faulted_runs"]
    record = s.get("stages_p99_us", {}).get("record")
    in_situ = round(record["slow"] - record["off"], 1) if record else None
    return [
        {"goal": "≥ 99.9 % of the state samples received on loopback", "met":
         f["received_pct"] >= 99.9, "value": f["received_pct"]},
        {"goal": "telemetry cost in the cycle ≤ 10 µs p99 (the tap alone, and the record "
         "stage's p99 with telemetry on over off in the realtime runs)",
         "met": f["tap_us"]["p99"] <= 10.0 and in_situ is not None and in_situ <= 10.0,
         "value": {"tap_alone_p99": f["tap_us"]["p99"], "record_p99_on_minus_off": in_situ}},
        {"goal": "slow subscriber: compute p99 and missed deadlines within 5 % of telemetry off",
         "met": ratio is not None and ratio <= 1.05 and slow <= 1.05 * max(off, 1)
         and not faulted,
         "value": {"p99_ratio": ratio, "missed_slow": slow, "missed_off": off,
                   "noise_floor_p99_ratio": s["noise_floor_p99_ratio"], "faulted_runs": faulted}},
        *ros2_goals(f.get("ros2")),
    ]  # fmt: skip


def ros2_goals(r: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The ROS 2 topics' goals, where the run measured them."""
    if not r:
        return []
    missed = r["missed_per_1000_cycles"]
    after = r["tokens_after_spawn_s"]
    return [
        {"goal": "ROS 2: ≥ 99.9 % of the joint_states samples delivered on loopback",
         "met": r["received_pct"] >= 99.9 and r["decode_errors"] == 0,
         "value": {"received": r["joint_states_received"], "sent": r["joint_states_sent"],
                   "at_rate": r["joint_states_at_rate"],
                   "pct": r["received_pct"], "decode_errors": r["decode_errors"]}},
        {"goal": "ROS 2 on: compute p99 within the telemetry-off runs' noise floor, missed "
         "deadlines no more than theirs (per 1000 cycles)",
         "met": r["compute_p99_ratio"] is not None and r["noise_floor_p99_ratio"] is not None
         and r["compute_p99_ratio"] <= max(1.0, r["noise_floor_p99_ratio"])
         and missed["ros2"] <= max(missed["off"], 0.001) * 1.05 and not r["faulted"],
         "value": {"p99_ratio": r["compute_p99_ratio"],
                   "noise_floor_p99_ratio": r["noise_floor_p99_ratio"], "missed": missed}},
        {"goal": "ROS 2: node and publisher tokens seen by the subscriber (the time from the "
         "daemon process's spawn: interpreter, model build and kernels included)",
         "met": r["tokens"] >= 4 and after is not None,
         "value": {"tokens": r["tokens"], "after_spawn_s": after}},
        {"goal": "ROS 2: tokens declared within 1 s of the telemetry thread's start",
         "met": (r.get("tokens_declared_after_start_s") or 1e9) <= 1.0,
         "value": r.get("tokens_declared_after_start_s")},
    ]  # fmt: skip


def _ratio(a: float, b: float) -> float | None:
    return round(a / b, 3) if b else None


def _print_table(f: dict[str, Any]) -> None:
    tap = f["tap_us"]
    print(
        f"tap (CDI change + wake-up + inbox check): p50 {tap['p50']:.1f}  p99 {tap['p99']:.1f}  "
        f"max {tap['max']:.1f} µs"
    )
    rows = [("run", "compute p50/p99/max µs", "CPU p50/p99", "record p99", "overruns",
             "skipped", "mode, received")]  # fmt: skip
    for name, r in f["runs"].items():
        c = r["compute_us"]
        cpu = r["compute_cpu_us"]
        sub = r.get("subscriber")
        received = f"{sub['received']}/{sub['sent']} ({sub['received_pct']} %)" if sub else "—"
        faults = "".join(f" ({f['fault']} at {f['t_s']:g} s)" for f in r.get("faults", []))
        received = f"{r['mode']}{faults}, {received}"
        rows.append(
            (
                name,
                f"{c['p50']:.0f}/{c['p99']:.0f}/{c['max']:.0f}",
                f"{cpu['p50']:.0f}/{cpu['p99']:.0f}",
                f"{r['record_us']['p99']:.0f}",
                str(r["overruns"]),
                str(r["skipped_slots"]),
                received,
            )
        )
    for row in rows:
        print(f"{row[0]:<6}{row[1]:>24}{row[2]:>12}{row[3]:>12}{row[4]:>10}{row[5]:>9}  {row[6]}")
    s = f["slow_vs_off"]
    print(
        f"slow vs off (A B B A × {BLOCKS}, medians): compute p99 {s['compute_p99_us']} µs "
        f"×{s['compute_p99_ratio']} (telemetry-off runs differ by up to "
        f"×{s['noise_floor_p99_ratio']}); missed deadlines {s['missed']}"
    )
    stages = ", ".join(f"{k} {v['off']:.0f}→{v['slow']:.0f}" for k, v in s["stages_p99_us"].items())
    print(f"stage p99 off→slow [µs]: {stages}")
    if s["faulted_runs"]:
        print(f"runs that faulted (they measured FAULT's cycle): {', '.join(s['faulted_runs'])}")
    print(f"fast subscriber received {f['received_pct']} % of the state samples")
    r = f.get("ros2")
    if r:
        print(
            f"ROS 2 on: joint_states {r['joint_states_received']}/{r['joint_states_sent']} "
            f"({r['received_pct']} %; cycles ÷ decimation {r['joint_states_at_rate']}), "
            f"{r['tokens']} liveliness tokens "
            f"{r['tokens_after_spawn_s']} s after the daemon's spawn; compute p99 "
            f"{r['compute_p99_us']} µs ×{r['compute_p99_ratio']} (off runs differ by up to "
            f"×{r['noise_floor_p99_ratio']}); missed per 1000 cycles {r['missed_per_1000_cycles']}"
        )
    b = f["busy_loop"]
    print(f"the sleep loop busy {b['busy_us']:g} µs per cycle, {f['seconds'] / 2:g} s: missed "
          f"{b['missed']} ({b['overruns']} overruns + {b['skipped_slots']} skipped)")  # fmt: skip


# ---------------------------------------------------------------------------- the subscriber
def _ros2_subscribers(session: Any, config_file: str, counts: dict[str, Any], lock: Any) -> list:
    """joint_states on its rmw_zenoh key, decoded by rosbags, and the ROS 2 graph's liveliness
    tokens (the first one's arrival time, Unix s)."""
    import zenoh

    from safehrc.config import load_config
    from safehrc.telemetry import ros2

    config = load_config(config_file)
    r = config.telemetry.ros2
    topic = f"{node_namespace(config)}/joint_states"
    counts.update(joint_states=0, ros2_decode_errors=0, tokens=0, tokens_unix=None)

    def on_joint_state(sample: Any) -> None:
        try:
            ros2.deserialize(sample.payload.to_bytes(), ros2.JOINT_STATE)
            ros2.parse_attachment(sample.attachment.to_bytes())
        except Exception:
            with lock:
                counts["ros2_decode_errors"] += 1
            return
        with lock:
            counts["joint_states"] += 1

    def on_token(sample: Any) -> None:
        if sample.kind != zenoh.SampleKind.PUT:  # a token's end (the daemon stopping)
            return
        with lock:
            counts["tokens"] += 1
            counts["tokens_unix"] = counts["tokens_unix"] or time.time()

    return [
        session.declare_subscriber(ros2.topic_key(r.domain_id, topic, ros2.JOINT_STATE),
                                   on_joint_state),
        session.liveliness().declare_subscriber(f"{ros2.ADMIN_SPACE}/{r.domain_id}/**", on_token),
    ]  # fmt: skip


def subscriber_main(argv: list[str] | None = None) -> int:
    """A counting subscriber (``python -m safehrc.bench.telemetry``), fast or slow."""
    import zenoh

    from safehrc.telemetry.session import build_zenoh_config
    from safehrc.telemetry.wire import decode_state

    parser = argparse.ArgumentParser(prog="python -m safehrc.bench.telemetry")
    parser.add_argument("--listen", action="append", default=[])
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--prefix", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--slow-ms", type=float, default=0.0)
    parser.add_argument(
        "--ros2-config", default=None, help="the daemon's config: count its ROS 2 joint_states"
    )
    args = parser.parse_args(argv)
    counts: dict[str, Any] = {"received": 0, "batches": 0, "gaps": 0, "restarts": 0}
    state: dict[str, Any] = {"boot": None, "next": None}
    lock = threading.Lock()

    def count(payload: bytes) -> None:
        batch = decode_state(payload)
        with lock:
            if batch.boot_id != state["boot"]:
                counts["restarts"] += int(state["boot"] is not None)
                state["boot"], state["next"] = batch.boot_id, None
                counts["first_seq"] = batch.seq
            if state["next"] is not None and batch.seq > state["next"]:
                counts["gaps"] += batch.seq - state["next"]
            state["next"] = batch.seq + batch.count
            counts["received"] += batch.count
            counts["batches"] += 1

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    conf = build_zenoh_config(mode="peer", listen=args.listen, connect=args.connect)
    session = zenoh.open(conf)
    key = f"{args.prefix}/state"
    if args.slow_ms > 0:
        fifo = session.declare_subscriber(key, zenoh.handlers.FifoChannel(2))
        print("subscriber: ready (slow)", file=sys.stderr, flush=True)
        while not stop.is_set():
            sample = fifo.try_recv()
            if sample is not None:
                count(sample.payload.to_bytes())
            time.sleep(args.slow_ms / 1000.0)
    else:
        callback = session.declare_subscriber(key, lambda s: count(s.payload.to_bytes()))
        ros2_config = args.ros2_config
        keep = _ros2_subscribers(session, ros2_config, counts, lock) if ros2_config else []
        print(f"subscriber: ready ({callback.key_expr})", file=sys.stderr, flush=True)
        stop.wait()
        del keep
    with lock:
        Path(args.out).write_text(json.dumps(counts) + "\n", encoding="utf-8")
    with contextlib.suppress(Exception):  # a blocked (slow) session may not close in time
        session.close()
    os._exit(0)  # Zenoh's threads of a back-pressured session would hold the exit


if __name__ == "__main__":
    sys.exit(subscriber_main())
