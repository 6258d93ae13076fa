"""The evaluation set: complete, reproducible, independent of the library, with the faults it claims.

Nothing here runs the estimator: these check the walks themselves against the library and against
physics (the human walk's momentum, the faults' sizes).
"""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import StepCondition
from dualslip_ros.errors import ParameterError
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model import baseline
from dualslip_ros.tools.accuracy import faults
from dualslip_ros.tools.accuracy.cli import markdown
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, build, evaluation_set
from dualslip_ros.tools.accuracy.family import GaitSpec, load_shipped, solve_missing
from dualslip_ros.tools.accuracy.human import human_walk
from dualslip_ros.tools.accuracy.methods import MethodResult, StepEstimate, touchdowns
from dualslip_ros.tools.accuracy.metrics import score
from dualslip_ros.tools.accuracy.recipes import KINDS, all_specs, recipes
from dualslip_ros.tools.accuracy.transitions import (
    NO_CHANGE,
    Change,
    held_rmse_deg,
    seconds_to_within,
    the_change,
    transition_score,
)


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def walks() -> dict[str, EvalWalk]:
    return {w.name: w for w in evaluation_set()}


def test_every_kind_has_train_and_test_walks(walks: dict[str, EvalWalk]) -> None:
    assert len(walks) >= 12
    for kind in KINDS:
        splits = {w.split for w in walks.values() if w.kind == kind}
        assert splits == {"train", "test"}, kind
    assert {w.name for w in evaluation_set("train")} | {w.name for w in evaluation_set("test")} == set(walks)
    assert not {w.name for w in evaluation_set("train")} & {w.name for w in evaluation_set("test")}


def test_walks_are_reproducible(lib: GaitLibrary, walks: dict[str, EvalWalk]) -> None:
    """A fresh build from the recipe gives the same samples (fixed seeds, shipped gaits)."""
    shipped = load_shipped()
    for r in recipes(lib):
        if r.name in ("family_slope_step_0to6_1.30", "sensor_100hz_dropouts_b", "human_decline"):
            again = build(r, lib, shipped).walk
            w = walks[r.name].walk
            assert np.array_equal(again.t, w.t) and np.array_equal(again.grf_left, w.grf_left)
            assert np.array_equal(again.com_velocity, w.com_velocity) and np.array_equal(
                again.com_valid, w.com_valid
            )


def test_every_model_gait_is_shipped_and_periodic(lib: GaitLibrary) -> None:
    """The shipped gaits satisfy the periodicity equalities in the baseline's own integrator."""
    shipped = load_shipped()
    specs = {seg.spec.key: seg.spec for r in recipes(lib) for seg in r.segments}
    assert set(specs) <= set(shipped)
    for key in list(specs)[::4]:
        spec = specs[key]
        res = baseline.constraints(
            spec.model(lib),
            np.array(shipped[key]),
            math.radians(spec.slope_deg),
            spec.speed,
            spec.step_time(lib, spec.slope_deg),
            spec.damping,
        )
        assert np.max(np.abs(res)) < 1e-6, key


def test_adding_gaits_to_a_complete_file_leaves_it_as_it_was(lib: GaitLibrary, tmp_path) -> None:
    """Every spec is shipped, so ``--add-gaits`` on the shipped file solves nothing and writes nothing."""
    shipped = Path(str(resources.files("dualslip_ros") / "data" / "eval_gaits.csv"))
    copy = tmp_path / "eval_gaits.csv"
    copy.write_bytes(shipped.read_bytes())
    logged: list[str] = []
    assert solve_missing(lib, all_specs(lib), copy, logged.append) == 0
    assert not logged and copy.read_bytes() == shipped.read_bytes()
    with pytest.raises(ParameterError):
        solve_missing(lib, all_specs(lib), tmp_path / "absent.csv")


def test_family_gaits_are_not_the_library_gaits(lib: GaitLibrary) -> None:
    """Step times 5-12 % off the library's at the same condition, and parameters far from its
    interpolation."""
    shipped = load_shipped()
    for r in recipes(lib):
        if r.kind not in ("family", "transition"):
            continue
        for seg in r.segments:
            spec: GaitSpec = seg.spec
            p = np.array(shipped[spec.key])
            slope = math.radians(spec.slope_deg)
            t_end = baseline.simulate(spec.model(lib), p, slope).t_end
            t_lib = float(lib.interpolate_events(spec.speed, slope)[2])
            assert 0.05 <= abs(t_end / t_lib - 1.0) <= 0.12, spec.key
            assert np.max(np.abs(p - lib.interpolate_params(spec.speed, slope))) > 5e-3, spec.key


def test_mean_velocity_of_a_clean_model_walk_is_the_truth(
    lib: GaitLibrary, walks: dict[str, EvalWalk]
) -> None:
    """A periodic gait's mean CoM velocity over whole steps is v (cos theta, sin theta)."""
    w = walks["family_offgrid_1.27_3.6deg"].walk
    sel = (w.t >= w.step_start[2]) & (w.t < w.step_start[18])
    v = w.com_velocity[sel].mean(axis=0)
    assert math.hypot(v[0], v[2]) == pytest.approx(1.27, abs=2e-3)
    assert math.degrees(math.atan2(v[2], v[0])) == pytest.approx(3.6, abs=0.05)


def test_sensor_faults_have_their_size(lib: GaitLibrary, walks: dict[str, EvalWalk]) -> None:
    clean = walks["family_offgrid_1.42_-5.3deg"].walk
    bias = walks["sensor_vz_bias_b"].walk
    odo = walks["sensor_odometry_b"].walk
    sel = clean.t > clean.step_start[2]
    assert np.mean(bias.com_velocity[sel, 2] - clean.com_velocity[sel, 2]) == pytest.approx(0.025, abs=2e-3)
    drift = (bias.com_position[-1, 2] - bias.com_position[0, 2]) - (
        clean.com_position[-1, 2] - clean.com_position[0, 2]
    )
    assert drift == pytest.approx(0.025 * (clean.t[-1] - clean.t[0]), rel=0.01)
    ratio = np.mean(odo.com_velocity[sel, 0]) / np.mean(clean.com_velocity[sel, 0])
    assert ratio == pytest.approx(1.04, abs=2e-3)
    drop = walks["sensor_100hz_dropouts_b"].walk
    assert np.median(np.diff(drop.t)) == pytest.approx(0.01)
    for valid in (drop.com_valid, drop.left_valid, drop.right_valid):
        assert 0.12 < 1.0 - valid.mean() < 0.18
    noisy = walks["sensor_grf_noise_b"].walk
    recipe = next(r for r in recipes(lib) if r.name == "sensor_grf_noise_b")
    exact = build(replace(recipe, grf_noise_bw=0.0), lib, load_shipped()).walk
    err = (noisy.grf_left - exact.grf_left) / noisy.wearer.weight
    assert np.std(err) == pytest.approx(0.05, rel=0.05)
    assert np.std(clean.grf_left - exact.grf_left) / noisy.wearer.weight == pytest.approx(0.01, rel=0.05)


def test_grf_lag_is_a_first_order_lag_of_its_time_constant(walks: dict[str, EvalWalk]) -> None:
    """A force switched on is at 1 - 1/e of its value one time constant (10 ms) later."""
    w = walks["family_offgrid_1.42_-5.3deg"].walk
    step = np.zeros_like(w.grf_left)
    step[w.t >= w.t[100], 2] = 1000.0
    lagged = faults.grf_lag(replace(w, grf_left=step, grf_right=step), 0.010)
    k = int(np.searchsorted(w.t, w.t[100] + 0.010 - 1e-9))
    assert lagged.grf_left[k, 2] == pytest.approx(1000.0 * (1.0 - math.exp(-1.0)), rel=1e-6)
    assert lagged.grf_left[99, 2] == 0.0


def test_heel_strike_adds_its_impulse_at_every_touchdown(lib: GaitLibrary) -> None:
    shipped = load_shipped()
    recipe = next(r for r in recipes(lib) if r.name == "family_offgrid_1.27_3.6deg")
    clean = build(replace(recipe, grf_noise_bw=0.0), lib, shipped).walk
    hit = faults.heel_strikes(clean, 0.5, 0.025)
    extra = np.sum(
        (hit.grf_left[:, 2] + hit.grf_right[:, 2]) - (clean.grf_left[:, 2] + clean.grf_right[:, 2])
    )
    impulse = extra * (clean.t[1] - clean.t[0])
    per_touchdown = 0.5 * clean.wearer.weight * 0.025 * 2.0 / math.pi  # half-sine
    n_touchdowns = len(clean.step_start)  # one per step (the first step's leg B included)
    assert impulse == pytest.approx(n_touchdowns * per_touchdown, rel=0.05)
    assert np.array_equal(hit.com_velocity, clean.com_velocity)  # the CoM is left as it was


@pytest.mark.parametrize("which", ["incline", "decline"])
def test_human_walk_is_consistent_with_its_forces(lib: GaitLibrary, which: str) -> None:
    """Mean vertical force 1 BW; the CoM velocity's change over a stride is the force's impulse."""
    from dualslip_ros.bags.walk_synthesis import similar_wearer

    wearer = similar_wearer(lib, 78.5, 0.92)
    w = human_walk(which, 4, 500.0, wearer)
    one = w.t < w.t[0] + 1.1 - 1e-9
    total = w.grf_left + w.grf_right
    assert np.mean(total[one, 2]) / wearer.weight == pytest.approx(1.0, abs=0.01)
    v = w.com_velocity[one].mean(axis=0)
    sign = 1.0 if which == "incline" else -1.0
    assert math.degrees(math.atan2(v[2], v[0])) == pytest.approx(sign * 7.5, abs=1e-6)
    # velocity change over the first 40 % of the stride against (F/m - g) integrated (the mean removed)
    acc = total[:, 2] / wearer.body_mass - wearer.gravity
    acc -= acc[one].mean()
    k = int(0.4 * one.sum())
    dv = np.trapezoid(acc[: k + 1], w.t[: k + 1])
    assert w.com_velocity[k, 2] - w.com_velocity[0, 2] == pytest.approx(dv, abs=1e-6)


# ---- transition walks and their metrics -------------------------------------------------------------
def _change_kind(before: GaitSpec, after: GaitSpec) -> str:
    if before.slope_deg == after.slope_deg:
        return "speed step"
    assert before.speed == after.speed, (before, after)
    if before.slope_deg == 0.0:
        return "level to ramp"
    if after.slope_deg == 0.0:
        return "ramp to level"
    assert before.slope_deg * after.slope_deg < 0.0, (before, after)
    return "ramp to ramp"


def test_transition_walks_cover_every_change_in_both_splits(
    lib: GaitLibrary, walks: dict[str, EvalWalk]
) -> None:
    """One abrupt change each, 10 steps before and 12 after; level to ramp, ramp to level, ramp to a ramp of
    the other sign and a speed step in each split, level to ramp both up and down."""
    kinds: dict[str, set[str]] = {"train": set(), "test": set()}
    ramps = set()
    for r in recipes(lib):
        if r.kind != "transition":
            continue
        assert [seg.steps for seg in r.segments] == [10, 12], r.name
        before, after = (seg.spec for seg in r.segments)
        kind = _change_kind(before, after)
        kinds[r.split].add(kind)
        if kind == "level to ramp":
            ramps.add(math.copysign(1.0, after.slope_deg))
        if kind == "speed step":
            assert abs(after.speed - before.speed) >= 0.2, r.name
        change = the_change(walks[r.name].walk)
        assert change is not None and change.step == 10, r.name
        assert change.after == StepCondition(after.speed, math.radians(after.slope_deg)), r.name
    every = {"level to ramp", "ramp to level", "ramp to ramp", "speed step"}
    assert kinds == {"train": every, "test": every}
    assert ramps == {1.0, -1.0}


def test_transition_conditions_are_new_off_grid_and_apart_from_the_other_split(lib: GaitLibrary) -> None:
    """Speeds 1.1-1.5 m/s, slopes within 8 deg, none a library grid point nor another walk's condition, new
    seeds; each at least 0.06 m/s or 1.5 deg from every condition of the other split (the test speed ramp's
    excepted, as for the spread gaits)."""
    rs = recipes(lib)
    conditions = {r.name: {(seg.spec.speed, seg.spec.slope_deg) for seg in r.segments} for r in rs}
    others = {c for r in rs if r.kind != "transition" for c in conditions[r.name]}
    seeds = [r.seed for r in rs]
    assert len(set(seeds)) == len(seeds)
    for r in rs:
        if r.kind != "transition":
            continue
        for v, th in conditions[r.name]:
            assert 1.1 <= v <= 1.5 and abs(th) <= 8.0, r.name
            assert (v, th) not in others, r.name
            on_grid = [abs(x / step - round(x / step)) < 1e-9 for x, step in ((v, 0.05), (th, 0.25))]
            assert not all(on_grid), (r.name, v, th)
            assert not on_grid[0], (r.name, v)  # the speed always off the grid
            for o in rs:
                if o.split == r.split or o.name == "family_speed_ramp_1.2to1.5":
                    continue
                for ov, oth in conditions[o.name]:
                    near = abs(v - ov) < 0.06 - 1e-9 and abs(th - oth) < 1.5 - 1e-9
                    assert not near, f"{r.name} ({v}, {th}) near {o.name} ({ov}, {oth})"


def _estimate(stamp: float, speed: float, slope_deg: float) -> StepEstimate:
    return StepEstimate(stamp, speed, math.radians(slope_deg), math.nan, math.nan, ())


def test_seconds_to_within_is_from_the_change_to_the_final_run_within_tolerance() -> None:
    new = StepCondition(1.4, math.radians(5.0))
    change = Change(20, 10.0, math.inf, 11.5, 0.5, StepCondition(1.4, 0.0), new)
    stamps = 8.25 + 0.5 * np.arange(24)  # one estimate per step, 8.25 ... 19.75 s
    speed = np.full(stamps.size, 1.4)
    # within 1 deg once at 10.25 s, out again at 10.75 s, within for good from 11.75 s
    slope = np.where((stamps >= 11.75) | (stamps == 10.25), 5.5, 0.0)
    assert seconds_to_within(change, stamps, speed, np.radians(slope)) == pytest.approx(1.75)
    slope_close = np.where(stamps >= 11.75, 5.99, 0.0)  # 0.99 deg off: within
    assert seconds_to_within(change, stamps, speed, np.radians(slope_close)) == pytest.approx(1.75)
    slope_out = np.where(stamps >= 11.75, 6.01, 0.0)  # 1.01 deg off: never within
    assert seconds_to_within(change, stamps, speed, np.radians(slope_out)) == math.inf
    slow = np.where(stamps >= 11.75, 1.34, 1.4)  # the slope within, the speed 0.06 m/s off from then on
    assert seconds_to_within(change, stamps, slow, np.radians(slope)) == math.inf
    late = np.where(stamps == stamps[-1], 0.0, 5.0)  # within, then off at the last estimate
    assert seconds_to_within(change, stamps, speed, np.radians(late)) == math.inf
    within = np.full(stamps.size, 5.0)  # within from before the change: its first estimate after it
    assert seconds_to_within(change, stamps, speed, np.radians(within)) == pytest.approx(0.25)


def test_held_slope_rmse_takes_the_latest_estimate_at_or_before_each_sample() -> None:
    stamps = np.array([0.0, 1.0, 2.0])
    slope = np.radians([0.0, 1.0, 2.0])
    at = np.array([-1.0, 0.5, 1.0, 1.5, 2.5])  # before the first estimate: left out
    # held: 0, 1 (at its stamp), 1, 2 deg against 1 deg: errors -1, 0, 0, +1
    assert held_rmse_deg(stamps, slope, at, np.radians(np.ones(5))) == pytest.approx(math.sqrt(0.5))
    assert math.isnan(held_rmse_deg(stamps, slope, np.array([-1.0]), np.zeros(1)))


def test_transition_score_on_a_walk(walks: dict[str, EvalWalk]) -> None:
    """On a 0 to -3.1 deg walk: an estimate exact from 1.5 steps after the change, held before at the old
    slope, gives 1.5 steps, the old error over half the 3 steps' samples; actuation in the first of the 3
    steps alone, a third of them."""
    walk = walks["transition_slope_0to-3.1_1.12"]
    w = walk.walk
    change = the_change(w)
    assert change is not None
    assert change.time == pytest.approx(w.step_start[10], abs=1.0 / 500.0) and change.time >= w.step_start[10]
    assert change.step_time == pytest.approx(w.step_start[11] - w.step_start[10])
    t_good = change.time + 1.5 * change.step_time
    ests = (_estimate(w.t[0] + 1.0, 1.12, 0.0), _estimate(t_good, 1.12, -3.1))
    valid = w.t[w.com_valid]
    served = valid < change.time + change.step_time
    res = score(walk, MethodResult("m", ests, math.nan, valid, served))
    assert res.change == "+0.0 -> -3.1 deg at 1.12 m/s"
    assert res.seconds_to_within == pytest.approx(1.5 * change.step_time)
    assert res.steps_to_within == pytest.approx(1.5)
    assert res.actuation_share_after_change == pytest.approx(1.0 / 3.0, abs=0.01)
    assert res.slope_rmse_after_change_deg == pytest.approx(3.1 * math.sqrt(0.5), abs=0.05)
    assert res.steps_observed_to_within == pytest.approx(1.5)  # no observed_until: its stamp
    # the floor: the old slope held to leg B's first touchdown on the new ground, within the first step
    contact = min(t for t, _ in touchdowns(w) if t >= change.time)
    assert 0.2 < (contact - change.time) / change.step_time < 0.7
    window = w.com_valid & (w.t >= change.time) & (w.t < change.window_end)
    share = float(np.mean(w.t[window] < contact))
    assert res.slope_rmse_floor_deg == pytest.approx(3.1 * math.sqrt(share), abs=1e-9)
    assert res.slope_rmse_floor_deg < res.slope_rmse_after_change_deg
    # an estimate about the first new step, published half a step after that step's end
    about = replace(ests[1], observed_until=change.time + change.step_time)
    late = score(walk, MethodResult("m", (ests[0], about), math.nan, valid, served))
    assert late.steps_to_within == pytest.approx(1.5) and late.steps_observed_to_within == pytest.approx(1.0)
    never = transition_score(w, MethodResult("m", ests[:1], math.nan))
    assert never.seconds_to_within == math.inf and never.steps_to_within == math.inf
    assert math.isnan(never.actuation_share_after_change)  # no actuation
    assert never.slope_rmse_after_change_deg == pytest.approx(3.1, abs=1e-9)
    assert transition_score(walks["family_level_1.30"].walk, MethodResult("m", ests, 0.0)) == NO_CHANGE
    assert the_change(walks["family_speed_ramp_1.2to1.5"].walk) is None  # more than one change


def test_transition_table_puts_the_estimator_beside_the_baseline(walks: dict[str, EvalWalk]) -> None:
    walk = walks["transition_slope_0to-3.1_1.12"]
    base = score(walk, MethodResult("estimator", (), math.nan))
    est = replace(base, steps_to_within=1.25, seconds_to_within=0.6, actuation_share_after_change=0.9)
    est = replace(
        est, slope_rmse_after_change_deg=0.5, steps_observed_to_within=1.0, slope_rmse_floor_deg=0.4
    )
    kin = replace(
        base, method="kinematic_baseline", steps_to_within=math.inf, slope_rmse_after_change_deg=2.0
    )
    md = markdown([est, kin])
    row = (
        "| transition_slope_0to-3.1_1.12 | test | +0.0 -> -3.1 deg at 1.12 m/s | 1.25 / never | 0.60 / never"
    )
    assert row + " | 1.00 | 90 % | 0.50 / 2.00 / 0.40 |" in md
