"""The step so far's template match taken at the speed the filter predicts (provisional estimates, issue 25).

Before leg B's single support the step's prefix does not hold its duration, and in its features the speed
trades against the gait family's member (the cadence): on the evaluation set's training walks a prefix to leg
A's lift-off is matched up to 0.1 m/s slow while its slope is right to a few tenths of a degree
(doc/estimator.md, section 5). So the prefix's match is used for the slope only, at the predicted speed
``v_p``: with the match ``m = (v_m, theta_m)`` and its covariance ``C = J^-1``, the slope given the speed
is the conditional Gaussian

    theta | v_p = theta_m + C_theta,v / C_v,v (v_p - v_m),   var = C_theta,theta - C_theta,v^2 / C_v,v,

and the speed is given the prediction's variance, so that it moves no estimate and a change of intent that
the slope shows keeps the speed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from dualslip_ros.estimator.matching.observation import Measurement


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
    speed, slope, info = slope_at_speed(meas.speed, meas.slope, meas.information, prior[0], speed_var)
    return replace(meas, speed=speed, slope=slope, information=info)
