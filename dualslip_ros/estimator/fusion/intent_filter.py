"""The intent filter: intent, CoM-velocity bias and template-error states, updated per step by both
measurements.

State ``x = (v, theta, b_z, s, e_v, e_theta)`` (library units): the intended speed along the ground and the
slope; a vertical offset ``b_z`` of the CoM velocity and a relative scale error ``s`` of its horizontal
component (an IMU-based or odometry CoM: ``v_z,meas = v_z + b_z``, ``v_x,meas = (1 + s) v_x``); and the
templates' systematic error ``e = (e_v, e_theta)``, what the match of this walker's steps is off by however
many steps are averaged (another member of the gait family, a leg that is not the model's, a human).

Between steps the intent and the biases are random walks, ``x_k = x_{k-1} + w``, ``w ~ N(0, Q)``: the intent
by its changes per step (measured online, :meth:`IntentFilter.set_process`), the biases by a slow drift;
the biases start at ``N(0, B)``. The template error is a first-order Gauss-Markov process,
``e_k = phi e_{k-1} + w_e``, ``phi = 1 - 1 / memory``, whose stationary variance is what the fits say it
may be: the running mean (over the same memory) of each step's ``E + kappa J^-1 max(0, chi2 - dof)``, ``E``
the templates' error measured online for this walker (:mod:`.template_error`, the evaluation set's
calibration its floor) and ``kappa`` chosen on its training walks. The second term is the size a
systematic residual of that chi2 can move the estimate by: a shift ``d`` that a misfit explains has
``d^T J d <= chi2 - dof`` (``kappa = 1`` is that worst case).

A step gives two measurements of the one state, taken in one update (sequentially, which for a linearised
Gaussian model is the same as one joint fit):

* the template match ``m = (v + e_v, theta + e_theta) + c (b_z - b_z,used) + n_T``, ``n_T ~ N(0, R_T)``,
  from the step's GRF, gait timing and the CoM velocity's fluctuation within the step
  (:mod:`..matching.template_bank`), made on the CoM velocity corrected by a vertical offset
  ``b_z,used`` (the estimator passes 0: the velocity as measured, so that no bias estimate is fed back into
  the match); ``c = d m / d b_z`` (the ``coupling``) because mid-stance, where the ground-normal velocity
  crosses zero, moves with the offset left. The prediction and the Jacobian both carry ``c``, so the filter
  knows that the match's error and the bias move together;
* the step's mean CoM velocity, the legs' asymmetry taken off, ``y = h(x) + n_K`` (world frame; for a
  periodic step it lies along the ground): ``h = ((1 + s) v cos theta, v sin theta + b_z)`` (iterated EKF
  from the state after the template update; where it fails its gate there but passes at the prediction, the
  match was the outlier and the step is updated by the mean velocity alone).

Kalman update for either: ``S = H P H^T + R``, ``K = P H^T S^-1``, ``x += K nu``,
``P = (I - K H) P (I - K H)^T + K R K^T`` (Joseph form). A template innovation beyond
``nu^T S_err^-1 nu > change_gate`` (``S_err = H P_err H^T + R``: the prediction's real error, below) is a
change of intent: the intent restarts from the match (covariance
``R_T + J``: the step that holds the change is not periodic), the template error restarts from its prior (a
new gait), the biases are kept. A kinematic innovation beyond ``kinematic_gate`` is tried as a change of
intent the templates did not see as one (their error state took it): the intent restarts from the mean
velocity with the biases known and is kept if the template agrees with it, the templates' error counted (an
intent from the mean velocity does not hold it, as one from a match does); otherwise the mean velocity is not
used (a stumble, a turn, a CoM with its mean taken out) and the step is flagged.

Without the templates a bias cannot be told from the intent: ``y`` has two components and the biases are two
unknowns (the information matrix of one step has rank 2, :func:`step_information`). With them the vertical
offset is told from a slope only by the ``1 - c`` share of their slope information, ``c`` = 0.86-0.96
measured, and the templates' error on one walk is as constant as the offset: an offset estimated from them
moves the slope by ``1 / (1 - c)`` times their error. So the gains' ``P`` holds the biases as known (no
prior, no walk: no update moves them, the scale is an input, :meth:`IntentFilter.set_scale`, measured
against the GRF impulse), and what they leave unknown goes to ``P_err``, not into the estimate
(``estimate_biases`` gives ``P`` their prior too, for templates that hold no offset and so know the biases
on their own).

What is published is ``P_err``, not ``P``: the covariance of the estimate's error under the model above, the
biases with their priors and walks, for the gains ``P`` gives: the same prediction, each update
``(I - K H) P_err (I - K H)^T + K R K^T`` with ``P``'s ``K`` (the Joseph form holds for any gain), and at a
restart the intent's error tied to the biases': ``P_IB = -c P_zB`` from a match, ``G P_BB`` with
``G = d(v, theta) / d(b_z, s)`` from the mean velocity. Without bias priors the two are equal.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

Prior = tuple[float, float, tuple[tuple[float, float], tuple[float, float]]]
N = 6
_H_T = np.zeros((2, N))
_H_T[0, 0] = _H_T[1, 1] = _H_T[0, 4] = _H_T[1, 5] = 1.0
_I, _B, _E = slice(0, 2), slice(2, 4), slice(4, 6)


class StepFit(NamedTuple):
    """How well an intent explains a step: the squared Mahalanobis distances of the template match and of
    the mean velocity from what it predicts (NaN: no such measurement), by the covariances the gates use."""

    template: float
    kinematics: float

    def within(self, template_gate: float, kinematic_gate: float) -> bool:
        """Neither measurement beyond its gate (a missing one refutes nothing)."""
        return not (self.template > template_gate or self.kinematics > kinematic_gate)


class _StepRecord(NamedTuple):
    match: tuple[float, float] | None
    r_t: np.ndarray
    mean_velocity: np.ndarray | None
    r_k: np.ndarray | None
    predicted: tuple[np.ndarray, np.ndarray, np.ndarray] | None  # (x, P, P_err); None at the first step


class IntentFilter:
    """Mean and covariance of ``(v, theta, b_z, s, e_v, e_theta)`` (see the module docstring)."""

    def __init__(
        self,
        process: np.ndarray,
        floor: np.ndarray,
        gate: float,
        bias_prior: np.ndarray,
        bias_process: np.ndarray,
        kinematic_gate: float,
        jump: np.ndarray,
        model_error: np.ndarray | None = None,
        memory: float = 10.0,
        estimate_biases: bool = False,
    ) -> None:
        """``process`` (2, 2) and ``bias_process`` (2, 2): ``Q`` of the intent and of the biases per step;
        ``floor`` (2, 2): added to every template covariance; ``bias_prior`` (2, 2): the biases' first
        covariance ``B``; the gates are squared Mahalanobis distances; ``jump`` (2, 2): added to the match's
        covariance when the intent restarts from it; ``model_error`` (2, 2): ``E`` (None: no template error);
        ``memory`` (steps, at least 1): the template error's correlation time; ``estimate_biases``: the gains'
        ``P`` holds the biases' prior too, so that the updates estimate them (templates that hold no CoM
        offset, whose information about the biases is their own)."""
        self._phi = 1.0 - 1.0 / max(float(memory), 1.0)
        self._jump = np.asarray(jump, dtype=float)
        # The gains' P holds the biases as known (no prior, no walk): the templates cannot tell them from
        # the intent (module docstring), so no update moves them; P_err, what is published, holds both.
        self._q = np.zeros((N, N))
        self._q[_I, _I] = process
        self._q_err = self._q.copy()
        self._q_err[_B, _B] = bias_process
        self._estimate_biases = bool(estimate_biases)
        if self._estimate_biases:
            self._q = self._q_err.copy()
        self._q2 = np.asarray(process, dtype=float)
        self._floor = np.asarray(floor, dtype=float)
        self._gate = float(gate)
        self._bias_prior = np.asarray(bias_prior, dtype=float)
        self._kin_gate = float(kinematic_gate)
        self._model_error = (
            np.zeros(2) if model_error is None else np.diag(np.asarray(model_error, dtype=float))
        )
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(N)
        self.p = np.zeros((N, N))
        self._h_t = _H_T.copy()
        self._b_used = 0.0
        if self._estimate_biases:
            self.p[_B, _B] = self._bias_prior
        self.p_err = self.p.copy()
        self.p_err[_B, _B] = self._bias_prior
        self.started = False
        self.steps = 0
        self._misfit = np.zeros(2)  # running mean of kappa diag(J^-1) max(0, chi2 - dof)
        self.jumped = False  # the latest template update was a change of intent
        self.kinematics_used = False  # the latest step's mean velocity entered the update
        self._step: _StepRecord | None = None  # the latest step's measurements and prediction

    @property
    def mean(self) -> np.ndarray | None:
        """``(v, theta)``, None before the first step."""
        return self.x[_I].copy() if self.started else None

    @property
    def cov(self) -> np.ndarray:
        """The intent's covariance the gains are computed from (``P``)."""
        return self.p[_I, _I].copy()

    @property
    def error_cov(self) -> np.ndarray:
        """The covariance of the intent estimate's error under the stated model (``P_err``): what is
        published."""
        return self.p_err[_I, _I].copy()

    @property
    def bias(self) -> tuple[float, float, float, float]:
        """``(b_z, s, sd b_z, sd s)``."""
        return (
            float(self.x[2]),
            float(self.x[3]),
            math.sqrt(max(self.p_err[2, 2], 0.0)),
            math.sqrt(max(self.p_err[3, 3], 0.0)),
        )

    def prior(self) -> Prior | None:
        """The predicted intent and the inverse of its covariance ``P + Q`` (None before the first step)."""
        if not self.started:
            return None
        inv = inv2(self.p[_I, _I] + self._q2)
        return float(self.x[0]), float(self.x[1]), ((inv[0, 0], inv[0, 1]), (inv[1, 0], inv[1, 1]))

    def set_process(self, process: np.ndarray) -> None:
        """The intent's random walk ``Q`` (2,) (variances per step, library units) from the next step on: the
        walker's own, measured online (:mod:`.intent_drift`), in place of the constructor's."""
        q = np.diag(np.asarray(process, dtype=float))
        self._q[_I, _I] = q
        self._q_err[_I, _I] = q
        self._q2 = q

    def set_scale(self, scale: float, variance: float) -> None:
        """The CoM's horizontal scale error as measured elsewhere (:mod:`.com_scale`): ``scale`` the value the
        kinematics are corrected by (0 until it is identified), ``variance`` its error's (the prior's until
        then). No update of this filter moves it: it is an input, its error in ``P_err`` only."""
        self.x[3] = float(scale)
        self.p_err[3, :], self.p_err[:, 3] = 0.0, 0.0
        self.p_err[3, 3] = float(variance)

    def template_covariance(self, information: np.ndarray, scale: float) -> np.ndarray:
        """``R_T = J^-1 scale + floor`` of a match with Fisher information ``J``."""
        j = 0.5 * (information + information.T) + 1e-12 * np.eye(2)
        return inv2(j) * scale + self._floor

    def update(
        self,
        match: tuple[float, float] | None,
        r_t: np.ndarray,
        mean_velocity: np.ndarray | None,
        r_k: np.ndarray | None,
        misfit: np.ndarray | None = None,
        coupling: np.ndarray | None = None,
        bias_used: float | None = None,
        model_error: np.ndarray | None = None,
    ) -> None:
        """One step: predict, update by the template match ``(v, theta)`` (covariance ``r_t``; None: the match
        sits on the library's edge, a bound rather than a measurement), then by the step's mean CoM velocity
        (library units, world (vx, vz), covariance ``r_k``) when given. ``misfit`` (2,): this step's
        ``kappa diag(J^-1) max(0, chi2 - dof)``; ``coupling`` (2,): how the match moves per unit of the
        vertical CoM velocity offset left after the bias correction it was made with, ``d m / d b_z``
        (None: it does not); ``bias_used``: the vertical offset (library units) the match's CoM velocity was
        corrected by (None: the filter's present estimate; 0: the raw velocity, so that no estimate of the
        bias is fed back into the match and the prediction of the match carries ``c b_z`` whole);
        ``model_error`` (2,): the templates' error variance ``E`` for this step (None: the constructor's), the
        online measure of :class:`~.template_error.TemplateError`.
        Afterwards :meth:`step_fit` says how well an intent explains the step's two measurements."""
        self._b_used = float(self.x[2]) if bias_used is None else float(bias_used)
        self._h_t = _H_T.copy()
        if coupling is not None and np.all(np.isfinite(coupling)):
            self._h_t[:, 2] = coupling
        self.steps += 1
        self.kinematics_used = False
        self.jumped = False
        c = (
            np.zeros(2)
            if misfit is None
            else np.where(np.isfinite(misfit), np.asarray(misfit, dtype=float), 0.0)
        )
        self._misfit = c if not self.started else self._phi * self._misfit + (1.0 - self._phi) * c
        base = self._model_error if model_error is None else np.asarray(model_error, dtype=float)
        error_var = base + self._misfit
        predicted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if not self.started:
            self.started, self.jumped = True, True
            if match is None:  # nothing but the kinematics: start from them, unsure
                y = np.zeros(2) if mean_velocity is None else np.asarray(mean_velocity, dtype=float)
                self.x[_I] = (math.hypot(y[0], y[1]), math.atan2(y[1], abs(y[0])) if y.any() else 0.0)
                self.p[_I, _I] = self.p_err[_I, _I] = np.diag([1.0, 1.0])
                self._restart_error(error_var)
            else:
                self._restart_intent(np.asarray(match, dtype=float), r_t, error_var)
                self._error_from_match()
        else:
            self._predict(error_var)
            predicted = self.x.copy(), self.p.copy(), self.p_err.copy()
            if match is not None:
                m = np.asarray(match, dtype=float)
                nu = m - self._match_prediction()
                s = self._h_t @ self.p @ self._h_t.T + r_t
                self.jumped = float(nu @ inv2(self._gate_cov(self._h_t, r_t)) @ nu) > self._gate
                if self.jumped:  # a new gait: intent from the match, widened (the step holds the change)
                    self._restart_intent(m, r_t + self._jump, error_var)
                    self._error_from_match()
                else:
                    self._kalman(nu, self._h_t, r_t, s)
            if mean_velocity is not None and r_k is not None and not self.jumped:
                y = np.asarray(mean_velocity, dtype=float)
                self.kinematics_used = self._kinematics(y, r_k)
                if not self.kinematics_used and match is not None:
                    # The two disagree: the mean velocity that the prediction holds wins (the match is the
                    # outlier, e.g. a step that holds two gaits and was matched as neither).
                    after = self.x, self.p, self.p_err
                    self.x, self.p, self.p_err = predicted[0].copy(), predicted[1].copy(), predicted[2].copy()
                    self.kinematics_used = self._kinematics(y, r_k)
                    if not self.kinematics_used:
                        self.x, self.p, self.p_err = after
                if not self.kinematics_used:
                    self._kinematic_jump(y, r_k, match, r_t, error_var, predicted)
                self._step = _StepRecord(match, r_t, y, r_k, predicted)
                return
        if mean_velocity is not None and r_k is not None:
            self.kinematics_used = self._kinematics(np.asarray(mean_velocity, dtype=float), r_k)
        kin = None if mean_velocity is None else np.asarray(mean_velocity, dtype=float)
        self._step = _StepRecord(match, r_t, kin, r_k, predicted)

    def step_fit(self, intent: tuple[float, float] | None = None) -> StepFit | None:
        """How well the latest step's measurements fit the updated intent (``intent`` None), or ``intent``
        (library units) put in the prediction's place, with its template error, biases and covariance (None
        before the first step, and for ``intent`` at the first step, which has no prediction)."""
        step = self._step
        if step is None:
            return None
        if intent is None:
            return self._fit(self.x, self.p_err, step)
        if step.predicted is None:
            return None
        x = step.predicted[0].copy()
        x[_I] = intent
        return self._fit(x, step.predicted[2], step)

    def _fit(self, x: np.ndarray, p_err: np.ndarray, step: _StepRecord) -> StepFit:
        """Both measurements' innovations at the state ``(x, P_err)``, judged as the gates judge them."""
        template = kinematics = math.nan
        if step.match is not None:
            nu = np.asarray(step.match, dtype=float) - (self._h_t @ x - self._h_t[:, 2] * self._b_used)
            template = float(nu @ inv2(self._h_t @ p_err @ self._h_t.T + step.r_t) @ nu)
        if step.mean_velocity is not None and step.r_k is not None:
            jac = _kinematic_jacobian(float(x[0]), float(x[1]), float(x[3]))
            nu = step.mean_velocity - _kinematic_model(x)
            kinematics = float(nu @ inv2(jac @ p_err @ jac.T + step.r_k) @ nu)
        return StepFit(template, kinematics)

    def _match_prediction(self) -> np.ndarray:
        """``(v + e_v, theta + e_theta) + c (b_z - b_z,used)``: the template match the state predicts."""
        return self._h_t @ self.x - self._h_t[:, 2] * self._b_used

    def _restart_intent(
        self, m: np.ndarray, cov: np.ndarray, error_var: np.ndarray, from_match: bool = True
    ) -> None:
        """The intent from ``m`` (covariance ``cov``), the template error from its prior (``from_match``:
        ``m`` is a template match, which holds that error; else the mean velocity, independent of it)."""
        self.x[_I] = m
        for p in (self.p, self.p_err):
            p[_I, :], p[:, _I] = 0.0, 0.0
            p[_I, _I] = cov
        self._restart_error(error_var, from_match)

    def _error_from_match(self) -> None:
        """``P_err`` after the intent restarted from a match ``m = x_I + e + c b_z + n``: the intent holds the
        bias's share ``c b_z`` too, which the gains' ``P`` leaves out (the match is taken as the intent), so
        its error moves with the bias's: ``P_IB = -c P_zB``, ``P_II += c c^T P_zz``."""
        self._error_with_bias(-np.outer(self._h_t[:, 2], [1.0, 0.0]))

    def _error_with_bias(self, g: np.ndarray) -> None:
        """``P_err`` of an intent restarted from a measurement whose error is ``g`` (2, 2) times the biases'
        estimation error (and independent of it otherwise)."""
        p_bb = self.p_err[_B, _B]
        self.p_err[_I, _I] += g @ p_bb @ g.T
        self.p_err[_I, _B] += g @ p_bb
        self.p_err[_B, _I] = self.p_err[_I, _B].T

    def _kinematic_jump(
        self,
        y: np.ndarray,
        r_k: np.ndarray,
        match: tuple[float, float] | None,
        r_t: np.ndarray,
        error_var: np.ndarray,
        predicted: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> None:
        """The mean velocity failed its gate: a change of intent the templates did not see as one (their error
        state took it), or an outlier. Tried as a change: the intent restarts from the mean velocity with the
        biases known, the template error from its prior, both measurements taken; kept if the template agrees
        with the new intent within the change gate, else the step's state stays as it was (an outlier)."""
        kept = self.x.copy(), self.p.copy(), self.p_err.copy()
        self.x, self.p, self.p_err = (a.copy() for a in predicted)
        bz, sc = float(self.x[2]), float(self.x[3])
        vx, vz = y[0] / (1.0 + sc), y[1] - bz
        kinematic = np.array([math.hypot(vx, vz), math.atan2(vz, abs(vx))])
        self._restart_intent(kinematic, self._jump, error_var, from_match=False)
        # the intent's error moves with the biases' it was corrected by: d(v, theta) / d(b_z, s), with
        # d vz / d b_z = -1 and d vx / d s = -vx / (1 + s)
        v2 = max(vx * vx + vz * vz, 1e-12)
        v, dvx_ds = math.sqrt(v2), -vx / (1.0 + sc)
        g = [[-vz / v, vx / v * dvx_ds], [-abs(vx) / v2, -vz / v2 * math.copysign(1.0, vx) * dvx_ds]]
        self._error_with_bias(np.array(g))
        agrees = True
        if match is not None:
            nu = np.asarray(match, dtype=float) - self._match_prediction()
            s = self._h_t @ self.p @ self._h_t.T + r_t
            agrees = float(nu @ inv2(self._gate_cov(self._h_t, r_t)) @ nu) <= self._gate
            if agrees:
                self._kalman(nu, self._h_t, r_t, s)
        if agrees and self._kinematics(y, r_k):
            self.jumped = self.kinematics_used = True
        else:
            self.x, self.p, self.p_err = kept

    def _restart_error(self, var: np.ndarray, from_match: bool = True) -> None:
        """The template error from its prior. After the intent was set from a match ``m = x_I + e`` the intent
        carries the error's variance too, anticorrelated with it (the template then predicts itself to within
        its noise); an intent set from the mean velocity is independent of it, so the next match is predicted
        to within the templates' error as well."""
        self.x[_E] = 0.0
        e = np.diag(var)
        for p in (self.p, self.p_err):
            p[_E, :], p[:, _E] = 0.0, 0.0
            p[_E, _E] = e
            if from_match:
                p[_I, _I] += e
                p[_I, _E] = p[_E, _I] = -e

    def _predict(self, error_var: np.ndarray) -> None:
        """``x = F x``, ``P = F P F^T + Q`` with ``F = diag(1, 1, 1, 1, phi, phi)`` and the template error's
        noise ``(1 - phi^2) E c``."""
        phi = self._phi
        self.x[_E] *= phi
        for p, q in ((self.p, self._q), (self.p_err, self._q_err)):
            p[_E, :] *= phi
            p[:, _E] *= phi
            p += q
            p[4, 4] += (1.0 - phi * phi) * error_var[0]
            p[5, 5] += (1.0 - phi * phi) * error_var[1]

    def _kinematics(self, y: np.ndarray, r_k: np.ndarray) -> bool:
        """Iterated EKF update by the mean velocity (Gauss-Newton on the linearisation point: the template can
        place the prediction far from where the kinematics put the walk, e.g. on a human walk); the gate is
        judged at the prediction."""
        x0, p0 = self.x.copy(), self.p
        jac = _kinematic_jacobian(x0[0], x0[1], x0[3])
        nu = y - _kinematic_model(x0)
        if float(nu @ inv2(self._gate_cov(jac, r_k)) @ nu) > self._kin_gate:
            return False
        jp = jac @ p0
        s_inv = inv2(jp @ jac.T + r_k)
        xi = x0
        for it in range(4):
            if it:  # the first iteration linearises at the prediction, as the gate did
                jac = _kinematic_jacobian(xi[0], xi[1], xi[3])
                jp = jac @ p0
                s_inv = inv2(jp @ jac.T + r_k)
            k = (s_inv @ jp).T
            xn = x0 + k @ (y - _kinematic_model(xi) - jac @ (x0 - xi))
            done = float(np.max(np.abs(xn - xi))) < 1e-10
            xi = xn
            if done:
                break
        self.x = xi
        self.p, self.p_err = _joseph(np.eye(N) - k @ jac, k, r_k, p0, self.p_err)
        return True

    def _gate_cov(self, h: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The innovation's covariance a gate judges it by: ``H P_err H^T + R``, the prediction's real error
        with the biases the gains hold as known (a template or a mean velocity a CoM offset moves is no
        change of intent)."""
        return h @ self.p_err @ h.T + r

    def _kalman(self, nu: np.ndarray, h: np.ndarray, r: np.ndarray, s: np.ndarray) -> None:
        k = (inv2(s) @ (h @ self.p)).T
        self.x = self.x + k @ nu
        self.p, self.p_err = _joseph(np.eye(N) - k @ h, k, r, self.p, self.p_err)


def inv2(a: np.ndarray) -> np.ndarray:
    """The inverse of a 2 x 2 matrix by its adjugate (every innovation covariance here is 2 x 2; LAPACK's
    call overhead was most of a step's filter time); not finite where ``a`` is singular."""
    (a00, a01), (a10, a11) = a.tolist()
    det = a00 * a11 - a01 * a10
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.array([[a11, -a01], [-a10, a00]]) / det


def _joseph(a: np.ndarray, k: np.ndarray, r: np.ndarray, *covs: np.ndarray) -> tuple[np.ndarray, ...]:
    """``A P A^T + K R K^T`` (symmetrised) of each ``P``: the Joseph form, the error covariance after an
    update with gain ``K`` whichever gain it is (``P_err`` too, whose gains are ``P``'s)."""
    noise = k @ r @ k.T
    out = []
    for p in covs:
        q = a @ p @ a.T + noise
        out.append(0.5 * (q + q.T))
    return tuple(out)


def _kinematic_model(x: np.ndarray) -> np.ndarray:
    """``h(x) = ((1 + s) v cos theta, v sin theta + b_z)``: the step's mean CoM velocity the state
    predicts."""
    v, th, bz, sc = (float(a) for a in x[:4])
    return np.array([(1.0 + sc) * v * math.cos(th), v * math.sin(th) + bz])


def _kinematic_jacobian(v: float, th: float, sc: float) -> np.ndarray:
    c, sn = math.cos(th), math.sin(th)
    jac = np.zeros((2, N))
    jac[0, :4] = ((1.0 + sc) * c, -(1.0 + sc) * v * sn, 0.0, v * c)
    jac[1, :4] = (sn, v * c, 1.0, 0.0)
    return jac


def step_information(
    r_t: np.ndarray | None, x: np.ndarray, r_k: np.ndarray, coupling: np.ndarray | None = None
) -> np.ndarray:
    """Fisher information (4, 4) of one step about ``(v, theta, b_z, s)`` at ``x`` (the template error known):
    ``H_T^T R_T^-1 H_T`` of the template match (None: no template) plus ``H_K^T R_K^-1 H_K`` of the mean CoM
    velocity. ``coupling`` (2,): ``d m / d b_z`` of the match (its ``H_T`` column of ``b_z``). Without the
    template its rank is 2: the mean velocity alone cannot tell a bias from an intent; nor can a template that
    moves with the bias as the mean velocity does (``sin theta c_v + v cos theta c_theta = 1``: rank 3)."""
    jac = _kinematic_jacobian(float(x[0]), float(x[1]), float(x[3]))[:, :4]
    info = jac.T @ np.linalg.solve(r_k, jac)
    if r_t is not None:
        h = _H_T[:, :4].copy()
        if coupling is not None:
            h[:, 2] = coupling
        info = info + h.T @ np.linalg.solve(r_t, h)
    return info
