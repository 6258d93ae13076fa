"""The six methods run on one evaluation walk, each returning per-step estimates.

* ``estimator``: the :class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator` as the node runs it
  with its default parameters (``com_source`` imu), every sample fed in stamp order (GRF before CoM at one
  stamp), ``actuation()`` asked at every CoM sample;
* ``matched_source``: the same, told the ``com_source`` preset that describes the walk's CoM
  (:func:`source_of`: motion_capture for a clean CoM, imu for a vertical offset, odometry for a horizontal
  scale error), what a user who knows the CoM source runs; its covariance is the one to judge;
* ``drift_free``: the same, told that the CoM velocity has no offset or scale error (:func:`drift_free`:
  the node's ``com_offset_sd`` and ``com_scale_sd`` at 0, what a motion-capture CoM is run with). On a walk
  whose CoM is biased it is told wrong, on purpose: it shows what the bias states buy;
* ``templates``: the same run of the estimator, each step's template match alone (``template_speed``,
  ``template_slope``: GRF, gait timing and the velocity's fluctuation, before the mean CoM velocity is
  fused); no uncertainty, no actuation; steps whose match lies on the library's edge are left out;
* ``grf_only``: the same estimator with templates that hold no constant CoM velocity offset
  (``IntentEstimator(offset_free=True)``: mid-stance found on the velocity's fluctuation), its CoM
  velocity input with each step's mean replaced by one fixed velocity, the library's middle speed on level
  ground, for every walk (the position integrated from it), and told that this mean says nothing of the
  intent (:func:`unknown_mean`: CoM-bias priors of 1 m/s and 100 %): what it gets right comes from the
  GRF, the gait timing and the velocity's fluctuation within the step, filtered over steps;
* ``kinematic_baseline``: :mod:`dualslip_ros.tools.accuracy.kinematic_baseline`, at every touchdown the mean
  CoM velocity since the same leg's previous touchdown. No uncertainty, no actuation.

Touchdowns for the last two are read from the measured vertical GRF (that module's thresholds).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator import feed
from dualslip_ros.estimator.config import com_source_priors
from dualslip_ros.estimator.intent_estimator import (
    ActuationReference,
    EstimatorConfig,
    IntentEstimate,
    IntentEstimator,
    with_com_source,
)
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.stiffness_set import StiffnessSet
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk
from dualslip_ros.tools.accuracy.kinematic_baseline import stride_velocities, touchdown_times

METHODS = ("estimator", "templates", "matched_source", "drift_free", "grf_only", "kinematic_baseline")
UNKNOWN_MEAN_SD = 1.0  # m/s and relative: grf_only's CoM-bias priors, far beyond any walk's mean velocity


@dataclass(frozen=True)
class StepEstimate:
    """One published estimate: stamp (s), speed (m/s), slope (rad), their standard deviations, flags; the
    step's template match alone and its reduced chi2 (NaN where the method has none)."""

    stamp: float
    speed: float
    slope: float
    speed_sd: float
    slope_sd: float
    flags: tuple[str, ...]
    template_speed: float = math.nan
    template_slope: float = math.nan
    reduced_chi2: float = math.nan
    stiffness: float = math.nan  # the wearer's k L/(m g) as estimated (NaN where the method has none)
    stiffness_sd: float = math.nan
    provisional: bool = False  # an estimate about the step so far (the estimator's, at a gait event)
    observed_until: float = math.nan  # s: the latest instant its step's match describes (NaN: the stamp)


def _no_stamps() -> np.ndarray:
    return np.zeros(0)


def _no_flags() -> np.ndarray:
    return np.zeros(0, dtype=bool)


@dataclass(frozen=True)
class MethodResult:
    """A method's estimates on a walk and its actuation share (NaN for a method without actuation); with
    actuation, the stamp of every CoM sample it was asked at and whether it returned a reference (empty
    arrays for a method without)."""

    method: str
    estimates: tuple[StepEstimate, ...]
    actuation_share: float
    actuation_stamps: np.ndarray = field(default_factory=_no_stamps, repr=False)
    actuation_served: np.ndarray = field(default_factory=_no_flags, repr=False)


def run_method(
    walk: EvalWalk, method: str, library: GaitLibrary | StiffnessSet, config: EstimatorConfig | None = None
) -> MethodResult:
    """Run ``method`` (one of :data:`METHODS`) on ``walk``."""
    if method == "estimator":
        return _run_estimator(walk.walk, library, config or EstimatorConfig(), method)
    if method == "matched_source":
        priors = com_source_priors(source_of(walk))
        matched = with_com_source(config or EstimatorConfig(), *priors)
        return _run_estimator(walk.walk, library, matched, method)
    if method == "drift_free":
        return _run_estimator(walk.walk, library, drift_free(config or EstimatorConfig()), method)
    if method == "templates":
        return templates_of(_run_estimator(walk.walk, library, config or EstimatorConfig(), "estimator"))
    if method == "grf_only":
        primary = library.primary_library if isinstance(library, StiffnessSet) else library
        mid = 0.5 * (primary.speeds[0] + primary.speeds[-1])
        return _run_estimator(
            without_mean_velocity(walk.walk, mid),
            library,
            unknown_mean(config or EstimatorConfig()),
            method,
            offset_free=True,
        )
    if method == "kinematic_baseline":
        return MethodResult(method, kinematic_baseline(walk.walk), math.nan)
    raise ParameterError(f"method {method!r}: choose from {', '.join(METHODS)}")


def source_of(walk: EvalWalk) -> str:
    """The ``com_source`` preset that describes ``walk``'s CoM: its fault's kind; motion_capture without
    one."""
    if walk.com_vertical_offset != 0.0:
        return "imu"
    if walk.com_scale_error != 0.0:
        return "odometry"
    return "motion_capture"


def drift_free(config: EstimatorConfig) -> EstimatorConfig:
    """``config`` for a drift-free CoM source: the velocity-bias states held at zero (no prior, no walk)."""
    return with_com_source(config, 0.0, 0.0)


def unknown_mean(config: EstimatorConfig) -> EstimatorConfig:
    """``config`` for a CoM velocity whose step mean says nothing of the intent: bias priors so wide
    (``UNKNOWN_MEAN_SD``: 1 m/s vertical offset, 100 % scale error) that the bias states take the mean
    whole, and the intent is the templates' alone."""
    return with_com_source(config, UNKNOWN_MEAN_SD, UNKNOWN_MEAN_SD)


def templates_of(estimator: MethodResult) -> MethodResult:
    """The ``templates`` method from a run of the ``estimator`` method: its whole steps' template matches
    alone (not the provisional ones')."""
    alone = tuple(
        StepEstimate(
            e.stamp,
            e.template_speed,
            e.template_slope,
            math.nan,
            math.nan,
            e.flags,
            stiffness=e.stiffness,
            stiffness_sd=e.stiffness_sd,
        )
        for e in estimator.estimates
        if math.isfinite(e.template_speed) and math.isfinite(e.template_slope) and not e.provisional
    )
    return MethodResult("templates", alone, math.nan)


def _run_estimator(
    w: SynthesisedWalk,
    library: GaitLibrary | StiffnessSet,
    config: EstimatorConfig,
    method: str,
    offset_free: bool = False,
) -> MethodResult:
    est = IntentEstimator(library, w.wearer, config, offset_free=offset_free)
    out: list[StepEstimate] = []
    scored = served = 0
    after = w.step_start[4] if w.step_start.size > 4 else math.inf
    asked: list[float] = []
    given: list[bool] = []
    for t, e, ref in play(est, w):
        if e is not None:
            cov = np.asarray(e.covariance, dtype=float)
            out.append(
                StepEstimate(
                    float(e.stamp),
                    float(e.speed),
                    float(e.slope),
                    math.sqrt(max(cov[0, 0], 0.0)),
                    math.sqrt(max(cov[1, 1], 0.0)),
                    tuple(e.flags),
                    float(e.template_speed),
                    float(e.template_slope),
                    float(e.reduced_chi2),
                    float(e.stiffness),
                    float(e.stiffness_sd),
                    bool(e.provisional),
                    float(e.observed_until),
                )
            )
        asked.append(t)
        given.append(ref is not None)
        if t >= after:
            scored += 1
            served += ref is not None
    return MethodResult(
        method,
        tuple(out),
        served / scored if scored else math.nan,
        np.array(asked),
        np.array(given, dtype=bool),
    )


def play(
    estimator: IntentEstimator, w: SynthesisedWalk
) -> Iterator[tuple[float, IntentEstimate | None, ActuationReference | None]]:
    """Feed ``w``'s valid samples to ``estimator`` in stamp order (a stamp's GRF before its CoM,
    :func:`dualslip_ros.estimator.feed.play`); per CoM sample, its stamp, the estimate ``add_com`` returned
    and the actuation there (None where withheld)."""
    return feed.play(estimator, streams_of(w))


def streams_of(w: SynthesisedWalk) -> feed.SampleStreams:
    """``w``'s valid samples as the three streams of :class:`~dualslip_ros.estimator.feed.SampleStreams`."""
    return feed.SampleStreams(
        com_time=w.t[w.com_valid],
        com_position=w.com_position[w.com_valid],
        com_velocity=w.com_velocity[w.com_valid],
        left_time=w.t[w.left_valid],
        left_force=w.grf_left[w.left_valid],
        right_time=w.t[w.right_valid],
        right_force=w.grf_right[w.right_valid],
    )


def touchdowns(w: SynthesisedWalk) -> list[tuple[float, str]]:
    """``(time, side)`` of every touchdown read from the measured vertical GRF, in time order."""
    events = [
        (stamp, side)
        for side, force, valid in (("left", w.grf_left, w.left_valid), ("right", w.grf_right, w.right_valid))
        for stamp in touchdown_times(w.t[valid], force[valid, 2], w.wearer.weight)
    ]
    return sorted(events)


def kinematic_baseline(w: SynthesisedWalk) -> tuple[StepEstimate, ...]:
    """Mean CoM velocity between consecutive touchdowns of the same leg, at every touchdown."""
    strides = stride_velocities(w.t[w.com_valid], w.com_velocity[w.com_valid], touchdowns(w))
    return tuple(StepEstimate(s.stamp, s.speed, s.slope, math.nan, math.nan, ()) for s in strides)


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
