"""``safehrc run``: the realtime daemon on real buses, until a signal or a duration.

Stopping: the first SIGTERM/SIGINT sets ``stop`` and the daemon ramps torque to zero, disables
the drives and exits 0; any exception in the cycle (including a second signal) first commands
zero torque and quick stop on every drive, then propagates.

systemd (``Type=notify``, safehrc/runtime/notify.py; no-ops without ``$NOTIFY_SOCKET``):
``READY=1`` the first time the cycle reaches NOMINAL (ACTIVE with every drive in OPERATION
ENABLED), or FAULT if that comes first — the daemon is up and commanding the safe state, so
systemd must not time the start out and restart it into the same fault. ``STATUS=`` at every
mode change (``"NOMINAL, cycle 12345"``). ``WATCHDOG=1`` is paced from each completed cycle,
FAULT included: the watchdog guards the cycle's liveness, not the arm's state. ``STOPPING=1``
before the shutdown ramp (after the emergency stop on an exception).

Latch (``latch_file``, ``safehrc run --latch-file``; runtime/latch.py): a STOPPED or FAULT,
or a run that never stopped cleanly, brings the next start up in FAULT (``restart_latched``)
until an operator reset — a crash or a watchdog kill followed by ``Restart=on-failure`` does not
put the arm back into its task by itself.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from safehrc.codes import FaultKind, Mode
from safehrc.config import DaemonConfig
from safehrc.drivers.bus import open_buses
from safehrc.drivers.can_log import CanLog
from safehrc.runtime.clock import RealtimeClock
from safehrc.runtime.daemon import Daemon
from safehrc.runtime.drives import link_spec
from safehrc.runtime.latch import LATCHED_STATES, Latch, describe
from safehrc.runtime.notify import Notifier, WatchdogPacer
from safehrc.runtime.realtime import apply_realtime, reset_scheduler, restore_gc
from safehrc.runtime.supervisor import Fault

FLIGHT_RECORDER_CYCLES = 2000
"""Cycles the ring keeps at least (more when ``telemetry.ring_capacity`` asks: the telemetry
thread reads it); ``--out DIR`` writes them to DIR/flight.npz at exit (the recorder's signals,
as ``safehrc sim`` writes telemetry.npz, the stop ramp included) — what the cycle saw before
it stopped."""
RSS_WARMUP_S = 10.0
"""RSS is sampled at activation, after this much of the cycle (allocations of the first
cycles: histograms, caches) and at the end; growth = end − warm (``bench soak``)."""


class Telemetry(Protocol):
    """What the realtime daemon's process does with its telemetry (``safehrc.telemetry``)."""

    def attach(self, daemon: Daemon) -> None: ...
    def start(self) -> None: ...
    def stop(self, timeout_s: float = ...) -> None: ...
    def stats(self) -> dict[str, Any]: ...
    def __enter__(self) -> Any: ...
    def __exit__(self, *exc: object) -> None: ...


class NullTelemetry:
    """Telemetry off: every call is a no-op."""

    def attach(self, daemon: Daemon) -> None:
        pass

    def start(self) -> None:
        pass

    def stop(self, timeout_s: float = 0.0) -> None:
        pass

    def stats(self) -> dict[str, Any]:
        return {"enabled": False}

    def __enter__(self) -> NullTelemetry:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def run_daemon(
    config: DaemonConfig,
    stop: threading.Event,
    *,
    duration_s: float | None = None,
    out_dir: Path | None = None,
    log: Callable[[str], None] = print,
    latch_file: Path | None = None,
    telemetry: Telemetry | None = None,
    can_log: Path | None = None,
) -> dict[str, Any]:
    """Configure, activate, cycle until stopped, shut down; returns the daemon's summary.

    ``telemetry`` (``safehrc.telemetry.telemetry_service``; none by default) is attached to
    the daemon, started before the realtime setup and stopped after the shutdown.
    ``can_log``: a trace of every frame on every bus (``drivers.can_log``), written by a process
    of its own off the cycle; frames a full ring dropped and the writer's error, if any, are in
    ``summary["can_log"]``."""
    Latch(latch_file).check()  # before any bus: a latch that cannot be kept is bad input
    latch = Latch(latch_file, background=True)  # no fsync in the cycle's thread
    left = latch.previous()  # before anything moves: what the last run left
    try:
        return _run(
            config,
            stop,
            duration_s,
            out_dir,
            log,
            latch,
            left,
            telemetry or NullTelemetry(),
            can_log,
        )
    finally:
        latch.close()
        for error in latch.errors:
            log(f"latch file not written: {error}")


def _run(
    config: DaemonConfig,
    stop: threading.Event,
    duration_s: float | None,
    out_dir: Path | None,
    log: Callable[[str], None],
    latch: Latch,
    left: dict[str, Any] | None,
    telemetry: Telemetry,
    can_log: Path | None = None,
) -> dict[str, Any]:
    duration = duration_s if duration_s is not None else config.loop.duration_s
    notifier = Notifier()
    pacer = WatchdogPacer(notifier)
    loop = config.loop
    clock = RealtimeClock(
        config.period_s, loop.read_deadline_us * 1e-6, loop.sync, spin_s=loop.spin_us * 1e-6
    )
    trace = None if can_log is None else CanLog(can_log)
    with (
        trace or contextlib.nullcontext(),  # closed (flushed) after the buses
        open_buses(link_spec(config), can_log=trace) as buses,
        telemetry,
    ):
        # the telemetry thread reads the flight recorder: it may fall ring_capacity behind
        capacity = FLIGHT_RECORDER_CYCLES
        if config.telemetry.enabled:
            capacity = max(capacity, config.telemetry.ring_capacity)
        daemon = Daemon(config, buses, clock, record_capacity=capacity, ring=True, log=log)
        telemetry.attach(daemon)
        telemetry.start()  # before realtime setup: its thread and Zenoh's stay SCHED_OTHER
        daemon.configure()
        for report in apply_realtime(config.realtime):
            log(f"realtime {report.setting}: {'ok' if report.ok else 'REFUSED'} ({report.detail})")
        notifier.status(f"{daemon.mode.name}, activating")
        daemon.activate()
        if left is not None:
            daemon.latch_fault(Fault(FaultKind.RESTART_LATCHED, describe(left)))
            latch.latched("FAULT", "restart_latched", describe(left))
        else:
            latch.running()
        mode = daemon.mode
        ready = False
        first_slot = clock.next_deadline  # the first cycle's deadline (set by activate)
        rss = {"activated_kb": rss_kb()}
        warm_cycles = round(RSS_WARMUP_S / config.period_s)
        try:
            while not stop.is_set() and (duration is None or daemon.t < duration):
                daemon.step()
                pacer.tick()
                if daemon.link.cycle == warm_cycles:  # once: RSS after the warm-up
                    rss["warm_kb"] = rss_kb()
                if daemon.mode is not mode:
                    _persist(latch, daemon, mode)
                    mode = daemon.mode
                    notifier.status(f"{mode.name}, cycle {daemon.link.cycle}")
                    if not ready and mode in (Mode.NOMINAL, Mode.FAULT):
                        notifier.ready()
                        ready = True
        except BaseException as exc:
            daemon.emergency_stop()  # safe state first, then tell systemd
            notifier.stopping()
            if not isinstance(exc, KeyboardInterrupt):  # a second signal is an operator's stop
                latch.latched(Mode.FAULT.name, FaultKind.CRASH, f"{type(exc).__name__}: {exc}")
            raise
        finally:
            reset_scheduler()
            restore_gc()
        # Drift: the slots the cycle ran or skipped against the time that passed since its
        # first deadline (bench soak); the stop ramp's cycles come after and are not in it.
        timing = {
            "slots": daemon.link.cycle + daemon.stats.skipped_slots,
            "elapsed_slots": (time.monotonic() - first_slot) / config.period_s,
        }
        rss["end_kb"] = rss_kb()
        mode_at_stop = daemon.mode.name
        notifier.stopping()
        notifier.status(f"STOPPING from {mode_at_stop}, cycle {daemon.link.cycle}")
        daemon.shutdown()
        if mode_at_stop not in LATCHED_STATES:
            latch.clear()  # else it stays: a stop clears nothing
        summary = daemon.summary()
        summary["mode"] = mode_at_stop  # what the cycle was doing when asked to stop
        summary["timing"] = timing
        summary["rss"] = rss
        summary["events"] = len(daemon.events)
        summary["faults"] = [
            {k: e[k] for k in ("t_s", "fault", "message")}
            for e in daemon.events
            if e.get("kind") == "fault"
        ]
    notifier.close()
    summary["telemetry"] = telemetry.stats()  # after the with: final counts, session closed
    if trace is not None:
        summary["can_log"] = trace.summary()
        log(f"can log: {trace.frames} frames to {trace.path}, {trace.dropped} dropped")
        if trace.writer_error is not None:
            log(f"can log: {trace.writer_error}")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        with (out_dir / "events.jsonl").open("w") as fh:
            for event in daemon.events:
                fh.write(json.dumps(event, separators=(",", ":")) + "\n")
        arrays: dict[str, Any] = daemon.recorder.arrays()  # (numpy's stub reads ** as allow_pickle)
        np.savez_compressed(out_dir / "flight.npz", **arrays)
    return summary


def _persist(latch: Latch, daemon: Daemon, before: Mode) -> None:
    """The latch file after a mode change (at mode changes only, never per cycle)."""
    now = daemon.mode
    if now.name in LATCHED_STATES:
        # the fault that entered FAULT was reported at the end of that cycle: the newest one
        fault = next((e for e in reversed(daemon.events) if e.get("kind") == "fault"), None)
        if now is not Mode.FAULT or fault is None:
            latch.latched(now.name, None, "")
        else:
            latch.latched(now.name, fault["fault"], fault["message"])
    elif before.name in LATCHED_STATES:
        latch.running()  # an accepted reset


def rss_kb() -> int:
    """Resident set size of this process [KiB] (/proc/self/statm; 0 where there is none)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            resident_pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return resident_pages * os.sysconf("SC_PAGE_SIZE") // 1024
