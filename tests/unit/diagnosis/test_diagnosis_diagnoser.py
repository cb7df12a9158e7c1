"""Online diagnoser (SPEC §3, Sec. 4.4): posterior (4.4)–(4.6) and Algorithm 1 on constructed
prediction series."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from safehrc.codes import COLLISION, CONTACT, FREE
from safehrc.diagnosis.diagnoser import (
    DiagnoserModel,
    OnlineDiagnoser,
    likelihood_from_counts,
    posterior,
    rule_confidences,
    vote,
)

C, K, F = COLLISION, CONTACT, FREE
# p(r | C) at b = 10 ms (weak) and b = 300 ms (good); rows true class, columns prediction
EARLY = ((0.3, 0.1, 0.6), (0.1, 0.2, 0.7), (0.01, 0.02, 0.97))
LATE = ((0.9, 0.05, 0.05), (0.05, 0.9, 0.05), (0.01, 0.02, 0.97))
PRIOR = (0.25, 0.25, 0.5)


def model(lag: tuple[float, float] = (0.0, 0.0)) -> DiagnoserModel:
    return DiagnoserModel(
        bias_ms=(10.0, 300.0), likelihood=(EARLY, LATE), prior=PRIOR, onset_lag_ms=lag
    )


def _posterior_run(
    series: list[int], lik_c: list[tuple[float, ...]], lik_k: list[tuple[float, ...]]
) -> list[float]:
    """p(C | R) with per-element rows: collision rows lik_c[j], contact rows lik_k[j], free
    always the free row."""
    free = LATE[F]
    post = [
        PRIOR[C] * math.prod(lik_c[j][r] for j, r in enumerate(series)),
        PRIOR[K] * math.prod(lik_k[j][r] for j, r in enumerate(series)),
        PRIOR[F] * math.prod(free[r] for r in series),
    ]
    total = sum(post)
    return [p / total for p in post]


def test_algorithm_1() -> None:
    assert vote([C, C, C, C, F]) == C
    assert vote([C, C, C, K, K]) == K  # 3 collisions are not enough; 2 contacts are
    assert vote([C, C, C, C, K]) == C  # collision is checked first
    assert vote([F, F, F, K, F]) == F
    assert vote([F, K, F, K, F]) == K
    assert vote([C, C, C, F, F]) == F


def test_posterior_by_hand() -> None:
    series = [F, C, C, K, C]
    liks = [LATE] * 5
    post = posterior(series, liks, PRIOR)
    by_hand = [PRIOR[c] * math.prod(LATE[c][r] for r in series) for c in range(3)]
    total = sum(by_hand)
    assert post == pytest.approx([v / total for v in by_hand], rel=1e-12)
    assert max(range(3), key=lambda c: post[c]) == C


def test_likelihood_from_counts_is_smoothed() -> None:
    lik = likelihood_from_counts(np.array([[8, 0, 2], [0, 0, 0], [1, 1, 98]]))
    np.testing.assert_allclose(lik.sum(axis=1), 1.0)
    assert lik.min() > 0
    np.testing.assert_allclose(lik[1], [1 / 3] * 3)  # no data: uniform
    np.testing.assert_allclose(lik[0], [9 / 13, 1 / 13, 3 / 13])


def test_rule_confidences_exact() -> None:
    # a perfect classifier: every decision of Algorithm 1 is right with certainty
    perfect = np.eye(3).tolist()
    conf = rule_confidences(perfect, PRIOR)
    assert conf == {"collision": 1.0, "contact": 1.0, "free": 1.0}
    # against a brute-force count over all 3^5 series for the LATE matrix
    conf = rule_confidences(LATE, PRIOR)
    joint = np.zeros((3, 3))
    for series in itertools.product(range(3), repeat=5):
        k = vote(series)
        for c in range(3):
            joint[k, c] += PRIOR[c] * math.prod(LATE[c][r] for r in series)
    assert conf["collision"] == pytest.approx(joint[C, C] / joint[C].sum())
    assert conf["contact"] == pytest.approx(joint[K, K] / joint[K].sum())


def test_online_bayes_on_a_collision_series() -> None:
    d = OnlineDiagnoser(model(), period_s=0.001, window=300, s=5, rule="bayes")
    for _ in range(50):
        assert d.update(F) == F
    assert d.bias_ms == -1.0
    assert d.confidence > 0.99
    # the run starts at the first non-free prediction; its age grows by 1 ms a cycle
    d.update(C)
    assert d.bias_ms == 0.0
    d.update(C)
    assert d.bias_ms == 1.0
    # lags 0: the newest two are at b = 1, 0 → EARLY rows; the older three predate the onset
    # under both hypotheses and take the free row
    free = LATE[F]
    expected = _posterior_run(
        [F, F, F, C, C], [free] * 3 + [EARLY[C]] * 2, [free] * 3 + [EARLY[K]] * 2
    )
    assert d.posterior == pytest.approx(expected, rel=1e-12)
    assert d.decision == max(range(3), key=lambda c: expected[c])
    for _ in range(3):
        d.update(C)
    assert d.decision == C and d.confidence > 0.99
    # five free predictions end the run; the decision returns to free
    for _ in range(5):
        d.update(F)
    assert d.bias_ms == -1.0 and d.decision == F


def test_per_class_onset_lags() -> None:
    # collisions show at once (lag 0), contacts only after 200 ms: under "contact", the four
    # free predictions before a first collision prediction are at b = 196..199 (LATE, where a
    # contact is rarely free); under "collision" they predate the onset (free row)
    d = OnlineDiagnoser(model(lag=(0.0, 200.0)), period_s=0.001, window=300, s=5)
    d.update(C)
    free = LATE[F]
    expected = _posterior_run([F, F, F, F, C], [free] * 4 + [EARLY[C]], [LATE[K]] * 5)
    assert d.posterior == pytest.approx(expected, rel=1e-12)
    assert d.decision == C
    # with one common lag of 200 ms the same series is judged at b ≈ 200 for both classes
    same = OnlineDiagnoser(model(lag=(200.0, 200.0)), period_s=0.001, window=300, s=5)
    same.update(C)
    expected = _posterior_run([F, F, F, F, C], [LATE[C]] * 5, [LATE[K]] * 5)
    assert same.posterior == pytest.approx(expected, rel=1e-12)


def test_vote_rule_and_its_confidence() -> None:
    d = OnlineDiagnoser(model(), period_s=0.001, window=300, s=5, rule="vote")
    for r in (F, K, F, K):
        d.update(r)
    assert d.decision == K  # 2 contacts of 5
    assert d.confidence == pytest.approx(d.posterior[K])
    d.update(F)
    d.update(F)
    assert d.decision == K  # R = (K, F, K, F, F): still 2 contacts
    d.update(F)
    assert d.decision == F  # R = (F, K, F, F, F)


def test_contact_hold_lets_a_collision_that_starts_as_contact_be_decided_collision() -> None:
    """A collision whose first predictions read contact (K K K K C C C C): Algorithm 1 decides
    contact at the second K; with the contact hold no contact is decided while the run is
    younger than the hold, so the fourth C decides collision. A contact is decided at the
    hold's end, and a collision is never held."""

    def decisions(series: list[int], hold_ms: float) -> list[int]:
        d = OnlineDiagnoser(model(), 0.001, 300, rule="vote", contact_hold_ms=hold_ms)
        return [d.update(r) for r in series]

    collision = [F, K, K, K, K, C, C, C, C, F]
    assert decisions(collision, 0.0)[2] == K
    held = decisions(collision, 7.0)
    assert held[:8] == [F] * 8 and held[8] == C  # the fourth C at run age 7 ms
    assert decisions(collision, 6.0)[7] == K  # a hold of 6 ms ends at age 6 ms: contact
    contact = [F] + [K] * 12
    assert decisions(contact, 6.0) == [F] * 7 + [K] * 6  # the run's age reaches 6 ms
    strike = [F] + [C] * 6
    assert decisions(strike, 50.0) == decisions(strike, 0.0)
    bayes = OnlineDiagnoser(model(), 0.001, 300, rule="bayes", contact_hold_ms=1e9)
    assert K not in [bayes.update(r) for r in contact]


def test_min_confidence_keeps_weak_decisions_free() -> None:
    strict = OnlineDiagnoser(model(), period_s=0.001, window=300, s=5, min_confidence=0.999)
    loose = OnlineDiagnoser(model(), period_s=0.001, window=300, s=5)
    for r in (F, F, F, C, C, C):
        strict.update(r)
        loose.update(r)
    assert loose.decision == C and loose.confidence < 0.999
    assert strict.decision == F


def test_reset_and_model_checks() -> None:
    d = OnlineDiagnoser(model(), period_s=0.001, window=300)
    for _ in range(6):
        d.update(C)
    assert d.decision == C
    d.reset()
    assert d.decision == F and d.bias_ms == -1.0
    bad = DiagnoserModel(bias_ms=(10.0,), likelihood=(((1.0, 0.0, 0.0),) * 3,), prior=PRIOR)
    assert bad.check() is not None
    with pytest.raises(ValueError):
        OnlineDiagnoser(bad, 0.001, 300)
