"""Independent lockstep runs mapped over workers, results in submission order.

``map_runs(fn, tasks, where=…)`` returns ``[fn(t) for t in tasks]`` whoever computes them:

* ``inline`` — this process, one task after the other;
* ``pool`` — a ``multiprocessing`` spawn pool of ``jobs`` processes on this machine;
* ``local`` — a Dask ``LocalCluster`` of ``jobs`` single-threaded worker processes on
  127.0.0.1;
* ``tcp://HOST:PORT`` — the workers of a Dask scheduler the user runs (``dask scheduler``,
  ``dask worker``); ``jobs`` does not apply.

Every run is a pure function of its task (config, scenario, seed), so where and in which order
the runs finish changes nothing: results are placed by submission index. Dask is the optional
extra ``safehrc[cluster]``: it is imported here only, inside the functions that need it, so the
daemon never loads it. Before any run, every Dask worker is asked for its identity
(``worker_identity``: package version, a fingerprint of the package's sources, the numeric
libraries' versions, the sha256 of the files the config names): a worker that would compute
other numbers is refused with one line instead of a data set that silently differs.
"""

from __future__ import annotations

import hashlib
import importlib.util
import platform
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from safehrc import source_fingerprint
from safehrc.errors import ConfigError

if TYPE_CHECKING:
    from safehrc.config import DaemonConfig

T = TypeVar("T")
R = TypeVar("R")

LOCAL = "local"
INSTALL_HINT = "pip install 'safehrc[cluster]'"
WORKER_WAIT_S = 60.0
"""How long a ``tcp://`` run waits for the scheduler's first worker before giving up."""

_LIBRARIES = ("numpy", "numba", "pin", "scikit-learn")
"""Distributions whose version can change a run's floating-point results."""


POOL = "pool"


def cluster_option(text: str) -> str:
    """argparse type of ``--cluster``: ``local``, ``pool`` (this machine's process pool, no
    Dask) or ``tcp://HOST:PORT`` (else a usage error)."""
    import argparse

    if text in (LOCAL, POOL):
        return text
    host, sep, port = text.removeprefix("tcp://").rpartition(":")
    if not text.startswith("tcp://") or not sep or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected local, pool or tcp://HOST:PORT, got {text!r}")
    return text


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported (the ``cluster`` extra is installed)."""
    return importlib.util.find_spec("distributed") is not None


def resolve_where(cluster: str | None, jobs: int) -> str:
    """Where ``map_runs`` runs for a command line's ``--cluster`` (None: not given).

    Not given: a LocalCluster of ``jobs`` workers when Dask is installed, else today's
    multiprocessing pool; one job runs in this process either way (no worker to start).
    Given without Dask installed: ConfigError naming the install command (exit 2)."""
    if cluster is None:
        if jobs <= 1:
            return "inline"
        return LOCAL if dask_available() else POOL
    if cluster == POOL:
        return POOL
    if not dask_available():
        raise ConfigError(
            "--cluster", "", f"Dask's distributed scheduler installed ({INSTALL_HINT})", cluster
        )
    return cluster


@dataclass(frozen=True)
class Progress:
    """How far a ``map_runs`` call is: runs done of ``total``, simulated and wall seconds."""

    done: int
    total: int
    simulated_s: float
    total_simulated_s: float
    wall_s: float

    def line(self) -> str:
        rate = self.simulated_s / max(self.wall_s, 1e-9)
        return (
            f"{self.done}/{self.total} runs, {self.simulated_s:.0f}/"
            f"{self.total_simulated_s:.0f} simulated s, {rate:.2f} simulated s per wall s"
        )


def map_runs(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    where: str = "inline",
    jobs: int = 1,
    simulated_s: Callable[[T], float] = lambda _t: 0.0,
    on_result: Callable[[int, R, Progress], None] | None = None,
    config: DaemonConfig | None = None,
    label: str = "runs",
) -> list[R]:
    """``[fn(t) for t in tasks]``, computed ``where`` (module docstring), in task order.

    :param fn: a module-level (picklable) pure function of one task.
    :param simulated_s: a task's simulated duration [s], for the progress figures.
    :param on_result: called as each run finishes (completion order) with its index, result
        and the progress so far.
    :param config: the config the tasks carry: its files are checked on every Dask worker.
    :raises ConfigError: a scheduler that cannot be reached or has no worker, or a worker
        with another package, library version or config file (before any run).
    """
    wall0 = time.perf_counter()
    durations = [float(simulated_s(t)) for t in tasks]
    total_s = sum(durations)
    results: list[Any] = [None] * len(tasks)
    done_s = 0.0

    def finished(index: int, result: R, done: int) -> None:
        nonlocal done_s
        results[index] = result
        done_s += durations[index]
        if on_result is not None:
            progress = Progress(done, len(tasks), done_s, total_s, time.perf_counter() - wall0)
            on_result(index, result, progress)

    if where == "inline" or not tasks:
        for i, task in enumerate(tasks):
            finished(i, fn(task), i + 1)
    elif where == "pool":
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(max(1, min(jobs, len(tasks)))) as pool:
            for i, result in enumerate(pool.imap(fn, tasks)):
                finished(i, result, i + 1)
    else:
        _map_dask(fn, tasks, where, jobs, config, label, finished)
    return results


def _map_dask(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    where: str,
    jobs: int,
    config: DaemonConfig | None,
    label: str,
    finished: Callable[[int, R, int], None],
) -> None:
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(
            "--cluster", "", f"Dask's distributed scheduler installed ({INSTALL_HINT})", where
        ) from None
    cluster = None
    try:
        if where == LOCAL:
            # the workers' statistical profiler samples the run's thread (GIL) 100 times a
            # second: off, so a worker computes as fast as a pool process
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                cluster = LocalCluster(
                    n_workers=max(1, min(jobs, len(tasks))),
                    threads_per_worker=1,  # a run is one Python thread: one per process
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    memory_limit=0,  # as the pool: a long 7-DoF run is never restarted for size
                )
            client = Client(cluster)
        else:
            try:
                client = Client(where, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError("--cluster", "", "a reachable Dask scheduler", str(exc)) from None
        with client:
            if where != LOCAL:
                try:
                    client.wait_for_workers(1, timeout=WORKER_WAIT_S)
                except TimeoutError:
                    raise ConfigError(
                        "--cluster", "", "a scheduler with at least one worker", where
                    ) from None
            check_workers(client, config, where)
            token = uuid.uuid4().hex[:8]
            keys = [f"safehrc-{label}-{token}-{i}" for i in range(len(tasks))]
            futures = client.map(fn, tasks, key=keys, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for done, future in enumerate(as_completed(futures), start=1):
                finished(index[future.key], future.result(), done)
                future.release()
    finally:
        if cluster is not None:
            cluster.close()


# -- workers' identity ------------------------------------------------------------------------


def config_files(config: DaemonConfig | None) -> dict[str, str]:
    """The files a run of ``config`` reads, by config key: key → the path as written (a
    worker resolves it as its own runs will, ``DaemonConfig.resolve``)."""
    if config is None:
        return {}
    files = {"drives.dcf": config.drives.dcf}
    urdf = getattr(config.robot, "urdf", None)
    if urdf:
        files["robot.urdf"] = urdf
    if config.cdi.enabled:
        files["cdi.model"] = config.cdi.model
    return files


def worker_identity(config: DaemonConfig | None = None) -> dict[str, Any]:
    """What makes a worker's runs this process's runs: versions, the package's source
    fingerprint, and the sha256 of each file ``config`` names (None: missing)."""
    identity: dict[str, Any] = {
        "safehrc": _version("safehrc"),
        "sources": source_fingerprint(),
        "python": platform.python_version(),
    }
    for name in _LIBRARIES:
        identity[name] = _version(name)
    for key, relative in config_files(config).items():
        path = config.resolve(relative) if config is not None else Path(relative)
        identity[key] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return identity


def check_workers(client: Any, config: DaemonConfig | None, where: str) -> None:
    """ConfigError naming the first worker whose identity is not this process's."""
    mine = worker_identity(config)
    theirs: dict[str, dict[str, Any]] = client.run(worker_identity, config)
    for address, identity in sorted(theirs.items()):
        for key, value in mine.items():
            got = identity.get(key)
            if got == value:
                continue
            if key in config_files(config) and got is None:
                expected = f"the file {key} names on every worker"
                raise ConfigError(where, f"worker {address}", expected, "missing")
            raise ConfigError(
                where, f"worker {address}", f"{key} {str(value)[:16]} as here", str(got)[:16]
            )


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None
