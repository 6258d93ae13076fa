"""The intent filter: intent and CoM-velocity bias states, updated per step by the templates and the kinematics.

State ``x = (v, theta, b_z, s)`` (library units): the intended speed along the ground and the slope, a vertical
offset ``b_z`` of the CoM velocity and a relative scale error ``s`` of its horizontal component (an IMU-based
or odometry CoM: ``v_z,meas = v_z + b_z``, ``v_x,meas = (1 + s) v_x``). All four are random walks between
steps, ``x_k = x_{k-1} + w``, ``w ~ N(0, Q)`` (``Q`` diagonal: the intent's changes per step, and the slow
drift of the biases); the biases start at ``N(0, diag(sd_bz^2, sd_s^2))``.

A step gives two measurements of the one state, taken in one update (sequentially, which for a linearised
Gaussian model is the same as one joint fit):

* the template match ``m = (v, theta) + e_T``, ``e_T ~ N(0, R_T)``, from the step's GRF, gait timing and the
  CoM velocity's fluctuation within the step (:mod:`dualslip_ros.estimator.matching`): ``H_T = [I 0]``;
* the step's mean CoM velocity ``y = h(x) + e_K`` (world frame; for a periodic step it lies along the ground):
  ``h = ((1 + s) v cos theta, v sin theta + b_z)``, ``H_K = [[(1+s) cos, -(1+s) v sin, 0, v cos],
  [sin, v cos, 1, 0]]`` (EKF, linearised at the prediction after the template update).

Kalman update for either: ``S = H P H^T + R``, ``K = P H^T S^-1``, ``x += K nu``, ``P = (I - K H) P (I - K H)^T
+ K R K^T`` (Joseph form). A template innovation beyond ``nu^T S^-1 nu > change_gate`` is a change of intent:
the intent restarts from the match (covariance ``R_T + J``, uncorrelated with the biases, which are kept:
the step that holds the change is not a periodic step, so its match is uncertain by ``J`` and the mean
velocity, with the biases known, places the new intent). A
kinematic innovation beyond ``kinematic_gate`` is not used (the step's mean velocity is an outlier for this
model: a stumble, a turn, a CoM with its mean taken out); the step is then flagged.

Without the templates the biases could not be separated from the intent: ``y`` alone has two components and
four unknowns. With them, the mean velocity refines the intent by as much as the biases are known.
"""

from __future__ import annotations

import math

import numpy as np

Prior = tuple[float, float, tuple[tuple[float, float], tuple[float, float]]]
_H_T = np.hstack([np.eye(2), np.zeros((2, 2))])


class IntentFilter:
    """Mean and covariance of ``(v, theta, b_z, s)`` (see the module docstring)."""

    def __init__(
        self, process: np.ndarray, floor: np.ndarray, gate: float, bias_prior: np.ndarray, bias_process: np.ndarray,
        kinematic_gate: float, jump: np.ndarray,
    ) -> None:
        """``process`` (2, 2) and ``bias_process`` (2, 2): ``Q`` of the intent and of the biases per step;
        ``floor`` (2, 2): added to every template covariance; ``bias_prior`` (2, 2): the biases' first
        covariance; the gates are squared Mahalanobis distances; ``jump`` (2, 2): added to the match's
        covariance when the intent restarts from it."""
        self._jump = np.asarray(jump, dtype=float)
        self._q = np.zeros((4, 4))
        self._q[:2, :2], self._q[2:, 2:] = process, bias_process
        self._q2 = np.asarray(process, dtype=float)
        self._floor = np.asarray(floor, dtype=float)
        self._gate = float(gate)
        self._bias_prior = np.asarray(bias_prior, dtype=float)
        self._kin_gate = float(kinematic_gate)
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(4)
        self.p = np.zeros((4, 4))
        self.p[2:, 2:] = self._bias_prior
        self.started = False
        self.steps = 0
        self.jumped = False  # the latest template update was a change of intent
        self.kinematics_used = False  # the latest step's mean velocity entered the update

    @property
    def mean(self) -> np.ndarray | None:
        """``(v, theta)``, None before the first step."""
        return self.x[:2].copy() if self.started else None

    @property
    def cov(self) -> np.ndarray:
        return self.p[:2, :2].copy()

    @property
    def bias(self) -> tuple[float, float, float, float]:
        """``(b_z, s, sd b_z, sd s)``."""
        return float(self.x[2]), float(self.x[3]), math.sqrt(max(self.p[2, 2], 0.0)), math.sqrt(max(self.p[3, 3], 0.0))

    def prior(self) -> Prior | None:
        """The predicted intent and the inverse of its covariance ``P + Q`` (None before the first step)."""
        if not self.started:
            return None
        inv = np.linalg.inv(self.p[:2, :2] + self._q2)
        return float(self.x[0]), float(self.x[1]), ((inv[0, 0], inv[0, 1]), (inv[1, 0], inv[1, 1]))

    def template_covariance(self, information: np.ndarray, scale: float) -> np.ndarray:
        """``R_T = J^-1 scale + floor`` of a match with Fisher information ``J``."""
        j = 0.5 * (information + information.T) + 1e-12 * np.eye(2)
        return np.linalg.inv(j) * scale + self._floor

    def update(self, match: tuple[float, float] | None, r_t: np.ndarray, mean_velocity: np.ndarray | None,
               r_k: np.ndarray | None) -> None:
        """One step: predict, update by the template match ``(v, theta)`` (covariance ``r_t``; None: the match
        sits on the library's edge, a bound rather than a measurement), then by the step's mean CoM velocity
        (library units, world (vx, vz), covariance ``r_k``) when given."""
        self.steps += 1
        self.kinematics_used = False
        self.jumped = False
        if not self.started:
            self.started, self.jumped = True, True
            if match is None:  # nothing but the kinematics: start from them, unsure
                y = np.zeros(2) if mean_velocity is None else np.asarray(mean_velocity, dtype=float)
                self.x[:2] = (math.hypot(y[0], y[1]), math.atan2(y[1], abs(y[0])) if y.any() else 0.0)
                self.p[:2, :2] = np.diag([1.0, 1.0])
            else:
                self.x[:2], self.p[:2, :2] = match, r_t
            self.p[:2, 2:], self.p[2:, :2] = 0.0, 0.0
        else:
            self.p = self.p + self._q
            if match is not None:
                m = np.asarray(match, dtype=float)
                nu = m - self.x[:2]
                self.jumped = float(nu @ np.linalg.solve(self.p[:2, :2] + r_t, nu)) > self._gate
                if self.jumped:  # the step holds the change, so its match is of a step that is not periodic
                    self.x[:2], self.p[:2, :2], self.p[:2, 2:], self.p[2:, :2] = m, r_t + self._jump, 0.0, 0.0
                else:
                    self._kalman(nu, _H_T, r_t)
        if mean_velocity is not None and r_k is not None:
            self.kinematics_used = self._kinematics(np.asarray(mean_velocity, dtype=float), r_k)

    def _kinematics(self, y: np.ndarray, r_k: np.ndarray) -> bool:
        v, th, bz, sc = self.x
        c, sn = math.cos(th), math.sin(th)
        h = np.array([(1.0 + sc) * v * c, v * sn + bz])
        jac = np.array([[(1.0 + sc) * c, -(1.0 + sc) * v * sn, 0.0, v * c], [sn, v * c, 1.0, 0.0]])
        nu = y - h
        s = jac @ self.p @ jac.T + r_k
        if float(nu @ np.linalg.solve(s, nu)) > self._kin_gate:
            return False
        self._kalman(nu, jac, r_k, s)
        return True

    def _kalman(self, nu: np.ndarray, h: np.ndarray, r: np.ndarray, s: np.ndarray | None = None) -> None:
        s = h @ self.p @ h.T + r if s is None else s
        k = np.linalg.solve(s, h @ self.p).T
        self.x = self.x + k @ nu
        a = np.eye(4) - k @ h
        p = a @ self.p @ a.T + k @ r @ k.T
        self.p = 0.5 * (p + p.T)


def step_information(r_t: np.ndarray | None, x: np.ndarray, r_k: np.ndarray) -> np.ndarray:
    """Fisher information (4, 4) of one step about ``(v, theta, b_z, s)`` at ``x``: ``H_T^T R_T^-1 H_T`` of the
    template match (None: no template) plus ``H_K^T R_K^-1 H_K`` of the mean CoM velocity. Without the
    template its rank is 2: the mean velocity alone cannot tell a bias from an intent."""
    v, th, _, sc = (float(a) for a in x)
    c, sn = math.cos(th), math.sin(th)
    jac = np.array([[(1.0 + sc) * c, -(1.0 + sc) * v * sn, 0.0, v * c], [sn, v * c, 1.0, 0.0]])
    info = jac.T @ np.linalg.solve(r_k, jac)
    if r_t is not None:
        info = info + _H_T.T @ np.linalg.solve(r_t, _H_T)
    return info
