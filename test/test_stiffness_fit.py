"""The wearer's leg stiffness: the state's weighted mean (unit), and the estimator on walkers of other
stiffness, masses and leg lengths (accuracy's ``wearer`` walks: the scipy baseline's gaits, never a library
template), told their mass and leg length only, beside the single library's match."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from dualslip_ros.estimator.fusion.measures.stiffness_fit import StiffnessState
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.library.stiffness_set import StiffnessSet, load_stiffness_set
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import StepEstimate, run_method

SLICES = np.array([16.0, 20.0, 25.5, 31.0, 36.0])


def test_state_before_any_step_is_the_primary_slice_unsure() -> None:
    state = StiffnessState(SLICES, 2)
    est = state.estimate()
    assert est.value == pytest.approx(25.5, rel=1e-12) and math.isnan(est.sd)
    assert est.slice == 2 and est.steps == 0
    told = StiffnessState(SLICES, 2, prior=(20.0, 0.2)).estimate()
    assert told.value == pytest.approx(20.0) and told.sd == pytest.approx(4.0) and told.slice == 1
    alone = StiffnessState(SLICES[2:3], 0)
    alone.add(math.log(20.0), 0.01)
    # one slice: nothing to fit
    assert alone.estimate().value == pytest.approx(25.5, rel=1e-12) and math.isnan(alone.estimate().sd)


def test_state_is_the_weighted_mean_of_the_steps_and_widens_with_their_scatter() -> None:
    state = StiffnessState(SLICES, 2, memory=1e9)  # no forgetting: the plain weighted mean
    state.add(math.log(21.0), 0.01**2)
    state.add(math.log(23.0), 0.03**2)
    w = np.array([1 / 0.01**2, 1 / 0.03**2])
    u = np.log([21.0, 23.0])
    mean = float(np.sum(w * u) / w.sum())
    est = state.estimate()
    assert math.log(est.value) == pytest.approx(mean, abs=1e-9)  # forgetting 1e-9 per step
    birge = float(np.sum(w * (u - mean) ** 2))  # n - 1 = 1
    assert est.sd == pytest.approx(est.value * math.sqrt(birge / w.sum()), rel=1e-9)
    assert est.slice == 1  # nearest 20 in ratio
    # steps that agree within their noise do not widen it: the Birge ratio is floored at 1
    calm = StiffnessState(SLICES, 2, memory=1e9)
    for _ in range(4):
        calm.add(math.log(22.0), 0.05**2)
    assert calm.estimate().sd == pytest.approx(22.0 * 0.05 / 2.0, rel=1e-9)


def test_state_forgets_and_flags_an_estimate_beyond_the_slices() -> None:
    state = StiffnessState(SLICES, 2, memory=5.0)
    for _ in range(30):
        state.add(math.log(30.0), 0.02**2)
    for _ in range(30):
        state.add(math.log(18.0), 0.02**2)
    assert state.estimate().value == pytest.approx(18.0, rel=0.01)  # the old walker forgotten
    low = StiffnessState(SLICES, 2)
    for _ in range(5):
        low.add(math.log(9.0), 0.02**2)
    est = low.estimate()
    assert est.outside and est.slice == 0
    # held half the least spacing (36 / 31) below the lowest slice
    assert est.value == pytest.approx(16.0 * math.exp(-0.5 * math.log(36.0 / 31.0)), rel=1e-9)
    state.add(math.nan, 0.1)
    state.add(0.0, -1.0)
    assert state.steps == 60  # unusable measurements are not counted


def _run(walk: EvalWalk, library: StiffnessSet | GaitLibrary) -> list[StepEstimate]:
    """The estimator's estimates on ``walk`` as accuracy runs it (every sample in stamp order)."""
    return list(run_method(walk, "estimator", library).estimates)


@pytest.fixture(scope="module")
def wearer_walks() -> list[EvalWalk]:
    walks = [w for w in evaluation_set("test") if w.kind == "wearer"]
    assert len(walks) >= 3
    return walks[:2]


def test_estimator_finds_the_wearers_stiffness_and_its_templates_fit(wearer_walks: list[EvalWalk]) -> None:
    stiffness_set, single = load_stiffness_set(None), load_library(None)
    for walk in wearer_walks:
        w = walk.walk
        true_k = w.stiffness * w.wearer.leg_length / w.wearer.weight
        assert abs(true_k / 25.48 - 1.0) > 0.1  # not the library's wearer
        got = _run(walk, stiffness_set)
        assert len(got) >= 15
        tenth = got[9]
        assert abs(tenth.stiffness / true_k - 1.0) < 0.10, (walk.name, tenth.stiffness, true_k)
        assert math.isfinite(tenth.stiffness_sd) and tenth.stiffness_sd > 0.0
        assert "stiffness_outside_library" not in tenth.flags
        truth_v = float(np.median(w.truth_speed))
        truth_th = float(np.median(w.truth_slope))
        after = [e for e in got[4:] if math.isfinite(e.template_speed)]
        assert len(after) >= 0.9 * len(got[4:])  # every step but an edge match or two is matched
        speed_err = np.sqrt(np.mean([(e.template_speed - truth_v) ** 2 for e in after]))
        slope_err = np.degrees(np.sqrt(np.mean([(e.template_slope - truth_th) ** 2 for e in after])))
        # the baseline: the single library's templates, the wearer told its stiffness by default
        base = [e for e in _run(walk, single)[4:] if math.isfinite(e.template_speed)]
        base_speed = np.sqrt(np.mean([(e.template_speed - truth_v) ** 2 for e in base])) if base else math.inf
        assert speed_err < 0.02 and slope_err < 0.3, (walk.name, speed_err, slope_err)
        assert speed_err < 0.5 * base_speed, (walk.name, speed_err, base_speed)


def test_a_settled_stiffness_is_matched_at_its_two_bracketing_slices_only(
    wearer_walks: list[EvalWalk], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Once the estimate has settled, a step is matched against the two slices around it (and the primary at
    full resolution where it measures), and the estimates are those of matching every slice."""
    from dualslip_ros.estimator.fusion import slice_choice, step_fusion
    from dualslip_ros.estimator.matching.template_bank import TemplateBank

    stiffness_set, walk = load_stiffness_set(None), wearer_walks[0]
    settled = slice_choice.SETTLED_STEPS
    calls: list[int] = []
    per_step: list[int] = []
    bank_match, step_match = TemplateBank.match, step_fusion.StepFusion._match

    def counted(self: TemplateBank, *args: Any, **kwargs: Any) -> Any:
        calls.append(id(self))
        return bank_match(self, *args, **kwargs)

    def one_step(self: step_fusion.StepFusion, *args: Any) -> Any:
        calls.clear()
        got = step_match(self, *args)
        per_step.append(len(calls))
        return got

    monkeypatch.setattr(TemplateBank, "match", counted)
    monkeypatch.setattr(step_fusion.StepFusion, "_match", one_step)
    bracketed = _run(walk, stiffness_set)
    steps = list(per_step)
    monkeypatch.setattr(slice_choice, "SETTLED_STEPS", 10**6)  # every slice, every step
    every = _run(walk, stiffness_set)
    assert len(every) == len(bracketed) >= 15
    assert steps[:settled] == [5] * settled  # at first all five
    assert max(steps[10:]) <= 3, steps  # the bracket's two, and the primary where it measures
    for a, b in zip(bracketed, every):
        assert a.speed == pytest.approx(b.speed, abs=0.005)
        assert math.degrees(abs(a.slope - b.slope)) < 0.1
        assert a.stiffness == pytest.approx(b.stiffness, rel=0.01)
