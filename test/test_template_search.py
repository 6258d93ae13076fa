"""The step matching's coarse-to-fine search finds the whole grid's best gait on other members' walks.

The walks are the evaluation set's training walks of other family members (solved by the scipy baseline,
never seeded by the library), so the library's templates are tested against gaits they do not hold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.estimator.matching import template_bank as matching
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.tools.accuracy import metrics
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import run_method

WALKS = ("family_level_1.30", "family_offgrid_1.27_3.6deg")


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


def _walk(name: str) -> EvalWalk:
    return next(w for w in evaluation_set("train") if w.name == name)


@pytest.mark.parametrize("name", WALKS)
def test_windowed_search_finds_the_whole_grids_minimum(
    lib: GaitLibrary, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[tuple[float, float]] = []
    search = matching.TemplateBank.chi2_near

    def checked(self, obs, prior, gate):  # type: ignore[no-untyped-def]
        near = search(self, obs, prior, gate)
        seen.append((float(np.min(near)), float(np.min(self.chi2(obs)))))
        return near

    monkeypatch.setattr(matching.TemplateBank, "chi2_near", checked)
    run_method(_walk(name), "estimator", lib)
    assert len(seen) >= 15
    near, full = np.array(seen).T
    # The prior may keep a change of intent out of the first node; beyond that the window holds the minimum.
    assert np.mean(near <= full * (1.0 + 1e-9)) >= 0.9, np.round(near / full, 2)


@pytest.mark.parametrize("name", WALKS)
def test_template_match_alone_lands_near_the_truth(lib: GaitLibrary, name: str) -> None:
    """The templates alone (no mean CoM velocity) within 0.1 deg / 0.01 m/s of the walk's intent (measured
    0.03 deg and 0.002 m/s with the family's unsampled directions fitted, 0.1-0.3 deg without them); the
    search that started from the default gaits alone placed ``family_level_1.30`` 3.4 deg off."""
    walk = _walk(name)
    est = run_method(walk, "estimator", lib).estimates
    k = metrics.step_of(walk, np.array([e.stamp for e in est]))
    first = metrics.segments(walk)
    conds = walk.walk.conditions
    err = [
        (e.template_speed - conds[i].speed, math.degrees(e.template_slope - conds[i].slope))
        for e, i in zip(est, k, strict=True)
        if 0 <= i < len(conds) and i - first[i] >= metrics.SETTLE_STEPS and math.isfinite(e.template_slope)
    ]
    assert len(err) >= 10
    dv, dt = np.mean(err, axis=0)
    assert abs(dt) < 0.1 and abs(dv) < 0.01, (dv, dt)


def test_the_match_moves_with_a_vertical_velocity_offset_by_a_measured_share(
    lib: GaitLibrary, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The coupling the filter is given: the match's slope moves with a vertical CoM velocity offset by a
    share of what the mean velocity's direction does (``v cos theta dtheta/db_z``), measured every 4 steps:
    on this walk (step time 8 % shorter than the library's) 0.63-0.995, median 0.93, with the 9-member
    family, whose members are 9 % of the step time apart on the short side, where the walk's gait lies
    (0.89-0.91 with the 7-member family, 4 % apart; 0.6 with single members), neither 0 nor beyond what the
    mean velocity's direction does."""
    from dualslip_ros.estimator.fusion import step_fusion as sf

    seen: list[float] = []
    measure = sf.StepFusion._coupling

    def recorded(self, win, ct, vel, grf, meas):  # type: ignore[no-untyped-def]
        c = measure(self, win, ct, vel, grf, meas)
        if c is not None:
            seen.append(float(c[1]) * meas.speed * math.cos(meas.slope))
        return c

    monkeypatch.setattr(sf.StepFusion, "_coupling", recorded)
    run_method(_walk("family_offgrid_1.27_3.6deg"), "estimator", lib)
    share = np.array(seen)
    assert share.size >= 15
    assert np.all((share > 0.5) & (share < 1.02)), np.round(share, 2)
    assert 0.8 < np.median(share) < 0.98, np.round(share, 2)


@pytest.mark.parametrize("offset_free", [False, True])
def test_offset_free_templates_do_not_move_with_a_vertical_velocity_offset(
    lib: GaitLibrary, monkeypatch: pytest.MonkeyPatch, offset_free: bool
) -> None:
    """``IntentEstimator(offset_free=True)`` (``accuracy``'s ``grf_only``): every step of a real walk observed
    again with its CoM velocity offset by 0.025 m/s vertically (an IMU-integrated CoM's) gives the same
    features and the same match; the estimator's own templates (mid-stance on the measured velocity) move."""
    from dualslip_ros.estimator.intent_estimator import IntentEstimator

    steps: list[tuple[object, ...]] = []
    match = matching.TemplateBank.match

    def recorded(self, win, com, grf_a, grf_b, wearer, noise, prior, gate):  # type: ignore[no-untyped-def]
        steps.append((win, com, grf_a, grf_b, wearer, noise, prior, gate))
        return match(self, win, com, grf_a, grf_b, wearer, noise, prior, gate)

    monkeypatch.setattr(matching.TemplateBank, "match", recorded)
    walk = _walk("family_offgrid_1.27_3.6deg").walk
    est = IntentEstimator(lib, walk.wearer, offset_free=offset_free)
    for i in range(walk.t.size):
        t = float(walk.t[i])
        est.add_grf(t, "left", walk.grf_left[i])
        est.add_grf(t, "right", walk.grf_right[i])
        est.add_com(t, walk.com_position[i], walk.com_velocity[i])
    assert len(steps) >= 15
    monkeypatch.undo()
    bank = est._bank
    moved = []
    for win, (ct, cv), grf_a, grf_b, wearer, noise, prior, gate in steps:
        shifted = cv.copy()
        shifted[:, 1] += 0.025
        a = bank.match(win, (ct, cv), grf_a, grf_b, wearer, noise, prior, gate)
        b = bank.match(win, (ct, shifted), grf_a, grf_b, wearer, noise, prior, gate)
        assert not isinstance(a, str) and not isinstance(b, str)
        if offset_free:
            np.testing.assert_allclose(b[1].z, a[1].z, rtol=0.0, atol=1e-12)
            assert (b[0].speed, b[0].slope) == pytest.approx((a[0].speed, a[0].slope), abs=1e-9)
        moved.append(math.degrees(b[0].slope - a[0].slope))
    if not offset_free:
        # about 0.9 of the 1.1 deg the offset makes of the mean velocity's direction at 1.27 m/s
        assert np.median(moved) > 0.5, np.round(moved, 2)


def test_no_coupling_is_measured_for_offset_free_templates(
    lib: GaitLibrary, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``grf_only`` runs offset-free templates, whose coupling to a CoM offset is zero by construction: the
    estimator measures none (the refit's own scatter would enter the filter as one); the default run does."""
    from dualslip_ros.estimator.fusion import step_fusion as sf

    calls: list[bool] = []
    measure = sf.StepFusion._coupling

    def counted(self, win, ct, vel, grf, meas):  # type: ignore[no-untyped-def]
        calls.append(self._bank.offset_free)
        return measure(self, win, ct, vel, grf, meas)

    monkeypatch.setattr(sf.StepFusion, "_coupling", counted)
    walk = _walk("family_offgrid_1.27_3.6deg")
    run_method(walk, "grf_only", lib)
    assert calls == []
    run_method(walk, "estimator", lib)
    assert len(calls) >= 15 and not any(calls)
