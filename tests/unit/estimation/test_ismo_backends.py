"""The ISMO's compiled path (``estimation.ismo_jit``, the default) against its reference, the
Python-float path (``backend="python"``): the same outputs and state bit for bit at every step
of a recorded lockstep run fed with held encoders (news masks, predicted periods, stale and
rejoining joints, resynchronisation), for every branch of the algorithm (closed form with and
without F̂, a general model, Pinocchio's 7-DoF arm, the dissertation's scheme, Euler); the
replica of CPython's multi-argument ``math.hypot``; nothing compiled after construction and
no array allocated per call."""

from __future__ import annotations

import dataclasses
import math
import tracemalloc
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from numba import njit
from numba.core.registry import CPUDispatcher
from numba.core.runtime import _nrt_python, rtsys

from safehrc.bench.observer import applied_torque_inputs
from safehrc.config import PROJECT_ROOT, IsmoConfig, load_config
from safehrc.estimation import GAP_BAND_COUNTS, ismo_jit
from safehrc.estimation.ismo import IntegralSlidingModeObserver, thesis_gains
from safehrc.estimation.momentum import MomentumObserver
from safehrc.evaluation.simulate import run_simulation
from safehrc.models import planar3_jit
from safehrc.models.friction import FrictionModel
from safehrc.models.loader import robot_model
from safehrc.models.planar3 import Planar3Model
from safehrc.sim_plant.scenario import load_scenario

CONFIG = load_config(PROJECT_ROOT / "config/planar3.yaml")
T = CONFIG.period_s
FRICTION = FrictionModel((1.0, 0.8, 0.5), (0.6, 0.4, 0.2), 0.05)


def _gap_band(config: Any) -> np.ndarray:
    """``make_estimator``'s noise band: two encoder counts per joint [rad]."""
    return np.array([GAP_BAND_COUNTS * 2 * math.pi / (j.counts_per_rev * j.gear_ratio)
                     for j in config.joints])  # fmt: skip


def _signatures() -> dict[str, int]:
    """How many specialisations every kernel of the compiled path has."""
    out = {}
    for module in (ismo_jit, planar3_jit):
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher):
                out[f"{module.__name__}.{name}"] = len(value.signatures)
    return out


# --------------------------------------------------------------------------- math.hypot


def _vectors(rng: np.random.Generator, n: int, count: int) -> Iterator[np.ndarray]:
    """Random vectors over the whole double range, with zeros, signed zeros, subnormals,
    huge values, infinities and NaNs mixed in."""
    yield from rng.standard_normal((count, n))
    yield from rng.standard_normal((count, n)) * 10.0 ** rng.uniform(-300, 300, (count, 1))
    yield from rng.standard_normal((count, n)) * 10.0 ** rng.uniform(-30, 30, (count, n))
    yield from rng.standard_normal((count, n)) * 10.0 ** rng.uniform(-323, -300, (count, n))
    bits = rng.integers(0, 2**63, (count, n), dtype=np.int64).view(np.float64)
    yield from np.where(rng.random((count, n)) < 0.5, -bits, bits)  # any bit pattern
    special = np.array([0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
                        1.0, np.inf, -np.inf, np.nan])  # fmt: skip
    mixed = rng.standard_normal((count, n))
    pick = rng.random((count, n)) < 0.4
    mixed[pick] = rng.choice(special, int(pick.sum()))
    yield from mixed


@pytest.mark.parametrize("n", [2, 3, 7])
def test_vector_norm_is_cpythons_math_hypot_bit_for_bit(n: int):
    rng = np.random.default_rng(n)
    count = 0
    for v in _vectors(rng, n, 20_000):
        want = math.hypot(*v.tolist())
        got = ismo_jit.vector_norm(np.ascontiguousarray(v))
        count += 1
        if math.isnan(want):
            assert math.isnan(got), v
        else:
            assert got.hex() == want.hex(), (v, got, want)
    assert count >= 100_000


def test_implicit_boundary_layer_kernel_is_the_python_one():
    from safehrc.estimation.ismo import implicit_boundary_layer

    rng = np.random.default_rng(5)
    for z, t_rho, delta in rng.uniform(0.0, 1.0, (20_000, 3)) * 10.0 ** rng.uniform(
        -8, 2, (20_000, 3)
    ):
        want = implicit_boundary_layer(z, t_rho, delta)
        assert ismo_jit.implicit_boundary_layer(z, t_rho, delta).hex() == want.hex()


# --------------------------------------------------------------------------- the recorded run


@pytest.fixture(scope="module")
def recorded() -> tuple[np.ndarray, np.ndarray]:
    """q [rad] and τ [N·m] the daemon handed its estimator in a lockstep run: the Sec. 3.5
    squares with friction in the plant, the disturbance moved to 1 s, 3 s. Also checks that
    the daemon's estimator compiled nothing after its construction (the types it hands are
    the compiled ones)."""
    scenario = load_scenario(
        PROJECT_ROOT / "config/scenarios/observer-sec35-square-friction.yaml", 3, [1, 2, 3]
    )
    moved = tuple(dataclasses.replace(d, start_s=d.start_s - 11.5) for d in scenario.disturbances)
    scenario = dataclasses.replace(scenario, duration_s=3.0, disturbances=moved)
    IntegralSlidingModeObserver(Planar3Model(), T, CONFIG.observer.ismo)  # as the daemon's
    before = _signatures()
    run = run_simulation(CONFIG, scenario, None, plots=False)
    assert _signatures() == before  # nothing compiled in a cycle
    tel = run.telemetry
    return np.ascontiguousarray(tel["q"]), applied_torque_inputs(tel)


Call = tuple[str, np.ndarray, np.ndarray, np.ndarray | None]


def _schedule(q: np.ndarray, tau: np.ndarray, seed: int) -> list[Call]:
    """The recorded rows as the daemon would feed them with TPDOs lost: ("update", q, τ, news)
    mostly; holds of 1…25 periods ("predict") and the encoders' return (all fresh, or one
    joint past its budget); a joint fed its old sample for 1…30 cycles (news False) and back;
    now and then a reset."""
    rng = np.random.default_rng(seed)
    rows, n = q.shape
    calls: list[Call] = []
    r = 0
    while r < rows:
        x = rng.random()
        if x < 0.03 and r > 10:
            for _ in range(int(rng.choice([1, 2, 3, 5, 6, 7, 10, 25]))):
                if r < rows:
                    calls.append(("predict", q[r], tau[r], None))
                    r += 1
            news = None
            if rng.random() < 0.3 and r < rows:
                news = np.ones(n, dtype=bool)
                news[rng.integers(n)] = False
            if r < rows:
                calls.append(("update", q[r], tau[r], news))
                r += 1
        elif x < 0.05 and r > 10:
            j = int(rng.integers(n))
            old = q[r - 1, j]
            news = np.ones(n, dtype=bool)
            news[j] = False
            for _ in range(int(rng.choice([1, 2, 4, 30]))):
                if r >= rows:
                    break
                held = q[r].copy()
                held[j] = old
                calls.append(("update", held, tau[r], news))
                r += 1
        elif x < 0.0505:
            calls.append(("reset", q[r], tau[r], None))
        else:
            calls.append(("update", q[r], tau[r], None))
            r += 1
    return [(kind, np.array(a), np.array(b), m) for kind, a, b, m in calls]


STATE = ("dq_hat", "tau_ext_hat", "x1_hat", "sigma", "s", "d_hat", "d_fast", "step_width",
         "step_hold", "d_out", "d_slope", "_q_prev")  # fmt: skip


def _state(obs: Any) -> list[bytes]:
    ismo = obs.velocity if isinstance(obs, MomentumObserver) else obs
    out = [np.asarray(getattr(ismo, name), dtype=np.float64).tobytes() for name in STATE]
    return [*out, float(ismo.sliding_norm).hex().encode(), obs.tau_ext_hat.tobytes()]


def _drive(make: Callable[[str], Any], calls: list[Call]) -> dict[str, int]:
    """Both backends through ``calls``; asserts equal bits after every call; returns how often
    the held-encoder branches ran (counted on the reference)."""
    ref, jit = make("python"), make("jit")
    compiled = _signatures()
    seen = {"resync_6": 0, "stale": 0, "rejoining": 0, "news": 0, "predict": 0}
    ismo = ref.velocity if isinstance(ref, MomentumObserver) else ref
    for k, (kind, q, tau, news) in enumerate(calls):
        if kind == "reset":
            ref.velocity.reset() if isinstance(ref, MomentumObserver) else ref.reset()
            jit.velocity.reset() if isinstance(jit, MomentumObserver) else jit.reset()
            continue
        if kind == "predict":
            a, b = ref.predict(tau), jit.predict(tau)
            assert a.tobytes() == b.tobytes(), k
            seen["predict"] += 1
        else:
            seen["resync_6"] += ismo._predicted >= 6
            ref.update(q, tau, news)
            jit.update(q, tau, news)
            seen["news"] += news is not None
        seen["stale"] += bool(ismo._stale)
        seen["rejoining"] += bool(ismo._rejoining)
        want, got = _state(ref), _state(jit)
        bad = [
            name for name, w, g in zip((*STATE, "norm", "out"), want, got, strict=True) if w != g
        ]
        assert not bad, f"call {k} ({kind}): {bad} differ"
    assert _signatures() == compiled  # nothing compiled after construction
    return seen


def _gains(**changes: Any) -> IsmoConfig:
    return dataclasses.replace(CONFIG.observer.ismo, **changes)


class GeneralPlanar3(Planar3Model):
    """The closed form taken as any model (not compiled into the kernel)."""


VARIANTS: dict[str, Callable[[str], Any]] = {
    "closed-form": lambda b: IntegralSlidingModeObserver(
        Planar3Model(), T, _gains(), None, _gap_band(CONFIG), backend=b
    ),
    "closed-form-friction": lambda b: IntegralSlidingModeObserver(
        Planar3Model().scaled(1.1), T, _gains(), FRICTION, _gap_band(CONFIG), backend=b
    ),
    "reversal-restart": lambda b: IntegralSlidingModeObserver(
        Planar3Model(), T, _gains(step_reversal_s=0.015), FRICTION, _gap_band(CONFIG), backend=b
    ),
    "general-model-friction": lambda b: IntegralSlidingModeObserver(
        GeneralPlanar3(), T, _gains(), FRICTION, _gap_band(CONFIG), backend=b
    ),
    "euler-first-order-smoother": lambda b: IntegralSlidingModeObserver(
        Planar3Model(),
        T,
        _gains(
            discretization="euler",
            smooth_trend_tau_s=0.0,
            step_capture_band_rad_s2=0.0,
            step_lead=0.5,
            initial="zero",
        ),
        FRICTION,
        _gap_band(CONFIG),
        backend=b,
    ),
    "thesis": lambda b: IntegralSlidingModeObserver(
        Planar3Model(),
        T,
        thesis_gains(discretization="implicit"),
        None,
        _gap_band(CONFIG),
        backend=b,
    ),
    "no-gap-band": lambda b: IntegralSlidingModeObserver(
        Planar3Model(), T, _gains(equivalent_control="v2"), None, None, backend=b
    ),
    "momentum-on-ismo": lambda b: MomentumObserver(
        Planar3Model(),
        T,
        100.0,
        IntegralSlidingModeObserver(
            Planar3Model(), T, _gains(), FRICTION, _gap_band(CONFIG), backend=b
        ),
        FRICTION,
    ),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_backends_agree_bit_for_bit_on_a_recorded_run(variant: str, recorded):
    q, tau = recorded
    seen = _drive(VARIANTS[variant], _schedule(q, tau, seed=len(variant)))
    assert seen["resync_6"] >= 3 and seen["stale"] >= 20 and seen["rejoining"] >= 3, seen
    assert seen["news"] >= 20 and seen["predict"] >= 100, seen


def test_backends_agree_bit_for_bit_on_the_7dof_arm():
    """Pinocchio's LWR4+ (a general model): a smooth motion with a disturbance step, quantised
    encoders, τ from the model's inverse dynamics."""
    config = load_config(PROJECT_ROOT / "config/lwr4plus.yaml")
    model = robot_model(config)
    n = model.dof
    rows = 2500
    t = np.arange(rows)[:, None] * T
    w = np.linspace(0.7, 2.1, n)
    q_true = 0.3 * np.sin(w * t) + 0.1
    dq = 0.3 * w * np.cos(w * t)
    ddq = -0.3 * w * w * np.sin(w * t)
    tau = np.array(
        [model.inverse_dynamics(a, b, c).copy() for a, b, c in zip(q_true, dq, ddq, strict=True)]
    )
    tau[1200:, 1] -= 3.0  # what the arm sees and the model does not: read as τ_d
    count = 2 * math.pi / (2000 * 100)
    q = np.round(q_true / count) * count
    band = np.full(n, GAP_BAND_COUNTS * count)
    friction = FrictionModel((0.5,) * n, (0.2,) * n, 0.05)

    def make(backend: str) -> IntegralSlidingModeObserver:
        return IntegralSlidingModeObserver(
            model.scaled(1.0), T, config.observer.ismo, friction, band, backend=backend
        )

    seen = _drive(make, _schedule(q, tau, seed=7))
    assert seen["resync_6"] >= 1 and seen["stale"] >= 1 and seen["predict"] >= 20, seen


# --------------------------------------------------------------------------- allocations


@njit
def _noop(a: Any, b: Any, c: Any, d: Any, e: Any, f: Any, g: Any) -> float:  # pragma: no cover
    return 0.0


def _calls(
    obs: IntegralSlidingModeObserver, q: np.ndarray, tau: np.ndarray
) -> list[Callable[[], object]]:
    """update / update with news / predict on preallocated inputs (the call allocates, not the
    caller)."""
    news = np.array([True, False, True])
    ins = [(q[k].copy(), tau[k].copy()) for k in range(200)]
    out: list[Callable[[], object]] = []
    for k, (a, b) in enumerate(ins):
        if k % 17 == 5:
            out.append(lambda b=b: obs.predict(b))
        elif k % 23 == 7:
            out.append(lambda a=a, b=b: obs.update(a, b, news))
        else:
            out.append(lambda a=a, b=b: obs.update(a, b))
    return out


def _held_at_once(calls: list[Callable[[], object]]) -> tuple[int, int]:
    """(bytes of numpy data left allocated after all calls, the most any one call held at once
    beyond what it found, on Python's and numpy's allocators — tracemalloc traces both)."""
    for call in calls[:20]:
        call()  # warm: caches, free lists
    numpy_data = [tracemalloc.DomainFilter(True, np.lib.tracemalloc_domain)]
    tracemalloc.start()
    try:
        first = tracemalloc.take_snapshot().filter_traces(numpy_data)
        worst = 0
        for call in calls:
            tracemalloc.reset_peak()
            before = tracemalloc.get_traced_memory()[0]
            call()
            worst = max(worst, tracemalloc.get_traced_memory()[1] - before)
        last = tracemalloc.take_snapshot().filter_traces(numpy_data)
    finally:
        tracemalloc.stop()
    return sum(d.size_diff for d in last.compare_to(first, "filename")), worst


@pytest.mark.parametrize("friction", [None, FRICTION], ids=["no-friction", "friction"])
def test_the_compiled_path_allocates_no_array_per_call(friction, recorded, monkeypatch):
    """tracemalloc: numpy's allocations do not grow, and no call holds more at once than numba's
    dispatch of a no-op kernel with 7 arguments does (its argument tuples; an (n,) array is
    ≥ 136 B more). NRT (numba's allocator): exactly one allocation per array argument handed
    to a kernel — numba's wrapper of a numpy argument, as a no-op kernel shows — so none inside
    the kernels. The reference path, for contrast, allocates lists every call."""
    q, tau = recorded
    obs = IntegralSlidingModeObserver(Planar3Model(), T, _gains(), friction, _gap_band(CONFIG))
    for k in range(5):
        obs.update(q[k], tau[k])
    c = obs._compiled
    assert c is not None
    a, b = q[0].copy(), tau[0].copy()
    left, dispatch = _held_at_once([lambda: _noop(a, b, c.fresh, 0, c.st, c.sc, c.m)] * 200)
    assert left == 0
    left, worst = _held_at_once(_calls(obs, q, tau))
    assert left == 0 and worst <= dispatch, (left, worst, dispatch)
    ref = IntegralSlidingModeObserver(Planar3Model(), T, _gains(), friction, backend="python")
    assert _held_at_once(_calls(ref, q, tau))[1] > dispatch  # the measure sees lists

    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats()
        for _ in range(100):
            _noop(a, b, c.fresh, 0, c.st, c.sc, c.m)
        after = rtsys.get_allocation_stats()
        assert after.alloc - before.alloc == 100 * 6  # six arrays among the seven arguments
        handed = [0]
        for name in ("update_step", "prepare", "finish", "predict_step"):
            kernel = getattr(ismo_jit, name)

            def counted(*a: Any, kernel: Any = kernel) -> Any:
                handed[0] += sum(isinstance(x, np.ndarray) for x in a)
                return kernel(*a)

            monkeypatch.setattr(ismo_jit, name, counted)
        calls = _calls(obs, q, tau)
        before = rtsys.get_allocation_stats()
        for call in calls:
            call()
        after = rtsys.get_allocation_stats()
    finally:
        _nrt_python.memsys_disable_stats()
    assert handed[0] > 0
    assert after.alloc - before.alloc == handed[0] == after.free - before.free


def test_backend_must_be_known():
    with pytest.raises(ValueError, match="backend"):
        IntegralSlidingModeObserver(Planar3Model(), T, backend="numpy")
