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
from dualslip_ros.tools.accuracy.cli import main
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import (
    MethodResult,
    StepEstimate,
    kinematic_baseline,
    run_method,
    touchdowns,
)
from dualslip_ros.tools.accuracy.metrics import Score, score

# What the estimator scored (slope RMSE deg, speed RMSE m/s) on these test walks, from `accuracy` (the
# issue-14 estimator: templates and kinematics in one fit with CoM bias states, the search over every member,
# the family's two unsampled directions fitted in the match, the match's coupling to the bias modelled, the
# model error E measured over the training split, the family fit one-sided at the family's last member).
MEASURED = {
    "family_offgrid_1.42_-5.3deg": (0.066, 0.0016),
    "family_slope_step_0to6_1.30": (0.122, 0.0018),
    "sensor_vz_bias_b": (0.932, 0.0063),
    "sensor_odometry_b": (0.152, 0.0054),
    "sensor_100hz_dropouts_b": (0.140, 0.0014),
    "human_decline": (0.101, 0.0008),
}
# The largest median published slope sd on the walks above (0.72-0.96 deg): the estimate's error covariance,
# which holds the share of a possible CoM offset (the prior's 0.02 m/s) that the templates cannot tell from a
# slope (they move with it by 0.9 of what the mean velocity does), on every walk.
MEASURED_SLOPE_SD_DEG = 0.96
# ``drift_free`` (the estimator told the CoM has no bias) as `accuracy` printed it on two of the walks
MEASURED_DRIFT_FREE = {"family_offgrid_1.42_-5.3deg": (0.030, 0.0004), "sensor_vz_bias_b": (0.993, 0.0026)}
FACTOR = 3.0


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def scored(lib: GaitLibrary) -> dict[str, tuple[EvalWalk, dict[str, MethodResult], dict[str, Score]]]:
    out = {}
    for w in evaluation_set("test"):
        if w.name in MEASURED:
            methods = ("estimator", "kinematic_baseline")
            if w.name in MEASURED_DRIFT_FREE:
                methods += ("drift_free",)
            res = {m: run_method(w, m, lib) for m in methods}
            out[w.name] = (w, res, {m: score(w, r) for m, r in res.items()})
    assert set(out) == set(MEASURED)
    return out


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


def test_the_bias_states_trade_clean_walks_for_biased_ones(scored) -> None:
    """Told the CoM is drift-free the estimator is the kinematics' equal on a clean walk; with its bias states
    (the default) it beats them where the CoM has a vertical offset, and pays on the clean walk."""
    clean = scored["family_offgrid_1.42_-5.3deg"][2]
    biased = scored["sensor_vz_bias_b"][2]
    for name, s in (("family_offgrid_1.42_-5.3deg", clean), ("sensor_vz_bias_b", biased)):
        free, base = s["drift_free"], s["kinematic_baseline"]
        slope, speed = MEASURED_DRIFT_FREE[name]
        beside = f"{name}: drift_free {free.slope_rmse_deg:.3f} deg, baseline {base.slope_rmse_deg:.3f} deg"
        assert free.slope_rmse_deg <= FACTOR * slope, beside
        assert free.speed_rmse_mps <= max(FACTOR * speed, 0.003), beside
        assert free.slope_rmse_deg <= 1.5 * base.slope_rmse_deg + 0.01, beside
    assert biased["estimator"].slope_rmse_deg < 0.95 * biased["kinematic_baseline"].slope_rmse_deg
    assert biased["estimator"].slope_rmse_deg < biased["drift_free"].slope_rmse_deg


def test_slope_step_is_followed_within_two_steps(scored) -> None:
    _, _, s = scored["family_slope_step_0to6_1.30"]
    est, base = s["estimator"], s["kinematic_baseline"]
    assert est.steps_to_follow_change <= 2, (
        f"estimator {est.steps_to_follow_change}, baseline {base.steps_to_follow_change}"
    )
    assert base.steps_to_follow_change <= 3  # one stride window behind, by construction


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
    s = score(walk, MethodResult("m", tuple(ests), 0.5))
    # scored: steps 3-5 and 9-11 (from the 4th step of each segment)
    assert s.n_scored == 6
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


def test_accuracy_command_writes_the_table_and_plots(tmp_path) -> None:
    out = tmp_path / "acc"
    assert main(["--output", str(out), "--walks", "human_incline,family_level_1.30"]) == 0
    rows = (out / "accuracy.csv").read_text().splitlines()
    assert rows[0].startswith(
        "walk,kind,split,method,slope_rmse_deg,speed_rmse_mps,slope_bias_deg,speed_bias_mps,coverage_2sigma"
    )
    assert len(rows) == 1 + 2 * 5
    methods = {"estimator", "templates", "drift_free", "grf_only", "kinematic_baseline"}
    assert {r.split(",")[3] for r in rows[1:]} == methods
    md = (out / "accuracy.md").read_text()
    assert "| human_incline | train | kinematic_baseline |" in md
    assert "| human_incline | train | templates |" in md
    assert "Estimator 2-sigma coverage pooled over the scored steps: " in md
    assert (out / "human_incline.png").stat().st_size > 10000
    assert main(["--output", str(out), "--walks", "no_such_walk"]) == 1
