"""``safehrc replay`` and ``safehrc trace``: a recorded bus trace through the daemon, or printed.

Replay runs the daemon itself (``runtime.daemon.Daemon``: decode, estimator feed, observer,
CDI, supervisor, reaction modes, recorder) over ``drivers.trace_replay.ReplayLink``: one cycle
per recorded SYNC, the TPDOs giving q and the statuswords, the recorded RPDOs the torque that
was applied (the estimator gets the torque of the RPDO sent two cycles before, as in the
daemon). Its controller still runs — the reaction modes shape its reference — but what it
computes is not what the estimator is fed. The outputs are a ``sim`` run's minus the ground
truth: telemetry.npz, events.jsonl, metrics.json (the trace's cycles, gaps, CDI decisions,
mode changes, faults, the link's counters). Replaying the trace of a lockstep ``sim`` run
reproduces its τ̂_d and CDI decisions bit for bit (tested); what the bus does not carry is
not replayed: operator commands (a STOPPED stays latched) and a scenario's own task (the
config's task gives q_d).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from safehrc.codes import CLASSES, MODE_NAMES
from safehrc.config import DaemonConfig
from safehrc.drivers.trace_decode import FrameDecoder
from safehrc.drivers.trace_replay import ReplayLink, read_trace
from safehrc.evaluation.run_files import write_run
from safehrc.runtime.clock import LockstepClock
from safehrc.runtime.daemon import Daemon
from safehrc.runtime.drives import link_spec, link_summary


@dataclasses.dataclass
class ReplayResult:
    metrics: dict[str, Any]
    events: list[dict[str, Any]]
    telemetry: dict[str, np.ndarray]
    files: list[Path]


def replay_config(config: DaemonConfig) -> DaemonConfig:
    """The config as replay runs it: lockstep (frames after a SYNC are its cycle's), no echo."""
    loop = dataclasses.replace(config.loop, clock="lockstep")
    bus = dataclasses.replace(config.bus, receive_own_messages=False)
    return dataclasses.replace(config, loop=loop, bus=bus)


def replay_trace(
    trace_file: Path,
    config: DaemonConfig,
    out_dir: Path | None,
    *,
    plots: bool = True,
    log: Callable[[str], None] | None = None,
) -> ReplayResult:
    """Replay ``trace_file`` on ``config``'s arm; write the run's files when ``out_dir`` is
    given. A trace of another arm raises ``TraceError`` (exit 2 at the CLI)."""
    messages = read_trace(trace_file)
    cfg = replay_config(config)
    link = ReplayLink(link_spec(cfg), messages, str(trace_file))
    try:
        trace = link.trace
        cycles = len(trace.cycles)
        clock = LockstepClock(link)  # the trace is the plant: each SYNC plays its next cycle
        daemon = Daemon(cfg, {}, clock, record_capacity=cycles, log=log, link=link)
        daemon.configure()  # nothing to set up: the recorded master did (ReplayLink)
        daemon.activate()
        for _ in range(cycles):
            daemon.step()
    finally:
        link.close()
    telemetry = daemon.recorder.arrays()
    metrics = _metrics(cfg, trace_file, daemon, telemetry, len(messages))
    files: list[Path] = []
    if out_dir is not None:
        meta = {
            "scenario": f"replay of {trace_file.name}",
            "trace_file": str(trace_file),
            "config_file": config.source,
            "period_s": cfg.period_s,
            "joints": [j.name for j in cfg.joints],
            "modes": list(MODE_NAMES),
            "constraints": dataclasses.asdict(cfg.constraints),
        }
        files = write_run(out_dir, metrics, daemon.events, telemetry, {}, meta, plots=plots)
    return ReplayResult(metrics, daemon.events, telemetry, files)


def _metrics(
    config: DaemonConfig,
    trace_file: Path,
    daemon: Daemon,
    telemetry: dict[str, np.ndarray],
    frames: int,
) -> dict[str, Any]:
    link = daemon.link
    assert isinstance(link, ReplayLink)
    trace = link.trace
    decisions: list[dict[str, Any]] = []
    if "cdi_decision" in telemetry:
        decision = telemetry["cdi_decision"]
        changes = np.flatnonzero(np.diff(decision, prepend=decision[:1]) != 0)
        decisions = [
            {"t_s": round(float(telemetry["t"][i]), 6), "decision": CLASSES[int(decision[i])]}
            for i in changes
        ]
    summary = daemon.summary()
    return {
        "trace": {
            "file": str(trace_file),
            "frames": frames,
            "setup_frames": trace.setup_frames,
            "cycles": len(trace.cycles),
            "gaps": {
                "tpdo_missing": sum(d.tpdo_missing for d in link.stats.drives),
                "rpdo_missing": sum(link.rpdo_missing),
                "sync_gaps": trace.sync_gaps(),
            },
        },
        "cycles": int(telemetry["t"].size),
        "duration_s": round(int(telemetry["t"].size) * config.period_s, 6),
        "cdi": {"decisions": decisions},
        "reaction": {"mode_changes": daemon.mode_changes},
        "faults": [
            {k: e[k] for k in ("t_s", "fault", "message")}
            for e in daemon.events
            if e.get("kind") == "fault"
        ],
        "loop": summary["loop"],
        **link_summary(link, config),
    }


def print_trace(
    trace_file: Path, config: DaemonConfig, *, limit: int | None = None, out: TextIO | None = None
) -> int:
    """Print every frame of a trace in CANopen terms (``drivers.trace_decode``); returns the
    number of frames printed. Columns: time [s], channel, direction, COB-ID, DLC, data, meaning."""
    messages = read_trace(trace_file)
    decoder = FrameDecoder(link_spec(config))
    out = sys.stdout if out is None else out
    printed = 0
    for msg in messages:
        if limit is not None and printed >= limit:
            break
        direction = "Rx" if msg.is_rx else "Tx"
        data = bytes(msg.data).hex(" ")
        out.write(
            f"{msg.timestamp:14.6f}  {msg.channel!s:>10}  {direction}  "
            f"{msg.arbitration_id:03X}  [{msg.dlc}]  {data:<23}  {decoder.describe(msg)}\n"
        )
        printed += 1
    return printed
