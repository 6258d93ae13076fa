"""Multilinear interpolation on the library's grids, whose cells may hold infeasible points.

An axis is a strictly increasing 1-D array ``g``. A value ``x`` lies in the cell ``[g_i, g_i+1]`` at the
fraction ``u = (x - g_i) / (g_i+1 - g_i)``, both clamped to the axis (:func:`bracket`). Over ``n`` axes
the ``2^n`` corners ``c`` of the cell carry the multilinear weights

    ``w_c = prod_a (u_a if c_a = i_a + 1 else 1 - u_a)``

(bilinear over (speed, slope), trilinear with the gait family's member axis). :func:`corners` keeps the
corners of positive weight that are feasible and divides their weights by their sum, so that the
interpolant is exact at the grid points and continuous inside the feasible region. Where no feasible
corner carries weight (their sum at most ``1e-12``), the nearest feasible grid point stands in with
weight 1: distance in grid units, each axis's offset divided by its :func:`spacing`.

The callers: :meth:`~dualslip_ros.library.gait_library.GaitLibrary.neighbours` (speed, slope) and
:meth:`~dualslip_ros.library.gait_members.GaitMembers.corners` (speed, slope, member).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dualslip_ros.errors import LibraryError

FEASIBLE_WEIGHT_FLOOR = 1e-12  # below this sum of feasible corner weights the nearest feasible point is used


def spacing(axis: np.ndarray) -> float:
    """The smallest step of ``axis``, the unit of distance along it (1 for an axis of one point)."""
    return float(np.min(np.diff(axis))) if axis.size > 1 else 1.0


def bracket(axis: np.ndarray, value: float) -> tuple[int, float]:
    """Index ``i`` and fraction ``u`` with ``value = axis[i] + u (axis[i+1] - axis[i])``, ``value`` clamped
    to the axis; ``(0, 0.0)`` for an axis of one point or a non-finite value."""
    if axis.size == 1 or not math.isfinite(value):
        return 0, 0.0
    x = min(max(float(value), float(axis[0])), float(axis[-1]))
    i = min(max(int(np.searchsorted(axis, x, side="right")) - 1, 0), axis.size - 2)
    return i, min(max((x - float(axis[i])) / float(axis[i + 1] - axis[i]), 0.0), 1.0)


def corners(
    axes: Sequence[np.ndarray], point: Sequence[float], feasible: np.ndarray, source: str = "the library"
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The feasible corners around ``point`` and their multilinear weights, renormalised over them.

    ``axes`` are the grid's axes, ``point`` one coordinate per axis, ``feasible`` the bool array over the
    grid (shape ``(axis.size for axis in axes)``). Returns one index array per axis and the weights (they
    sum to 1), corners in the order the first axis fastest; the nearest feasible point with weight 1 where
    no feasible corner carries weight (module docstring). Raises LibraryError (``"<source> has no feasible
    gait"``) if no point of the grid is feasible.
    """
    # Python scalars, not arrays: an estimator step asks for single points, where numpy's per-call overhead
    # over 4-8 corners would be most of the cost. Each axis doubles the corners, the first axis fastest.
    cells: list[tuple[tuple[int, ...], float]] = [((), 1.0)]
    for axis, x, n in zip(axes, point, feasible.shape):
        i, u = bracket(axis, x)
        cells = [(c + (j,), w * wj) for j, wj in ((i, 1.0 - u), (min(i + 1, n - 1), u)) for c, w in cells]
    kept = [(c, w) for c, w in cells if w > 0.0 and feasible[c]]
    weight = [w for _, w in kept]
    total = sum(weight)
    if total > FEASIBLE_WEIGHT_FLOOR:
        return tuple(np.array(ia) for ia in zip(*(c for c, _ in kept))), np.array(weight) / total
    return _nearest(axes, point, feasible, source), np.ones(1)


def _nearest(
    axes: Sequence[np.ndarray], point: Sequence[float], feasible: np.ndarray, source: str
) -> tuple[np.ndarray, ...]:
    """The feasible grid point nearest ``point`` in grid units, as one index array of length 1 per axis."""
    at = np.nonzero(feasible)
    if at[0].size == 0:
        raise LibraryError(f"{source} has no feasible gait")
    distance = sum(((axis[ia] - x) / spacing(axis)) ** 2 for axis, ia, x in zip(axes, at, point))
    k = int(np.argmin(distance))
    return tuple(ia[k : k + 1] for ia in at)
