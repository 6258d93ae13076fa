"""The library's one grid interpolation (library/grid.py): brackets, corner weights, the nearest fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.errors import LibraryError
from dualslip_ros.library import grid

AXIS = np.array([1.0, 1.5, 2.0, 3.0])


def test_bracket_clamps_to_the_axis_and_gives_the_fraction_in_the_cell() -> None:
    assert grid.bracket(AXIS, 1.25) == (0, 0.5)
    assert grid.bracket(AXIS, 2.5) == (2, 0.5)
    assert grid.bracket(AXIS, 3.0) == (2, 1.0)
    assert grid.bracket(AXIS, 0.0) == (0, 0.0)
    assert grid.bracket(AXIS, 9.0) == (2, 1.0)
    assert grid.bracket(AXIS, math.nan) == (0, 0.0)
    assert grid.bracket(np.array([4.0]), 5.0) == (0, 0.0)


def test_spacing_is_the_smallest_step() -> None:
    assert grid.spacing(AXIS) == 0.5
    assert grid.spacing(np.array([7.0])) == 1.0


def test_weights_are_multilinear_and_renormalised_over_the_feasible_corners() -> None:
    axes = (AXIS, np.array([0.0, 1.0]))
    feasible = np.ones((4, 2), bool)
    (ci, cj), w = grid.corners(axes, (1.25, 0.25), feasible)
    assert ci.tolist() == [0, 1, 0, 1] and cj.tolist() == [0, 0, 1, 1]  # the first axis fastest
    np.testing.assert_allclose(w, [0.375, 0.375, 0.125, 0.125], rtol=0, atol=1e-15)
    feasible[1, 0] = False
    (ci, cj), w = grid.corners(axes, (1.25, 0.25), feasible)
    assert list(zip(ci.tolist(), cj.tolist())) == [(0, 0), (0, 1), (1, 1)]
    np.testing.assert_allclose(w, np.array([0.375, 0.125, 0.125]) / 0.625, rtol=0, atol=1e-15)


def test_the_nearest_feasible_point_in_grid_units_stands_in_for_an_infeasible_cell() -> None:
    axes = (AXIS, np.array([0.0, 1.0]))
    feasible = np.zeros((4, 2), bool)
    feasible[3, 1] = feasible[0, 1] = True
    (ci, cj), w = grid.corners(axes, (2.2, 0.0), feasible)
    assert (ci.tolist(), cj.tolist(), w.tolist()) == ([3], [1], [1.0])
    with pytest.raises(LibraryError, match="has no feasible gait"):
        grid.corners(axes, (2.2, 0.0), np.zeros((4, 2), bool))
