"""Scores of one method around a walk's change of intent: the transition columns of ``accuracy.csv``.

Only walks with exactly one change of intent (two constant segments) are scored; the others get NaN. The
change is at the first sample of the first step on the new condition (the step boundary, from the walk's
step timing). An estimate counts from its stamp, which is when it was published (at a gait event).

* ``seconds_to_within``: from the change to the stamp of the first estimate of the run of estimates that
  are within 1 deg and 0.05 m/s of the new intent and stay so to the end of the new segment (estimates
  stamped from the change on); inf when the last one is not within, or none is published after the change;
* ``steps_to_within``: the same over the new gait's step time (a fraction of a step, not a count);
* ``steps_observed_to_within``: from the change to the instant that estimate's step match describes (its
  ``observed_until``: leg B's mid-stance ending the step, a touchdown for a touchdown's prefix; the stamp
  for a method without one), over the step time: 1.0 is the estimate about the first step on the new
  condition, whatever the latency of its publication, below 1 one about a part of it;
* ``actuation_share_after_change``: the share of the CoM samples of the 3 steps from the change at which
  ``actuation()`` returned a reference (NaN for a method without actuation);
* ``slope_rmse_after_change_deg``: the RMSE of the published slope over the valid CoM samples of those 3
  steps, each sample taking the latest estimate stamped at or before it (zero-order hold, what a consumer
  of the topic holds), against the intent of the step the sample is in; samples before the first estimate
  are left out;
* ``slope_rmse_floor_deg``: the same RMSE of a reference that holds the old intent until leg B's first
  touchdown after the change (the first contact that can feel the new ground) and the true slope from
  then on: what a causal estimate that is exact from that contact on would score.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.walk_synthesis import StepCondition, SynthesisedWalk
from dualslip_ros.tools.accuracy.methods import MethodResult, touchdowns

WITHIN_SLOPE_DEG = 1.0  # the tolerance of "followed", also steps_to_follow_change's
WITHIN_SPEED = 0.05  # m/s
AFTER_CHANGE_STEPS = 3  # the window of the actuation share and the held slope's RMSE


@dataclass(frozen=True)
class Change:
    """A walk's one change of intent: the first step on the new condition, its first sample's time (s),
    the end of the new segment and of the window after the change (s, inf at the walk's end), the new gait's
    step time (s) and the intents on either side."""

    step: int
    time: float
    end: float
    window_end: float
    step_time: float
    before: StepCondition
    after: StepCondition

    def describe(self) -> str:
        """``"0.0 -> +4.7 deg at 1.38 m/s"`` or ``"1.19 -> 1.46 m/s at +0.0 deg"`` (both when both change)."""
        b, a = self.before, self.after
        slope = f"{math.degrees(b.slope):+.1f} -> {math.degrees(a.slope):+.1f} deg"
        speed = f"{b.speed:.2f} -> {a.speed:.2f} m/s"
        if b.speed == a.speed:
            return f"{slope} at {a.speed:.2f} m/s"
        if b.slope == a.slope:
            return f"{speed} at {math.degrees(a.slope):+.1f} deg"
        return f"{speed}, {slope}"


@dataclass(frozen=True)
class TransitionScore:
    """The transition columns of one method on one walk (``change`` empty and NaN without one change)."""

    change: str
    steps_to_within: float
    seconds_to_within: float
    steps_observed_to_within: float
    actuation_share_after_change: float
    slope_rmse_after_change_deg: float
    slope_rmse_floor_deg: float


NO_CHANGE = TransitionScore("", math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)


def the_change(w: SynthesisedWalk) -> Change | None:
    """``w``'s change of intent; None when its intent never changes or changes more than once."""
    conds, starts = w.conditions, w.step_start
    steps = [k for k in range(1, len(conds)) if conds[k] != conds[k - 1]]
    if len(steps) != 1:
        return None
    s = steps[0]

    def first_sample(k: int) -> float:  # of step k; inf past the walk's last step
        if k >= len(conds):
            return math.inf
        return float(w.t[min(int(np.searchsorted(w.t, starts[k] - 1e-9)), w.t.size - 1)])

    new = starts[s:]
    step_time = float(np.median(np.diff(new))) if new.size > 1 else float(w.t[-1] - new[0])
    return Change(
        s,
        first_sample(s),
        first_sample(len(conds)),
        first_sample(s + AFTER_CHANGE_STEPS),
        step_time,
        conds[s - 1],
        conds[s],
    )


def first_within(change: Change, stamps: np.ndarray, speed: np.ndarray, slope: np.ndarray) -> int | None:
    """The index of the first estimate of the final run within tolerance of the new intent (``stamps`` s,
    ``speed`` m/s, ``slope`` rad, one per published estimate, in time order); None if there is none."""
    idx = np.nonzero((stamps >= change.time) & (stamps < change.end))[0]
    if not idx.size:
        return None
    good = (np.abs(speed[idx] - change.after.speed) < WITHIN_SPEED) & (
        np.abs(np.degrees(slope[idx] - change.after.slope)) < WITHIN_SLOPE_DEG
    )
    if not good[-1]:
        return None
    bad = np.nonzero(~good)[0]
    return int(idx[bad[-1] + 1] if bad.size else idx[0])


def seconds_to_within(change: Change, stamps: np.ndarray, speed: np.ndarray, slope: np.ndarray) -> float:
    """Seconds from the change to the stamp of :func:`first_within`'s estimate; inf if there is none."""
    first = first_within(change, stamps, speed, slope)
    return math.inf if first is None else float(stamps[first] - change.time)


def floor_rmse_deg(w: SynthesisedWalk, change: Change, at: np.ndarray, truth: np.ndarray) -> float:
    """The held slope's RMSE (deg) at ``at`` (truth ``truth``, rad) of the reference that holds the old
    slope until the first touchdown after the change, the truth from then on (module docstring)."""
    after = [t for t, _ in touchdowns(w) if t >= change.time]
    contact = after[0] if after else math.inf
    ref = np.where(at < contact, change.before.slope, truth)
    err = np.degrees(ref - truth)
    return float(np.sqrt(np.mean(err * err))) if err.size else math.nan


def held(stamps: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The latest of ``values`` stamped at or before each of ``at`` (zero-order hold); NaN before the
    first. ``stamps`` in time order."""
    if not values.size:
        return np.full(np.shape(at), math.nan)
    i = np.searchsorted(stamps, at, side="right") - 1
    return np.where(i >= 0, values[np.maximum(i, 0)], math.nan)


def held_rmse_deg(stamps: np.ndarray, slope: np.ndarray, at: np.ndarray, truth: np.ndarray) -> float:
    """RMSE (deg) of the slope estimates (rad) held at ``at`` against ``truth`` (rad) there; NaN where no
    estimate precedes any of ``at``."""
    err = np.degrees(held(stamps, slope, at) - truth)
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err * err))) if err.size else math.nan


def share_served(stamps: np.ndarray, served: np.ndarray, start: float, end: float) -> float:
    """The share of ``served`` over the samples stamped in ``[start, end)``; NaN without any."""
    sel = (stamps >= start) & (stamps < end)
    return float(np.mean(served[sel])) if np.any(sel) else math.nan


def transition_score(w: SynthesisedWalk, result: MethodResult) -> TransitionScore:
    """The transition columns of ``result`` on ``w`` (:data:`NO_CHANGE` unless ``w`` has one change)."""
    change = the_change(w)
    if change is None:
        return NO_CHANGE
    est = sorted(result.estimates, key=lambda e: e.stamp)
    stamps = np.array([e.stamp for e in est])
    speed = np.array([e.speed for e in est])
    slope = np.array([e.slope for e in est])
    first = first_within(change, stamps, speed, slope)
    seconds = observed = math.inf
    if first is not None:
        seconds = float(stamps[first] - change.time)
        until = est[first].observed_until
        observed = float((stamps[first] if math.isnan(until) else until) - change.time)
    window = w.com_valid & (w.t >= change.time) & (w.t < change.window_end)
    at, truth = w.t[window], w.truth_slope[window]
    return TransitionScore(
        change=change.describe(),
        steps_to_within=seconds / change.step_time,
        seconds_to_within=seconds,
        steps_observed_to_within=observed / change.step_time,
        actuation_share_after_change=share_served(
            result.actuation_stamps, result.actuation_served, change.time, change.window_end
        ),
        slope_rmse_after_change_deg=held_rmse_deg(stamps, slope, at, truth),
        slope_rmse_floor_deg=floor_rmse_deg(w, change, at, truth),
    )
