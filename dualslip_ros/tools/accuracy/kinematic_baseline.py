"""The model-free baseline that every accuracy figure stands beside: the mean CoM velocity of each stride.

A stride runs from a touchdown of one leg to that leg's next touchdown. The time average of the CoM
velocity over it, ``(vx, vz)`` in the world frame, gives the speed ``hypot(vx, vz)`` and the slope
``atan2(vz, |vx|)`` (:func:`~dualslip_ros.model.ground_frame.speed_and_slope`; for a forward walk the
interface's ``atan2(z, x)`` of ``intent``). A touchdown is the foot's vertical GRF
rising above ``TOUCHDOWN_BW`` body weights after at least ``MIN_SWING`` s below ``RELEASE_BW``, the
event at the stamp of the first sample above, the first sample deciding whether the foot starts in
contact: the package's contact detector
(:class:`~dualslip_ros.estimator.segmentation.gait_events.ContactDetector`) with these thresholds and
rules, which are the baseline's own and part of every accuracy figure. It knows nothing of the model or
the library, which is the point of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.segmentation import gait_events
from dualslip_ros.model.ground_frame import speed_and_slope

TOUCHDOWN_BW = 0.2
RELEASE_BW = 0.05
MIN_SWING = 0.1  # s: a shorter dip of the force is noise in stance, not a swing


@dataclass(frozen=True)
class StrideVelocity:
    """The mean CoM velocity of the stride that ended at ``stamp`` (s), as speed (m/s) and slope (rad)."""

    stamp: float
    speed: float
    slope: float


def touchdown_times(t: np.ndarray, fz: np.ndarray, weight: float) -> list[float]:
    """Touchdowns (s) in one foot's vertical GRF ``fz(t)`` (N) for a walker of ``weight`` (N).

    A walk that starts in stance has no touchdown at its first sample."""
    return gait_events.touchdown_times(
        t,
        fz,
        TOUCHDOWN_BW * weight,
        RELEASE_BW * weight,
        min_swing=MIN_SWING,
        interpolate=False,
        first_sample_decides=True,
    )


def time_mean(t: np.ndarray, x: np.ndarray, t0: float, t1: float) -> float:
    """Time average of the samples ``x(t)`` over ``[t0, t1]``: trapezoids, the ends interpolated, so gaps
    (dropped samples) are bridged rather than weighted by how many samples survived."""
    inside = (t > t0) & (t < t1)
    tt = np.concatenate([[t0], t[inside], [t1]])
    xx = np.concatenate([[np.interp(t0, t, x)], x[inside], [np.interp(t1, t, x)]])
    return float(np.sum(0.5 * (xx[1:] + xx[:-1]) * np.diff(tt)) / (t1 - t0))


def stride_velocities(
    t_com: np.ndarray, v_com: np.ndarray, touchdowns: Sequence[tuple[float, str]], min_samples: int = 3
) -> tuple[StrideVelocity, ...]:
    """One :class:`StrideVelocity` per touchdown that closes a stride of the same leg holding at least
    ``min_samples`` CoM samples; ``touchdowns`` are ``(time, side)`` in time order, ``v_com`` (n, 3)."""
    last: dict[str, float] = {}
    out = []
    for stamp, side in touchdowns:
        start = last.get(side)
        if start is not None and np.count_nonzero((t_com >= start) & (t_com < stamp)) >= min_samples:
            vx, vz = (time_mean(t_com, v_com[:, c], start, stamp) for c in (0, 2))
            out.append(StrideVelocity(stamp, *speed_and_slope(vx, vz)))
        last[side] = stamp
    return tuple(out)
