"""A compute stall (overrun burst) in the realtime cycle: shorter than ``overrun_limit`` it is
counted and the arm carries on; as long as the limit it is ``overrun_streak`` — zero torque and
quick stop in that cycle, FAULT, the event with its flight record.

In process, on python-can's virtual bus with the simulated plant serving from a thread, at
50 Hz (a 20 ms period leaves the normal cycle, < 1 ms, far from an overrun on a loaded
machine; the stall is injected as 1.5 periods of sleep in the estimator, so the test asserts
behaviour, not timing)."""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, DaemonConfig, load_config
from safehrc.drivers.bus import open_buses
from safehrc.runtime import daemon as daemon_module
from safehrc.runtime.clock import RealtimeClock
from safehrc.runtime.daemon import Daemon, Mode
from safehrc.sim_plant.plant import SimulatedPlant
from safehrc.sim_plant.scenario import load_scenario

RATE_HZ = 50.0
T = 1.0 / RATE_HZ
LIMIT = 5  # overrun_limit
STALL_FROM = 40  # estimator call at which the stall starts (the arm is NOMINAL by then)
_channels = itertools.count()


def _config() -> DaemonConfig:
    config = load_config(PROJECT_ROOT / "config/planar3.yaml")
    channel = f"safehrc-stall-{next(_channels)}"
    return dataclasses.replace(
        config,
        bus=dataclasses.replace(config.bus, interface="virtual", channel=channel),
        joints=tuple(dataclasses.replace(j, channel=None) for j in config.joints),
        loop=dataclasses.replace(
            config.loop, clock="realtime", rate_hz=RATE_HZ, sync="loop", read_deadline_us=10_000.0
        ),
        supervisor=dataclasses.replace(config.supervisor, tpdo_hold_cycles=10, overrun_limit=LIMIT),
        # gains for a 20 ms period, as the VM's realtime smoke (the ISMO, the super-twisting
        # and the CDI model are designed for T = 1 ms)
        controller=dataclasses.replace(config.controller, kind="pd", kp=4.0, kd=3.0),
        observer=dataclasses.replace(config.observer, kind="finite_difference"),
        cdi=dataclasses.replace(config.cdi, enabled=False),
        constraints=dataclasses.replace(config.constraints, linear=(), cartesian=()),
    )


def _run(stall_cycles: int, monkeypatch: pytest.MonkeyPatch) -> tuple[Daemon, SimulatedPlant]:
    config = _config()
    real = daemon_module.make_estimator

    class Stalling:
        """The real estimator, asleep for 1.5 periods on ``stall_cycles`` calls in a row."""

        def __init__(self, inner):
            self.inner = inner
            self.calls = 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def update(self, q, tau):
            self.calls += 1
            if STALL_FROM <= self.calls < STALL_FROM + stall_cycles:
                time.sleep(1.5 * T)
            self.inner.update(q, tau)

    monkeypatch.setattr(daemon_module, "make_estimator", lambda c, m: Stalling(real(c, m)))
    scenario = load_scenario(PROJECT_ROOT / "config/scenarios/skeleton-faults.yaml", 3, [1, 2, 3])
    scenario = dataclasses.replace(scenario, duration_s=3.0, faults=())
    with (
        open_buses(config, receive_own_messages=False) as plant_buses,
        open_buses(config) as daemon_buses,
    ):
        plant = SimulatedPlant(config, scenario, plant_buses, truth_capacity=1000)
        plant.boot()
        plant.start_background()
        try:
            clock = RealtimeClock(config.period_s, config.loop.read_deadline_us * 1e-6, "loop")
            daemon = Daemon(config, daemon_buses, clock, record_capacity=1000)
            daemon.configure()
            daemon.activate()
            while daemon.t < 2.0:
                daemon.step()
            daemon.shutdown()
        finally:
            plant.stop_background()
    return daemon, plant


def test_a_short_overrun_burst_is_counted_and_the_arm_carries_on(monkeypatch):
    daemon, _ = _run(LIMIT - 2, monkeypatch)
    assert [e for e in daemon.events if e["kind"] == "fault"] == []
    assert daemon.stats.overruns >= LIMIT - 2
    assert daemon.stats.max_overrun_streak < LIMIT
    modes = daemon.recorder.arrays()["mode"]
    assert int(modes[-1]) == int(Mode.NOMINAL)


def test_a_burst_as_long_as_the_limit_faults_with_zero_torque(monkeypatch):
    daemon, plant = _run(LIMIT + 3, monkeypatch)
    (fault,) = [e for e in daemon.events if e["kind"] == "fault"]
    assert fault["fault"] == "overrun_streak"
    rec = daemon.recorder.arrays()
    t, tau, mode = rec["t"], rec["tau_c"], rec["mode"]
    # within the budget + 1 cycle: the stall starts at the STALL_FROM-th estimated cycle
    first_stalled = t[np.flatnonzero(mode == int(Mode.NOMINAL))[0]] + (STALL_FROM - 1) * T
    assert fault["t_s"] <= first_stalled + LIMIT * T + 1e-9
    after = t > fault["t_s"]
    assert after.any() and np.all(tau[after] == 0.0)
    assert np.all(mode[after] == int(Mode.FAULT))
    assert len(fault["flight_record"]["t"]) > 0
    assert plant.cycle >= len(t)  # the plant kept answering: the fault is the cycle's own
