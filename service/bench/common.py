"""What the realtime benchmarks share: the daemon and the plant as two processes over
udp_multicast in a private network namespace (DESIGN.md, Transports 2), a bare sleep loop under
the same scheduling policy as the baseline, the benchmarks' supervisor budgets, the machine.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from safehrc.config import PROJECT_ROOT, DaemonConfig, SupervisorConfig
from safehrc.errors import SafehrcError
from safehrc.runtime.clock import sleep_until
from safehrc.runtime.stats import Histogram

BENCH_HOLD_CYCLES = 50

BENCH_OVERRUN_LIMIT = 1000
"""The loop benchmarks measure the NOMINAL loop: budgets wide enough that a stall of the shared
machine does not end the measurement in FAULT (faults are still listed)."""

MULTICAST_GROUP = "239.74.163.2"  # python-can's default IPv4 group, only ever inside a netns
MULTICAST_PORT = 43113  # python-can's default port

BENCH_SCENARIO = PROJECT_ROOT / "config/scenarios/thesis-observer-sin-nodist.yaml"
"""The 3-DoF arm's realtime benchmark plant: Sec. 3.4's start, no τ_d (planar3.yaml's task)."""

FREE_AMPLITUDE_RAD = 0.15
FREE_OMEGA_RAD_S = 2.0 * math.pi / 8.0
"""Any other robot's benchmark task: every joint swings ±0.15 rad with an 8 s period around
the start of the config's own task (free motion: the shipped 7-DoF config's keep-out plane
stays 15 cm away)."""


class BenchError(SafehrcError):
    """A benchmark could not run (e.g. no permission for a network namespace)."""


def bench_supervisor(
    config: DaemonConfig, hold_cycles: int = BENCH_HOLD_CYCLES
) -> SupervisorConfig:
    """The config's supervisor with the benchmarks' wide budgets: a TPDO hold of
    ``hold_cycles`` and an overrun streak of ``BENCH_OVERRUN_LIMIT`` (never narrower than the
    config's). A shared build machine stalls the plant process for a few ms now and then;
    with the production budgets that is a FAULT, and the rest of a run would measure a faulted
    loop — the benchmarks measure the NOMINAL loop (and still list any fault)."""
    sup = config.supervisor
    return dataclasses.replace(
        sup,
        tpdo_hold_cycles=max(sup.tpdo_hold_cycles, hold_cycles),
        overrun_limit=max(sup.overrun_limit, BENCH_OVERRUN_LIMIT),
    )


def multicast_config(config: DaemonConfig) -> DaemonConfig:
    """The config on python-can's udp_multicast (DESIGN.md, Transports 2), one bus per CAN
    channel of the config — ``MULTICAST_GROUP`` on UDP ports ``MULTICAST_PORT``, +1, … — so
    that a layout over several buses keeps its bus-load budget per bus."""
    groups = {
        channel: f"{MULTICAST_GROUP}:{MULTICAST_PORT + i}"
        for i, channel in enumerate(config.channels())
    }
    bus = dataclasses.replace(
        config.bus, interface="udp_multicast", channel=groups[config.channels()[0]]
    )
    joints = tuple(
        dataclasses.replace(j, channel=groups[j.channel or config.bus.channel])
        for j in config.joints
    )
    return dataclasses.replace(config, bus=bus, joints=joints)


def bench_workload(
    config: DaemonConfig,
    workdir: Path,
    *,
    duration_s: float = 6.0,
    planar3_scenario: Path = BENCH_SCENARIO,
) -> tuple[DaemonConfig, Path]:
    """The config and the plant's scenario of a benchmark run that fit the robot.

    planar3 (3 joints): the config as it is and ``planar3_scenario``. Any other robot: free
    motion of the config's joints — the task q_d = q₀ + A sin(ω t) on every joint (A =
    ``FREE_AMPLITUDE_RAD``, ω = ``FREE_OMEGA_RAD_S``, q₀ = the config task's q_d(0)) in the
    config, and a scenario (written to ``workdir``, ``duration_s`` long) that starts the
    config's robot on that task, with the robot's own gear friction (the URDF's, which the
    config's F̂ models), without disturbances or faults."""
    if config.robot == "planar3" and config.dof == 3:
        return config, planar3_scenario
    from safehrc.config import Segment, TaskConfig
    from safehrc.control.trajectory import Trajectory

    start = Trajectory(config.task, config.dof)
    start.sample(0.0)
    q0 = [float(x) for x in start.q_d]
    n = config.dof
    segment = Segment(
        from_s=0.0,
        to_s=1e6,
        offset=tuple(q0),
        amplitude=(FREE_AMPLITUDE_RAD,) * n,
        omega_rad_s=FREE_OMEGA_RAD_S,
        phase_rad=0.0,
        t_ref_s=0.0,
    )
    task = TaskConfig(segments=(segment,))
    scenario = {
        "name": f"bench-free-{n}dof",
        "duration_s": float(duration_s),
        "seed": 0,
        "plant": {
            "initial": {"q": q0, "dq": [FREE_AMPLITUDE_RAD * FREE_OMEGA_RAD_S] * n},
            "substeps": 1,
        },
        "task": {"segments": [dataclasses.asdict(segment)]},
        "disturbances": [],
    }
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / "bench-scenario.yaml"
    path.write_text(yaml.safe_dump(scenario, sort_keys=False), encoding="utf-8")
    return dataclasses.replace(config, task=task), path


def sleep_loop(
    period_s: float, seconds: float, *, busy_s: float = 0.0, spin_s: float = 0.0
) -> dict[str, Any]:
    """A loop that sleeps to absolute deadlines (as the daemon's clock does, ``spin_s`` as
    ``loop.spin_us``) and then, with ``busy_s`` > 0, keeps the CPU busy that long — a
    stand-in cycle with no I/O. Deadlines are counted as the daemon's clock counts them: a
    wake-up a whole period late skips the lost slots (``skipped_slots``, phase kept), and a
    cycle that ends after the next deadline is an overrun. ``missed`` = both, the count
    the soak compares (a bare loop, ``busy_s`` = 0, only ever loses slots). Returns wake
    latency and cycle end [µs] (from the deadline) too."""
    wake = Histogram()
    cycle_end = Histogram()
    overruns = 0
    skipped = 0
    deadline = time.monotonic() + period_s
    end = deadline + seconds
    while deadline < end:
        sleep_until(deadline, spin_s)
        woke = time.monotonic()
        late = woke - deadline
        wake.add(late * 1e6)
        if late >= period_s:
            lost = int(late // period_s)
            skipped += lost
            deadline += period_s * lost  # skip the lost slots, keep phase
        while (now := time.monotonic()) < woke + busy_s:
            pass
        cycle_end.add((now - deadline) * 1e6)
        if now > deadline + period_s:
            overruns += 1
        deadline += period_s
    return {
        "wake_latency_us": wake.summary(),
        "cycle_end_us": cycle_end.summary(),
        "overruns": overruns,
        "skipped_slots": skipped,
        "missed": overruns + skipped,
        "busy_us": round(busy_s * 1e6, 1),
        "spin_us": round(spin_s * 1e6, 1),
    }


def busy_us(loop: dict[str, Any]) -> float:
    """The daemon's median wake-up → RPDO time [µs] of a run's loop summary: how long the
    busy sleep loop of the same run keeps the CPU per cycle (its misses are what this
    machine's stalls do to any cycle that long; the daemon's excess is its own)."""
    return max(0.0, loop["cycle_end_us"]["p50"] - loop["wake_latency_us"]["p50"])


def under_policy(config: DaemonConfig, run: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``run()`` under the SCHED_FIFO priority the daemon asks for (if granted)."""
    from safehrc.runtime.realtime import reset_scheduler, sched_fifo

    granted = sched_fifo(config.realtime.priority)
    try:
        result = run()
    finally:
        reset_scheduler()
    result["policy"] = granted.detail if granted.ok else f"SCHED_OTHER ({granted.detail})"
    return result


def config_to_yaml(config: DaemonConfig) -> str:
    """A config back to YAML (the loader's own format; ``source`` left out), loadable from
    any directory: a URDF path relative to the config's directory is made absolute."""
    from safehrc.config import UrdfRobot

    if isinstance(config.robot, UrdfRobot) and not Path(config.robot.urdf).is_absolute():
        urdf = str((config.base_dir / config.robot.urdf).resolve())
        config = dataclasses.replace(config, robot=dataclasses.replace(config.robot, urdf=urdf))

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {
                f.name: plain(getattr(value, f.name))
                for f in dataclasses.fields(value)
                if f.name != "source" and getattr(value, f.name) is not None
            }
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    return yaml.safe_dump(plain(config), sort_keys=False)


@contextmanager
def private_netns() -> Iterator[str]:
    """A namespace with only ``lo`` (up, multicast, 224.0.0.0/4): frames cannot leave it."""
    if os.geteuid() != 0:
        raise BenchError("bench loop needs root for a private network namespace (ip netns)")
    name = f"safehrc-{os.getpid()}-bench"
    subprocess.run(["ip", "netns", "delete", name], capture_output=True, check=False)
    subprocess.run(["ip", "netns", "add", name], check=True, capture_output=True)
    try:
        subprocess.run(
            ["ip", "-n", name, "link", "set", "dev", "lo", "up", "multicast", "on"], check=True
        )
        subprocess.run(["ip", "-n", name, "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
        yield name
    finally:
        subprocess.run(["ip", "netns", "delete", name], capture_output=True, check=False)


def two_process_run(
    config: DaemonConfig,
    seconds: float,
    workdir: Path,
    log: Callable[[str], None],
    *,
    scenario: Path | None = None,
    daemon_args: Sequence[str] = (),
) -> dict[str, Any]:
    """``safehrc plant`` + ``safehrc run`` in a private netns over udp_multicast.

    ``scenario`` None: the workload that fits the robot (``bench_workload``). ``daemon_args``:
    more options of ``safehrc run`` (e.g. ``--can-log FILE``). Returns the daemon's summary;
    the plant's ground truth is left in ``workdir/truth.npz``.
    """
    if scenario is None:
        config, scenario = bench_workload(config, workdir)
    rt = multicast_config(config)
    cfg_file = workdir / "bench-config.yaml"
    cfg_file.write_text(config_to_yaml(rt), encoding="utf-8")
    exe = [sys.executable, "-m", "safehrc.cli"]
    with private_netns() as ns:
        wrap = ["ip", "netns", "exec", ns]
        plant = subprocess.Popen(
            [
                *wrap,
                *exe,
                "plant",
                "--config",
                str(cfg_file),
                "--scenario",
                str(scenario),
                "--duration",
                str(seconds + 60),
                "--out",
                str(workdir),
                # the plant stands in for drive firmware: realtime, one step below the daemon
                "--priority",
                str(max(1, config.realtime.priority - 1)),
            ],
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            wait_for_line(plant, "plant:", timeout_s=60)
            log(f"bench loop: daemon running {seconds:g} s in realtime (netns {ns})")
            daemon = subprocess.run(
                [
                    *wrap,
                    *exe,
                    "run",
                    "--config",
                    str(cfg_file),
                    "--duration",
                    str(seconds),
                    "--out",
                    str(workdir),
                    *daemon_args,
                ],
                capture_output=True,
                text=True,
                timeout=seconds + 120,
            )
        finally:
            plant.terminate()
            plant.wait(timeout=30)
    if daemon.returncode not in (0, 1):
        raise BenchError(f"safehrc run exited {daemon.returncode}: {daemon.stderr.strip()[-800:]}")
    summary = json.loads((workdir / "summary.json").read_text())
    summary["exit_code"] = daemon.returncode
    events = workdir / "events.jsonl"
    lines = events.read_text().splitlines() if events.is_file() else []
    summary["mode_changes"] = [  # when a run ends STOPPED or FAULT, when it went there
        {k: e.get(k) for k in ("t_s", "from", "to")} | stop_context(e.get("flight_record"))
        for e in map(json.loads, lines)
        if e.get("kind") == "mode"
    ]
    summary["realtime_report"] = [
        line for line in daemon.stderr.splitlines() if line.startswith("realtime ")
    ]
    return summary


def stop_context(record: dict[str, Any] | None) -> dict[str, Any]:
    """What a collision stop's flight record says about its cause (empty without one): the
    cycles of the record in which some drive gave no current TPDO (the joint ran on the
    observer's prediction), and the largest |τ̂_d| [N·m] it saw."""
    if not record or not record.get("q"):
        return {}
    everyone = (1 << len(record["q"][0])) - 1
    return {
        "stale_cycles_before": sum(m != everyone for m in record["fresh_mask"]),
        "tau_ext_hat_peak_nm": round(max(abs(v) for row in record["tau_ext_hat"] for v in row), 3),
    }


def wait_for_line(
    proc: subprocess.Popen[str], prefix: str, timeout_s: float, *, name: str = "safehrc plant"
) -> None:
    """Block until the process prints a stderr line starting with ``prefix`` (it is ready);
    a process that exits first is reported with its own last words (its stderr)."""
    assert proc.stderr is not None  # Popen(stderr=PIPE)
    said: list[str] = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if line.startswith(prefix):
            return
        if line:
            said.append(line.rstrip())
        elif proc.poll() is not None:
            said += proc.stderr.read().splitlines()
            words = " | ".join(x for x in said[-5:] if x.strip()) or "(nothing on stderr)"
            raise BenchError(f"{name} exited {proc.returncode} before it was ready: {words}")
    raise BenchError(f"{name} not ready within {timeout_s:g} s")


def machine_info() -> dict[str, Any]:
    """What a benchmark ran on (its figures are only comparable on the same machine)."""
    return {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "kernel": platform.release(),
    }


LONG_HOLD_CYCLES = 200
"""The TPDO hold budget of the long realtime runs (``bench soak``, ``bench telemetry``): on a
shared machine the plant's process stalls for longer than ``bench loop``'s 50 cycles now and
then (docs/results.md, soak), and a latched FAULT would end the measurement. These runs
measure the daemon's drift, memory and deadlines; the cycles its drives gave no current TPDO
are counted and reported (``tpdo_missing``); a fault still shows as the final mode."""
