"""Bus traces of lockstep runs (``--can-log``), read back by python-can, and their replay
through the daemon (``safehrc replay``): the same estimates and CDI decisions, bit for bit."""

from __future__ import annotations

import can
import numpy as np
import pytest

from safehrc.cli import main
from safehrc.config import PROJECT_ROOT, load_config
from safehrc.drivers import codec
from safehrc.evaluation.replay import print_trace, replay_trace
from safehrc.evaluation.simulate import run_simulation
from safehrc.sim_plant.scenario import load_scenario

CONFIG = load_config(PROJECT_ROOT / "config/planar3.yaml")
SCENARIO = load_scenario(PROJECT_ROOT / "config/scenarios/trace-replay.yaml", 3, [1, 2, 3])
SIGNALS = (
    "q",
    "dq_hat",
    "tau_c",
    "tau_ext_hat",
    "mode",
    "cdi_prediction",
    "cdi_decision",
    "cdi_confidence",
    "fresh_mask",
)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("traces")
    plain = run_simulation(CONFIG, SCENARIO, None, plots=False)
    trace = folder / "run.blf"
    logged = run_simulation(CONFIG, SCENARIO, None, plots=False, can_log=trace)
    return folder, plain, logged, trace


def test_the_trace_does_not_change_the_run(runs):
    _, plain, logged, _ = runs
    for key in (*SIGNALS, "q_r", "gamma"):
        assert np.array_equal(plain.telemetry[key], logged.telemetry[key]), key
    assert np.array_equal(plain.truth["q"], logged.truth["q"])


def test_every_frame_of_the_cycle_is_in_the_trace(runs):
    _, _, logged, trace = runs
    frames = list(can.BLFReader(str(trace)))
    assert len(frames) == logged.metrics["can_log"]["frames"]
    assert logged.metrics["can_log"]["dropped"] == 0
    first_sync = next(i for i, m in enumerate(frames) if m.arbitration_id == codec.SYNC_COB_ID)
    cycle = frames[first_sync:]
    counters = logged.metrics["frames"]
    syncs = [m for m in cycle if m.arbitration_id == codec.SYNC_COB_ID]
    assert len(syncs) == counters["sync_sent"] and not any(m.is_rx for m in syncs)
    # what the link read in its cycles (frames_in) is what the trace holds as received
    assert sum(m.is_rx for m in cycle) == counters["in"]
    for node in (1, 2, 3):  # one RPDO per drive per SYNC, sent
        rpdos = [m for m in cycle if m.arbitration_id == 0x200 + node]
        assert len(rpdos) == counters["sync_sent"] and not any(m.is_rx for m in rpdos)
    # simulated time: the k-th SYNC at (k − 1) T
    assert [round(m.timestamp - syncs[0].timestamp, 9) for m in syncs[:3]] == [0.0, 0.001, 0.002]


def test_replay_reproduces_the_run_bit_for_bit(runs, tmp_path):
    _, _, logged, trace = runs
    replayed = replay_trace(trace, CONFIG, tmp_path / "replay", plots=False)
    rows = logged.telemetry["t"].size
    assert replayed.telemetry["t"].size >= rows  # the trace holds the stop ramp too
    for key in (*SIGNALS, "t", "q_r"):
        assert np.array_equal(replayed.telemetry[key][:rows], logged.telemetry[key]), key
    decisions = logged.telemetry["cdi_decision"]
    assert len(set(decisions.tolist())) == 3  # free, contact and collision all happened
    run_changes = [c for c in logged.metrics["reaction"]["mode_changes"] if c["to"] != "STOPPING"]
    assert len(run_changes) >= 3  # enabled, and reactions to the contact and the collision
    assert replayed.metrics["reaction"]["mode_changes"][: len(run_changes)] == run_changes
    assert replayed.metrics["trace"]["gaps"] == {
        "tpdo_missing": 0,
        "rpdo_missing": 0,
        "sync_gaps": 0,
    }
    assert (tmp_path / "replay" / "telemetry.npz").is_file()
    assert (tmp_path / "replay" / "metrics.json").is_file()


def _rewrite(src, dst, keep=lambda i, m: m):
    """A trace rewritten through python-can's own writer (``keep`` may drop or change)."""
    with can.Logger(str(dst)) as writer:
        for i, msg in enumerate(can.LogReader(str(src))):
            out = keep(i, msg)
            if out is not None:
                writer.on_message_received(out)


def test_gaps_in_a_trace_are_counted(runs, tmp_path):
    _, _, _, trace = runs
    gappy = tmp_path / "gappy.asc"
    dropped = {"n": 0}

    def drop_some_tpdos(i, msg):
        if msg.arbitration_id == 0x182 and i % 500 == 0:
            dropped["n"] += 1
            return None
        return msg

    _rewrite(trace, gappy, drop_some_tpdos)
    result = replay_trace(gappy, CONFIG, None, plots=False)
    assert dropped["n"] > 0
    assert result.metrics["trace"]["gaps"]["tpdo_missing"] == dropped["n"]


def test_a_trace_of_another_arm_is_refused_in_one_line(runs, tmp_path, capsys):
    _, _, _, trace = runs
    code = main(["replay", str(trace), "--config", str(PROJECT_ROOT / "config/lwr4plus.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "nodes [4, 5, 6, 7]" in err
    other_layout = tmp_path / "other-layout.log"

    def longer_tpdo(i, msg):
        if msg.arbitration_id == 0x181:
            msg.data = bytearray(msg.data) + b"\x00\x00"
            msg.dlc = len(msg.data)
        return msg

    _rewrite(trace, other_layout, longer_tpdo)
    code = main(
        ["replay", str(other_layout), "--config", str(PROJECT_ROOT / "config/planar3.yaml")]
    )
    err = capsys.readouterr().err
    assert code == 2 and "TPDO 0x181 of 6 data bytes" in err and "Traceback" not in err


def test_trace_prints_frames_as_canopen(runs, capsys):
    _, _, _, trace = runs
    assert print_trace(trace, CONFIG, limit=400) == 400
    text = capsys.readouterr().out
    assert "boot-up node 1 (j1)" in text
    assert "SDO request -> node 1 (j1): download 0x6060:00 = 0a" in text  # CST, 10
    assert "NMT START_REMOTE_NODE -> all nodes" in text
    assert "  SYNC\n" in text and "statusword 0x0237 OPERATION ENABLED" in text
    assert " rad" in text and " N·m" in text
