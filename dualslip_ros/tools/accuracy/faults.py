"""Measurement of a clean walk: white noise, dropouts, and the faults of real sensors and walkers.

Every function takes a clean :class:`~dualslip_ros.bags.walk_synthesis.SynthesisedWalk` and returns a new one
(the truth fields unchanged). Magnitudes are those of real sensors and walkers (doc/accuracy.md), not
tuned to the estimator.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk


def measured(
    walk: SynthesisedWalk, grf_noise_bw: float, com_velocity_noise: float, drop_fraction: float, seed: int
) -> SynthesisedWalk:
    """White noise on every GRF component (fraction of body weight) and CoM velocity component (m/s),
    and each sample of each stream lost with probability ``drop_fraction``."""
    rng = np.random.default_rng(seed)
    n = walk.t.size
    weight = walk.wearer.weight
    keep = rng.random((3, n)) >= drop_fraction
    return replace(
        walk,
        grf_left=walk.grf_left + rng.normal(0.0, grf_noise_bw * weight, (n, 3)),
        grf_right=walk.grf_right + rng.normal(0.0, grf_noise_bw * weight, (n, 3)),
        com_velocity=walk.com_velocity + rng.normal(0.0, com_velocity_noise, (n, 3)),
        com_valid=walk.com_valid & keep[0],
        left_valid=walk.left_valid & keep[1],
        right_valid=walk.right_valid & keep[2],
    )


def vertical_velocity_bias(walk: SynthesisedWalk, bias: float) -> SynthesisedWalk:
    """An IMU-integrated CoM: ``vz + bias`` and the height drifting by ``bias (t - t0)``."""
    vel = walk.com_velocity.copy()
    pos = walk.com_position.copy()
    vel[:, 2] += bias
    pos[:, 2] += bias * (walk.t - walk.t[0])
    return replace(walk, com_velocity=vel, com_position=pos)


def odometry_scale(walk: SynthesisedWalk, scale: float) -> SynthesisedWalk:
    """Horizontal odometry off by a factor: ``vx, x`` times ``scale`` (x about the start)."""
    vel = walk.com_velocity.copy()
    pos = walk.com_position.copy()
    vel[:, 0] *= scale
    pos[:, 0] = pos[0, 0] + (pos[:, 0] - pos[0, 0]) * scale
    return replace(walk, com_velocity=vel, com_position=pos)


def grf_lag(walk: SynthesisedWalk, tau: float) -> SynthesisedWalk:
    """A first-order low-pass ``tau dF/dt = F_true - F`` on both GRF streams (an insole amplifier),
    exact for a true force held from each sample to the next."""
    dt = np.diff(walk.t, prepend=walk.t[0])
    a = 1.0 - np.exp(-dt / tau)
    out = []
    for force in (walk.grf_left, walk.grf_right):
        y = np.empty_like(force)
        y[0] = force[0]
        for i in range(1, len(force)):
            y[i] = y[i - 1] + a[i] * (force[i - 1] - y[i - 1])
        out.append(y)
    return replace(walk, grf_left=out[0], grf_right=out[1])


def heel_strikes(walk: SynthesisedWalk, peak_bw: float, duration: float) -> SynthesisedWalk:
    """A half-sine vertical transient of ``peak_bw`` body weights over ``duration`` s at every touchdown.

    Touchdowns are where a leg's clean force turns from zero to non-zero. The CoM is left as it was:
    the transient is the impact that stops the foot and shank, mass the point-mass model does not
    have, and a pelvis-mounted CoM estimate does not see it (so the GRF is not consistent with the
    CoM for those 25 ms, as in measured walking).
    """
    weight = walk.wearer.weight
    out = []
    for force in (walk.grf_left, walk.grf_right):
        f = force.copy()
        on = np.linalg.norm(force, axis=1) > 0.0
        starts = np.nonzero(on[1:] & ~on[:-1])[0] + 1
        for i in starts:
            tau = walk.t - walk.t[i]
            sel = (tau >= 0.0) & (tau < duration)
            f[sel, 2] += peak_bw * weight * np.sin(math.pi * tau[sel] / duration)
        out.append(f)
    return replace(walk, grf_left=out[0], grf_right=out[1])
