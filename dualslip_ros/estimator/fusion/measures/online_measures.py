"""What the walker's steps teach the step path beside the filter, measured online.

:class:`OnlineMeasures` groups the step path's running measures, each a part of its own:

* ``template_error`` and ``prefix_error`` (:mod:`.template_error`): how far this walker's templates, and
  its step prefixes, are off;
* ``kinematic_scatter`` (:mod:`.template_error`): the noise of a step's mean CoM velocity;
* ``drift`` (:mod:`.intent_drift`): the intent's random walk per step, the filter's ``Q``;
* ``asymmetry`` (:mod:`.template_error`): the legs' asymmetry of a step's mean velocity;
* ``scale`` (:mod:`.com_scale`): the CoM's horizontal scale against the GRF impulse.

Contract: :meth:`OnlineMeasures.kinematics` is a step's mean CoM velocity (mid-stance to mid-stance at the
match's slope, the scale undone), that with the legs' asymmetry taken off, and its noise model;
:meth:`OnlineMeasures.follows` whether a step follows the previous one (its differences with it are one
walk's); :meth:`OnlineMeasures.clear` forgets all (a reset). The measures are read and fed through their
own public methods.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.measures.com_scale import ScaleEvidence
from dualslip_ros.estimator.fusion.measures.intent_drift import IntentDrift
from dualslip_ros.estimator.fusion.measures.template_error import (
    KinematicScatter,
    LegAsymmetry,
    PrefixError,
    TemplateError,
)
from dualslip_ros.estimator.matching.observation import Measurement, Observation

# s: a step that starts further from the previous one's end does not follow it (a dropped step, a restart).
# Consecutive steps share a mid-stance, found twice within a few ms; 0.05 s is ten samples at 200 Hz and
# below the shortest double support of the library's gaits (0.062 s)
STEP_GAP = 0.05
# steps the start of each measure is worth: the kinematic noise model 0.1 of a step (it assumes twice the
# evaluation set's CoM noise, and a weight of 1 left the published sd 1.3-1.7 times the error), the
# configured drift 0.01 (at 0.1 the configured walk, a hundred times the drift the steps show, still set most
# of Q after 10 steps: 0.05 deg on human_incline where the steps say about 0.03); both chosen on the
# training split. The calibrated model error is the template and prefix errors' floor and is worth 3
# steps for good: a walker's first steps are weighed by the calibration, its tenth mostly by itself.
KINEMATIC_PRIOR_STEPS = 0.1
DRIFT_PRIOR_STEPS = 0.01
ERROR_PRIOR_STEPS = 3.0


class StepKinematics(NamedTuple):
    """A step's mean CoM velocity (world m/s), that less the legs' asymmetry, the noise model's covariance
    of it (library units, (2, 2)) and its span ``(ms_a, ms_b)`` (s)."""

    mean_velocity: np.ndarray
    step_velocity: np.ndarray
    noise: np.ndarray
    span: tuple[float, float]


class OnlineMeasures:
    """The step path's online measures (see the module docstring)."""

    def __init__(
        self, config: EstimatorConfig, *, model_error: np.ndarray, drift_prior: np.ndarray, speed_unit: float
    ) -> None:
        """``model_error`` (2,): the templates' calibrated error variance, the template and prefix errors'
        prior; ``drift_prior`` (2,): the configured random walk's variances, the drift's start (both library
        units); ``speed_unit``: the wearer's m/s per library m/s."""
        memory = config.model_error_memory
        self.template_error = TemplateError(model_error, prior_steps=ERROR_PRIOR_STEPS, memory=memory)
        self.prefix_error = PrefixError(model_error, prior_steps=ERROR_PRIOR_STEPS, memory=memory)
        self.kinematic_scatter = KinematicScatter(prior_steps=KINEMATIC_PRIOR_STEPS, memory=memory)
        self.drift = IntentDrift(drift_prior, prior_steps=DRIFT_PRIOR_STEPS, memory=memory)
        self.asymmetry = LegAsymmetry(memory=memory, gap=STEP_GAP)
        self.scale = ScaleEvidence(z=config.scale_z, min_steps=config.scale_min_steps)
        self._velocity_noise, self._kinematic_noise = config.velocity_noise, config.kinematic_noise
        self._speed_unit = speed_unit
        self._last_end: float | None = None  # the end (s) of the previous step's mean velocity

    def clear(self) -> None:
        """Forget what the steps taught (a reset)."""
        self.template_error.clear()
        self.prefix_error.clear()
        self.kinematic_scatter.clear()
        self.drift.clear()
        self.asymmetry.clear()
        self.scale.clear()
        self._last_end = None

    def follows(self, start: float, end: float) -> bool:
        """Whether the step whose mean velocity spans ``[start, end]`` follows the previous one (within
        ``STEP_GAP``); it becomes the previous one."""
        last, self._last_end = self._last_end, end
        return last is not None and abs(last - start) <= STEP_GAP

    def kinematics(
        self,
        meas: Measurement,
        obs: Observation,
        ct: np.ndarray,
        *,
        scale: float,
        side_b: str,
        slopes: np.ndarray,
    ) -> StepKinematics:
        """The step's mean CoM velocity from mid-stance to mid-stance at the match's slope (the candidate of
        ``slopes`` nearest it; world m/s, the horizontal scale ``scale`` undone), that with the legs'
        asymmetry taken off (leg B ``side_b`` touching down), its noise model (the sensor noise over the CoM
        samples ``ct`` in it plus ``kinematic_noise``) and its span."""
        j = int(np.argmin(np.abs(slopes - meas.slope)))
        mean_v = obs.mean_velocity[j] * np.array([1.0 + scale, 1.0])  # the measured mean again
        samples = max(int(np.count_nonzero((ct >= obs.ms_a[j]) & (ct <= obs.ms_b[j]))), 1)
        prior_k = np.full(2, (self._velocity_noise**2 / samples + self._kinematic_noise**2))
        r_k = np.diag(prior_k / self._speed_unit**2)
        step_v = mean_v - self.asymmetry.correction(side_b)
        span = (float(obs.ms_a[j]), float(obs.ms_b[j]))
        return StepKinematics(mean_velocity=mean_v, step_velocity=step_v, noise=r_k, span=span)
