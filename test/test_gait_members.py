"""The gait family view and the free-length schedule, on the shipped library."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.estimator.actuation.reference import free_length_bounds, step_schedule
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.model.similarity import WearerScaling

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library()


def test_members_interpolate_exactly_at_grid_gaits_and_agree_with_the_library_between(
    lib: GaitLibrary,
) -> None:
    members = GaitMembers.of(lib)
    k = members.default
    i, j = 5, 56
    np.testing.assert_allclose(
        members.interpolate(members.params, lib.speeds[i], lib.slopes[j], k),
        members.params[i, j, k],
        rtol=1e-12,
    )
    if members.count == 1:  # without a family the view is the library's default gait
        for speed, slope in ((1.27, 3.6 * DEG), (1.12, -5.1 * DEG)):
            np.testing.assert_allclose(
                members.interpolate(members.params, speed, slope, 0),
                lib.interpolate_params(speed, slope),
                rtol=1e-12,
            )


def test_corner_weights_are_a_partition_of_one_over_feasible_gaits(lib: GaitLibrary) -> None:
    members = GaitMembers.of(lib)
    rng = np.random.default_rng(1)
    for _ in range(50):
        speed, slope = rng.uniform(0.9, 1.7), rng.uniform(-12, 12) * DEG
        ci, cj, ck, w = members.corners(speed, slope, rng.uniform(0, members.count - 1))
        assert w.sum() == pytest.approx(1.0) and np.all(w > 0)
        assert np.all(members.feasible[ci, cj, ck])


@pytest.mark.parametrize(("speed", "slope_deg"), [(1.25, 4.0), (1.3, 0.0), (1.1, -6.3)])
def test_the_schedule_meets_eqs_4_9_14_15_at_the_events(
    lib: GaitLibrary, speed: float, slope_deg: float
) -> None:
    sched = step_schedule(lib, WearerScaling(), speed, slope_deg * DEG)
    assert sched is not None
    p = dict(zip(lib.param_names, lib.interpolate_params(speed, slope_deg * DEG)))
    t_td, t_lo, t_end = sched.times[1:]
    # leg A from l_MS at beta_A (Eq 4) reaches l_LO at t_LO (Eq 14); leg B from l_TD at beta_B reaches
    # l_MS (Eq 15)
    assert sched.lengths[0][0] == pytest.approx(p["free_length_ms"])
    assert sched.lengths[2][0] == pytest.approx(p["free_length_lo"])
    assert sched.lengths[1][1] == pytest.approx(p["free_length_td"])
    assert p["free_length_ms"] + p["beta_a"] * t_lo == pytest.approx(p["free_length_lo"], abs=2e-3)
    assert p["free_length_td"] + p["beta_b"] * (t_end - t_td) == pytest.approx(sched.lengths[3][1], abs=2e-3)
    low, high = free_length_bounds(lib)
    assert all(low - 1e-9 <= v <= high + 1e-9 for row in sched.lengths for v in row)
