"""The ISMO's reversal restart (``step_reversal_s``): for that long after a joint's x̂2 changes
sign its step filter equals d̂ (the step stage passes nothing). In fast free motion against
friction and an inertia error the observer's model lacks (the fast filter's lead stays inside
the capture band, so no restart ends early), that lowers τ̂_d's peaks — free motion's level,
where the CDI's detection gate sits; a step that reverses the joints still leaves at once."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safehrc.bench.observer import applied_torque_inputs
from safehrc.config import PROJECT_ROOT, load_config
from safehrc.estimation.ismo import IntegralSlidingModeObserver
from safehrc.evaluation.simulate import run_simulation
from safehrc.models.planar3 import Planar3Model
from safehrc.sim_plant.scenario import load_scenario

CONFIG = load_config(PROJECT_ROOT / "config/planar3.yaml")
T = CONFIG.period_s
HOLD = 15


@pytest.fixture(scope="module")
def fast_free() -> tuple[np.ndarray, np.ndarray]:
    """q [rad] and τ [N·m] the daemon handed its estimator in the first 4 s of
    ``cdi-free-fast`` (ω = 8 rad/s, Coulomb 0.2 / 0.1 / 0.05 N·m and inertia − 2 % unknown to
    the observer)."""
    scenario = load_scenario(PROJECT_ROOT / "config/scenarios/cdi-free-fast.yaml", 3, [1, 2, 3])
    run = run_simulation(CONFIG, dataclasses.replace(scenario, duration_s=4.0), None, plots=False)
    return np.ascontiguousarray(run.telemetry["q"]), applied_torque_inputs(run.telemetry)


def _replay(q: np.ndarray, tau: np.ndarray, reversal_s: float) -> tuple[np.ndarray, int]:
    """τ̂_d (rows, 3) of the Python path with ``step_reversal_s``; the periods in which the
    step filter was restarted (checked: d_fast = d̂ for HOLD periods after each x̂2 reversal)."""
    gains = dataclasses.replace(CONFIG.observer.ismo, step_reversal_s=reversal_s)
    obs = IntegralSlidingModeObserver(Planar3Model(), T, gains, backend="python")
    out = np.zeros_like(q)
    sign = np.zeros(3)
    left = np.zeros(3, dtype=int)
    restarted = 0
    for k in range(len(q)):
        obs.update(q[k], tau[k])
        out[k] = obs.tau_ext_hat
        x2 = np.array(obs.dq_hat)
        left[(sign != 0) & (np.sign(x2) != sign)] = HOLD if reversal_s else 0
        for j in np.flatnonzero(left > 0):
            assert obs.d_fast[j] == obs.d_hat[j], (k, j)
            left[j] -= 1
            restarted += 1
        sign = np.where(x2 != 0, np.sign(x2), sign)
    return out, restarted


def test_the_restart_lowers_fast_free_motions_peaks_on_every_joint(fast_free) -> None:
    q, tau = fast_free
    plain, none = _replay(q, tau, 0.0)
    held, restarted = _replay(q, tau, HOLD * T)
    assert none == 0 and restarted >= HOLD * 3 * 10  # ≥ 10 reversals per joint in 4 s
    first = int(np.argmax(np.any(plain != held, axis=1)))
    assert first > 100 and np.array_equal(plain[:first], held[:first])
    settled = slice(1000, None)
    peak_plain = np.abs(plain[settled]).max(axis=0)
    peak_held = np.abs(held[settled]).max(axis=0)
    assert np.all(peak_held < 0.9 * peak_plain), (peak_held, peak_plain)


def test_a_step_that_reverses_the_joints_is_not_held_back() -> None:
    """The Sec. 3.5 square (steps of 15 / 18 / 12 N·m that reverse the joints' motion): with
    the restart the step still reaches 50 % within 6 ms — a lead beyond the capture band ends
    the restart — where a restart that ignored it took 11 ms with inertia error."""
    from safehrc.bench.observer import replay, score
    from safehrc.estimation import make_observer
    from safehrc.models.loader import robot_model

    config = dataclasses.replace(CONFIG, cdi=dataclasses.replace(CONFIG.cdi, enabled=False))
    scenario = load_scenario(
        PROJECT_ROOT / "config/scenarios/observer-sec35-square-inertia.yaml", 3, [1, 2, 3]
    )
    scenario = dataclasses.replace(scenario, duration_s=15.0)  # the square at 12.5–14.5 s
    run = run_simulation(config, scenario, None, plots=False)
    gains = dataclasses.replace(CONFIG.observer.ismo, step_reversal_s=HOLD * T)
    observer = make_observer(
        dataclasses.replace(CONFIG.observer, ismo=gains), robot_model(CONFIG), T
    )
    est = replay(observer, run.telemetry)
    delays = score("ismo", run.telemetry, run.truth, T, est.tau_ext_hat, est.dq_hat)[
        "step_delay_ms"
    ]
    assert delays and max(delays) <= 6.0, delays
