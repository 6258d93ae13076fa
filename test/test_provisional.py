"""Provisional estimates within a step: the steps so far that the gait events open, the
templates' prefix, and the estimator on evaluation walks of the test split (made by the baseline
generator, not from the library's templates), beside the estimator without them and the kinematic baseline.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.measures.template_error import PrefixError
from dualslip_ros.estimator.intent_estimator import IntentEstimator
from dualslip_ros.estimator.matching.step_prefix import prefix_mask, prefix_weights, restrict
from dualslip_ros.estimator.segmentation.gait_events import (
    LIFTOFF,
    TOUCHDOWN,
    GaitEvent,
    PartialStep,
    StepWindow,
    partial_steps,
)
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import kinematic_baseline
from dualslip_ros.tools.accuracy.transitions import held_rmse_deg, seconds_to_within, the_change

from walks import feed_synthesised

BINS = 10


def test_the_gait_events_open_the_steps_so_far() -> None:
    ev = [GaitEvent(0.0, TOUCHDOWN, "right"), GaitEvent(0.1, LIFTOFF, "left")]
    assert (
        partial_steps(ev, 0.7, touchdown=True) == []
    )  # leg B has lifted off: nothing walked of the step yet
    ev.append(GaitEvent(0.5, TOUCHDOWN, "left"))
    one = StepWindow(0.1, 0.5, 0.5, 0.5, side_a="right", side_b="left")
    assert partial_steps(ev, 0.7, touchdown=True) == [PartialStep(one, 1, 0.5)]
    assert partial_steps(ev, 0.7) == []  # the touchdown's prefix only when asked for
    ev.append(GaitEvent(0.6, LIFTOFF, "right"))
    got = partial_steps(ev, 0.7, touchdown=True)
    assert [(p.phases, p.end) for p in got] == [(3, pytest.approx(0.6 + 0.7 * 0.4))]
    assert got[0].window == StepWindow(0.1, 0.5, 0.6, got[0].end, side_a="right", side_b="left")
    # not a walking pattern: a flight (both legs off) and a leg touching down twice
    assert partial_steps([GaitEvent(0.0, LIFTOFF, "right"), *ev[1:3]], 0.7, touchdown=True) == []
    assert partial_steps([*ev[:2], GaitEvent(0.5, TOUCHDOWN, "right")], 0.7, touchdown=True) == []


def test_the_prefix_error_is_its_disagreement_with_the_whole_step_measured_online() -> None:
    """A prefix 1 unit off its whole step, with negligible noise, raises the slope's error variance from the
    prior towards 1 as the steps come (covariance matching, the prior worth 3 steps); a prefix whose step was
    never matched, or a whole step without a prefix, teaches nothing; the speed's, never off, stays at its
    prior; a cleared one is back at the prior."""
    prior = np.array([1e-4, 0.01])
    err = PrefixError(prior, prior_steps=3.0, memory=1e6)
    err.settle(1.0, np.zeros(2), np.zeros(2))  # no prefix at that touchdown
    err.expect(2.0, np.array([0.0, 1.0]), np.zeros(2))
    err.settle(2.5, np.zeros(2), np.zeros(2))  # another step: the prefix at 2.0 is stale, dropped
    np.testing.assert_allclose(err.value, prior)
    for k in range(1, 8):
        err.expect(float(k), np.array([0.0, 1.0]), np.full(2, 1e-6))
        err.settle(float(k), np.zeros(2), np.full(2, 1e-6))
        assert err.value[1] == pytest.approx((3.0 * 0.01 + k * (1.0 - 2e-6)) / (3.0 + k))
    assert err.value[0] == prior[0]
    err.clear()
    np.testing.assert_allclose(err.value, prior)


def test_the_prefix_holds_the_walked_phases_centred_and_nothing_else() -> None:
    rng = np.random.default_rng(3)
    f = rng.normal(size=(4, 6 * 3 * BINS + 3))
    f[:, -3:] = rng.uniform(0.5, 2.0, size=(4, 3))  # phase durations
    with pytest.raises(ParameterError, match="1 to 3 phases"):
        prefix_mask(BINS, 0)
    for phases in (1, 2):
        mask = prefix_mask(BINS, phases)
        assert mask.sum() == 6 * phases * BINS + phases
        w = prefix_weights(f[:, -3:], BINS, phases)
        np.testing.assert_allclose(w.sum(axis=1), 1.0)
        got = restrict(f, w, BINS, phases)
        assert np.all(got[:, ~mask] == 0.0)
        for signal in (0, 1):  # the CoM velocity: about its own mean over the walked bins
            block = got[:, signal * 3 * BINS : signal * 3 * BINS + phases * BINS]
            np.testing.assert_allclose(np.sum(block * w, axis=1), 0.0, atol=1e-12)
        forces = slice(2 * 3 * BINS, 2 * 3 * BINS + phases * BINS)
        np.testing.assert_array_equal(got[:, forces], f[:, forces])  # the GRF as they are
        # linear for given weights: the family's tangents map as the features do
        g = rng.normal(size=f.shape)
        np.testing.assert_allclose(restrict(f + g, w, BINS, phases), got + restrict(g, w, BINS, phases))


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def walks() -> dict[str, EvalWalk]:
    return {w.name: w for w in evaluation_set("test")}


def _run(lib: GaitLibrary, w: EvalWalk, provisional: bool, touchdown: bool = False) -> tuple[list, list]:
    """The estimates published and the actuation at every CoM sample."""
    cfg = EstimatorConfig(provisional=provisional, provisional_touchdown=touchdown)
    est = IntentEstimator(lib, w.walk.wearer, cfg)
    estimates, refs, _ = feed_synthesised(est, w.walk)
    return estimates, refs


def test_provisional_estimates_come_between_the_steps_and_change_none_of_theirs(
    lib: GaitLibrary, walks: dict[str, EvalWalk]
) -> None:
    """On a constant walk (1.10 m/s, +6 deg, step time 7 % off the library's): one provisional estimate a
    step (the mid-stance's), each stamped between two whole-step estimates, within 0.1 deg of the whole
    step's that follows it and within 1 deg and 0.05 m/s once the filter has three steps; the whole-step
    estimates and the actuation are those of the estimator without them, number for number. With the
    touchdown's prefix too, nothing changes: on steady ground the prefix never says a change of intent, so
    none of its estimates is published."""
    w = walks["family_incline_1.10_6deg"]
    plain, plain_refs = _run(lib, w, provisional=False)
    default = _run(lib, w, provisional=True)[0]
    assert [(e.stamp, e.slope) for e in default if not e.provisional] == [(e.stamp, e.slope) for e in plain]
    assert len(default) > 1.8 * len(plain)
    for a, b in itertools.pairwise(default):
        if a.provisional and not b.provisional and b.steps > 3:
            assert abs(math.degrees(a.slope - b.slope)) < 0.1 and abs(a.speed - b.speed) < 0.005
    both, refs = _run(lib, w, provisional=True, touchdown=True)
    whole = [e for e in both if not e.provisional]
    prov = [e for e in both if e.provisional]
    assert [(e.stamp, e.speed, e.slope) for e in whole] == [(e.stamp, e.speed, e.slope) for e in plain]
    for a, b in zip(whole, plain):
        np.testing.assert_array_equal(a.covariance, b.covariance)
    assert refs == plain_refs
    assert [(e.stamp, e.slope) for e in prov] == [(e.stamp, e.slope) for e in default if e.provisional]
    stamps = np.array([e.stamp for e in whole])
    per_step = np.bincount(np.searchsorted(stamps, [e.stamp for e in prov]), minlength=stamps.size + 1)
    assert per_step[1:-1].max() == 1 and np.median(per_step[1:-1]) == 1
    assert not set(stamps) & {e.stamp for e in prov}
    truth_v, truth_th = float(np.median(w.walk.truth_speed)), float(np.median(w.walk.truth_slope))
    late = [e for e in prov if e.steps > 3]
    assert late
    assert max(abs(e.speed - truth_v) for e in late) < 0.05
    assert max(abs(math.degrees(e.slope - truth_th)) for e in late) < 1.0
    assert all(e.covariance[1, 1] > 0.0 for e in prov)


@pytest.mark.parametrize("name", ["transition_slope_-6.6to+6.9_1.46", "transition_slope_0to-3.1_1.12"])
def test_at_a_change_the_provisional_estimates_take_the_new_slope_sooner(
    lib: GaitLibrary, walks: dict[str, EvalWalk], name: str
) -> None:
    """Test-split transitions: with the provisional estimates the estimate is within 1 deg and 0.05 m/s for
    good sooner than without them, and the slope held over the 3 steps from the change is nearer the truth
    than without them and than the kinematic baseline's (the figures beside each other in the message)."""
    walk = walks[name].walk
    change = the_change(walk)
    assert change is not None
    window = walk.com_valid & (walk.t >= change.time) & (walk.t < change.window_end)
    at, truth = walk.t[window], walk.truth_slope[window]

    def scores(est: list) -> tuple[float, float]:
        st = np.array([e.stamp for e in est])
        v, th = np.array([e.speed for e in est]), np.array([e.slope for e in est])
        return seconds_to_within(change, st, v, th) / change.step_time, held_rmse_deg(st, th, at, truth)

    with_prov, without = scores(_run(lib, walks[name], True)[0]), scores(_run(lib, walks[name], False)[0])
    base = kinematic_baseline(walk)
    base_rmse = held_rmse_deg(np.array([b.stamp for b in base]), np.array([b.slope for b in base]), at, truth)
    beside = (
        f"{name}: steps to within {with_prov[0]:.2f} (without provisional {without[0]:.2f}); held slope "
        f"RMSE over 3 steps {with_prov[1]:.2f} deg (without {without[1]:.2f}, kinematic baseline "
        f"{base_rmse:.2f})"
    )
    assert with_prov[0] < without[0], beside
    assert with_prov[1] < min(without[1], base_rmse), beside


def test_at_a_large_change_the_touchdown_prefix_says_it_within_the_first_new_step(lib: GaitLibrary) -> None:
    """+6.2 to -6.1 deg, a walk of the training split: a behaviour of the option, not an accuracy figure (the
    option's one setting, its gate, is the filter's change gate; of the test split's changes the prefix takes
    none). With the touchdown's prefix one more provisional estimate is published, within the first step on
    the new slope, at leg B's touchdown (its ``observed_until``), before that step's end, past half the
    change towards the new slope; its slope sd is wider than the whole steps'; the held slope's RMSE over
    the 3 steps after the change drops by more than 1 deg against the mid-stance's alone."""
    w = next(x for x in evaluation_set("train") if x.name == "transition_slope_+6.2to-6.1_1.23")
    change = the_change(w.walk)
    assert change is not None
    both = _run(lib, w, provisional=True, touchdown=True)[0]
    default = _run(lib, w, provisional=True)[0]
    extra = [e for e in both if (e.stamp, e.slope) not in {(d.stamp, d.slope) for d in default}]
    assert len(extra) == 1
    e = extra[0]
    assert change.time < e.observed_until <= e.stamp < change.time + change.step_time
    assert e.provisional
    assert e.slope < change.before.slope - 0.5 * (change.before.slope - change.after.slope)
    whole_sd = np.median([math.sqrt(d.covariance[1, 1]) for d in default if not d.provisional])
    assert math.sqrt(e.covariance[1, 1]) > whole_sd
    window = w.walk.com_valid & (w.walk.t >= change.time) & (w.walk.t < change.window_end)
    at, truth = w.walk.t[window], w.walk.truth_slope[window]

    def rmse(est: list) -> float:
        return held_rmse_deg(np.array([x.stamp for x in est]), np.array([x.slope for x in est]), at, truth)

    assert rmse(both) < rmse(default) - 1.0, (rmse(both), rmse(default))
