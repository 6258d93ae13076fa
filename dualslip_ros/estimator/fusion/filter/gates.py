"""The intent filter's gates: when a step's template match is a change of intent, when its mean velocity is
no measurement of the intent, and how well an intent explains a step.

Every gate judges an innovation ``nu`` by its squared Mahalanobis distance ``d^2 = nu^T S_err^-1 nu``
(:func:`distance2`) with ``S_err = H P_err H^T + R``: the prediction's real error, the CoM biases the gains
hold as known included, so that a template or a mean velocity an unknown CoM offset moves is no change of
intent. For a Gaussian innovation of two components ``d^2`` is chi-square with 2 degrees of freedom,
``P(d^2 > g) = exp(-g / 2)``: ``change_gate`` 16 is exceeded with probability 3.4e-4 per steady step,
``kinematic_gate`` 25 with 3.7e-6 (``EstimatorConfig``).

Contract:

* :func:`template_innovation` - the template innovation at the prediction, its covariance for the gains,
  and its ``d^2``: beyond ``change_gate`` a change of intent (the filter restarts the intent from the match);
* :func:`kinematic_update` - the mean velocity's update (:meth:`.IntentState.kinematic_update`) if its
  innovation at the linearisation point lies within ``kinematic_gate``; else the state is untouched and the
  answer False;
* :func:`kinematic_jump` - a mean velocity beyond its gate tried as a change the templates did not see as
  one: the intent restarted from it (biases known, the templates' error from its prior), kept only if the
  step's match agrees with the new intent within ``change_gate`` and the mean velocity then passes its own
  gate; else the state stays as it was (an outlier);
* :func:`fit_of` - a step's :class:`~dualslip_ros.estimator.step_fit.StepFit` at a state: both
  measurements' distances, as the gates judge them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from dualslip_ros.estimator.fusion.filter.intent_state import IntentState, Saved
from dualslip_ros.estimator.fusion.filter.linalg2 import inv2
from dualslip_ros.estimator.fusion.filter.measurement_model import (
    kinematic_jacobian,
    kinematic_model,
    velocity_less_biases,
)
from dualslip_ros.estimator.step_fit import StepFit
from dualslip_ros.model.ground_frame import speed_and_slope


class StepRecord(NamedTuple):
    """A step's measurements as the filter took them, and the prediction before them (None at the first
    step): what :func:`fit_of` judges an intent by after the update."""

    match: tuple[float, float] | None
    r_t: np.ndarray
    mean_velocity: np.ndarray | None
    r_k: np.ndarray | None
    predicted: Saved | None


def distance2(nu: np.ndarray, cov: np.ndarray) -> float:
    """``nu^T cov^-1 nu``: the squared Mahalanobis distance of a 2-component innovation."""
    return float(nu @ inv2(cov) @ nu)


def template_innovation(
    state: IntentState, match: np.ndarray, r_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """``(nu, S, d^2)`` of the template match ``match`` (covariance ``r_t``) at the state's prediction: the
    innovation, its covariance by the gains' ``P`` and its squared distance by ``P_err``."""
    nu = match - state.match_prediction()
    s = state.h_t @ state.p @ state.h_t.T + r_t
    return nu, s, distance2(nu, state.gate_cov(state.h_t, r_t))


def kinematic_update(state: IntentState, y: np.ndarray, r_k: np.ndarray, kinematic_gate: float) -> bool:
    """The mean velocity ``y`` (covariance ``r_k``) judged at the state's prediction and taken if within
    ``kinematic_gate``; whether it was."""
    x0 = state.x
    jac = kinematic_jacobian(x0[0], x0[1], x0[3])
    nu = y - kinematic_model(x0)
    if distance2(nu, state.gate_cov(jac, r_k)) > kinematic_gate:
        return False
    state.kinematic_update(y, r_k)
    return True


def kinematic_jump(
    state: IntentState,
    *,
    predicted: Saved,
    y: np.ndarray,
    r_k: np.ndarray,
    match: tuple[float, float] | None,
    r_t: np.ndarray,
    error_var: np.ndarray,
    jump: np.ndarray,
    change_gate: float,
    kinematic_gate: float,
) -> bool:
    """The mean velocity ``y`` failed its gate: tried as a change of intent from the ``predicted`` state (see
    the module docstring), the intent's covariance ``jump``; whether it was kept (else the state is as
    before the call)."""
    kept = state.copies()
    state.load(tuple(a.copy() for a in predicted))  # type: ignore[arg-type]
    bz, sc = float(state.x[2]), float(state.x[3])
    vx, vz = velocity_less_biases(y, bz, sc)
    state.restart_intent(np.array(speed_and_slope(vx, vz)), jump, error_var, from_match=False)
    # the intent's error moves with the biases' it was corrected by: d(v, theta) / d(b_z, s), with
    # d vz / d b_z = -1 and d vx / d s = -vx / (1 + s)
    v2 = max(vx * vx + vz * vz, 1e-12)
    v, dvx_ds = math.sqrt(v2), -vx / (1.0 + sc)
    g = [[-vz / v, vx / v * dvx_ds], [-abs(vx) / v2, -vz / v2 * math.copysign(1.0, vx) * dvx_ds]]
    state.error_with_bias(np.array(g))
    agrees = True
    if match is not None:
        nu, s, d2 = template_innovation(state, np.asarray(match, dtype=float), r_t)
        agrees = d2 <= change_gate
        if agrees:
            state.kalman(nu=nu, h=state.h_t, r=r_t, s=s)
    if agrees and kinematic_update(state, y=y, r_k=r_k, kinematic_gate=kinematic_gate):
        return True
    state.load(kept)
    return False


def fit_of(state: IntentState, x: np.ndarray, p_err: np.ndarray, step: StepRecord) -> StepFit:
    """Both measurements' distances at ``(x, P_err)`` (the state's template model for the step), judged as
    the gates judge them."""
    template = kinematics = math.nan
    h_t = state.h_t
    if step.match is not None:
        nu = np.asarray(step.match, dtype=float) - (h_t @ x - h_t[:, 2] * state.b_used)
        template = distance2(nu, h_t @ p_err @ h_t.T + step.r_t)
    if step.mean_velocity is not None and step.r_k is not None:
        jac = kinematic_jacobian(float(x[0]), float(x[1]), float(x[3]))
        nu = step.mean_velocity - kinematic_model(x)
        kinematics = distance2(nu, jac @ p_err @ jac.T + step.r_k)
    return StepFit(template, kinematics)
