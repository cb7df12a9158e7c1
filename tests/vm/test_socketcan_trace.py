"""A ``candump -L`` log of vcan0 taken beside a lockstep run over SocketCAN: it parses with
python-can's reader (an independent writer: can-utils) and replays through the daemon to the
run's own estimates and CDI decisions. Run by scripts/vm-test (DESIGN.md, Transports 1)."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import time

import can
import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, BusConfig, load_config
from safehrc.drivers import codec
from safehrc.evaluation.replay import replay_trace
from safehrc.evaluation.simulate import run_simulation
from safehrc.sim_plant.scenario import load_scenario
from tests.support import skip_or_fail, vcan_available

pytestmark = [pytest.mark.vm, pytest.mark.timeout(1200)]

CHANNEL = "vcan0"
CONFIG = load_config(PROJECT_ROOT / "config/planar3.yaml")
VCAN = BusConfig(interface="socketcan", channel=CHANNEL, receive_own_messages=True)


@pytest.fixture(autouse=True)
def _need_vcan():
    if not vcan_available(CHANNEL):
        skip_or_fail(f"{CHANNEL} is not available (run scripts/vm-test)", "SAFEHRC_REQUIRE_VCAN")
    if shutil.which("candump") is None:
        skip_or_fail("candump (can-utils) is not installed", "SAFEHRC_REQUIRE_VCAN")


def test_a_candump_log_beside_the_daemon_parses_and_replays(tmp_path):
    scenario = load_scenario(PROJECT_ROOT / "config/scenarios/trace-replay.yaml", 3, [1, 2, 3])
    scenario = dataclasses.replace(scenario, duration_s=0.4)
    log = tmp_path / "vcan0.log"
    with log.open("w") as fh:
        dump = subprocess.Popen(["candump", "-L", CHANNEL], stdout=fh)
        try:
            time.sleep(0.5)  # candump's socket is bound before the first frame
            run = run_simulation(CONFIG, scenario, None, plots=False, transport=VCAN)
            time.sleep(0.5)
        finally:
            dump.terminate()
            dump.wait(timeout=10)
    frames = list(can.CanutilsLogReader(str(log)))
    counters = run.metrics["frames"]
    syncs = sum(m.arbitration_id == codec.SYNC_COB_ID for m in frames)
    assert syncs == counters["sync_sent"]
    for node in (1, 2, 3):
        assert sum(m.arbitration_id == 0x180 + node for m in frames) == counters["sync_sent"]
    replayed = replay_trace(log, CONFIG, tmp_path / "replay", plots=False)
    assert replayed.metrics["trace"]["gaps"]["tpdo_missing"] == 0
    rows = run.telemetry["t"].size
    for key in ("q", "tau_c", "tau_ext_hat", "cdi_decision"):
        assert np.array_equal(replayed.telemetry[key][:rows], run.telemetry[key]), key
