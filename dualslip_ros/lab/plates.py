"""Force platforms: their channels to force and centre of pressure in lab axes, and which foot bears what.

**A plate's axes** (C3D ``FORCE_PLATFORM:CORNERS``, four lab points numbered as the C3D standard does,
the convention ``ezc3d`` implements): ``X = c1 - c2``, ``Z = X x (c1 - c4)``, ``Y = Z x X``, normalised;
``R = [X Y Z]`` takes plate axes to lab axes, the plate's surface centre is the corners' mean ``c``.

**Type 2** (Fx, Fy, Fz, Mx, My, Mz, ``FORCE_PLATFORM:CHANNEL``) and **type 4** (the same through the 6x6
``CAL_MATRIX``): ``F`` and ``M_o`` in plate axes about the transducer origin. ``FORCE_PLATFORM:ORIGIN``
is the vector between the surface centre and the transducer origin in plate axes; its sign varies between
manufacturers: ``o`` is taken as the vector from the transducer origin to the surface centre, which lies
above the transducer in a plate whose ``z`` points down into it, so an ORIGIN with a positive ``z`` is
negated whole (as ``ezc3d`` does). The moment about
the surface centre is ``M = M_o + F x o`` and the centre of pressure, where the line of action meets
the surface (``z = 0``), ``(x, y) = (-M_y / F_z, M_x / F_z)`` in plate axes; in the lab ``p = c + R
(x, y, 0)``. Below :data:`MIN_COP_FORCE` of ``|F_z|`` the centre of pressure is undefined (NaN).

The force ``R F`` is what the plate measures; whether that is the action on the plate or on the body is
decided later against gravity (:mod:`.frames`): the body's GRF points up.

**Which foot** (:func:`carry`): a plate given as one foot's carries all its force to that foot. A plate
that may carry both (a treadmill, or plates told apart by markers) gives a foot load only while the
foot's contact point (the mean of its markers) lies over the plate (within :data:`PLATE_MARGIN_M` of its
outline) and is still (:func:`still`); with one such foot, all of it; with two, the vertical force is
split by where the centre of pressure lies between the two contact points, ``w = (p - f_R).(f_L - f_R) /
|f_L - f_R|^2`` clipped to [0, 1] (horizontal components; exact for feet that touch at points), and the
horizontal force so that each foot's force points along its leg, from its contact point to the CoM (the
spring-leg model's force, exact for it), the remainder of the measured horizontal force shared as ``w``.
A foot off the plate or in swing gets none of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_COP_FORCE = 5.0  # N of |F_z| below which a plate's centre of pressure is undefined
PLATE_MARGIN_M = 0.05  # a contact point this far beyond a plate's outline still counts as on it
MIN_LEG_HEIGHT_M = 0.2  # a CoM lower than this above a contact point gives no leg direction


@dataclass(frozen=True)
class Plate:
    """One force platform: number (1-based), type, the analog indices (0-based) of its six channels,
    corners (4, 3) m in lab axes, ORIGIN (3,) m in plate axes, CAL_MATRIX (6x6, type 4) or None."""

    number: int
    type: int
    channels: tuple[int, ...]
    corners: np.ndarray
    origin: np.ndarray
    cal_matrix: np.ndarray | None = None

    @property
    def rotation(self) -> np.ndarray:
        """``R`` (3x3): plate axes to lab axes (module docstring)."""
        x = self.corners[0] - self.corners[1]
        z = np.cross(x, self.corners[0] - self.corners[3])
        y = np.cross(z, x)
        return np.column_stack([v / np.linalg.norm(v) for v in (x, y, z)])

    @property
    def centre(self) -> np.ndarray:
        return np.asarray(self.corners.mean(axis=0))

    def wrench(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force (N) and centre of pressure (m), both (n, 3) in lab axes, from the six channels (n, 6) in
        N and N m (module docstring)."""
        data = raw @ self.cal_matrix.T if self.cal_matrix is not None else raw
        force, moment = data[:, :3], data[:, 3:6]
        origin = -self.origin if self.origin[2] > 0.0 else self.origin
        moment = moment + np.cross(force, origin)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = -moment[:, 1] / force[:, 2]
            y = moment[:, 0] / force[:, 2]
        local = np.column_stack((x, y, np.zeros(len(x))))
        local[np.abs(force[:, 2]) < MIN_COP_FORCE] = np.nan
        rot = self.rotation
        return force @ rot.T, self.centre + local @ rot.T

    def over(self, points: np.ndarray) -> np.ndarray:
        """(n,) whether lab ``points`` (n, 3) lie over the plate's outline (within PLATE_MARGIN_M)."""
        rot = self.rotation
        half = np.abs((self.corners - self.centre) @ rot).max(axis=0)
        local = (points - self.centre) @ rot
        return (np.abs(local[:, 0]) <= half[0] + PLATE_MARGIN_M) & (
            np.abs(local[:, 1]) <= half[1] + PLATE_MARGIN_M
        )


def still(t: np.ndarray, point: np.ndarray, belt: np.ndarray, limit: float) -> np.ndarray:
    """(n,) whether a contact point (n, 3) m at ``t`` moves slower than ``limit`` m/s relative to the
    belt's velocity ``belt`` (3,): the smaller of its backward and forward differences, so that the sample
    of a touchdown and of a lift-off counts as still."""
    rel = np.diff(point, axis=0) / np.diff(t)[:, None] - belt
    speed = np.linalg.norm(rel, axis=1)
    backward = np.concatenate(([np.inf], speed))
    forward = np.concatenate((speed, [np.inf]))
    return np.asarray(np.minimum(backward, forward) < limit)


def carry(
    plate: Plate,
    force: np.ndarray,
    cop: np.ndarray,
    feet: dict[str, np.ndarray],
    stills: dict[str, np.ndarray],
    com: np.ndarray,
    up: np.ndarray,
) -> dict[str, np.ndarray]:
    """Each foot's share (n, 3) of a plate's force (n, 3) that may carry both feet (module docstring):
    ``feet`` the contact points and ``stills`` their stillness per side, ``com`` the CoM, all at the
    force's samples, lab axes."""
    left, right = feet["left"], feet["right"]
    on_l = plate.over(left) & stills["left"]
    on_r = plate.over(right) & stills["right"]
    horizontal = np.eye(3) - np.outer(up, up)
    d = (left - right) @ horizontal
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.einsum("ij,ij->i", (cop - right) @ horizontal, d) / np.einsum("ij,ij->i", d, d)
    w = np.clip(np.where(np.isfinite(w), w, 0.5), 0.0, 1.0)
    w = np.where(on_l & ~on_r, 1.0, np.where(on_r & ~on_l, 0.0, w))
    neither = ~on_l & ~on_r  # no foot can bear it (noise, or a foot the markers miss): the nearest one
    if neither.any():
        ref = np.where(np.isfinite(cop), cop, plate.centre)
        nearer_l = np.linalg.norm(ref - left, axis=1) <= np.linalg.norm(ref - right, axis=1)
        w = np.where(neither, nearer_l.astype(float), w)
    f_up = force @ up
    out = {}
    shares = {"left": w, "right": 1.0 - w}
    lean = {}
    for side, point in (("left", left), ("right", right)):
        leg = com - point
        height = leg @ up
        ratio = np.where(height > MIN_LEG_HEIGHT_M, 1.0, 0.0)[:, None] * (leg @ horizontal)
        with np.errstate(divide="ignore", invalid="ignore"):
            lean[side] = np.where(height[:, None] > MIN_LEG_HEIGHT_M, ratio / height[:, None], 0.0)
    along = {side: (shares[side] * f_up)[:, None] * lean[side] for side in shares}
    rest = force @ horizontal - along["left"] - along["right"]
    for side, share in shares.items():
        out[side] = (share * f_up)[:, None] * up + along[side] + share[:, None] * rest
    return out
