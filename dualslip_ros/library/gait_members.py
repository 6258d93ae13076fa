"""The library's gaits as members of the gait family: one view whether or not the library holds the family.

At one speed and slope the paper's constraints admit a family of periodic gaits; a library of format 2 holds
``nm`` members per cell along the step duration (``GaitLibrary.family``: ``relative_step_time`` (nm,), the
member ``nm // 2`` the cell's default gait). Without a family the view has one member, the default gait, and
everything downstream is the two-dimensional (speed, slope) case.

Continuous coordinates: the speed and slope of the grid, and the member coordinate ``m`` in index units
(``0 .. nm - 1``; ``relative_step_time`` is linear in it). :meth:`GaitMembers.corners` gives the feasible
corners
of the cell around a point and their trilinear weights, renormalised over the feasible corners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import LibraryError
from dualslip_ros.library.gait_library import GaitLibrary


@dataclass(frozen=True)
class GaitMembers:
    """Arrays over (speed, slope, member) of one library (views, not copies)."""

    speeds: np.ndarray  # (ns,)
    slopes: np.ndarray  # (nt,)
    relative_step_time: np.ndarray  # (nm,)
    params: np.ndarray  # (ns, nt, nm, 11)
    events: np.ndarray  # (ns, nt, nm, 3) t_td, t_lo, t_end (s)
    feasible: np.ndarray  # (ns, nt, nm)
    templates: np.ndarray  # (ns, nt, nm, nc, n) float32

    @classmethod
    def of(cls, lib: GaitLibrary) -> GaitMembers:
        family = getattr(lib, "family", None)
        if family is None:
            return cls(
                lib.speeds,
                lib.slopes,
                np.zeros(1),
                lib.params[:, :, None],
                lib.events[:, :, None],
                lib.feasible[:, :, None],
                lib.templates[:, :, None],
            )
        out = cls(
            lib.speeds,
            lib.slopes,
            np.asarray(family.relative_step_time, dtype=float),
            np.asarray(family.params),
            np.asarray(family.events),
            np.asarray(family.feasible, dtype=bool),
            np.asarray(family.templates),
        )
        want = (*lib.shape, out.count)
        for name in ("params", "events", "feasible", "templates"):
            if getattr(out, name).shape[:3] != want:
                raise LibraryError(
                    f"{lib.source}: family.{name} has shape {getattr(out, name).shape}, "
                    f"not (speeds, slopes, members) = {want}"
                )
        return out

    @property
    def count(self) -> int:
        """Members per cell (1 without a family)."""
        return int(self.relative_step_time.size)

    @property
    def default(self) -> int:
        """Index of the cell's default gait."""
        return self.count // 2

    def relative(self, member: float) -> float:
        """The relative step time at the continuous member coordinate ``member``."""
        if self.count == 1:
            return float(self.relative_step_time[0])
        return float(np.interp(member, np.arange(self.count), self.relative_step_time))

    def corners(
        self, speed: float, slope: float, member: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Feasible corners ``(i, j, k)`` around ``(speed, slope, member)`` and their trilinear weights.

        The point is clamped to the grid; weights are renormalised over the feasible corners; if none is
        feasible, the nearest feasible gait (grid units) with weight 1.
        """
        i0, u = _bracket(self.speeds, speed)
        j0, v = _bracket(self.slopes, slope)
        k0, w = _bracket(np.arange(float(self.count)), member)
        ns, nt, nm = self.feasible.shape
        feasible = self.feasible
        # the 8 corners (speed fastest), in Python scalars: a step asks for one point, and numpy's per-call
        # overhead over 8-element arrays was most of its cost
        ci, cj, ck, weight = [], [], [], []
        for k, wk in ((k0, 1.0 - w), (k0 + 1, w)):
            for j, wj in ((j0, 1.0 - v), (j0 + 1, v)):
                for i, wi in ((i0, 1.0 - u), (i0 + 1, u)):
                    c = (min(i, ns - 1), min(j, nt - 1), min(k, nm - 1))
                    wt = wi * wj * wk
                    if wt > 0.0 and feasible[c]:
                        ci.append(c[0])
                        cj.append(c[1])
                        ck.append(c[2])
                        weight.append(wt)
        total = sum(weight)
        if total > 1e-12:
            return np.array(ci), np.array(cj), np.array(ck), np.array(weight) / total
        ii, jj, kk = np.nonzero(self.feasible)
        if ii.size == 0:
            raise LibraryError("the library has no feasible gait")
        d = ((self.speeds[ii] - speed) / _step(self.speeds)) ** 2 + (
            (self.slopes[jj] - slope) / _step(self.slopes)
        ) ** 2
        n = int(np.argmin(d + (kk - member) ** 2))
        return ii[n : n + 1], jj[n : n + 1], kk[n : n + 1], np.ones(1)

    def interpolate(self, array: np.ndarray, speed: float, slope: float, member: float) -> np.ndarray:
        """``array`` (ns, nt, nm, ...) interpolated at the point (float64)."""
        ci, cj, ck, w = self.corners(speed, slope, member)
        values = np.asarray(array[ci, cj, ck], dtype=np.float64)
        return (w @ values.reshape(w.size, -1)).reshape(values.shape[1:])


def _step(grid: np.ndarray) -> float:
    return float(np.min(np.diff(grid))) if grid.size > 1 else 1.0


def _bracket(grid: np.ndarray, value: float) -> tuple[int, float]:
    """Index ``i`` and fraction ``u`` with ``value = grid[i] + u (grid[i+1] - grid[i])``, clamped to the
    grid."""
    if grid.size == 1 or not math.isfinite(value):
        return 0, 0.0
    x = min(max(float(value), float(grid[0])), float(grid[-1]))
    i = min(max(int(np.searchsorted(grid, x, side="right")) - 1, 0), grid.size - 2)
    return i, min(max((x - float(grid[i])) / float(grid[i + 1] - grid[i]), 0.0), 1.0)
