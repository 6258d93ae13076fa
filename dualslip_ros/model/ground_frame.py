"""The world frame and the ground frame of the paper's Fig. 1, and a walk's speed and slope between them.

The world frame is gravity-aligned, ``x`` forward and horizontal, ``z`` up. The model's ground frame is
the world frame turned by the slope ``theta`` (positive uphill): its ``x`` runs along the ground, its
``y`` is normal to it. A world vector ``(x, z)`` has the ground components ``x_g = x cos theta + z sin
theta`` and ``y_g = -x sin theta + z cos theta``.

Over a whole periodic step the centre of mass returns to its height above the ground, so the step's mean
velocity lies along the ground: its norm is the walk's speed along the ground and its direction the
ground's slope. :func:`speed_and_slope` is that conversion, the one every part of the package that turns
a mean velocity into a walk uses.
"""

from __future__ import annotations

import math


def speed_and_slope(vx: float, vz: float) -> tuple[float, float]:
    """``(speed, slope)`` of a mean velocity that lies along the ground: ``speed = hypot(vx, vz)`` (m/s or
    any unit ``vx`` and ``vz`` share) and ``slope = atan2(vz, |vx|)`` (rad, positive uphill).

    ``|vx|``: a walk backwards (``vx < 0``) up a slope rises as one forwards does, so the slope keeps its
    sign whichever way the walker faces; the speed is never negative (where a direction matters the caller
    signs it by ``vx``). A zero velocity is level ground at speed 0."""
    return math.hypot(vx, vz), math.atan2(vz, abs(vx))
