"""Scores of one method on one walk: the columns of ``accuracy.csv``.

* RMSE and bias of speed (m/s) and slope (deg) over the estimates from the 4th step of each constant
  segment (a run of steps of one intent) on; an estimate is about the step in which its stamp minus
  half a step time falls;
* ``coverage_2sigma``: the mean over speed and slope of the share of those estimates whose error is
  within twice their standard deviation (NaN for a method without one);
* ``slope_sd_deg``: the median published slope standard deviation over those estimates (NaN without one);
* ``actuation_share``: share of CoM samples from the 5th step on for which ``actuation()`` returned a
  reference;
* ``steps_to_follow_change``: over the changes of intent into a segment of 4 steps or more, the
  largest number of steps after the change until the estimate stays within 1 deg and 0.05 m/s of the
  new intent (NaN without a change, inf when it never does);
* ``change``, ``steps_to_within``, ``seconds_to_within``, ``steps_observed_to_within``,
  ``actuation_share_after_change``, ``slope_rmse_after_change_deg``, ``slope_rmse_floor_deg``: around the
  change of a walk with one change of intent (:mod:`.transitions`; empty and NaN on other walks), over
  every published estimate, the provisional ones included;
* ``n_provisional``, ``provisional_slope_rmse_deg``, ``provisional_speed_rmse_mps``: the provisional
  estimates (``provisional``: made at the gait events within a step) and their RMSEs against the
  intent of the step their stamp falls in, scored from the 4th step of each segment on as above.

Every other column is of the whole-step estimates alone.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.walk_synthesis import StepCondition
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk
from dualslip_ros.tools.accuracy.methods import MethodResult, StepEstimate
from dualslip_ros.tools.accuracy.transitions import WITHIN_SLOPE_DEG, WITHIN_SPEED, transition_score

SETTLE_STEPS = 3  # estimates about steps 0..2 of a segment are not scored
FOLLOW_SLOPE_DEG = WITHIN_SLOPE_DEG
FOLLOW_SPEED = WITHIN_SPEED
COLUMNS = (
    "walk",
    "kind",
    "split",
    "method",
    "slope_rmse_deg",
    "speed_rmse_mps",
    "slope_bias_deg",
    "speed_bias_mps",
    "coverage_2sigma",
    "coverage_speed",
    "coverage_slope",
    "slope_sd_deg",
    "actuation_share",
    "steps_to_follow_change",
    "n_estimates",
    "n_scored",
    "flags",
    "change",
    "steps_to_within",
    "seconds_to_within",
    "steps_observed_to_within",
    "actuation_share_after_change",
    "slope_rmse_after_change_deg",
    "slope_rmse_floor_deg",
    "n_provisional",
    "provisional_slope_rmse_deg",
    "provisional_speed_rmse_mps",
    "true_stiffness",
    "stiffness_after_10",
    "stiffness_sd_after_10",
    "stiffness_error_after_10",
)
STIFFNESS_STEPS = 10  # the stiffness estimate is scored after this many steps


@dataclass(frozen=True)
class Score:
    """One row of ``accuracy.csv``."""

    walk: str
    kind: str
    split: str
    method: str
    slope_rmse_deg: float
    speed_rmse_mps: float
    slope_bias_deg: float
    speed_bias_mps: float
    coverage_2sigma: float
    coverage_speed: float
    coverage_slope: float
    slope_sd_deg: float
    actuation_share: float
    steps_to_follow_change: float
    n_estimates: int
    n_scored: int
    flags: str
    change: str
    steps_to_within: float
    seconds_to_within: float
    actuation_share_after_change: float
    slope_rmse_after_change_deg: float
    steps_observed_to_within: float = math.nan
    slope_rmse_floor_deg: float = math.nan
    n_provisional: int = 0
    provisional_slope_rmse_deg: float = math.nan
    provisional_speed_rmse_mps: float = math.nan
    true_stiffness: float = math.nan  # the walker's k L/(m g)
    stiffness_after_10: float = math.nan  # the estimate published after STIFFNESS_STEPS steps
    stiffness_sd_after_10: float = math.nan
    stiffness_error_after_10: float = math.nan  # relative: estimate / truth - 1

    def row(self) -> list[str]:
        out = []
        for name in COLUMNS:
            v = getattr(self, name)
            out.append(f"{v:.6g}" if isinstance(v, float) else str(v))
        return out


def segments(walk: EvalWalk) -> np.ndarray:
    """Per step: the index of its first step's constant segment (runs of equal conditions)."""
    conds = walk.walk.conditions
    first = np.zeros(len(conds), dtype=int)
    for k in range(1, len(conds)):
        first[k] = first[k - 1] if conds[k] == conds[k - 1] else k
    return first


def step_of(walk: EvalWalk, stamps: np.ndarray) -> np.ndarray:
    """The step each estimate is about (-1 before the first step)."""
    starts = walk.walk.step_start
    half = 0.5 * float(np.median(np.diff(starts))) if starts.size > 1 else 0.0
    return np.searchsorted(starts, stamps - half, side="right") - 1


def score(walk: EvalWalk, result: MethodResult) -> Score:
    """The row of ``result`` on ``walk``."""
    est = [e for e in result.estimates if not e.provisional]
    conds = walk.walk.conditions
    first = segments(walk)
    stamps = np.array([e.stamp for e in est])
    k = step_of(walk, stamps) if est else np.zeros(0, dtype=int)
    k = np.clip(k, -1, len(conds) - 1)
    ok = k >= 0
    speed = np.array([e.speed for e in est])
    slope = np.array([e.slope for e in est])
    t_speed = np.array([conds[i].speed if i >= 0 else math.nan for i in k])
    t_slope = np.array([conds[i].slope if i >= 0 else math.nan for i in k])
    kk = np.where(ok, k, 0)
    scored = ok & (kk - first[kk] >= SETTLE_STEPS) if est else np.zeros(0, dtype=bool)
    e_speed = (speed - t_speed)[scored]
    e_slope = np.degrees(slope - t_slope)[scored]
    sd_speed = np.array([e.speed_sd for e in est])[scored] if est else np.zeros(0)
    sd_slope = np.degrees(np.array([e.slope_sd for e in est]))[scored] if est else np.zeros(0)
    cov_v, cov_t = _coverage(e_speed, sd_speed), _coverage(e_slope, sd_slope)
    flags = Counter(f for i, e in enumerate(est) if scored[i] for f in e.flags)
    n = int(scored.sum())
    tr = transition_score(walk.walk, result)
    n_provisional, provisional_slope, provisional_speed = _provisional_scores(walk, result)
    return Score(
        walk=walk.name,
        kind=walk.kind,
        split=walk.split,
        method=result.method,
        slope_rmse_deg=_rms(e_slope),
        speed_rmse_mps=_rms(e_speed),
        slope_bias_deg=float(e_slope.mean()) if n else math.nan,
        speed_bias_mps=float(e_speed.mean()) if n else math.nan,
        coverage_2sigma=0.5 * (cov_v + cov_t),
        coverage_speed=cov_v,
        coverage_slope=cov_t,
        slope_sd_deg=float(np.median(sd_slope))
        if sd_slope.size and np.all(np.isfinite(sd_slope))
        else math.nan,
        actuation_share=result.actuation_share,
        steps_to_follow_change=_follow(first, k, speed, slope, conds),
        n_estimates=len(est),
        n_scored=n,
        flags=";".join(f"{f}:{100 * c / n:.0f}%" for f, c in sorted(flags.items())) if n else "",
        change=tr.change,
        steps_to_within=tr.steps_to_within,
        seconds_to_within=tr.seconds_to_within,
        actuation_share_after_change=tr.actuation_share_after_change,
        slope_rmse_after_change_deg=tr.slope_rmse_after_change_deg,
        steps_observed_to_within=tr.steps_observed_to_within,
        slope_rmse_floor_deg=tr.slope_rmse_floor_deg,
        n_provisional=n_provisional,
        provisional_slope_rmse_deg=provisional_slope,
        provisional_speed_rmse_mps=provisional_speed,
        **_stiffness_scores(walk, est),
    )


def _provisional_scores(walk: EvalWalk, result: MethodResult) -> tuple[int, float, float]:
    """``n_provisional`` and the provisional estimates' slope (deg) and speed (m/s) RMSEs (module
    docstring)."""
    est = [e for e in result.estimates if e.provisional]
    if not est:
        return 0, math.nan, math.nan
    conds, first = walk.walk.conditions, segments(walk)
    stamps = np.array([e.stamp for e in est])
    k = np.searchsorted(walk.walk.step_start, stamps, side="right") - 1
    kk = np.clip(k, 0, len(conds) - 1)
    scored = (k >= 0) & (k < len(conds)) & (kk - first[kk] >= SETTLE_STEPS)
    e_speed = np.array([e.speed - conds[i].speed for e, i in zip(est, kk)])[scored]
    e_slope = np.degrees([e.slope - conds[i].slope for e, i in zip(est, kk)])[scored]
    return len(est), _rms(e_slope), _rms(e_speed)


def _stiffness_scores(walk: EvalWalk, estimates: list[StepEstimate]) -> dict[str, float]:
    """The walker's true k L/(m g) and the whole-step estimate published after STIFFNESS_STEPS steps, where
    the method estimates it."""
    w = walk.walk
    true = w.stiffness * w.wearer.leg_length / w.wearer.weight
    est = [e for e in estimates if math.isfinite(e.stiffness)]
    if len(est) < STIFFNESS_STEPS:
        return {"true_stiffness": true}
    e = est[STIFFNESS_STEPS - 1]
    return {
        "true_stiffness": true,
        "stiffness_after_10": e.stiffness,
        "stiffness_sd_after_10": e.stiffness_sd,
        "stiffness_error_after_10": e.stiffness / true - 1.0,
    }


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def _coverage(err: np.ndarray, sd: np.ndarray) -> float:
    if not err.size or not np.all(np.isfinite(sd)):
        return math.nan
    return float(np.mean(np.abs(err) <= 2.0 * sd))


def _follow(
    first: np.ndarray, k: np.ndarray, speed: np.ndarray, slope: np.ndarray, conds: tuple[StepCondition, ...]
) -> float:
    n_steps = len(conds)
    changes = [s for s in range(1, n_steps) if first[s] == s and int(np.sum(first == s)) >= 4]
    if not changes:
        return math.nan
    worst = 0.0
    for s in changes:
        end = s + int(np.sum(first == s))
        sel = np.nonzero((k >= s) & (k < end))[0]
        good = [
            abs(speed[i] - conds[s].speed) < FOLLOW_SPEED
            and abs(math.degrees(slope[i] - conds[s].slope)) < FOLLOW_SLOPE_DEG
            for i in sel
        ]
        if not good or not good[-1]:
            return math.inf
        j = len(good) - 1
        while j > 0 and good[j - 1]:
            j -= 1
        worst = max(worst, float(k[sel[j]] - s + 1))
    return worst
