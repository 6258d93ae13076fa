"""Consistency of the intent estimator with its own library: walks made of the library's gaits.

Walks are made from the library's templates (on grid) and from gaits the fast optimiser solves
between grid points seeded by the library's gait (the library's own member of the gait family
there), with the noise the estimator assumes (GRF 2 % body weight, CoM velocity 0.02 m/s), at
1 kHz unless said otherwise. The figures here show that the estimator reproduces the library it
was given (consistency); they are not accuracy figures, which come from ``test_accuracy.py`` and the
``accuracy`` command on walks the library never held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from dualslip_ros.bags.step_gaits import solved_step, template_step
from dualslip_ros.bags.walk_synthesis import StepCondition, solve_condition
from dualslip_ros.estimator.intent_estimator import IntentEstimate, IntentEstimator, WearerScaling
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model.dual_slip import DualSlipModel
from dualslip_ros.model.similarity import Similarity

from walks import Walk, feed, make_walk

DEG = math.pi / 180.0
# The 2-sigma ellipse read strictly: Mahalanobis radius 2 (a calibrated 2-D Gaussian puts 86.5 % inside;
# the looser reading, the ellipse holding 95.4 %, has radius^2 6.18).
TWO_SIGMA_M2 = 4.0

ON_GRID = [(1.2, 0.0), (1.35, 4.0 * DEG), (1.05, -6.0 * DEG), (1.5, -2.5 * DEG), (1.3, 8.0 * DEG)]
OFF_GRID = [
    (1.125, 2.125 * DEG),
    (1.275, -3.6 * DEG),
    (1.475, 5.3 * DEG),
    (1.025, -8.4 * DEG),
    (1.575, 0.4 * DEG),
    (1.325, 7.15 * DEG),
]


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@dataclass(frozen=True)
class Run:
    walk: Walk
    estimates: list[IntentEstimate]

    def errors(self, min_steps: int = 3) -> np.ndarray:
        """(speed error m/s, slope error rad, squared Mahalanobis distance) per estimate after
        ``min_steps``."""
        rows = []
        for e in self.estimates:
            if e.steps < min_steps:
                continue
            v, th = self.walk.truth_at(e.stamp)
            d = np.array([e.speed - v, e.slope - th])
            rows.append((d[0], d[1], float(d @ np.linalg.solve(e.covariance, d))))
        return np.array(rows)


def _run(
    lib: GaitLibrary,
    conditions: list[tuple[float, float]],
    solved: bool = False,
    seed: int = 0,
    **kw: object,
) -> Run:
    walk = make_walk(lib, conditions, solved=solved, seed=seed, **kw)
    est, _ = feed(IntentEstimator(lib), walk)
    return Run(walk, est)


@pytest.fixture(scope="module")
def steady_runs(lib: GaitLibrary) -> list[Run]:
    runs = [_run(lib, [c] * 10, seed=k) for k, c in enumerate(ON_GRID)]
    runs += [_run(lib, [c] * 10, solved=True, seed=100 + k) for k, c in enumerate(OFF_GRID)]
    return runs


def test_off_grid_library_walks_are_solved_not_interpolated(lib: GaitLibrary) -> None:
    """The off-grid walks come from solved gaits (otherwise the test below would be the on-grid one)."""
    v, th = OFF_GRID[0]
    model = DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)
    same = Similarity(1.0, 1.0, 1.0, 1.0)
    solved = solved_step(model, solve_condition(model, lib, StepCondition(v, th)), same)
    interpolated = template_step(lib, v, th, same)
    local = np.linspace(0.0, min(solved.duration, interpolated.duration), 400)
    diff = max(
        float(np.nanmax(np.abs(a - b))) for a, b in zip(solved.sample(local), interpolated.sample(local))
    )
    assert diff > 0.0
    assert not any(np.isclose(v, lib.speeds)) and not any(np.isclose(th, lib.slopes))


@pytest.mark.parametrize("which", ["on_grid", "off_grid"])
def test_library_walks_are_reproduced(steady_runs: list[Run], which: str) -> None:
    runs = steady_runs[: len(ON_GRID)] if which == "on_grid" else steady_runs[len(ON_GRID) :]
    for run in runs:
        err = run.errors()
        assert len(err) >= 6, "too few estimates: steps were missed"
        rmse_speed = math.sqrt(np.mean(err[:, 0] ** 2))
        rmse_slope = math.sqrt(np.mean(err[:, 1] ** 2)) / DEG
        truth = run.walk.step_speed[0], run.walk.step_slope[0] / DEG
        assert rmse_speed <= 0.02, f"speed RMSE {rmse_speed:.4f} m/s at {truth}"
        assert rmse_slope <= 0.3, f"slope RMSE {rmse_slope:.3f} deg at {truth}"
        assert all(e.in_library and not e.flags for e in run.estimates if e.steps >= 3)


def test_estimate_is_continuous_not_snapped_to_the_grid(lib: GaitLibrary, steady_runs: list[Run]) -> None:
    """Off-grid truth 1/4..1/2 cell from the nodes: the estimates land much closer to the truth."""
    for run in steady_runs[len(ON_GRID) :]:
        v = run.walk.step_speed[0]
        node_gap = min(abs(lib.speeds - v)) / 0.05
        if node_gap < 0.2:
            continue
        late = [e for e in run.estimates if e.steps >= 3]
        assert all(e.in_library for e in late)  # the matched gait, not a flagged fallback
        speeds = np.array([e.speed for e in late])
        assert np.median(np.abs(speeds - v)) < 0.2 * node_gap * 0.05
        assert np.min(np.abs(speeds[:, None] - lib.speeds[None, :])) > 1e-4


def test_covariance_is_consistent_on_library_walks(steady_runs: list[Run]) -> None:
    """After convergence the truth is inside the 2-sigma ellipse for at least 90 % of the steps."""
    m2 = np.concatenate([run.errors()[:, 2] for run in steady_runs])
    coverage = float(np.mean(m2 <= TWO_SIGMA_M2))
    assert coverage >= 0.9, f"2-sigma coverage {coverage:.3f}"
    # and not absurdly wide: the reported speed sd is what the default CoM source's possible scale error (2 %,
    # not identified on these unscaled walks) leaves, 2 % of the speed, and little more
    ratio = [
        math.sqrt(e.covariance[0, 0]) / e.speed for run in steady_runs for e in run.estimates if e.steps >= 3
    ]
    assert max(ratio) < 0.025


def test_library_slope_step_is_followed_within_two_steps(lib: GaitLibrary) -> None:
    change = 6
    run = _run(lib, [(1.2, 0.0)] * change + [(1.2, 6.0 * DEG)] * 8, solved=True, seed=7)
    t_change = run.walk.step_end[change - 1]
    after = [e for e in run.estimates if e.stamp > run.walk.step_end[change]]  # from the 2nd step at 6 deg
    before = [e for e in run.estimates if e.stamp < t_change and e.steps >= 3]
    assert len(after) >= 6 and before
    for e in before:
        assert abs(e.slope) < 0.3 * DEG
    for e in after:
        v, th = run.walk.truth_at(e.stamp)
        assert th == pytest.approx(6.0 * DEG)
        assert abs(e.slope - th) < 1.0 * DEG and abs(e.speed - v) < 0.05
        assert e.in_library and e.confidence > 0.5  # followed by the filter, not only flagged kinematics


def test_library_speed_ramp_is_followed_within_two_steps(lib: GaitLibrary) -> None:
    ramp = [(1.1 + 0.04 * k, 0.5 * DEG) for k in range(1, 11)]
    conditions = [(1.1, 0.5 * DEG)] * 4 + ramp + [(1.5, 0.5 * DEG)] * 4
    run = _run(lib, conditions, solved=True, seed=11)
    start = run.walk.step_end[3]  # the ramp's first step ends at step_end[4]
    checked = 0
    for e in run.estimates:
        if e.stamp <= run.walk.step_end[5]:  # two steps into the ramp
            continue
        v, th = run.walk.truth_at(e.stamp)
        assert abs(e.speed - v) < 0.05, f"{e.speed:.3f} vs {v:.3f} at {e.stamp - start:.2f} s into the ramp"
        assert abs(e.slope - th) < 1.0 * DEG
        assert e.in_library and e.confidence > 0.5
        checked += 1
    assert checked >= 10


def test_low_sample_rate_still_works(lib: GaitLibrary) -> None:
    run = _run(lib, [(1.25, 3.0 * DEG)] * 10, rate=100.0, seed=4)
    err = run.errors()
    assert len(err) >= 5
    assert math.sqrt(np.mean(err[:, 0] ** 2)) <= 0.02
    assert math.sqrt(np.mean(err[:, 1] ** 2)) <= 0.3 * DEG


def test_legs_may_start_either_way(lib: GaitLibrary) -> None:
    run = _run(lib, [(1.4, -4.0 * DEG)] * 8, seed=5, first_leg_a="right")
    err = run.errors()
    assert len(err) >= 4 and np.all(np.abs(err[:, 1]) < 0.3 * DEG) and np.all(np.abs(err[:, 0]) < 0.02)


def test_dynamically_similar_wearer_uses_the_same_library(lib: GaitLibrary) -> None:
    """60 kg, 0.9 m and the library's k L/(m g): speeds scale by sqrt(L), slopes are the same."""
    wearer = WearerScaling(
        body_mass=60.0, leg_length=0.9, leg_stiffness=lib.dimensionless_stiffness * 60.0 * 9.81 / 0.9
    )
    sim = Similarity.between(wearer, lib.mass, lib.nominal_length, lib.gravity)
    walk = make_walk(lib, [(1.3, 3.0 * DEG)] * 10, seed=1, wearer=wearer)
    estimator = IntentEstimator(lib, wearer)
    estimates, _ = feed(estimator, walk)
    late = [e for e in estimates if e.steps >= 3]
    assert len(late) >= 5
    for e in late:
        assert abs(e.speed - 1.3 * sim.speed) < 0.02 and abs(e.slope - 3.0 * DEG) < 0.3 * DEG
        assert "stiffness_mismatch" not in e.flags
    st = estimator.status
    assert st.dimensionless_stiffness == pytest.approx(st.library_dimensionless_stiffness)
    # The same walk read as a default wearer's does not fit the templates (the mean CoM velocity still
    # carries the speed): scaling matters.
    wrong, _ = feed(IntentEstimator(lib), walk)
    assert "unlike_library" in wrong[-1].flags and wrong[-1].reduced_chi2 > 3.0 * late[-1].reduced_chi2


def test_far_dimensionless_stiffness_is_reported(lib: GaitLibrary) -> None:
    wearer = WearerScaling(body_mass=60.0, leg_length=0.9, leg_stiffness=40000.0)
    estimator = IntentEstimator(lib, wearer)
    st = estimator.status
    assert st.dimensionless_stiffness > 1.25 * st.library_dimensionless_stiffness
    assert "dimensionless stiffness" in st.last_problem
    estimates, _ = feed(estimator, make_walk(lib, [(1.2, 0.0)] * 5, seed=2))
    assert estimates and all("stiffness_mismatch" in e.flags for e in estimates)


# ---- the reference actuation ------------------------------------------------------------------
Actuated = tuple[Walk, list, IntentEstimator]


@pytest.fixture(scope="module")
def actuated(lib: GaitLibrary) -> Actuated:
    walk = make_walk(lib, [(1.3, 2.0 * DEG)] * 10, seed=8)
    estimator = IntentEstimator(lib)
    _, refs = feed(estimator, walk, actuation=True)
    return walk, refs, estimator


def test_actuation_follows_the_matched_gait(lib: GaitLibrary, actuated: Actuated) -> None:
    walk, refs, _ = actuated
    assert len(refs) > 2000  # published for every com sample once locked
    stamps = np.array([r.stamp for r in refs])
    k = np.clip(np.searchsorted(walk.com_t, stamps - 1e-6), 0, walk.com_t.size - 1)
    for side in ("left", "right"):
        legs = [getattr(r, side) for r in refs]
        free = np.array([leg.free_length for leg in legs])
        stance = np.array([leg.in_stance for leg in legs])
        truth = getattr(walk, f"free_{side}")[k]
        both = stance & np.isfinite(truth)
        assert np.mean(stance == np.isfinite(truth)) > 0.97  # contact state agrees (edges excepted)
        assert np.max(np.abs(free[both] - truth[both])) < 0.003  # m
        force = np.array([leg.axial_force for leg in legs])
        assert np.all(force >= 0.0) and np.all(force[~stance] == 0.0) and force[stance].max() > 300.0
        rate = np.array([leg.free_length_rate for leg in legs])
        # the rate is the derivative of the free length (away from phase switches)
        fd = np.gradient(free, stamps)
        smooth = np.abs(np.gradient(rate, stamps)) < 1e-6
        assert np.median(np.abs(rate[smooth] - fd[smooth])) < 1e-6
    p = lib.interpolate_params(1.3, 2.0 * DEG)
    for r in refs:
        assert 0.0 <= r.phase < 1.0
        assert r.next_touchdown_angle == pytest.approx(p[10], abs=0.01)
        assert r.next_free_length_td == pytest.approx(p[4], abs=0.003)
        assert r.next_free_length_lo == pytest.approx(p[6], abs=0.003)


def test_swing_leg_moves_linearly_from_lift_off_to_touchdown_length(actuated: Actuated) -> None:
    _, refs, _ = actuated
    swing = [r.left for r in refs if not r.left.in_stance]
    rates = {round(leg.free_length_rate, 9) for leg in swing if leg.free_length_rate != 0.0}
    assert len(rates) <= 3  # one rate per step (the estimate moves a little between steps)
    first = refs[next(i for i, r in enumerate(refs) if not r.left.in_stance)]
    assert first.left.free_length == pytest.approx(first.next_free_length_lo, abs=0.003)


def test_actuation_lengths_stay_in_the_library_range(lib: GaitLibrary, actuated: Actuated) -> None:
    _, refs, _ = actuated
    lo = float(np.min(lib.params[..., [3, 4, 6]][lib.feasible]))
    hi = float(np.max(lib.params[..., [3, 4, 6]][lib.feasible]))
    lengths = np.array([[r.left.free_length, r.right.free_length] for r in refs])
    assert np.all(lengths >= lo - 1e-12) and np.all(lengths <= hi + 1e-12)


def test_actuation_is_withheld_before_lock_and_when_a_stream_stops(lib: GaitLibrary) -> None:
    walk = make_walk(lib, [(1.2, 0.0)] * 8, seed=9)
    estimator = IntentEstimator(lib)
    first_ref = None
    first_lock = None
    for stamp, stream, vec, vel in walk.samples():
        if stream == "com":
            est = estimator.add_com(stamp, vec, vel)
            if est is not None and first_lock is None and estimator.status.state == "locked":
                first_lock = stamp
            ref = estimator.actuation(stamp)
            if ref is not None and first_ref is None:
                first_ref = stamp
        else:
            estimator.add_grf(stamp, stream, vec)
    assert first_lock is not None and first_ref is not None and first_ref >= first_lock
    end = walk.com_t[-1]
    assert estimator.actuation(end) is not None
    # grf/left falls silent while the others continue
    for k in range(1, 400):
        t = end + k * 1e-3
        estimator.add_grf(t, "right", walk.grf_right[-1])
        estimator.add_com(t, walk.com_p[-1], walk.com_v[-1])
    t = end + 0.4
    assert estimator.stale_streams(t) == ("grf/left",)
    assert estimator.actuation(t) is None
    assert estimator.status.state == "stale"
