"""Faults only a realtime clock can show, in process on python-can's virtual bus with the
simulated plant serving from a thread, at 50 Hz (a 20 ms period leaves the normal cycle,
< 1 ms, far from an overrun on a loaded machine: the tests assert behaviour, not timing).

* a compute stall (overrun burst, 1.5 periods of sleep in the estimator): shorter than
  ``overrun_limit`` it is counted and the arm carries on; as long as the limit it is
  ``overrun_streak`` — FAULT and the controlled stop from that cycle on, then zero torque,
  the flight record;
* delayed TPDOs (``delay_tpdo``: a drive that answers SYNCs late): never taken for the
  current reading — the joint takes the observer's prediction — and beyond
  the hold budget ``tpdo_timeout``."""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any

import numpy as np
import pytest

from safehrc.codes import Mode
from safehrc.config import PROJECT_ROOT, DaemonConfig, load_config
from safehrc.drivers.bus import open_buses
from safehrc.runtime import daemon as daemon_module
from safehrc.runtime.clock import RealtimeClock
from safehrc.runtime.daemon import Daemon
from safehrc.runtime.drives import link_spec
from safehrc.sim_plant.plant import SimulatedPlant
from safehrc.sim_plant.scenario import FaultSpec
from tests.support import RATE_HZ, serving_plant, skeleton_scenario, slow_realtime_config

T = 1.0 / RATE_HZ
LIMIT = 5  # overrun_limit
STALL_FROM = 40  # estimator call at which the stall starts (the arm is NOMINAL by then)
MAKE_ESTIMATOR = daemon_module.make_estimator  # the real one (a rerun must not wrap a wrapper)


SPINNING = {"spin_us": 2000.0, "read_poll": True}  # loop.*: busy-wait the wake and the read


@pytest.fixture(autouse=True)
def _plant_thread_gets_the_gil():
    """The plant serves from a thread of this process, and a cycle busy-polling (``SPINNING``)
    holds the GIL it needs for up to the switch interval — 5 ms of the 10 ms read deadline.
    Real drives are other machines: give the plant's thread the GIL as an OS scheduler would
    give it a CPU (with one core busy beside the test, 0–23 of 95 cycles had j1 and j3 late at
    the default interval, none at 0.5 ms)."""
    interval = sys.getswitchinterval()
    sys.setswitchinterval(5e-4)
    yield
    sys.setswitchinterval(interval)


def _config(**loop: Any) -> DaemonConfig:
    config = slow_realtime_config(tpdo_hold_cycles=10, overrun_limit=LIMIT)
    return dataclasses.replace(config, loop=dataclasses.replace(config.loop, **loop))


def _run(
    stall_cycles: int,
    monkeypatch: pytest.MonkeyPatch,
    faults: tuple[FaultSpec, ...] = (),
    **loop: Any,
) -> tuple[Daemon, SimulatedPlant]:
    config = _config(**loop)
    real = MAKE_ESTIMATOR

    class Stalling:
        """The real estimator, asleep for 1.5 periods on ``stall_cycles`` cycles in a row."""

        def __init__(self, inner):
            self.inner = inner
            self.calls = 0

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def _stall(self):
            self.calls += 1
            if STALL_FROM <= self.calls < STALL_FROM + stall_cycles:
                time.sleep(1.5 * T)

        def update(self, q, tau, news=None):
            self._stall()
            self.inner.update(q, tau, news)

        def predict(self, tau):  # a cycle that holds a late TPDO stalls as well
            self._stall()
            return self.inner.predict(tau)

    monkeypatch.setattr(daemon_module, "make_estimator", lambda c, m: Stalling(real(c, m)))
    scenario = skeleton_scenario(3.0, faults=faults)
    with serving_plant(config, scenario) as plant, open_buses(link_spec(config)) as daemon_buses:
        clock = RealtimeClock(
            config.period_s,
            config.loop.read_deadline_us * 1e-6,
            "loop",
            spin_s=config.loop.spin_us * 1e-6,
        )
        daemon = Daemon(config, daemon_buses, clock, record_capacity=1000)
        daemon.configure()
        daemon.activate()
        while daemon.t < 2.0:
            daemon.step()
        daemon.shutdown()
    return daemon, plant


@pytest.mark.parametrize("loop", [{}, SPINNING], ids=["sleeping", "spinning"])
def test_a_short_overrun_burst_is_counted_and_the_arm_carries_on(monkeypatch, loop):
    daemon, _ = _run(LIMIT - 2, monkeypatch, **loop)
    assert [e for e in daemon.events if e["kind"] == "fault"] == []
    assert daemon.stats.overruns >= LIMIT - 2
    assert daemon.stats.max_overrun_streak < LIMIT
    modes = daemon.recorder.arrays()["mode"]
    assert int(modes[-1]) == int(Mode.NOMINAL)


def test_a_burst_as_long_as_the_limit_faults_and_stops_the_arm(monkeypatch):
    daemon, plant = _run(LIMIT + 3, monkeypatch)
    (fault,) = [e for e in daemon.events if e["kind"] == "fault"]
    assert fault["fault"] == "overrun_streak"
    rec = daemon.recorder.arrays()
    t, tau, mode = rec["t"], rec["tau_c"], rec["mode"]
    # within the budget + 1 cycle: the stall starts at the STALL_FROM-th estimated cycle
    first_stalled = t[np.flatnonzero(mode == int(Mode.NOMINAL))[0]] + (STALL_FROM - 1) * T
    assert fault["t_s"] <= first_stalled + LIMIT * T + 1e-9
    after = t > fault["t_s"]
    assert fault["stop"]["controlled"] == [0, 1, 2]  # the master can still act: category 1
    # at rest, or (a machine that stalls the cycle on) after max_time_s: torque off then
    (stop,) = [e for e in daemon.events if e["kind"] == "stop"]
    assert stop["duration_s"] <= daemon.config.supervisor.stop.max_time_s + 1e-9
    assert np.all(tau[t > stop["t_s"]] == 0.0)
    assert after.any() and np.all(mode[after] == int(Mode.FAULT))
    assert len(fault["flight_record"]["t"]) > 0
    assert plant.cycle >= len(t)  # the plant kept answering: the fault is the cycle's own


def _late_tpdo_run(
    monkeypatch: pytest.MonkeyPatch, start: float, loop: dict[str, Any]
) -> tuple[Daemon, SimulatedPlant, int] | None:
    """One run of node 2 answering one SYNC late for 6 cycles from ``start``: the daemon, the
    plant and j2's first late cycle — or None when the machine stalled the plant's thread near
    the delay (j1 or j3 late too), which leaves nothing there to judge."""
    delay = FaultSpec(kind="delay_tpdo", node=2, start_s=start, duration_s=6 * T, cycles=1)
    daemon, plant = _run(0, monkeypatch, (delay,), **loop)
    rec = daemon.recorder.arrays()
    t, fresh = rec["t"], rec["fresh_mask"]
    others = (fresh & 0b101) == 0b101
    near = (t >= start - 3 * T - 1e-9) & (t <= start + 9 * T + 1e-9)
    if not np.all(others[near]):
        return None
    # from the delay's start on: the daemon's slot clock labels the plant's first late SYNC
    # one period early, and an earlier overrun can shift it by a slot
    k0 = int(np.flatnonzero((fresh & 0b010 == 0) & (t >= start - T - 1e-9))[0])
    return daemon, plant, k0


@pytest.mark.parametrize("loop", [{}, SPINNING], ids=["sleeping", "spinning"])
def test_late_tpdos_are_never_the_current_reading(monkeypatch, loop):
    """Node 2 answers one SYNC late for 6 cycles (hold budget 10): its readings are counted
    late and the joint takes the observer's prediction, so the cycle's q stays on the true q;
    then on time.
    The same with the wake and the TPDO wait busy-polled (``loop.spin_us``, ``read_poll``)."""
    # A loaded machine can still stall the plant's thread (the CI run's full suite did, for 3
    # and for 5 cycles of 95): j1 or j3 are late too and those cycles say nothing about node
    # 2's delay. A run where that happened near the delay is run again, twice at most.
    start = 1.0
    for _ in range(3):
        if (run := _late_tpdo_run(monkeypatch, start, loop)) is not None:
            break
    else:
        pytest.fail("the plant's thread stalled near the delay in three runs out of three")
    daemon, plant, k0 = run
    assert [e for e in daemon.events if e["kind"] == "fault"] == []
    rec, truth = daemon.recorder.arrays(), plant.truth.arrays()
    t, fresh = rec["t"], rec["fresh_mask"]
    others = (fresh & 0b101) == 0b101
    settled = t > 0.1
    assert abs(t[k0] - start) <= T + 1e-9
    span = np.zeros(len(t), dtype=bool)
    span[k0 : k0 + 6] = True
    assert np.all(fresh[span] & 0b010 == 0)  # j2 never current inside the span
    assert np.all(fresh[~span & settled & others] == 0b111)  # j2 current outside it
    stalled = int(np.count_nonzero(settled & ~others))
    assert stalled < 0.5 * np.count_nonzero(settled)  # else the run shows little
    j2 = daemon.link.stats.drives[1]
    # every late TPDO is one of the span's, or one of a start-up cycle where j2 was not
    # current (a loaded machine's first cycles; no delay is injected there)
    early = int(np.count_nonzero(~settled & (fresh & 0b010 == 0)))
    late_max = 6 + early if stalled == 0 else len(t)
    assert j2.tpdo_lost == 0 and 6 <= j2.tpdo_late <= late_max, (j2, early, stalled)
    # the cycle's q for j2 against the plant's true q at the same SYNC: predicted, not stale
    rows = np.searchsorted(truth["t"], t[span] - 1e-9)
    err = np.abs(rec["q"][span, 1] - truth["q"][rows, 1])
    step = np.abs(np.diff(truth["q"][:, 1])).max()  # one period of motion at its largest
    assert err.max() < 0.25 * step, (err, step)


def test_tpdos_late_beyond_the_hold_budget_are_a_timeout(monkeypatch):
    start = 1.0
    delay = FaultSpec(kind="delay_tpdo", node=2, start_s=start, duration_s=None, cycles=2)
    daemon, _ = _run(0, monkeypatch, (delay,))
    (fault,) = [e for e in daemon.events if e["kind"] == "fault"]
    assert fault["fault"] == "tpdo_timeout" and "j2" in fault["message"]
    hold = daemon.config.supervisor.tpdo_hold_cycles
    rec = daemon.recorder.arrays()
    k0 = int(np.flatnonzero((rec["fresh_mask"] & 0b010 == 0) & (rec["t"] > 0.1))[0])
    assert abs(fault["t_s"] - (rec["t"][k0] + hold * T)) < 1e-9  # the (budget + 1)-th cycle
    assert np.all(rec["tau_c"][rec["t"] > fault["t_s"], 1] == 0.0)  # j2: its own quick stop
    (stop,) = [e for e in daemon.events if e["kind"] == "stop"]
    assert stop["joints"] == [0, 2] and np.all(rec["tau_c"][rec["t"] > stop["t_s"]] == 0.0)


def test_lockstep_refuses_delayed_tpdos_with_a_config_error(tmp_path):
    from safehrc.errors import ConfigError
    from safehrc.evaluation.simulate import run_simulation

    config = load_config(PROJECT_ROOT / "config/planar3.yaml")
    delay = FaultSpec(kind="delay_tpdo", node=2, start_s=0.1, duration_s=0.01, cycles=1)
    scenario = skeleton_scenario(0.2, faults=(delay,))
    with pytest.raises(ConfigError, match=r"faults\[0\]\.kind: expected a fault lockstep can run"):
        run_simulation(config, scenario, tmp_path, plots=False)
    assert not any(tmp_path.iterdir())  # refused before anything ran
