"""Measuring the gait family's reach: the shares of cells whose family spans +-10 %, and the longest step of
a branch."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dualslip_ros.library.family_measure import family_shares, longest_step, problem_values
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, simulate_step
from dualslip_ros.model.optimiser import OptimiserSettings, solve_gait


@pytest.fixture(scope="module")
def shipped() -> GaitLibrary:
    return load_library(None)


def test_family_shares_counts_cells_by_hand() -> None:
    r = np.linspace(-0.12, 0.12, 7)
    members = np.array(
        [
            [1, 1, 1, 1, 1, 1, 1],  # all 7: >= 5, both ends, spans +-10 %
            [1, 1, 1, 1, 1, 0, 0],  # 5, no long end
            [0, 0, 1, 1, 1, 1, 1],  # 5, no short end
            [1, 1, 1, 1, 0, 0, 0],  # 4
            [0, 0, 0, 0, 0, 0, 0],  # an infeasible cell: not counted
        ],
        dtype=bool,
    ).reshape(1, 5, 7)
    lib = SimpleNamespace(
        feasible=np.array([[True, True, True, True, False]]),
        family=SimpleNamespace(feasible=members, relative_step_time=r),
    )
    shares = family_shares(lib)  # type: ignore[arg-type]
    assert shares["cells"] == 4
    assert shares[">= 5 members"] == pytest.approx(3 / 4)
    assert shares["reach -12 %"] == pytest.approx(3 / 4)
    assert shares["reach +12 %"] == pytest.approx(2 / 4)
    assert shares["span +-10 %"] == pytest.approx(1 / 4)


def test_longest_step_of_a_branch_is_a_gait_the_optimiser_confirms(shipped: GaitLibrary) -> None:
    # 1.60 m/s, +0.25 deg: the library's family ends at +8 %; its branch goes on to about +11.7 %,
    # where the mid-stance inequality ends it (doc/gait_family.md).
    i = int(np.argmin(np.abs(shipped.speeds - 1.6)))
    j = int(np.argmin(np.abs(shipped.slopes - math.radians(0.25))))
    fam = shipped.family
    assert fam is not None and shipped.feasible[i, j]
    last = int(np.flatnonzero(fam.feasible[i, j]).max())
    assert last < fam.size - 1
    model = DualSlipModel(shipped.mass, shipped.stiffness, shipped.gravity, shipped.nominal_length)
    speed, slope = float(shipped.speeds[i]), float(shipped.slopes[j])
    t0 = float(fam.step_time[i, j, fam.default_member])
    x, edge = longest_step(model, speed, slope, fam.params[i, j, last])
    values = problem_values(model, x, slope, speed)
    longest = float(values[10])
    assert edge == "mid-stance" and values[7] < 1e-4
    # Longer than the last member reached, shorter than the next grid member.
    assert t0 * (1 + fam.relative_step_time[last]) < longest < t0 * (1 + fam.relative_step_time[last + 1])
    # The full optimiser with t_END fixed there accepts it: constraints to 1e-9, normal GRF >= 0.
    sol = solve_gait(
        model, speed, slope, GaitParameters.from_array(x), OptimiserSettings(), step_time=longest
    )
    assert abs(sol.step.t_end - longest) < 1e-9 and sol.cost < 1e-9
    assert simulate_step(model, sol.params, slope).min_normal_grf_margin > -1e-9
