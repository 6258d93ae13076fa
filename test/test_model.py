"""The step simulation (Eqs 1-13): conservation, symmetry, agreement with independent solutions, failures."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.errors import StepFailure
from dualslip_ros.model import baseline
from dualslip_ros.model.dual_slip import (
    DualSlipModel,
    GaitParameters,
    StepStatus,
    mechanical_energy,
    simulate_step,
    trajectory,
)

MODEL = DualSlipModel()
REFERENCE = Path(__file__).resolve().parents[1] / "test" / "data" / "passive_gaits_measured.csv"


def _reference_rows() -> list[dict[str, str]]:
    with REFERENCE.open() as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def _passive(row: dict[str, str]) -> GaitParameters:
    return GaitParameters.passive(
        float(row["y_i"]), float(row["xdot_i"]), math.radians(float(row["touchdown_angle_deg"]))
    )


@pytest.mark.parametrize("row", _reference_rows(), ids=lambda r: f"{r['speed_mps']}mps")
def test_independent_passive_gaits_close_on_themselves(row: dict[str, str]) -> None:
    """Gaits found by an independent implementation are periodic in ours, with the same events."""
    step = simulate_step(MODEL, _passive(row), 0.0)
    assert step.status is StepStatus.OK
    for ours, theirs in ((step.t_td, "t_touchdown"), (step.t_lo, "t_liftoff"), (step.t_end, "t_end")):
        assert ours == pytest.approx(float(row[theirs]), abs=1e-7)
    assert step.step_length == pytest.approx(float(row["step_length"]), abs=1e-7)
    y_i, xdot_i = float(row["y_i"]), float(row["xdot_i"])
    assert abs(step.state_end[1] - y_i) < 1e-7
    assert abs(step.state_end[2] - xdot_i) < 1e-7
    assert abs(step.state_end[0] - step.step_length) < 1e-7  # x_f - x_i = d with x_i = 0
    # Their "valid_leg_length" flag is our normal-GRF margin at mid-stance.
    assert (row["valid_leg_length"] == "True") == (step.min_normal_grf_margin >= -1e-12)


def test_energy_is_conserved_without_actuation() -> None:
    gait = GaitParameters.passive(0.975, 1.05, math.radians(68.0))  # not periodic: conservation holds anyway
    for slope in (0.0, math.radians(6.0), math.radians(-8.0)):
        step = simulate_step(MODEL, gait, slope)
        assert step.ok
        energy = mechanical_energy(MODEL, trajectory(MODEL, gait, slope, step, (200, 200, 200)), slope)
        assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-8


def test_actuation_changes_energy() -> None:
    """The check above can fail: a lengthening leg injects energy (the paper's incline mechanism)."""
    base = GaitParameters.passive(0.975, 1.05, math.radians(68.0)).as_array()
    base[8] = 0.1  # beta_a
    base[6] = base[7] = 1.05  # lift-off lengths beyond the lengthened leg
    step = simulate_step(MODEL, base, 0.0)
    energy = mechanical_energy(MODEL, trajectory(MODEL, base, 0.0, step), 0.0)
    assert energy[-1] - energy[0] > 1.0  # joules


def test_level_passive_gait_is_symmetric() -> None:
    row = next(r for r in _reference_rows() if r["speed_mps"] == "1.3")
    gait = _passive(row)
    step = simulate_step(MODEL, gait, 0.0)
    # 3.4e-10: the CSV gait's own asymmetry, the same to the last bit with another BLAS kernel, libm or
    # numba target and without JIT (the simulation uses no fastmath).
    assert step.t_lo == pytest.approx(step.t_end - step.t_td, abs=1e-9)
    traj = trajectory(MODEL, gait, 0.0, step, (60, 60, 60))
    t_mirror = step.t_end - traj.t
    # The mirror image of the step (time reversed, x reflected about d/2) is the step itself.
    x_mirror = np.interp(t_mirror[::-1], traj.t, traj.position[:, 0])[::-1]
    y_mirror = np.interp(t_mirror[::-1], traj.t, traj.position[:, 1])[::-1]
    assert np.max(np.abs(step.step_length - x_mirror - traj.position[:, 0])) < 2e-4
    assert np.max(np.abs(y_mirror - traj.position[:, 1])) < 2e-4
    assert np.allclose(
        traj.force_a[:, 1] + traj.force_b[:, 1], (traj.force_a[:, 1] + traj.force_b[:, 1])[::-1], atol=5.0
    )  # normal GRF is symmetric in time (N; grid interpolation error)


def test_fast_simulation_matches_solve_ivp_baseline() -> None:
    gait = GaitParameters(0.05, 0.99, 1.11, 0.997, 0.975, 0.975, 1.019, 1.019, 0.066, 0.066, 1.158)
    slope = math.radians(3.0)
    step = simulate_step(MODEL, gait, slope)
    t_td, t_lo, t_end, d, final = baseline.simulate_events(MODEL, gait.as_array(), slope)
    assert step.ok
    assert abs(step.t_td - t_td) < 1e-9 and abs(step.t_lo - t_lo) < 1e-9 and abs(step.t_end - t_end) < 1e-9
    assert abs(step.step_length - d) < 1e-9
    assert np.max(np.abs(step.state_end - final)) < 1e-9


def _gait(**changes: float) -> np.ndarray:
    gait = GaitParameters.passive(0.98, 1.14, math.radians(64.5)).as_array()
    names = list(GaitParameters.__dataclass_fields__)
    for name, value in changes.items():
        gait[names.index(name)] = value
    return gait


@pytest.mark.parametrize(
    ("changes", "t_max", "status"),
    [
        ({"y_i": 0.85}, 3.0, StepStatus.TOUCHDOWN_AT_START),  # starts below the touchdown height
        ({"length_lo": 0.95}, 3.0, StepStatus.FLIGHT),  # leg A passes its lift-off length before touchdown
        (
            {"xdot_i": 0.0, "touchdown_angle": math.radians(30.0)},
            3.0,
            StepStatus.NO_TOUCHDOWN,
        ),  # bounces on A
        ({}, 0.30, StepStatus.NO_LIFTOFF),  # t_TD = 0.27 s, t_LO = 0.33 s
        ({}, 0.45, StepStatus.NO_MIDSTANCE),  # t_END = 0.55 s
        ({"beta_b": -1.5}, 3.0, StepStatus.FELL),  # leg B shortens until the mass hits the ground
        ({"xdot_i": math.nan}, 3.0, StepStatus.INVALID_INPUT),
    ],
    ids=["touchdown-at-start", "flight", "no-touchdown", "no-liftoff", "no-midstance", "fell", "nan"],
)
def test_failed_steps_are_reported_not_raised(
    changes: dict[str, float], t_max: float, status: StepStatus
) -> None:
    step = simulate_step(DualSlipModel(t_max=t_max), _gait(**changes), 0.0)
    assert step.status is status, step.status.reason
    assert not step.ok
    with pytest.raises(StepFailure, match=status.reason.split(" (")[0]):
        step.raise_for_status()


def test_event_order_of_a_completed_step() -> None:
    step = simulate_step(MODEL, _gait(), 0.0)
    assert step.ok
    assert 0.0 < step.t_td < step.t_lo < step.t_end


def test_model_rejects_nonsense_constants() -> None:
    with pytest.raises(ValueError, match="stiffness"):
        DualSlipModel(stiffness=-1.0)
