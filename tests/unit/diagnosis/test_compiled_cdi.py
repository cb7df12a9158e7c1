"""The compiled CDI cycle (``OnlineCdi`` backend "jit") = the reference (backend "numpy") bit
for bit (NaN's sign aside, ``_bits``), state included, on the τ̂_d of a lockstep run; no
overflow warning; nothing allocated per cycle; no kernel compiled after construction."""

from __future__ import annotations

import dataclasses
import math
import tracemalloc
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from safehrc.codes import FREE
from safehrc.config import PROJECT_ROOT, CdiConfig, load_config
from safehrc.diagnosis import kernels
from safehrc.diagnosis.classifier import read_npz, write_npz
from safehrc.diagnosis.compiled import CompiledDiagnoser
from safehrc.diagnosis.diagnoser import DiagnoserModel, OnlineDiagnoser
from safehrc.diagnosis.online import OnlineCdi

CONFIG = load_config(PROJECT_ROOT / "config/planar3.yaml")
MODEL = CONFIG.resolve(CONFIG.cdi.model)
Step = np.ndarray | None  # a sample of τ̂_d, or None for an operator reset


@pytest.fixture(scope="module")
def lockstep_steps() -> list[Step]:
    """What the daemon's CDI was fed in the showcase (lockstep: a contact, a collision that
    stops the arm, an operator reset, free motion), then samples far beyond any arm's τ̂_d
    (finite ones whose logistic overflows, inf, NaN), another reset and quiet samples."""
    from safehrc.evaluation.simulate import run_simulation
    from safehrc.sim_plant.scenario import load_scenario

    steps: list[Step] = []
    update, reset = OnlineCdi.update, OnlineCdi.reset

    def recording_update(self: OnlineCdi, tau_ext_hat: np.ndarray) -> int:
        steps.append(np.array(tau_ext_hat, dtype=np.float64))
        return update(self, tau_ext_hat)

    def recording_reset(self: OnlineCdi) -> None:
        steps.append(None)
        reset(self)

    scenario = load_scenario(
        PROJECT_ROOT / "config/scenarios/showcase.yaml",
        CONFIG.dof,
        [j.node_id for j in CONFIG.joints],
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(OnlineCdi, "update", recording_update)
        mp.setattr(OnlineCdi, "reset", recording_reset)
        run_simulation(CONFIG, scenario, None, plots=False)
    assert sum(s is None for s in steps) >= 1 and len(steps) > 10_000
    rng = np.random.default_rng(7)
    for magnitude in (30.0, 1e3, 1e6, 1e150):
        for k in range(400):
            steps.append(magnitude * math.sin(k / 9.0) * (1.0 + 0.1 * rng.standard_normal(3)))
    steps += [np.array([np.inf, 0.0, -1.0]), np.array([0.0, np.nan, 0.0])]
    steps += [0.1 * rng.standard_normal(3) for _ in range(400)]
    steps.append(None)
    steps += [3.0 * rng.standard_normal(3) for _ in range(700)]
    return steps


def _bits(value: Any) -> bytes:
    """The bits of a float or array, every NaN as one NaN: −0.0 ≠ 0.0, but the sign of a NaN
    is not compared (the kernels' np.dot is scipy's OpenBLAS build, numpy's is its own: the
    same finite bits, not always the same NaN sign where τ̂_d was not finite)."""
    a = np.atleast_1d(np.array(value))
    flat = a.view(np.float64) if a.dtype == np.complex128 else a.astype(np.float64)
    flat[np.isnan(flat)] = np.nan
    return flat.tobytes()


def _diagnoser_state(d: OnlineDiagnoser | CompiledDiagnoser) -> tuple[Any, ...]:
    if isinstance(d, CompiledDiagnoser):
        it, s = d.ints, d.s
        ring = it[kernels.D_RING : kernels.D_RING + s].tolist()
        series = it[kernels.D_RING + s : kernels.D_RING + 2 * s].tolist()
        counters = [int(it[j]) for j in (kernels.D_POS, kernels.D_FREE_RUN, kernels.D_RUN)]
    else:
        ring, series = list(d._ring), list(d._series)
        counters = [d._pos, d._free_run, d._run_cycles]
    return (
        ring,
        series,
        counters,
        d.decision,
        _bits(d.confidence),
        _bits(d.bias_ms),
        _bits(d.posterior),
    )


def _state(cdi: OnlineCdi) -> dict[str, Any]:
    """Everything a cycle leaves behind, outputs and state."""
    f, fwd = cdi.features, cdi.forward
    return {
        "prediction": cdi.prediction,
        "decision": cdi.decision,
        "confidence": _bits(cdi.confidence),
        "bias_ms": _bits(cdi.bias_ms),
        "gated": cdi.gated,
        "invalid_input": cdi.invalid_input,
        "proba": _bits(cdi.proba),
        "features.counters": f._counters.tolist(),
        "features.ring": _bits(f._ring),
        "features.ordered": _bits(f._ordered),
        "features.spectrum": _bits(f._c),
        "features.table": _bits(f._table),
        "features.values": _bits(f.values),
        "forward.hidden": [_bits(h) for h in fwd._h],
        "forward.p": _bits(fwd.p),
        "diagnoser": _diagnoser_state(cdi.diagnoser),
    }


def _drive(jit: OnlineCdi, ref: OnlineCdi, steps: list[Step]) -> Iterator[int]:
    """Both through the same steps, the compiled one with every warning an error; asserts
    the same result and state after each step and yields the count of the reference's
    hidden units that are exactly 0 — a logistic unit is 0 only where e^{−h} overflowed."""
    for k, x in enumerate(steps):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            a = jit.reset() if x is None else jit.update(x)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            b = ref.reset() if x is None else ref.update(x)
        state_jit, state_ref = _state(jit), _state(ref)
        if state_jit != state_ref:
            differ = [key for key in state_ref if state_jit[key] != state_ref[key]]
            pytest.fail(f"step {k} ({x}): {differ} differ")
        assert a == b
        yield int(np.count_nonzero(ref.forward._h[0] == 0.0))


@pytest.mark.parametrize(
    "cdi_config",
    [
        CONFIG.cdi,
        dataclasses.replace(CONFIG.cdi, rule="bayes", gate=False, min_confidence=0.9),
        dataclasses.replace(CONFIG.cdi, rule="bayes", s=3),
        dataclasses.replace(CONFIG.cdi, contact_hold_ms=10.0),
    ],
    ids=["shipped-vote-gate", "bayes-threshold-no-gate", "bayes-s3", "vote-contact-hold"],
)
def test_compiled_cycle_equals_the_reference_on_a_lockstep_run(
    lockstep_steps: list[Step], cdi_config: CdiConfig
) -> None:
    jit = OnlineCdi.load(MODEL, 3, CONFIG.period_s, cdi_config, backend="jit")
    ref = OnlineCdi.load(MODEL, 3, CONFIG.period_s, cdi_config, backend="numpy")
    assert _state(jit) == _state(ref)  # the construction (and its warm-up) left the same state
    decisions: set[int] = set()
    seen = {"gated": 0, "invalid": 0, "classified": 0, "overflowed": 0}
    for zeros in _drive(jit, ref, lockstep_steps):
        decisions.add(jit.decision)
        seen["overflowed"] += zeros
        seen["gated"] += jit.gated
        seen["invalid"] += jit.invalid_input
        seen["classified"] += jit.features.full and not jit.gated and not jit.invalid_input
    # the run exercised every path: all three decisions, the gate, NaN windows, the
    # reference's overflowing exp (where the compiled cycle must give the same 0 silently)
    assert decisions == {0, 1, 2}
    assert seen["classified"] > 1000 and seen["invalid"] > 100
    assert seen["gated"] > 1000 or not cdi_config.gate
    assert seen["overflowed"] > 0


def _model_file(tmp_path: Path, family: str, hidden: tuple[int, ...], members: int) -> Path:
    """The shipped model file with another (random) network of the same inputs."""
    arrays, meta = read_npz(MODEL)
    rng = np.random.default_rng(len(hidden) * 10 + members)
    d = arrays["scaler_mean"].size
    new = {"scaler_mean": arrays["scaler_mean"], "scaler_scale": arrays["scaler_scale"]}
    if family == "lda":
        new["coef"] = rng.standard_normal((3, d))
        new["intercept"] = rng.standard_normal(3)
        entry: dict[str, Any] = {"family": "lda", "solver": "svd"}
    else:
        widths = [d, *(members * h for h in hidden), 3 * members]
        for i in range(len(widths) - 1):
            new[f"W{i}"] = rng.standard_normal((widths[i], widths[i + 1])) * 3 / widths[i] ** 0.5
            new[f"b{i}"] = rng.standard_normal(widths[i + 1])
        entry = {"family": "mlp", "activation": family, "layers": len(widths) - 1}
        entry |= {"hidden": list(widths[1:-1]), "members": members}
    path = tmp_path / "m.npz"
    write_npz(path, new, dict(meta, model=entry))
    return path


@pytest.mark.parametrize(
    ("family", "hidden", "members"),
    [
        ("logistic", (6, 5), 1),
        ("logistic", (4,), 3),
        ("tanh", (7, 5), 2),
        ("relu", (9,), 1),
        ("identity", (6, 4), 1),
        ("lda", (), 1),
    ],
)
def test_every_exportable_network_compiles_to_the_same_bits(
    tmp_path: Path,
    lockstep_steps: list[Step],
    family: str,
    hidden: tuple[int, ...],
    members: int,
) -> None:
    path = _model_file(tmp_path, family, hidden, members)
    cdi_config = dataclasses.replace(CONFIG.cdi, gate=False)
    jit = OnlineCdi.load(path, 3, CONFIG.period_s, cdi_config, backend="jit")
    ref = OnlineCdi.load(path, 3, CONFIG.period_s, cdi_config, backend="numpy")
    steps = lockstep_steps[3000:6000] + lockstep_steps[-2400:]
    predictions = {jit.prediction for _ in _drive(jit, ref, steps)}
    assert len(predictions) >= 2  # the random networks are not constant


def test_huge_tau_gives_no_overflow_warning_and_the_reference_zeros() -> None:
    """−h beyond log(DBL_MAX) would overflow numpy's e^{−h}: the compiled logistic gives the
    same exact 0 without computing it, and warns of nothing."""
    jit = OnlineCdi.load(MODEL, 3, CONFIG.period_s, dataclasses.replace(CONFIG.cdi, gate=False))
    ref = OnlineCdi.load(
        MODEL, 3, CONFIG.period_s, dataclasses.replace(CONFIG.cdi, gate=False), backend="numpy"
    )
    rng = np.random.default_rng(3)
    steps: list[Step] = [rng.standard_normal(3) * 1e4 for _ in range(600)]
    hidden = jit.forward._h[0]
    overflowing = 0
    for x in steps:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            a = jit.update(x)
        with np.errstate(over="ignore"):
            b = ref.update(x)
        assert a == b and _bits(jit.proba) == _bits(ref.proba)
        assert _bits(hidden) == _bits(ref.forward._h[0])
        overflowing += int(np.count_nonzero(hidden == 0.0))
    assert overflowing > 100  # units whose e^{−h} overflowed in the reference, exactly 0 in both
    assert kernels.LOG_DBL_MAX == 709.782712893384
    edge = np.nextafter(kernels.LOG_DBL_MAX, np.inf)
    with np.errstate(over="raise"):
        assert np.isfinite(np.exp(np.full(9, kernels.LOG_DBL_MAX))).all()
        with pytest.raises(FloatingPointError):
            np.exp(np.full(9, edge))


def _model(lag: tuple[float, float] = (4.0, 60.0)) -> DiagnoserModel:
    rng = np.random.default_rng(1)
    grid = (2.0, 4.0, 10.0, 40.0, 120.0, 300.0)
    likelihood = []
    for _ in grid:
        m = rng.uniform(0.05, 1.0, (3, 3))
        likelihood.append(tuple(tuple(float(v) for v in row / row.sum()) for row in m))
    return DiagnoserModel(grid, tuple(likelihood), (0.2, 0.3, 0.5), lag)


@pytest.mark.parametrize(
    "knobs",
    [
        {"rule": "bayes"},
        {"rule": "bayes", "min_confidence": 0.8, "s": 7},
        {"rule": "vote"},
        {"rule": "vote", "s": 3, "collision_votes": 2, "contact_votes": 1},
        {"rule": "vote", "contact_hold_ms": 12.0},
        {"rule": "bayes", "contact_hold_ms": 7.0},
    ],
)
def test_compiled_diagnoser_equals_the_reference(knobs: dict[str, Any]) -> None:
    rng = np.random.default_rng(5)
    ref = OnlineDiagnoser(_model(), 0.001, 300, **knobs)
    jit = CompiledDiagnoser(OnlineDiagnoser(_model(), 0.001, 300, **knobs))
    assert _diagnoser_state(jit) == _diagnoser_state(ref)
    # runs of each class of random length, free stretches, single outliers, resets
    predictions: list[int | None] = []
    while len(predictions) < 20_000:
        predictions += [int(rng.integers(0, 3))] * int(rng.integers(1, 400))
        predictions += [FREE] * int(rng.integers(0, 30))
        if rng.random() < 0.05:
            predictions.append(None)
    kinds = set()
    for r in predictions:
        if r is None:
            ref.reset()
            jit.reset()
            continue
        assert jit.update(r) == ref.update(r)
        assert _diagnoser_state(jit) == _diagnoser_state(ref)
        kinds.add((ref.decision, ref.bias_ms >= 0))
    # every decision within a run, and free outside one (where R is all free)
    assert kinds == {(0, True), (1, True), (2, True), (2, False)}


def test_no_allocation_and_no_compilation_per_cycle() -> None:
    """After construction the cycle compiles nothing, and a cycle allocates no more than
    calling an empty kernel with the same arguments does (numba's own argument tuple) —
    except the exact rfft every l cycles, whose iterator numpy allocates."""
    from numba import njit

    cdi = OnlineCdi.load(MODEL, 3, CONFIG.period_s, dataclasses.replace(CONFIG.cdi, gate=False))
    dispatchers = (kernels.cycle_start, kernels.cycle_resynced, kernels.cycle_resume)
    compiled = [len(k.overloads) for k in dispatchers]
    assert all(compiled)
    rng = np.random.default_rng(0)
    samples = [rng.standard_normal(3) * 5 for _ in range(1200)]
    for x in samples[:600]:  # two resyncs, classifications, overflowing units
        cdi.update(x * 1e3)
    assert [len(k.overloads) for k in dispatchers] == compiled

    @njit(nogil=True)
    def empty(f: np.ndarray, z: np.ndarray, i: np.ndarray, k: int) -> int:  # pragma: no cover
        return 0

    arena = cdi._cycle
    assert arena is not None
    empty(arena.f, arena.z, arena.i, 0)
    window = cdi.features.window

    def peak(run: Any) -> int:
        tracemalloc.start()
        try:
            tracemalloc.reset_peak()
            before = tracemalloc.get_traced_memory()[0]
            run()
            current, top = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert current <= before + 256  # nothing kept
        return top - before

    between = samples[600 : 600 + window - 2]  # no exact rfft (the last: the 600th cycle)

    def cycles() -> None:
        for x in between:
            cdi.update(x)

    def calls() -> None:
        for _ in range(window - 2):
            empty(arena.f, arena.z, arena.i, 0)
            empty(arena.f, arena.z, arena.i, 0)

    assert peak(cycles) <= peak(calls)
    assert not cdi.gated and cdi.features.full
