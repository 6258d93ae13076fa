"""The three methods run on one evaluation walk, each returning per-step estimates.

* ``estimator``: the :class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator` as the node runs it,
  every sample fed in stamp order (GRF before CoM at one stamp), ``actuation()`` asked at every CoM sample;
* ``grf_only``: the same estimator, its CoM velocity input with each step's mean replaced by one fixed
  velocity, the library's middle speed on level ground, for every walk (the position integrated from
  it): GRF, gait timing and the velocity's fluctuation within the step are kept, so whatever it gets
  right beyond that fixed velocity comes from what the templates know;
* ``kinematic_baseline``: at every touchdown, the mean CoM velocity ``(vx, vz)`` since the same leg's
  previous touchdown (time average of the samples, gaps bridged linearly): speed its norm, slope
  ``atan2(vz, vx)``. No uncertainty, no actuation.

Touchdowns for the last two are read from the measured vertical GRF: above 0.2 BW after at least
0.1 s below 0.05 BW.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.intent_estimator import EstimatorConfig, IntentEstimator
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk

METHODS = ("estimator", "grf_only", "kinematic_baseline")
TOUCHDOWN_BW = 0.2
RELEASE_BW = 0.05
MIN_SWING = 0.1


@dataclass(frozen=True)
class StepEstimate:
    """One published estimate: stamp (s), speed (m/s), slope (rad), their standard deviations, flags."""

    stamp: float
    speed: float
    slope: float
    speed_sd: float
    slope_sd: float
    flags: tuple[str, ...]


@dataclass(frozen=True)
class MethodResult:
    """A method's estimates on a walk and its actuation share (NaN for a method without actuation)."""

    method: str
    estimates: tuple[StepEstimate, ...]
    actuation_share: float


def run_method(walk: EvalWalk, method: str, library: GaitLibrary,
               config: EstimatorConfig | None = None) -> MethodResult:
    """Run ``method`` (one of :data:`METHODS`) on ``walk``."""
    if method == "estimator":
        return _run_estimator(walk.walk, library, config or EstimatorConfig(), method)
    if method == "grf_only":
        mid = 0.5 * (library.speeds[0] + library.speeds[-1])
        return _run_estimator(without_mean_velocity(walk.walk, mid), library, config or EstimatorConfig(), method)
    if method == "kinematic_baseline":
        return MethodResult(method, kinematic_baseline(walk.walk), math.nan)
    raise ParameterError(f"method {method!r}: choose from {', '.join(METHODS)}")


def _run_estimator(w: SynthesisedWalk, library: GaitLibrary, config: EstimatorConfig, method: str) -> MethodResult:
    est = IntentEstimator(library, w.wearer, config)
    out: list[StepEstimate] = []
    scored = served = 0
    after = w.step_start[4] if w.step_start.size > 4 else math.inf
    for i in range(w.t.size):
        t = float(w.t[i])
        if w.left_valid[i]:
            est.add_grf(t, "left", w.grf_left[i])
        if w.right_valid[i]:
            est.add_grf(t, "right", w.grf_right[i])
        if not w.com_valid[i]:
            continue
        e = est.add_com(t, w.com_position[i], w.com_velocity[i])
        if e is not None:
            cov = np.asarray(e.covariance, dtype=float)
            out.append(StepEstimate(float(e.stamp), float(e.speed), float(e.slope), math.sqrt(max(cov[0, 0], 0.0)),
                                    math.sqrt(max(cov[1, 1], 0.0)), tuple(e.flags)))
        ref = est.actuation(t)
        if t >= after:
            scored += 1
            served += ref is not None
    return MethodResult(method, tuple(out), served / scored if scored else math.nan)


def touchdowns(w: SynthesisedWalk) -> list[tuple[float, str]]:
    """``(time, side)`` of every touchdown read from the measured vertical GRF, in time order."""
    weight = w.wearer.weight
    events: list[tuple[float, str]] = []
    for side, force, valid in (("left", w.grf_left, w.left_valid), ("right", w.grf_right, w.right_valid)):
        ts, fz = w.t[valid], force[valid, 2]
        if not ts.size:
            continue
        on = bool(fz[0] > TOUCHDOWN_BW * weight)  # a walk that starts in stance has no event there
        below_since = -math.inf if on else float(ts[0])
        for t, f in zip(ts, fz):
            if on and f < RELEASE_BW * weight:
                on, below_since = False, float(t)
            elif not on and f > TOUCHDOWN_BW * weight:
                if t - below_since >= MIN_SWING:  # a shorter dip is not a swing
                    events.append((float(t), side))
                on = True
    return sorted(events)


def kinematic_baseline(w: SynthesisedWalk) -> tuple[StepEstimate, ...]:
    """Mean CoM velocity between consecutive touchdowns of the same leg, at every touchdown."""
    last: dict[str, float] = {}
    t = w.t[w.com_valid]
    v = w.com_velocity[w.com_valid]
    out = []
    for stamp, side in touchdowns(w):
        if side in last and np.sum((t >= last[side]) & (t < stamp)) >= 3:
            vx, vz = (_time_mean(t, v[:, c], last[side], stamp) for c in (0, 2))
            out.append(StepEstimate(stamp, math.hypot(vx, vz), math.atan2(vz, vx), math.nan, math.nan, ()))
        last[side] = stamp
    return tuple(out)


def _time_mean(t: np.ndarray, x: np.ndarray, t0: float, t1: float) -> float:
    """Time average of the samples ``x(t)`` over ``[t0, t1]``: trapezoids, the ends interpolated (gaps bridged)."""
    inside = (t > t0) & (t < t1)
    tt = np.concatenate([[t0], t[inside], [t1]])
    xx = np.concatenate([[np.interp(t0, t, x)], x[inside], [np.interp(t1, t, x)]])
    return float(np.sum(0.5 * (xx[1:] + xx[:-1]) * np.diff(tt)) / (t1 - t0))


def without_mean_velocity(w: SynthesisedWalk, speed: float) -> SynthesisedWalk:
    """``w`` with each step's mean CoM velocity (touchdown to touchdown) replaced by ``(speed, 0, 0)``."""
    td = np.array([e[0] for e in touchdowns(w)])
    vel = w.com_velocity.copy()
    if td.size >= 2:
        idx = np.clip(np.searchsorted(td, w.t, side="right") - 1, 0, td.size - 2)
        for k in range(td.size - 1):
            sel = idx == k
            valid = sel & w.com_valid
            if valid.any():
                vel[sel] -= w.com_velocity[valid].mean(axis=0)
    else:
        vel -= w.com_velocity[w.com_valid].mean(axis=0)
    vel += np.array([speed, 0.0, 0.0])
    pos = np.empty_like(vel)
    pos[0] = w.com_position[0]
    pos[1:] = pos[0] + np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(w.t)[:, None], axis=0)
    return replace(w, com_velocity=vel, com_position=pos)
