"""The intent's random walk measured online (``fusion/intent_drift``), on series drawn here from a known
truth: a held intent, a random walk of known ``Q``, a ramp (the filter told it: test_intent_filter)."""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.fusion.measures.intent_drift import IntentDrift
from dualslip_ros.estimator.fusion.measures.running_mean import RunningMean

DEG = math.pi / 180.0
PRIOR = np.array([0.03, 0.5 * DEG]) ** 2  # the configured random walk (variances per step)
R_SD = np.array([0.0005, 0.04 * DEG])  # a step mean's noise, as on the evaluation walks


def _velocity(intent: np.ndarray) -> np.ndarray:
    """The step mean velocity ``(v cos theta, v sin theta)`` of an intent ``(v, theta)``."""
    return np.array([intent[0] * math.cos(intent[1]), intent[0] * math.sin(intent[1])])


def _series(rng: np.random.Generator, steps: int, q_sd: np.ndarray, r_sd: np.ndarray) -> list[np.ndarray]:
    """Mean velocities of steps whose intent walks by ``q_sd`` and is measured with noise ``r_sd``."""
    walk = np.cumsum(rng.normal(0.0, 1.0, (steps, 2)) * q_sd, axis=0)
    intents = np.array([1.2, 3.0 * DEG]) + walk + rng.normal(0.0, 1.0, (steps, 2)) * r_sd
    return [_velocity(u) for u in intents]


def test_a_held_intent_forgets_the_configured_walk() -> None:
    drift = IntentDrift(PRIOR, prior_steps=0.01, memory=10.0)
    assert np.allclose(drift.value, PRIOR)  # before any difference: the configured value
    values = []
    for seed in range(20):
        drift.clear()
        for u in _series(np.random.default_rng(seed), 30, np.zeros(2), R_SD):
            drift.add(u)
        values.append(drift.value)
    q = np.mean(values, axis=0)
    # the noise's own scatter is what is left: a fraction of R, against a prior 10^3 times R on the slope
    assert np.all(q < 0.5 * R_SD**2), np.sqrt(q) / R_SD
    assert np.all(q >= 0.0)


def test_a_random_walk_of_known_size_is_measured_whatever_the_noise() -> None:
    q_sd = np.array([0.002, 0.1 * DEG])
    drift = IntentDrift(PRIOR, prior_steps=0.01, memory=5000.0)
    for u in _series(np.random.default_rng(3), 4000, q_sd, 2.0 * R_SD):
        drift.add(u)
    ratio = drift.value / q_sd**2
    assert np.all(np.abs(ratio - 1.0) < 0.2), ratio


def test_a_ramp_is_measured_as_a_walk_of_six_times_its_change_squared() -> None:
    a = np.array([0.01, 0.05 * DEG])  # change per step
    drift = IntentDrift(PRIOR, prior_steps=0.01, memory=10.0)
    for k in range(60):
        drift.add(_velocity(np.array([1.0, 0.0]) + k * a))
    assert np.allclose(drift.value, 6.0 * a * a, rtol=1e-3)


def test_no_difference_reaches_over_a_change_or_a_gap() -> None:
    drift = IntentDrift(PRIOR, prior_steps=0.01, memory=10.0)
    for _ in range(4):
        drift.add(_velocity(np.array([1.0, 0.0])))
    drift.add(_velocity(np.array([1.5, 0.1])), changed=True)  # the step holding the change: left out
    for _ in range(4):
        drift.add(_velocity(np.array([1.5, 0.1])))
    assert np.allclose(drift.value, PRIOR)  # four steps after the change: no lag-4 difference yet
    drift.add(_velocity(np.array([1.5, 0.1])))
    assert np.all(drift.value < 0.01 * PRIOR)  # one difference, no walk: the prior is 1 % of it
    drift.add(_velocity(np.array([2.0, 0.2])), restart=True)  # after a gap the history starts from this step
    for _ in range(4):
        drift.add(_velocity(np.array([2.0, 0.2])))
    assert np.all(drift.value < 0.01 * PRIOR)


def test_the_running_mean_keeps_a_calibrated_prior_and_forgets_a_start() -> None:
    prior = np.array([4.0, 4.0])
    kept, forgotten = RunningMean(3.0, 10.0, forget_prior=False), RunningMean(3.0, 10.0, forget_prior=True)
    assert not kept.has_samples and np.allclose(kept.mean(prior), prior)
    for _ in range(200):
        kept.add(np.zeros(2))
        forgotten.add(np.zeros(2))
    assert kept.has_samples
    # 200 steps of memory 10 weigh 10: the prior's 3 steps stay, 4 * 3 / 13; the forgotten one is gone
    assert np.allclose(kept.mean(prior), 4.0 * 3.0 / 13.0, rtol=1e-6)
    assert np.all(forgotten.mean(prior) < 1e-8)
