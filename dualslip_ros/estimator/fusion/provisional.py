"""Provisional estimates: the step so far matched at a gait event within the step and fused into a copy of
the filter (doc/estimator.md, section 5).

:class:`ProvisionalPath` makes them from the step path's parts (the filter, the slice choice, the online
measures, the coupling and the assessment, each read through its public methods), and changes none of them
but the prefix error's pending prefix: the whole step's match at the step's end stays the measurement.

* At leg B's candidate mid-stance (``phases`` 3) the whole step is matched as at the step's end and fused
  with its mean velocity.
* At leg B's touchdown (``phases`` 1, ``provisional_touchdown``) the step's prefix is matched against the
  templates' prefix (:meth:`~..matching.template_bank.TemplateBank.prefix`). Before leg B's single support
  the prefix does not hold the step's duration, and in its features the speed trades against the gait
  family's member (the cadence): on the evaluation set's training walks a prefix to leg A's lift-off is
  matched up to 0.1 m/s slow while its slope is right to a few tenths of a degree. So the prefix's match is
  used for the slope only, at the predicted speed ``v_p`` (:func:`at_predicted_speed`): with the match
  ``m = (v_m, theta_m)`` and its covariance ``C = J^-1``, the slope given the speed is the conditional
  Gaussian

      theta | v_p = theta_m + C_theta,v / C_v,v (v_p - v_m),   var = C_theta,theta - C_theta,v^2 / C_v,v,

  and the speed is given the prediction's variance, so that it moves no estimate and a change of intent that
  the slope shows keeps the speed. Its error against the whole step's match is measured online
  (:class:`~.template_error.PrefixError`) and added to the templates'; it is published only where its update
  is a change of intent.

Contract: :meth:`ProvisionalPath.estimate` gives the provisional verdict (never ``settled``: the actuation
does not follow it) with its diagnostic fields, ``provisional`` and ``observed_until`` set, or why there is
none (before the first step, on the library's edge, a fit beyond ``reject_fit``, a prefix that agrees with
the prediction).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.assessment import Assessment, Verdict
from dualslip_ros.estimator.fusion.estimate_fields import estimate_fields
from dualslip_ros.estimator.fusion.filter.intent_filter import IntentFilter
from dualslip_ros.estimator.fusion.measures.coupling import Coupling
from dualslip_ros.estimator.fusion.measures.online_measures import OnlineMeasures
from dualslip_ros.estimator.fusion.measures.template_error import misfit_variance
from dualslip_ros.estimator.fusion.slice_choice import SliceChoice, template_velocity
from dualslip_ros.estimator.matching.observation import Measurement
from dualslip_ros.estimator.matching.step_prefix import PHASES
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
from dualslip_ros.model.similarity import Similarity


def slope_at_speed(
    speed: float, slope: float, information: np.ndarray, speed_given: float, speed_var: float
) -> tuple[float, float, np.ndarray]:
    """``(speed_given, theta | speed_given, information)`` of a match (``speed``, ``slope``, its Fisher
    information (2, 2)) conditioned on ``speed_given`` (see the module docstring); the information's speed
    entry is ``1 / speed_var``. The match as it is where its covariance is singular."""
    j = 0.5 * (np.asarray(information, dtype=float) + np.asarray(information, dtype=float).T)
    try:
        cov = np.linalg.inv(j)
    except np.linalg.LinAlgError:
        return speed, slope, j
    if not (np.all(np.isfinite(cov)) and cov[0, 0] > 0.0 and speed_var > 0.0):
        return speed, slope, j
    theta = slope + cov[1, 0] / cov[0, 0] * (speed_given - speed)
    var = max(cov[1, 1] - cov[1, 0] ** 2 / cov[0, 0], 1e-12)
    return float(speed_given), float(theta), np.diag([1.0 / speed_var, 1.0 / var])


def at_predicted_speed(
    meas: Measurement, prior: tuple[float, float, Sequence[Sequence[float]]] | None, extra_var: float
) -> Measurement:
    """``meas`` (library units) at the filter's predicted speed (``prior``: the predicted ``(v, theta)``
    and the inverse of its covariance; None: ``meas`` as it is), the speed given the prediction's variance
    plus ``extra_var`` (a change of intent's widening: :func:`slope_at_speed`)."""
    if prior is None:
        return meas
    speed_var = float(np.linalg.inv(np.asarray(prior[2], dtype=float))[0, 0]) + extra_var
    speed, slope, info = slope_at_speed(
        speed=meas.speed,
        slope=meas.slope,
        information=meas.information,
        speed_given=prior[0],
        speed_var=speed_var,
    )
    return replace(meas, speed=speed, slope=slope, information=info)


class ProvisionalPath:
    """The provisional estimates of the step path (see the module docstring)."""

    def __init__(
        self,
        *,
        flt: IntentFilter,
        slices: SliceChoice,
        measures: OnlineMeasures,
        coupling: Coupling,
        assess: Assessment,
        config: EstimatorConfig,
        sim: Similarity,
    ) -> None:
        self._filter, self._slices, self._measures = flt, slices, measures
        self._coupling, self._assess, self._config, self._sim = coupling, assess, config, sim

    def estimate(
        self, win: StepWindow, data: tuple[Window, ...], phases: int
    ) -> tuple[Verdict, dict[str, object]] | str:
        """The step so far, its first ``phases`` phases (``win``: a ``PartialStep``'s; ``data``: its CoM and
        both legs' GRF samples), matched against the followed slice's templates of its prefix and fused into
        a copy of the filter (module docstring); or why there is none."""
        flt, cfg, sim, measures = self._filter, self._config, self._sim, self._measures
        if not flt.started:
            return "no provisional estimate before the first step"
        (ct, cv), grf_a, grf_b = data
        vel = template_velocity(cv, flt.bias[1])  # the CoM scale as the whole step's match takes it
        got = self._slices.match_so_far(
            phases, win=win, com=(ct, vel), grf=(grf_a, grf_b), prior=flt.prior(), gate=cfg.change_gate
        )
        if isinstance(got, str):
            return got
        meas, obs = got
        red = meas.chi2 / max(meas.dof, 1)
        bank = self._slices.bank
        if bank.lib.on_edge(meas.speed, meas.slope) or red > cfg.reject_fit:
            return "no provisional estimate: the step so far lies on the library's edge or fits no gait"
        # the whole step has its mean velocity; a shorter prefix tells the slope at the predicted speed, and
        # counts with the error its walker's prefixes have shown against their whole steps
        step_v = r_k = None
        mean_v, error_var, until = np.zeros(2), measures.template_error.value, win.td_a_next
        if phases < PHASES:
            meas = at_predicted_speed(meas, flt.prior(), (cfg.jump_speed_sd / sim.speed) ** 2)
        r_t = flt.template_covariance(meas.information, max(1.0, red))
        if phases < PHASES:
            measures.prefix_error.expect(win.td_b, np.array([meas.speed, meas.slope]), np.diag(r_t))
            error_var = error_var + measures.prefix_error.value
        else:
            kin = measures.kinematics(
                meas, obs, ct, scale=flt.bias[1], side_b=win.side_b, slopes=bank.lib.slopes
            )
            mean_v, until = kin.mean_velocity, kin.span[1]
            step_v = kin.step_velocity / sim.speed
            r_k = np.diag(measures.kinematic_scatter.value(np.diag(kin.noise)))
        flt = copy.deepcopy(flt)
        flt.update(
            match=(meas.speed, meas.slope),
            r_t=r_t,
            mean_velocity=step_v,
            r_k=r_k,
            misfit=misfit_variance(meas.information, meas.chi2 - meas.dof, cfg.model_error_misfit),
            coupling=self._coupling.latest,
            bias_used=0.0,
            model_error=error_var,
        )
        assert flt.mean is not None  # update() has set the state
        if phases < PHASES and not flt.jumped:
            return "no provisional estimate: the step so far agrees with the prediction"
        # before leg B's mid-stance no mean velocity: the kinematics neither enter the update nor are judged
        verdict = self._assess.step(
            mean=flt.mean,
            cov=flt.error_cov,
            red=red,
            steps=flt.steps,
            mean_velocity=mean_v,
            kinematics_used=flt.kinematics_used or step_v is None,
        )
        extra = estimate_fields(
            verdict=verdict,
            meas=meas,
            red=red,
            edge=False,
            step_time=math.nan,
            error_var=error_var,
            bias=flt.bias[:2],
            scale=measures.scale.verdict,
            members=bank.members,
            sim=sim,
            stiffness=self._slices.estimate,
        )
        return replace(verdict, settled=False), {**extra, "provisional": True, "observed_until": until}
