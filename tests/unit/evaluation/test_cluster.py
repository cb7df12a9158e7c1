"""Runs mapped over a Dask cluster: submission order, identical data sets whatever computes
them, worker identity checked before any run, one-line errors without Dask."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from safehrc import cli
from safehrc.config import load_config
from safehrc.evaluation import cluster
from safehrc.evaluation.cdi_streams import build_dataset

CONFIG = Path(__file__).resolve().parents[3] / "config" / "planar3.yaml"

distributed = pytest.importorskip("distributed")


def _slow_first(i: int) -> int:
    """The earlier the task, the later it finishes."""
    time.sleep(0.3 * (3 - i))
    return i * i


def test_results_come_in_submission_order_whatever_finishes_first() -> None:
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers lack tests/
    seen: list[tuple[int, int, int]] = []
    try:
        out = cluster.map_runs(
            _slow_first,
            [0, 1, 2, 3],
            where="local",
            jobs=2,
            simulated_s=lambda _t: 10.0,
            on_result=lambda i, r, p: seen.append((i, r, p.done)),
        )
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert out == [0, 1, 4, 9]
    assert [done for _i, _r, done in seen] == [1, 2, 3, 4]
    assert sorted(i for i, _r, _d in seen) == [0, 1, 2, 3]
    assert [i for i, _r, _d in seen] != [0, 1, 2, 3]  # completion order is not submission's


def _same_dataset(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        if key == "meta":
            assert json.loads(str(a[key])) == json.loads(str(b[key]))
        else:
            assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, key
            assert a[key].tobytes() == b[key].tobytes(), key


def test_dataset_is_byte_identical_in_process_pool_and_local_clusters() -> None:
    config = load_config(CONFIG)
    kwargs: dict[str, Any] = {"seed": 3, "runs": 2, "run_s": 8.0, "rate_per_min": 40.0}
    inline = build_dataset(config, where="inline", **kwargs)
    assert np.count_nonzero(inline["label"] != 2) > 0  # events were cut: a real comparison
    for where, jobs in (("pool", 2), ("local", 1), ("local", 2)):
        _same_dataset(inline, build_dataset(config, where=where, jobs=jobs, **kwargs))


def test_the_data_set_file_is_the_same_bytes_in_process_and_on_a_cluster(tmp_path) -> None:
    from safehrc.cli import main

    files = []
    builds = (("inline", ["--jobs", "1"]), ("local", ["--cluster", "local", "--jobs", "2"]))
    for name, where in builds:
        out = tmp_path / f"{name}.npz"
        args = ["train", "dataset", "--config", str(CONFIG), "--runs", "2", "--run-s", "8"]
        assert main([*args, "--seed", "3", "--quiet", "--out", str(out), *where]) == 0
        files.append(out.read_bytes())
    assert files[0] == files[1]


def test_bench_cdi_records_are_identical_on_a_local_cluster() -> None:
    from safehrc.bench.cdi import _record_job, report_only
    from safehrc.evaluation.cdi_streams import eval_scenarios

    config = report_only(load_config(CONFIG))
    scenarios = eval_scenarios(config, seed=20_000, minutes=0.2, run_s=6.0)
    tasks = [("held_out", config, s) for s in scenarios]
    inline = cluster.map_runs(_record_job, tasks, where="inline")
    local = cluster.map_runs(_record_job, tasks, where="local", jobs=2, config=config)
    assert len(inline) == len(local) == 2
    for a, b in zip(inline, local, strict=True):
        assert a["name"] == b["name"] and a["events"] == b["events"]
        for key in ("t", "decision", "residual"):
            assert np.asarray(a[key]).tobytes() == np.asarray(b[key]).tobytes(), key


class _FakeClient:
    """A client whose one worker reports ``identity``; any run fails the test."""

    def __init__(self, identity: dict[str, Any]) -> None:
        self.identity = identity

    def run(self, fn: Any, *args: Any) -> dict[str, Any]:
        assert fn is cluster.worker_identity
        return {"tcp://10.0.0.7:40000": self.identity}

    def map(self, *args: Any, **kwargs: Any) -> Any:
        raise AssertionError("no run before the workers are checked")


def test_a_worker_with_other_sources_or_a_missing_file_is_refused() -> None:
    config = load_config(CONFIG)
    mine = cluster.worker_identity(config)
    assert mine["safehrc"] and len(mine["sources"]) == 64 and mine["drives.dcf"]
    cluster.check_workers(_FakeClient(dict(mine)), config, "tcp://h:8786")
    with pytest.raises(Exception, match=r"worker tcp://10\.0\.0\.7:40000.*sources"):
        cluster.check_workers(_FakeClient({**mine, "sources": "0" * 64}), config, "tcp://h:8786")
    with pytest.raises(Exception, match=r"drives\.dcf.*missing"):
        cluster.check_workers(_FakeClient({**mine, "drives.dcf": None}), config, "tcp://h:8786")
    with pytest.raises(Exception, match="safehrc"):
        cluster.check_workers(_FakeClient({**mine, "safehrc": "0.0.1"}), config, "tcp://h:8786")


def test_cluster_option_errors_are_one_line_exit_2(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = str(tmp_path / "d.npz")
    base = ["train", "dataset", "--config", str(CONFIG), "--runs", "1", "--out", out]
    with pytest.raises(SystemExit) as exc:
        cli.main([*base, "--cluster", "http://h:8786"])
    assert exc.value.code == 2 and "tcp://HOST:PORT" in capsys.readouterr().err
    monkeypatch.setattr(cluster, "dask_available", lambda: False)
    assert cli.main([*base, "--cluster", "local"]) == 2
    err = capsys.readouterr().err.strip()
    assert "pip install 'safehrc[cluster]'" in err and "\n" not in err
    assert not Path(out).exists()
    # without --cluster and without Dask: the process pool, the same runs
    assert cluster.resolve_where(None, 2) == "pool" and cluster.resolve_where(None, 1) == "inline"
    assert cluster.resolve_where("pool", 2) == "pool"  # asked for: no Dask needed


def test_an_unreachable_scheduler_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(Exception, match="reachable Dask scheduler"):
        cluster.map_runs(abs, [1, 2], where="tcp://127.0.0.1:9")


def test_the_daemon_does_not_import_dask() -> None:
    import subprocess

    code = (
        "import sys, safehrc.cli, safehrc.runtime.daemon, safehrc.drivers.bus;"
        "sys.exit(any(m == 'dask' or m.startswith(('dask.', 'distributed')) for m in sys.modules))"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_bench_cdi_takes_jobs_and_cluster(monkeypatch: pytest.MonkeyPatch) -> None:
    from safehrc.bench import cdi

    seen: dict[str, Any] = {}
    monkeypatch.setattr(cdi, "bench_cdi", lambda _config, **kw: seen.update(kw) or {})
    argv = ["bench", "cdi", "--config", str(CONFIG), "--jobs", "3"]
    assert cli.main([*argv, "--cluster", "tcp://127.0.0.1:8786"]) == 0
    assert seen["jobs"] == 3 and seen["cluster"] == "tcp://127.0.0.1:8786"
    assert cli.main(["bench", "cdi", "--config", str(CONFIG), "--jobs", "0"]) == 2
