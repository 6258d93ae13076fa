"""The library's gaits as members of the gait family: one view whether or not the library holds the family.

At one speed and slope the paper's constraints admit a family of periodic gaits; a library of format 2 holds
``nm`` members per cell along the step duration (``GaitLibrary.family``: ``relative_step_time`` (nm,), the
member ``nm // 2`` the cell's default gait). Without a family the view has one member, the default gait, and
everything downstream is the two-dimensional (speed, slope) case.

Continuous coordinates: the speed and slope of the grid, and the member coordinate ``m`` in index units
(``0 .. nm - 1``; ``relative_step_time`` is linear in it). :meth:`GaitMembers.corners` gives the feasible
corners of the cell around a point and their trilinear weights, renormalised over the feasible corners
(:func:`dualslip_ros.library.grid.corners`, the library's one interpolation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import LibraryError
from dualslip_ros.library import grid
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
        axes = (self.speeds, self.slopes, np.arange(float(self.count)))
        (ci, cj, ck), w = grid.corners(axes, (speed, slope, member), self.feasible)
        return ci, cj, ck, w

    def interpolate(self, array: np.ndarray, speed: float, slope: float, member: float) -> np.ndarray:
        """``array`` (ns, nt, nm, ...) interpolated at the point (float64)."""
        ci, cj, ck, w = self.corners(speed, slope, member)
        values = np.asarray(array[ci, cj, ck], dtype=np.float64)
        return (w @ values.reshape(w.size, -1)).reshape(values.shape[1:])
