"""``safehrc plant``: the simulated drives + plant as their own process on real buses.

The plant advances one period per SYNC it receives (plant time = SYNC count × T), whoever
produces the SYNC and however late it comes; it never reads a clock for the dynamics.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from safehrc.config import DaemonConfig
from safehrc.drivers.bus import open_buses
from safehrc.drivers.can_log import CanLog
from safehrc.runtime.drives import link_spec
from safehrc.sim_plant.plant import SimulatedPlant
from safehrc.sim_plant.scenario import Scenario


def run_plant(
    config: DaemonConfig,
    scenario: Scenario,
    stop: threading.Event,
    *,
    duration_s: float | None = None,
    out_dir: Path | None = None,
    log: Callable[[str], None] = print,
    can_log: Path | None = None,
) -> SimulatedPlant:
    """Serve frames until ``stop`` is set or ``duration_s`` of wall time has passed.

    ``can_log``: a trace of the plant's side of every bus (``drivers.can_log``, realtime: a
    writer process of its own; a full ring drops and counts, never delays an answer)."""
    capacity = scenario.cycles(config.period_s) + 10
    if duration_s is not None:
        capacity = max(capacity, int(duration_s / config.period_s) + 1000)
    trace = None if can_log is None else CanLog(can_log)
    with (
        trace or contextlib.nullcontext(),
        open_buses(link_spec(config), receive_own_messages=False, can_log=trace) as buses,
    ):
        plant = SimulatedPlant(config, scenario, buses, truth_capacity=capacity)
        plant.boot()
        log(f"plant: {len(plant.drives)} simulated drives on {', '.join(buses)}")
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set() and (end is None or time.monotonic() < end):
            plant.serve(0.05)
        log(f"plant: {plant.cycle} SYNC periods simulated")
    if trace is not None:
        log(f"plant: can log: {trace.frames} frames to {trace.path}, {trace.dropped} dropped")
        if trace.writer_error is not None:
            log(f"plant: can log: {trace.writer_error}")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = plant.truth.arrays()  # (numpy's stub reads ** as allow_pickle)
        np.savez_compressed(out_dir / "truth.npz", **arrays)
    return plant
