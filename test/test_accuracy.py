"""Accuracy on walks the library never held, each figure beside the kinematic baseline of the same run.

Walks come from the evaluation set (:mod:`dualslip_ros.tools.accuracy`): test-split walks, which the
estimator is not tuned on. ``MEASURED`` holds what ``accuracy`` printed for the estimator on them
(doc/accuracy.md); each threshold is at most 3x that figure, so a regression fails. The kinematic
baseline (mean CoM velocity between touchdowns of one leg) is measured beside every figure and named
in every message.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import StepCondition
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.tools.accuracy.cli import main, within_bound
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import (
    MethodResult,
    StepEstimate,
    kinematic_baseline,
    run_method,
    touchdowns,
)
from dualslip_ros.tools.accuracy.metrics import Score, score

# What the estimator's whole-step estimates scored (slope RMSE deg, speed RMSE m/s) on these test walks, from
# `accuracy` (the CoM biases held as known by the gains and published, the horizontal scale measured against
# the GRF impulse, the templates' error, the kinematics' noise and the legs' asymmetry learnt online; the
# family's short side, -36 .. +12 %).
MEASURED = {
    "family_offgrid_1.42_-5.3deg": (0.029, 0.0005),
    "family_slope_step_0to6_1.30": (0.044, 0.0011),
    "sensor_vz_bias_b": (1.010, 0.0027),
    "sensor_odometry_b": (0.057, 0.0140),
    "sensor_100hz_dropouts_b": (0.091, 0.0015),
    "human_decline": (0.038, 0.0006),
}
# The largest median published slope sd on the walks above with the default com_source (imu): the share of a
# possible 0.02 m/s CoM offset, which no measurement tells from a slope (0.75-1.07 deg on every walk).
MEASURED_SLOPE_SD_DEG = 0.96
FACTOR = 3.0


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def scored(lib: GaitLibrary) -> dict[str, tuple[EvalWalk, dict[str, MethodResult], dict[str, Score]]]:
    out = {}
    for w in evaluation_set("test"):
        if w.name in MEASURED:
            methods = ("estimator", "matched_source", "kinematic_baseline")
            res = {m: run_method(w, m, lib) for m in methods}
            out[w.name] = (w, res, {m: score(w, r) for m, r in res.items()})
    assert set(out) == set(MEASURED)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(MEASURED))
def test_estimator_accuracy_on_a_test_walk(scored, name: str) -> None:
    _, _, s = scored[name]
    est, base = s["estimator"], s["kinematic_baseline"]
    slope, speed = MEASURED[name]
    beside = (
        f"estimator {est.slope_rmse_deg:.3f} deg / {est.speed_rmse_mps:.4f} m/s, kinematic baseline "
        f"{base.slope_rmse_deg:.3f} deg / {base.speed_rmse_mps:.4f} m/s"
    )
    assert est.n_scored >= 10, beside
    assert est.slope_rmse_deg <= FACTOR * slope, beside
    assert est.speed_rmse_mps <= max(FACTOR * speed, 0.003), beside
    assert base.n_scored >= 10 and math.isfinite(base.slope_rmse_deg)


@pytest.mark.slow
def test_the_default_is_no_worse_than_the_mean_com_velocity_it_is_given(scored) -> None:
    """With its defaults (``com_source`` imu) the estimator holds the CoM's biases as known unless measured:
    on a clean CoM it is within 1.1 x (or +0.03 deg / +0.003 m/s) of the kinematic baseline, where the CoM
    has a vertical offset (which no measurement tells from a slope) no worse than 1.05 x it, and an odometry
    scale error is measured against the GRF impulse and corrected (the baseline is 0.05 m/s off)."""
    for name, (walk, _, s) in scored.items():
        est, base = s["estimator"], s["kinematic_baseline"]
        beside = (
            f"{name}: estimator {est.slope_rmse_deg:.3f} deg / {est.speed_rmse_mps:.4f} m/s, kinematic "
            f"baseline {base.slope_rmse_deg:.3f} deg / {base.speed_rmse_mps:.4f} m/s"
        )
        if walk.com_vertical_offset:
            assert est.slope_rmse_deg <= 1.05 * base.slope_rmse_deg, beside
        elif walk.com_scale_error:
            assert est.speed_rmse_mps <= 0.02 < base.speed_rmse_mps, beside
        else:
            assert within_bound(est, base), beside
        assert est.actuation_share >= 0.9, f"{name}: actuation {est.actuation_share:.2f}"


@pytest.mark.slow
def test_told_the_com_source_the_covariance_is_the_errors(scored) -> None:
    """Run with the ``com_source`` that describes its CoM (motion_capture on a clean one), the estimate's
    published covariance holds its error: pooled 2-sigma coverage 85-99 % over these walks, and on a clean
    CoM a median published slope sd at most 3 x the slope RMSE (at 0.02 m/s of possible offset, imu's, it is
    0.8-1 deg whatever the error)."""
    n = hits = 0.0
    for name, (walk, res, s) in scored.items():
        told = s["matched_source"]
        n += told.n_scored
        hits += told.coverage_2sigma * told.n_scored
        if not (walk.com_vertical_offset or walk.com_scale_error):
            assert told.slope_sd_deg <= 3.0 * told.slope_rmse_deg, (
                f"{name}: published slope sd {told.slope_sd_deg:.3f} deg, RMSE {told.slope_rmse_deg:.3f} deg"
            )
    assert 0.85 <= hits / n <= 0.99, f"pooled coverage {hits / n:.3f}"


@pytest.mark.slow
def test_slope_step_is_followed_within_two_steps(scored) -> None:
    _, _, s = scored["family_slope_step_0to6_1.30"]
    est, base = s["estimator"], s["kinematic_baseline"]
    assert est.steps_to_follow_change <= 2, (
        f"estimator {est.steps_to_follow_change}, baseline {base.steps_to_follow_change}"
    )
    assert base.steps_to_follow_change <= 3  # one stride window behind, by construction


@pytest.mark.slow
def test_coverage_and_reported_spread(scored) -> None:
    """The truth inside 2 sigma on at least 85 % of the scored steps of every walk, the vertical-bias one
    included (its published slope sd is the size of its error, not a fifth of it as the gains' covariance
    said), and the spread not grown beyond 3x."""
    for name, (_, res, s) in scored.items():
        est = s["estimator"]
        assert est.coverage_2sigma >= 0.85, f"{name}: {est.coverage_2sigma:.2f}"
        assert est.coverage_slope >= 0.85, f"{name}: slope {est.coverage_slope:.2f}"
        sd = np.degrees(np.median([e.slope_sd for e in res["estimator"].estimates]))
        assert sd <= FACTOR * MEASURED_SLOPE_SD_DEG, f"{name}: median slope sd {sd:.2f} deg"
        if name == "sensor_vz_bias_b":
            assert sd >= 0.5 * est.slope_rmse_deg, f"{name}: sd {sd:.2f} against {est.slope_rmse_deg:.2f} deg"


# ---- the metrics and the baseline on walks whose answer is known -----------------------------------
def _fake_walk(walk: EvalWalk, conditions: list[StepCondition]) -> EvalWalk:
    w = walk.walk
    starts = w.t[0] + 0.5 * np.arange(len(conditions))
    return replace(walk, walk=replace(w, step_start=starts, conditions=tuple(conditions)))


def test_score_of_known_estimates() -> None:
    base = evaluation_set("train")[0]
    conds = [StepCondition(1.2, 0.0)] * 6 + [StepCondition(1.2, math.radians(5.0))] * 6
    walk = _fake_walk(base, conds)
    t0 = walk.walk.step_start[0]
    ests = []
    for k, c in enumerate(conds):
        stamp = t0 + 0.5 * k + 0.5  # at the end of step k: about step k
        late = k in (6, 7)  # two steps behind the change
        slope = 0.0 if late else c.slope + math.radians(0.1)
        ests.append(
            StepEstimate(stamp, c.speed + 0.01, slope, 0.02, math.radians(0.2), ("x",) if k == 3 else ())
        )
    # provisional estimates (stamped within steps 4 and 10, 2 deg off) are scored apart from the whole steps'
    prov = [
        StepEstimate(
            t0 + 0.5 * k + 0.25, 1.2, conds[k].slope + math.radians(2.0), 0.02, 0.01, (), provisional=True
        )
        for k in (4, 10)
    ]
    s = score(walk, MethodResult("m", tuple(sorted(ests + prov, key=lambda e: e.stamp)), 0.5))
    assert s.n_provisional == 2 and s.provisional_slope_rmse_deg == pytest.approx(2.0)
    assert s.provisional_speed_rmse_mps == pytest.approx(0.0)
    # scored: steps 3-5 and 9-11 (from the 4th step of each segment)
    assert s.n_scored == 6 and s.n_estimates == len(ests)
    assert s.speed_rmse_mps == pytest.approx(0.01) and s.speed_bias_mps == pytest.approx(0.01)
    assert s.slope_rmse_deg == pytest.approx(0.1) and s.slope_bias_deg == pytest.approx(0.1)
    assert s.coverage_2sigma == pytest.approx(1.0)
    assert s.steps_to_follow_change == 3.0  # steps 6 and 7 are 5 deg off, step 8 (the 3rd) is within 1 deg
    assert s.flags == "x:17%"
    assert s.actuation_share == 0.5


def test_kinematic_baseline_is_the_truth_on_a_clean_model_walk(lib: GaitLibrary) -> None:
    w = next(w for w in evaluation_set("train") if w.name == "family_level_1.30")
    td = touchdowns(w.walk)
    assert len(td) == len(w.walk.step_start)  # one per step: the walk starts at mid-stance, leg B in swing
    sides = [side for _, side in td]
    assert all(a != b for a, b in itertools.pairwise(sides))  # legs alternate
    est = kinematic_baseline(w.walk)
    speeds = np.array([e.speed for e in est])
    assert np.all(np.abs(speeds - 1.30) < 0.003)


@pytest.mark.slow
def test_accuracy_command_writes_the_table_and_plots(tmp_path) -> None:
    out = tmp_path / "acc"
    assert main(["--output", str(out), "--walks", "human_incline,family_level_1.30"]) == 0
    rows = (out / "accuracy.csv").read_text().splitlines()
    assert rows[0].startswith(
        "walk,kind,split,method,slope_rmse_deg,speed_rmse_mps,slope_bias_deg,speed_bias_mps,coverage_2sigma"
    )
    assert len(rows) == 1 + 2 * 6
    methods = {"estimator", "templates", "matched_source", "drift_free", "grf_only", "kinematic_baseline"}
    assert {r.split(",")[3] for r in rows[1:]} == methods
    md = (out / "accuracy.md").read_text()
    assert "| human_incline | train | kinematic_baseline |" in md
    assert "| human_incline | train | templates |" in md
    assert "Estimator 2-sigma coverage pooled over the scored steps: " in md
    assert "Told the CoM source (`matched_source`), per kind of walk:" in md
    assert (out / "human_incline.png").stat().st_size > 10000
    assert main(["--output", str(out), "--walks", "no_such_walk"]) == 1
