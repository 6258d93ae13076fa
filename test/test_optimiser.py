"""The gait optimiser (Table 1, Eqs 14-16), the baseline it must agree with, and the passive seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.model import baseline
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters
from dualslip_ros.model.optimiser import OptimiserSettings, passive_seed, solve_gait

MODEL = DualSlipModel()


@pytest.fixture(scope="module")
def level_1_3() -> GaitParameters:
    seed = passive_seed(MODEL, 1.3)
    assert seed.valid
    return solve_gait(MODEL, 1.3, 0.0, seed.params).params


def test_passive_seed_is_periodic_and_human_like() -> None:
    seed = passive_seed(MODEL, 1.2)
    assert seed.valid and seed.params is not None
    sol = solve_gait(MODEL, 1.2, 0.0, seed.params)
    # The passive gait is already a zero-cost periodic gait: the optimiser leaves it where it is.
    assert np.max(np.abs(sol.params.as_array() - seed.params.as_array())) < 1e-9
    assert sol.step.t_end == pytest.approx(seed.step_time_target, rel=1e-6)
    assert sol.params.beta_a == 0.0 and sol.params.beta_b == 0.0  # SLSQP returns the seed as it is


@pytest.mark.parametrize("speed", [1.5, 1.6])
def test_fast_passive_gaits_are_refused_as_seeds(speed: float) -> None:
    seed = passive_seed(MODEL, speed)
    assert not seed.valid
    assert "exceeds the free length" in seed.problem
    assert seed.params is not None and seed.params.y_i > MODEL.nominal_length


@pytest.mark.parametrize("slope_deg", [-6.0, 4.0])
def test_sloped_gait_satisfies_every_constraint(level_1_3: GaitParameters, slope_deg: float) -> None:
    seed = level_1_3
    direction = math.copysign(1.0, slope_deg)
    for deg in np.arange(0.25, abs(slope_deg) + 1e-9, 0.25):
        sol = solve_gait(MODEL, 1.3, math.radians(direction * deg), seed)
        seed = sol.params
    assert sol.max_residual < 1e-8
    assert np.all(sol.residual_ineq >= -1e-10)
    assert sol.step.min_normal_grf_margin >= -1e-9
    assert sol.cost >= -1e-12
    assert sol.step.step_length / sol.step.t_end == pytest.approx(1.3, abs=1e-8)
    # Energy must be injected uphill and absorbed downhill: beta_a has the sign of the slope (Table 4).
    assert math.copysign(1.0, sol.params.beta_a) == direction
    assert math.copysign(1.0, sol.params.x_i) == direction  # Table 2


def test_solution_is_deterministic(level_1_3: GaitParameters) -> None:
    a = solve_gait(MODEL, 1.3, math.radians(0.25), level_1_3)
    b = solve_gait(MODEL, 1.3, math.radians(0.25), level_1_3)
    assert np.array_equal(a.params.as_array(), b.params.as_array())


def test_fast_path_agrees_with_the_scipy_baseline(level_1_3: GaitParameters) -> None:
    slope = math.radians(0.25)
    fast = solve_gait(MODEL, 1.3, slope, level_1_3)
    slow, _ = baseline.solve_gait(MODEL, 1.3, slope, level_1_3)
    assert np.max(np.abs(fast.params.as_array() - slow.as_array())) < 1e-6
    assert np.max(np.abs(baseline.constraints(MODEL, fast.params.as_array(), slope, 1.3))) < 1e-8


def test_impossible_gait_raises(level_1_3: GaitParameters) -> None:
    settings = OptimiserSettings(max_iterations=30)
    with pytest.raises(GaitNotFound, match="speed 3.000 m/s"):
        solve_gait(MODEL, 3.0, math.radians(25.0), level_1_3, settings)


@pytest.mark.parametrize("tie_break", ["neighbour", "effort"])
def test_switchable_tie_breaks_reach_valid_gaits(level_1_3: GaitParameters, tie_break: str) -> None:
    sol = solve_gait(MODEL, 1.3, math.radians(0.25), level_1_3, OptimiserSettings(tie_break=tie_break))
    assert sol.max_residual < 1e-8
    assert sol.cost < 1e-6


def test_unknown_tie_break_is_refused() -> None:
    with pytest.raises(ParameterError, match="tie_break"):
        OptimiserSettings(tie_break="magic")


def test_step_duration_as_an_added_equality(level_1_3: GaitParameters) -> None:
    from dualslip_ros.model import _kernels as K

    t0 = solve_gait(MODEL, 1.3, 0.0, level_1_3).step.t_end
    for rel in (-0.04, 0.04):
        asked = t0 * (1.0 + rel)
        sol = solve_gait(MODEL, 1.3, 0.0, level_1_3, step_time=asked)
        assert abs(sol.step.t_end - asked) < 1e-9
        assert sol.max_residual < 1e-9 and np.min(sol.residual_ineq) > -1e-10
        assert abs(sol.cost) < 1e-9
        assert sol.step.step_length == pytest.approx(1.3 * asked, abs=1e-8)
        # The kernel's t_END row is the duration the simulation reports.
        out = np.empty(K.N_EVAL)
        K.evaluate(sol.params.as_array(), MODEL.consts(0.0), 1.3, MODEL.step_size, MODEL.t_max, out)
        assert out[10] == pytest.approx(sol.step.t_end, abs=1e-12)


def test_step_duration_must_be_positive(level_1_3: GaitParameters) -> None:
    with pytest.raises(ParameterError, match="step_time"):
        solve_gait(MODEL, 1.3, 0.0, level_1_3, step_time=-0.5)
