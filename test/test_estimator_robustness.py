"""The estimator under bad input and walks the library cannot explain: never a crash, never a NaN.

Property-based tests throw arbitrary floats, stamps and shapes at the public add_*/actuation API;
scenario tests cover stamps out of order, duplicated, far in the future or jumping back (a looped
bag), and walks that are not in the library: running with a flight phase, standing still, walking
backwards, a 15 deg slope and a speed beyond the library's range. Also the per-sample cost.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualslip_ros.bags.walk_synthesis import similar_wearer
from dualslip_ros.estimator.intent_estimator import EstimatorConfig, IntentEstimate, IntentEstimator
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model.similarity import WearerScaling

from walks import Walk, feed, make_walk, mirrored, rotated, running, standing

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def corner(lib: GaitLibrary) -> GaitLibrary:
    """A 3 x 9 piece of the shipped library: cheap to build an estimator on for every example."""
    i, j = slice(3, 6), slice(36, 45)
    kw = {}
    for f in dataclasses.fields(GaitLibrary):
        v = getattr(lib, f.name)
        if f.name in ("speeds", "slope_limits"):
            v = v[i]
        elif f.name == "slopes":
            v = v[j]
        elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == lib.shape:
            v = v[i, j]
        elif f.name == "family" and v is not None:  # the gait family's arrays over (speed, slope, member)
            v = dataclasses.replace(
                v,
                **{
                    g.name: getattr(v, g.name)[i, j]
                    for g in dataclasses.fields(v)
                    if np.ndim(getattr(v, g.name)) >= 3
                },
            )
        kw[f.name] = v
    return GaitLibrary(**kw)


@pytest.fixture(scope="module")
def walk(lib: GaitLibrary) -> Walk:
    return make_walk(lib, [(1.25, 2.0 * DEG)] * 9, seed=21)


def _finite_estimate(e: IntentEstimate, lib: GaitLibrary) -> None:
    assert math.isfinite(e.stamp) and math.isfinite(e.speed) and math.isfinite(e.slope)
    assert e.covariance.shape == (2, 2) and np.all(np.isfinite(e.covariance))
    assert np.all(np.linalg.eigvalsh(e.covariance) > 0.0)
    assert 0.0 <= e.confidence <= 1.0
    lo, hi = lib.speed_range
    assert lo - 1e-9 <= e.speed <= hi + 1e-9  # clamped (default wearer: library units)
    assert lib.slopes[0] - 1e-9 <= e.slope <= lib.slopes[-1] + 1e-9


def _check_outputs(est: IntentEstimator, lib: GaitLibrary, stamp: float) -> None:
    if est.estimate is not None:
        _finite_estimate(est.estimate, lib)
    ref = est.actuation(stamp)
    if ref is not None:
        values = [
            ref.stamp,
            ref.phase,
            ref.next_touchdown_angle,
            ref.next_free_length_td,
            ref.next_free_length_lo,
        ]
        for leg in (ref.left, ref.right):
            values += [leg.free_length, leg.free_length_rate, leg.axial_force]
        assert all(math.isfinite(v) for v in values)
    s = est.status
    assert s.state in ("waiting", "tracking", "locked", "stale") and s.rejected_samples >= 0
    assert isinstance(est.stale_streams(stamp), tuple)


any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
vector = st.one_of(
    st.lists(any_float, min_size=0, max_size=4),
    st.tuples(any_float, any_float, any_float),
    st.just("abc"),
    st.none(),
)
side = st.one_of(st.sampled_from(["left", "right", "middle", ""]), st.none(), st.integers())
operation = st.one_of(
    st.tuples(st.just("grf"), any_float, side, vector),
    st.tuples(st.just("com"), any_float, vector, vector),
    st.tuples(st.just("act"), any_float, st.none(), st.none()),
    st.tuples(st.just("stale"), any_float, st.none(), st.none()),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(operation, max_size=40))
def test_arbitrary_input_never_raises_or_leaks_nan(corner: GaitLibrary, ops: list) -> None:
    est = IntentEstimator(corner)
    for kind, stamp, a, b in ops:
        if kind == "grf":
            assert est.add_grf(stamp, a, b) is None
        elif kind == "com":
            r = est.add_com(stamp, a, b)
            if r is not None:
                _finite_estimate(r, corner)
        elif kind == "act":
            est.actuation(stamp)
        else:
            est.stale_streams(stamp)
        _check_outputs(est, corner, stamp if isinstance(stamp, float) and math.isfinite(stamp) else 0.0)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    picks=st.lists(
        st.tuples(st.integers(0, 10**6), st.sampled_from(["nan", "inf", "huge", "dup", "back"])),
        min_size=1,
        max_size=30,
    ),
)
def test_corrupted_samples_in_a_real_walk_are_rejected_and_the_walk_still_tracks(
    lib: GaitLibrary, walk: Walk, picks: list
) -> None:
    samples = walk.samples()
    bad: dict[int, str] = {k % len(samples): how for k, how in picks}
    est = IntentEstimator(lib)
    rejected_expected = 0
    last_stamp: dict[str, float] = {}
    for n, (stamp, stream, vec, vel) in enumerate(samples):
        how = bad.get(n)
        v, w, t = np.array(vec, dtype=float), None if vel is None else np.array(vel, dtype=float), stamp
        if how == "nan":
            v[0] = np.nan
        elif how == "inf":
            v[2] = np.inf
        elif how == "huge":
            v[2] = 1e9
        elif how == "dup" and stream in last_stamp:
            t = last_stamp[stream]
        elif how == "back" and stream in last_stamp:
            t = last_stamp[stream] - 0.01
        corrupted = how in ("nan", "inf", "huge") or (how in ("dup", "back") and stream in last_stamp)
        rejected_expected += corrupted
        if stream == "com":
            r = est.add_com(t, v, w)
            if r is not None:
                _finite_estimate(r, lib)
        else:
            est.add_grf(t, stream, v)
        if not corrupted:
            last_stamp[stream] = stamp
    assert est.status.rejected_samples == rejected_expected
    assert est.status.resets == 0
    final = est.estimate
    assert final is not None and final.in_library
    assert abs(final.speed - 1.25) < 0.02 and abs(final.slope - 2.0 * DEG) < 0.3 * DEG


def test_duplicate_and_slightly_older_stamps_are_rejected_without_reset(lib: GaitLibrary) -> None:
    est = IntentEstimator(lib)
    est.add_grf(1.0, "left", (0.0, 0.0, 400.0))
    est.add_grf(1.0, "left", (0.0, 0.0, 400.0))
    assert est.status.rejected_samples == 1 and "duplicate" in est.status.last_problem
    est.add_grf(0.9, "left", (0.0, 0.0, 400.0))
    assert est.status.rejected_samples == 2 and est.status.resets == 0
    est.add_grf(1.001, "left", (0.0, 0.0, 400.0))
    assert est.status.rejected_samples == 2


def test_looped_bag_resets_and_converges_again(lib: GaitLibrary, walk: Walk) -> None:
    est = IntentEstimator(lib)
    first, _ = feed(est, walk)
    assert first and first[-1].in_library and est.status.resets == 0
    second, _ = feed(est, walk)  # the same stamps again: a jump back of the whole walk
    st_ = est.status
    assert st_.resets == 1 and "jumped back" in st_.last_problem
    assert second and second[-1].steps < first[-1].steps + 1  # counted from the reset
    assert second[-1].in_library and abs(second[-1].speed - 1.25) < 0.02


def test_far_future_stamp_does_not_wedge_the_estimator(lib: GaitLibrary, walk: Walk) -> None:
    est = IntentEstimator(lib)
    samples = walk.samples()
    half = len(samples) // 2
    for stamp, stream, vec, vel in samples[:half]:
        if stream == "com":
            est.add_com(stamp, vec, vel)
        else:
            est.add_grf(stamp, stream, vec)
    est.add_com(1e12, walk.com_p[0], walk.com_v[0])
    est.add_grf(1e12, "left", walk.grf_left[0])
    got = []
    for stamp, stream, vec, vel in samples[half:]:
        if stream == "com":
            r = est.add_com(stamp, vec, vel)
            if r is not None:
                got.append(r)
        else:
            est.add_grf(stamp, stream, vec)
    assert est.status.resets >= 1
    assert got and all(math.isfinite(e.speed) for e in got)
    _check_outputs(est, lib, samples[-1][0])


def _out_of_library(est: IntentEstimator, walk: Walk, lib: GaitLibrary) -> list[IntentEstimate]:
    estimates, refs = feed(est, walk, actuation=True)
    assert estimates, "an out-of-library walk must still give (flagged) estimates"
    for e in estimates:
        _finite_estimate(e, lib)
    late = estimates[len(estimates) // 2 :]
    assert all(not e.in_library and e.confidence <= 0.2 and e.flags for e in late)
    assert est.status.state != "locked"
    # actuation withheld once the walk is recognised: no reference for the last 50 CoM samples
    assert not refs or refs[-1].stamp < walk.com_t[-50]
    assert est.actuation(float(walk.com_t[-1])) is None
    return late


def test_running_with_flight_is_flagged(lib: GaitLibrary) -> None:
    late = _out_of_library(IntentEstimator(lib), running(), lib)
    assert any("flight_phase" in e.flags for e in late)
    assert all(e.speed == pytest.approx(lib.speed_range[1]) for e in late if "flight_phase" in e.flags)


def test_standing_still_is_flagged(lib: GaitLibrary) -> None:
    late = _out_of_library(IntentEstimator(lib), standing(), lib)
    assert all("no_steps" in e.flags and "outside_speed_range" in e.flags for e in late)
    assert all(e.speed == pytest.approx(lib.speed_range[0]) for e in late)


def test_walking_backwards_is_flagged(lib: GaitLibrary) -> None:
    back = mirrored(make_walk(lib, [(1.2, 0.0)] * 8, seed=3))
    late = _out_of_library(IntentEstimator(lib), back, lib)
    assert all("outside_speed_range" in e.flags for e in late)


def test_slope_beyond_the_library_is_flagged_and_clamped(lib: GaitLibrary) -> None:
    steep = rotated(make_walk(lib, [(1.2, 6.0 * DEG)] * 9, seed=4), 9.0 * DEG)  # 15 deg
    late = _out_of_library(IntentEstimator(lib), steep, lib)
    _, top = lib.slope_range(1.2)
    assert all("outside_slope_range" in e.flags for e in late)
    assert all(e.slope <= top + 1e-9 for e in late)
    assert all(e.covariance[1, 1] > (4.0 * DEG) ** 2 for e in late)  # honest: not presented as certain


def test_speed_beyond_the_library_is_flagged_and_clamped(lib: GaitLibrary) -> None:
    # The 1.55 m/s gait of a walker 1.44x as long-legged, read as the default wearer: 1.86 m/s.
    fast = make_walk(lib, [(1.55, 0.0)] * 9, seed=5, wearer=similar_wearer(lib, lib.mass, 1.44))
    late = _out_of_library(IntentEstimator(lib), fast, lib)
    assert all("outside_speed_range" in e.flags for e in late)
    assert all(e.speed <= lib.speed_range[1] + 1e-9 for e in late)


def test_a_small_slow_walker_is_actuated_though_the_offset_keeps_slope_uncertain(lib: GaitLibrary) -> None:
    """Legs of 0.7 m at the library's slowest speed walk 0.84 m/s: the CoM offset's prior (0.02 m/s) then
    keeps the published slope sd near 1.4 deg, and no number of steps reduces it. The settle bound is on
    ``v sd_theta`` (0.020 m/s here, below 0.025), so the actuation follows; a bound of 1.25 deg held it back
    for ever."""
    k = lib.dimensionless_stiffness * 56.0 * lib.gravity / 0.7
    wearer = WearerScaling(body_mass=56.0, leg_length=0.7, leg_stiffness=k)
    walk = make_walk(lib, [(1.0, -8.0 * DEG)] * 12, seed=9, wearer=wearer)
    config = EstimatorConfig()
    estimates, refs = feed(IntentEstimator(lib, wearer, config), walk, actuation=True)
    late = estimates[config.lock_steps :]
    assert len(late) >= 6 and all(abs(e.slope + 8.0 * DEG) < 1.0 * DEG for e in late)
    sds = np.sqrt([e.covariance[1, 1] for e in late])
    assert np.degrees(sds).min() > 1.25, np.degrees(sds)  # honest: the offset's share is published
    assert (sds * np.array([e.speed for e in late])).max() < config.settle_vertical_sd
    after = [t for t in walk.com_t if t > late[0].stamp]
    assert len(refs) >= 0.9 * len(after), (len(refs), len(after))


def test_a_slope_known_no_better_than_the_bound_is_not_actuated(lib: GaitLibrary) -> None:
    """The same walk with a CoM offset prior of 0.04 m/s: ``v sd_theta`` is near 0.04 m/s, the actuation
    waits."""
    k = lib.dimensionless_stiffness * 56.0 * lib.gravity / 0.7
    wearer = WearerScaling(body_mass=56.0, leg_length=0.7, leg_stiffness=k)
    walk = make_walk(lib, [(1.0, -8.0 * DEG)] * 12, seed=9, wearer=wearer)
    config = EstimatorConfig(bias_vertical_sd=0.04)
    estimates, refs = feed(IntentEstimator(lib, wearer, config), walk, actuation=True)
    late = estimates[config.lock_steps :]
    sds = np.sqrt([e.covariance[1, 1] for e in late])
    assert (sds * np.array([e.speed for e in late])).min() > config.settle_vertical_sd
    assert refs == []


def test_per_sample_cost_is_small(lib: GaitLibrary) -> None:
    """3 streams at 1 kHz in well under real time, with no pathological path in a sample or a step.

    Not a benchmark: `bench` measures the costs against the 5 ms / 30 % targets and prints them. These
    bounds sit 5-10x above this machine's values (about 3 % of a core, 6-7 us per sample, a step's median
    2.9-3.6 ms CPU in a quiet process), so that only per-sample work in Python or a lost compiled kernel
    fails here, not a loaded CI machine (one measured a median step of 5.2 ms inside the full suite).
    """
    w = make_walk(lib, [(1.3, -2.0 * DEG)] * 10, seed=6)
    est = IntentEstimator(lib)
    clock = time.process_time
    per_sample, per_step = [], []
    start = clock()
    for stamp, stream, vec, vel in w.samples():
        t0 = clock()
        if stream == "com":
            r = est.add_com(stamp, vec, vel)
            (per_step if r is not None else per_sample).append(clock() - t0)
        else:
            est.add_grf(stamp, stream, vec)
            per_sample.append(clock() - t0)
    total = clock() - start
    duration = w.com_t[-1] - w.com_t[0]
    assert len(per_step) >= 7
    assert total / duration < 0.3, f"{total / duration:.0%} of a core for 3 x 1 kHz"
    assert float(np.mean(per_sample)) < 50e-6, f"{np.mean(per_sample) * 1e6:.1f} us per sample"
    assert float(np.median(per_step)) < 20e-3, f"median step {np.median(per_step) * 1e3:.2f} ms"


def test_config_is_validated() -> None:
    from dualslip_ros.errors import ParameterError

    with pytest.raises(ParameterError):
        EstimatorConfig(contact_threshold=-1.0)
    with pytest.raises(ParameterError):
        EstimatorConfig(stale_timeout=float("nan"))


def test_a_com_source_without_drift_holds_its_bias_state_at_zero() -> None:
    """``with_com_source``: the node's ``com_offset_sd`` / ``com_scale_sd`` as bias priors; a zero also stops
    that state's random walk, a non-zero keeps the config's walk; a negative sd is refused."""
    from dualslip_ros.errors import ParameterError
    from dualslip_ros.estimator.intent_estimator import with_com_source

    base = EstimatorConfig()
    imu = with_com_source(base, 0.03, 0.0)
    assert (imu.bias_vertical_sd, imu.bias_vertical_walk) == (0.03, base.bias_vertical_walk)
    assert (imu.bias_scale_sd, imu.bias_scale_walk) == (0.0, 0.0)
    still = with_com_source(base, 0.0, 0.0)
    assert still.bias_vertical_walk == still.bias_scale_walk == 0.0
    assert still.contact_threshold == base.contact_threshold  # nothing else changes
    with pytest.raises(ParameterError):
        with_com_source(base, -0.01, 0.02)
