"""The evaluation set: complete, reproducible, independent of the library, with the faults it claims.

Nothing here runs the estimator: these check the walks themselves against the library and against
physics (the human walk's momentum, the faults' sizes).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model import baseline
from dualslip_ros.tools.accuracy import faults
from dualslip_ros.tools.accuracy.evaluation_set import KINDS, EvalWalk, build, evaluation_set, recipes
from dualslip_ros.tools.accuracy.family import GaitSpec, load_shipped
from dualslip_ros.tools.accuracy.human import human_walk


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
            assert np.array_equal(again.com_velocity, w.com_velocity) and np.array_equal(again.com_valid, w.com_valid)


def test_every_model_gait_is_shipped_and_periodic(lib: GaitLibrary) -> None:
    """The shipped gaits satisfy the periodicity equalities in the baseline's own integrator."""
    shipped = load_shipped()
    specs = {seg.spec.key: seg.spec for r in recipes(lib) for seg in r.segments}
    assert set(specs) <= set(shipped)
    for key in list(specs)[::4]:
        spec = specs[key]
        res = baseline.constraints(spec.model(lib), np.array(shipped[key]), math.radians(spec.slope_deg),
                                   spec.speed, spec.step_time(lib, spec.slope_deg), spec.damping)
        assert np.max(np.abs(res)) < 1e-6, key


def test_family_gaits_are_not_the_library_gaits(lib: GaitLibrary) -> None:
    """Step times 5-12 % off the library's at the same condition, and parameters far from its interpolation."""
    shipped = load_shipped()
    for r in recipes(lib):
        if r.kind != "family":
            continue
        for seg in r.segments:
            spec: GaitSpec = seg.spec
            p = np.array(shipped[spec.key])
            slope = math.radians(spec.slope_deg)
            t_end = baseline.simulate(spec.model(lib), p, slope).t_end
            t_lib = float(lib.interpolate_events(spec.speed, slope)[2])
            assert 0.05 <= abs(t_end / t_lib - 1.0) <= 0.12, spec.key
            assert np.max(np.abs(p - lib.interpolate_params(spec.speed, slope))) > 5e-3, spec.key


def test_mean_velocity_of_a_clean_model_walk_is_the_truth(lib: GaitLibrary, walks: dict[str, EvalWalk]) -> None:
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
    drift = (bias.com_position[-1, 2] - bias.com_position[0, 2]) - (clean.com_position[-1, 2] - clean.com_position[0, 2])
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
    extra = np.sum((hit.grf_left[:, 2] + hit.grf_right[:, 2]) - (clean.grf_left[:, 2] + clean.grf_right[:, 2]))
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
    dv = np.trapezoid(acc[:k + 1], w.t[:k + 1])
    assert w.com_velocity[k, 2] - w.com_velocity[0, 2] == pytest.approx(dv, abs=1e-6)
