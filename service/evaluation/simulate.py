"""``safehrc sim``: the daemon's full pipeline against the embedded simulated plant, lockstep.

Thin CLI glue, the one place in service/ that imports sim_plant (DESIGN.md). Both ends sit on
an in-process bus — ``lockstep`` (``drivers.lockstep_bus``: frames shared, never copied) by
default, python-can's ``virtual`` on request (the same run, bit for bit: tested) — with the
same codec and drive link as production; the channel names are made unique per run so that
runs in one process never hear each other.
During the drives' SDO setup the plant answers from a background thread; from the first SYNC
on, everything runs in one thread (SYNC → plant.pump() → read), bit-for-bit reproducible.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import os
import secrets
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from safehrc.codes import MODE_NAMES
from safehrc.config import BusConfig, DaemonConfig
from safehrc.drivers.bus import LOCKSTEP, in_process, open_buses
from safehrc.drivers.can_log import CanLog
from safehrc.errors import ConfigError
from safehrc.evaluation.metrics import compute_metrics
from safehrc.evaluation.run_files import write_run
from safehrc.runtime.clock import LockstepClock
from safehrc.runtime.daemon import Daemon
from safehrc.runtime.drives import link_spec
from safehrc.sim_plant.plant import SimulatedPlant
from safehrc.sim_plant.scenario import Scenario
from safehrc.sim_plant.truth import event_records

_run_ids = itertools.count()


@dataclasses.dataclass
class SimResult:
    """A lockstep run's outputs. ``truth`` holds the plant's ground-truth arrays (``sim_plant.
    truth``, with the per-row ``label``) and ``truth["events"]``: the interaction events
    (list of dicts: kind, onset_s, end_s, joints, peak_abs_nm, generator parameters)."""

    metrics: dict[str, Any]
    events: list[dict[str, Any]]
    telemetry: dict[str, Any]
    truth: dict[str, Any]
    wall_s: float
    files: list[Path]


class ScriptedOperator:
    """A scenario's operator commands, sent as an operator would send them over Zenoh: signed
    (HMAC, timestamp, nonce) with a secret made for this run and verified by the daemon's
    ``CommandVerifier`` before they act; the verdict goes into the events."""

    def __init__(self, config: DaemonConfig) -> None:
        from safehrc.telemetry.auth import CommandVerifier
        from safehrc.telemetry.session import key_prefix

        self.prefix = key_prefix(config)
        self.secret = secrets.token_bytes(32)
        commands = config.telemetry.commands
        self.verifier = CommandVerifier(
            self.secret,
            self.prefix,
            max_skew_s=commands.max_skew_s,
            nonce_capacity=commands.nonce_cache,
        )

    def send(self, daemon: Daemon, name: str) -> bool:
        from safehrc.telemetry.auth import sign_command

        envelope = sign_command(self.secret, self.prefix, name)
        verdict = self.verifier.verify(name, json.dumps(envelope).encode())
        daemon.record_event(
            {
                "kind": "command",
                "t_s": round(daemon.t, 6),
                "command": name,
                "accepted": verdict.accepted,
                "reason": verdict.reason,
                "authenticated": "hmac-sha256",
            }
        )
        if verdict.accepted and name == "reset":
            return daemon.operator_reset()
        return False


def sim_config(
    config: DaemonConfig,
    scenario: Scenario,
    transport: BusConfig | None = None,
    *,
    interface: str = LOCKSTEP,
) -> DaemonConfig:
    """The config as the embedded run uses it: lockstep, the scenario's task, and the
    in-process bus ``interface`` (``lockstep`` or ``virtual``) with channel names unique to
    this run — or, given ``transport``, that real bus."""
    loop = dataclasses.replace(config.loop, clock="lockstep")
    task = scenario.task if scenario.task is not None else config.task
    if transport is not None:
        joints = tuple(dataclasses.replace(j, channel=None) for j in config.joints)
        return dataclasses.replace(config, bus=transport, joints=joints, loop=loop, task=task)
    run = f"sim{os.getpid()}-{next(_run_ids)}"
    channels = {ch: f"{run}-{ch}" for ch in config.channels()}
    joints = tuple(
        dataclasses.replace(j, channel=channels[j.channel or config.bus.channel])
        for j in config.joints
    )
    bus = dataclasses.replace(
        config.bus,
        interface=interface,
        channel=channels.get(config.bus.channel, f"{run}-{config.bus.channel}"),
        receive_own_messages=False,  # lockstep needs no SYNC echo: cycles are cut by order
    )
    return dataclasses.replace(config, bus=bus, joints=joints, loop=loop, task=task)


def run_simulation(
    config: DaemonConfig,
    scenario: Scenario,
    out_dir: Path | None,
    *,
    seed: int | None = None,
    plots: bool = True,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    transport: BusConfig | None = None,
    interface: str = LOCKSTEP,
    can_log: Path | None = None,
) -> SimResult:
    """Run a scenario to its end; write the run's files when ``out_dir`` is given.

    ``can_log``: a trace file (``drivers.can_log``: .asc, .blf, .log, .mf4) of every frame the
    daemon's side sends and receives, complete, stamped with the simulated time, under the
    config's channel names; ``metrics["can_log"]`` says how many frames it holds.

    ``transport`` (e.g. socketcan on vcan0) replaces the in-process bus; the run stays
    lockstep, waiting for frames instead of finding them queued. ``interface`` picks the
    in-process bus (``lockstep``, or python-can's ``virtual``): the results are the same.
    """
    if seed is not None:
        scenario = dataclasses.replace(scenario, seed=seed)
    for i, fault in enumerate(scenario.faults):
        if fault.kind == "delay_tpdo":  # lockstep takes a TPDO after its SYNC for its answer
            raise ConfigError(
                scenario.source or "<scenario>",
                f"faults[{i}].kind",
                "a fault lockstep can run (delay_tpdo needs a realtime clock: safehrc plant "
                "+ safehrc run)",
                fault.kind,
            )
    cfg = sim_config(config, scenario, transport, interface=interface)
    period = cfg.period_s
    cycles = scenario.cycles(period)
    wall0 = time.perf_counter()
    wait_s = None if in_process(cfg.bus.interface) else 1.0
    trace = None if can_log is None else CanLog(can_log, period_s=period)
    names = (  # the run's own channel names -> the config's
        {}
        if transport is not None
        else {
            run.channel or cfg.bus.channel: own.channel or config.bus.channel
            for run, own in zip(cfg.joints, config.joints, strict=True)
        }
    )
    with (
        trace or contextlib.nullcontext(),  # closed (flushed) after the buses
        open_buses(link_spec(cfg), receive_own_messages=False) as plant_buses,
        open_buses(link_spec(cfg), can_log=trace, log_names=names) as daemon_buses,
    ):
        plant = SimulatedPlant(cfg, scenario, plant_buses, truth_capacity=cycles + 10)
        clock = LockstepClock(plant, wait_s)
        daemon = Daemon(cfg, daemon_buses, clock, record_capacity=cycles, log=log)
        plant.boot()
        plant.start_background()
        try:
            daemon.configure()
        finally:
            plant.stop_background()
        plant.pump()  # frames the setup left behind, before the first SYNC
        # Cycle k (1-based) handles the encoders latched at t = (k − 1) T.
        operator = {round(c.at_s / period) + 1: c.command for c in scenario.operator}
        channel = ScriptedOperator(cfg)
        daemon.activate()
        loop0 = time.perf_counter()
        for k in range(1, cycles + 1):
            daemon.step()
            command = operator.get(k)
            if command is not None:
                channel.send(daemon, command)
            if progress is not None and (k % 100 == 0 or k == cycles):
                progress(k, cycles)
        loop_wall = time.perf_counter() - loop0
        daemon.shutdown()
        telemetry = daemon.recorder.arrays()
        truth: dict[str, Any] = dict(plant.truth.arrays())
        truth["events"] = event_records(plant.disturbances.events, truth)
        summary = daemon.summary()
    wall = time.perf_counter() - wall0
    metrics = compute_metrics(
        cfg,
        scenario.name,
        telemetry,
        truth,
        summary,
        daemon.mode_changes,
        daemon.events,
        daemon.model,
    )
    metrics["lockstep"] = {  # whole run (setup included) and the cycle loop alone
        "wall_s": round(wall, 3),
        "realtime_factor": round(cycles * period / wall, 2) if wall > 0 else None,
        "loop_wall_s": round(loop_wall, 3),
        "loop_realtime_factor": round(cycles * period / loop_wall, 2) if loop_wall > 0 else None,
    }
    if trace is not None:
        metrics["can_log"] = trace.summary()
    files: list[Path] = []
    if out_dir is not None:
        meta = {
            "scenario": scenario.name,
            "scenario_file": scenario.source,
            "config_file": config.source,
            "period_s": period,
            "seed": scenario.seed,
            "joints": [j.name for j in cfg.joints],
            "modes": list(MODE_NAMES),
            "constraints": dataclasses.asdict(cfg.constraints),  # as the run had them
        }
        files = write_run(out_dir, metrics, daemon.events, telemetry, truth, meta, plots=plots)
    return SimResult(metrics, daemon.events, telemetry, truth, wall, files)
