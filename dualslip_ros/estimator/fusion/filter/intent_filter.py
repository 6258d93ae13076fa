"""The intent filter: intent, CoM-velocity bias and template-error states, updated per step by both
measurements.

State ``x = (v, theta, b_z, s, e_v, e_theta)`` (library units, :mod:`.measurement_model`): the intended speed
along the ground and the slope; a vertical offset ``b_z`` of the CoM velocity and a relative scale error
``s`` of its horizontal component (an IMU-based or odometry CoM: ``v_z,meas = v_z + b_z``, ``v_x,meas =
(1 + s) v_x``); and the templates' systematic error ``e = (e_v, e_theta)``, what the match of this walker's
steps is off by however many steps are averaged (another member of the gait family, a leg that is not the
model's, a human).

Between steps the intent and the biases are random walks, ``x_k = x_{k-1} + w``, ``w ~ N(0, Q)``: the intent
by its changes per step (measured online, :meth:`IntentFilter.set_process`), the biases by a slow drift;
the biases start at ``N(0, B)``. The template error is a first-order Gauss-Markov process,
``e_k = phi e_{k-1} + w_e``, ``phi = 1 - 1 / memory``, whose stationary variance is what the fits say it
may be: the running mean (over the same memory) of each step's ``E + kappa J^-1 max(0, chi2 - dof)``, ``E``
the templates' error measured online for this walker (:mod:`..measures.template_error`, the evaluation set's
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

Kalman update for either (:mod:`.intent_state`): ``S = H P H^T + R``, ``K = P H^T S^-1``, ``x += K nu``,
``P = (I - K H) P (I - K H)^T + K R K^T`` (Joseph form). A template innovation beyond ``change_gate``
(:mod:`.gates`, judged by ``S_err = H P_err H^T + R``: the prediction's real error, below) is a change of
intent: the intent restarts from the match (covariance ``R_T + J``: the step that holds the change is not
periodic), the template error restarts from its prior (a new gait), the biases are kept. A kinematic
innovation beyond ``kinematic_gate`` is tried as a change of intent the templates did not see as one (their
error state took it): the intent restarts from the mean velocity with the biases known and is kept if the
template agrees with it, the templates' error counted (an intent from the mean velocity does not hold it, as
one from a match does); otherwise the mean velocity is not used (a stumble, a turn, a CoM with its mean
taken out) and the step is flagged.

Without the templates a bias cannot be told from the intent: ``y`` has two components and the biases are two
unknowns (the information matrix of one step has rank 2, :func:`.measurement_model.step_information`). With
them the vertical offset is told from a slope only by the ``1 - c`` share of their slope information, ``c`` =
0.86-0.96 measured, and the templates' error on one walk is as constant as the offset: an offset estimated
from them moves the slope by ``1 / (1 - c)`` times their error. So the gains' ``P`` holds the biases as known
(no prior, no walk: no update moves them, the scale is an input, :meth:`IntentFilter.set_scale`, measured
against the GRF impulse), and what they leave unknown goes to ``P_err``, not into the estimate
(``estimate_biases`` gives ``P`` their prior too, for templates that hold no offset and so know the biases
on their own).

What is published is ``P_err``, not ``P``: the covariance of the estimate's error under the model above, the
biases with their priors and walks, for the gains ``P`` gives: the same prediction, each update
``(I - K H) P_err (I - K H)^T + K R K^T`` with ``P``'s ``K`` (the Joseph form holds for any gain), and at a
restart the intent's error tied to the biases': ``P_IB = -c P_zB`` from a match, ``G P_BB`` with
``G = d(v, theta) / d(b_z, s)`` from the mean velocity. Without bias priors the two are equal.

Contract of :class:`IntentFilter`: :meth:`~IntentFilter.update` fuses one step and sets ``jumped`` (a change
of intent) and ``kinematics_used`` (the mean velocity entered); :meth:`~IntentFilter.step_fit` then says how
well an intent explains that step; :attr:`~IntentFilter.mean` and :attr:`~IntentFilter.error_cov` are the
published intent, :attr:`~IntentFilter.bias` the biases with their sds, :meth:`~IntentFilter.prior` the
prediction the next step's match is searched near, :meth:`~IntentFilter.unbiased_velocity` a mean velocity
as the state's biases correct it.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.fusion.filter import gates
from dualslip_ros.estimator.fusion.filter.gates import StepRecord
from dualslip_ros.estimator.fusion.filter.intent_state import IntentState, Saved
from dualslip_ros.estimator.fusion.filter.linalg2 import inv2
from dualslip_ros.estimator.fusion.filter.measurement_model import BIASES, INTENT, N, velocity_less_biases
from dualslip_ros.estimator.part_settings import FilterSettings
from dualslip_ros.estimator.step_fit import StepFit
from dualslip_ros.model.ground_frame import speed_and_slope

Prior = tuple[float, float, tuple[tuple[float, float], tuple[float, float]]]


class IntentFilter:
    """Mean and covariance of ``(v, theta, b_z, s, e_v, e_theta)`` (see the module docstring)."""

    def __init__(self, settings: FilterSettings) -> None:
        self.settings = s = settings
        self._phi = 1.0 - 1.0 / max(float(s.memory), 1.0)
        # The gains' P holds the biases as known (no prior, no walk): the templates cannot tell them from
        # the intent (module docstring), so no update moves them; P_err, what is published, holds both.
        self._q = np.zeros((N, N))
        self._q[INTENT, INTENT] = s.process
        self._q_err = self._q.copy()
        self._q_err[BIASES, BIASES] = s.bias_process
        if s.estimate_biases:
            self._q = self._q_err.copy()
        self._q2 = np.asarray(s.process, dtype=float)
        self._model_error = np.diag(np.asarray(s.model_error, dtype=float))
        self.reset()

    def reset(self) -> None:
        self._state = IntentState(
            np.asarray(self.settings.bias_prior, dtype=float), self.settings.estimate_biases
        )
        self.started = False
        self.steps = 0
        self._misfit = np.zeros(2)  # running mean of kappa diag(J^-1) max(0, chi2 - dof)
        self.jumped = False  # the latest template update was a change of intent
        self.kinematics_used = False  # the latest step's mean velocity entered the update
        self._step: StepRecord | None = None  # the latest step's measurements and prediction

    @property
    def x(self) -> np.ndarray:
        """The state's mean (N,)."""
        return self._state.x

    @property
    def p(self) -> np.ndarray:
        """The gains' covariance ``P`` (N, N)."""
        return self._state.p

    @property
    def mean(self) -> np.ndarray | None:
        """``(v, theta)``, None before the first step."""
        return self.x[INTENT].copy() if self.started else None

    @property
    def cov(self) -> np.ndarray:
        """The intent's covariance the gains are computed from (``P``)."""
        return self.p[INTENT, INTENT].copy()

    @property
    def error_cov(self) -> np.ndarray:
        """The covariance of the intent estimate's error under the stated model (``P_err``): what is
        published."""
        return self._state.p_err[INTENT, INTENT].copy()

    @property
    def bias(self) -> tuple[float, float, float, float]:
        """``(b_z, s, sd b_z, sd s)``."""
        p_err = self._state.p_err
        return (
            float(self.x[2]),
            float(self.x[3]),
            math.sqrt(max(p_err[2, 2], 0.0)),
            math.sqrt(max(p_err[3, 3], 0.0)),
        )

    def unbiased_velocity(self, mean_velocity: np.ndarray) -> tuple[float, float]:
        """A step's mean CoM velocity (library units, world ``(v_x, v_z)``) with the state's CoM biases taken
        off (:func:`.measurement_model.velocity_less_biases`)."""
        return velocity_less_biases(mean_velocity, self.x[2], self.x[3])

    def prior(self) -> Prior | None:
        """The predicted intent and the inverse of its covariance ``P + Q`` (None before the first step)."""
        if not self.started:
            return None
        inv = inv2(self.p[INTENT, INTENT] + self._q2)
        return float(self.x[0]), float(self.x[1]), ((inv[0, 0], inv[0, 1]), (inv[1, 0], inv[1, 1]))

    def set_process(self, process: np.ndarray) -> None:
        """The intent's random walk ``Q`` (2,) (variances per step, library units) from the next step on: the
        walker's own, measured online (:mod:`..measures.intent_drift`), in place of the settings'."""
        q = np.diag(np.asarray(process, dtype=float))
        self._q[INTENT, INTENT] = q
        self._q_err[INTENT, INTENT] = q
        self._q2 = q

    def set_scale(self, scale: float, variance: float) -> None:
        """The CoM's horizontal scale error as measured elsewhere (:mod:`..measures.com_scale`): ``scale`` the
        value the kinematics are corrected by (0 until it is identified), ``variance`` its error's (the
        prior's until then). No update of this filter moves it: it is an input, its error in ``P_err``
        only."""
        p_err = self._state.p_err
        self.x[3] = float(scale)
        p_err[3, :], p_err[:, 3] = 0.0, 0.0
        p_err[3, 3] = float(variance)

    def template_covariance(self, information: np.ndarray, scale: float) -> np.ndarray:
        """``R_T = J^-1 scale + floor`` of a match with Fisher information ``J``."""
        j = 0.5 * (information + information.T) + 1e-12 * np.eye(2)
        return inv2(j) * scale + self.settings.floor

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
        ``model_error`` (2,): the templates' error variance ``E`` for this step (None: the settings'), the
        online measure of :class:`~.template_error.TemplateError`.
        Afterwards :meth:`step_fit` says how well an intent explains the step's two measurements."""
        st, cfg = self._state, self.settings
        st.set_template_model(coupling, float(self.x[2]) if bias_used is None else float(bias_used))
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
        predicted: Saved | None = None
        if not self.started:
            self.started, self.jumped = True, True
            if match is None:  # nothing but the kinematics: start from them, unsure
                y = np.zeros(2) if mean_velocity is None else np.asarray(mean_velocity, dtype=float)
                self.x[INTENT] = speed_and_slope(float(y[0]), float(y[1]))
                self.p[INTENT, INTENT] = st.p_err[INTENT, INTENT] = np.diag([1.0, 1.0])
                st.restart_error(error_var)
            else:
                st.restart_intent(np.asarray(match, dtype=float), r_t, error_var)
                st.error_from_match()
        else:
            st.predict(error_var, q=self._q, q_err=self._q_err, phi=self._phi)
            predicted = st.copies()
            if match is not None:
                m = np.asarray(match, dtype=float)
                nu, s, d2 = gates.template_innovation(st, m, r_t)
                self.jumped = d2 > cfg.change_gate
                if self.jumped:  # a new gait: intent from the match, widened (the step holds the change)
                    st.restart_intent(m, r_t + cfg.jump, error_var)
                    st.error_from_match()
                else:
                    st.kalman(nu=nu, h=st.h_t, r=r_t, s=s)
            if mean_velocity is not None and r_k is not None and not self.jumped:
                y = np.asarray(mean_velocity, dtype=float)
                self.kinematics_used = self._kinematics(y=y, r_k=r_k, match=match, predicted=predicted)
                if not self.kinematics_used:
                    self.kinematics_used = self.jumped = gates.kinematic_jump(
                        st,
                        predicted=predicted,
                        y=y,
                        r_k=r_k,
                        match=match,
                        r_t=r_t,
                        error_var=error_var,
                        jump=cfg.jump,
                        change_gate=cfg.change_gate,
                        kinematic_gate=cfg.kinematic_gate,
                    )
                self._step = StepRecord(match=match, r_t=r_t, mean_velocity=y, r_k=r_k, predicted=predicted)
                return
        if mean_velocity is not None and r_k is not None:
            y = np.asarray(mean_velocity, dtype=float)
            self.kinematics_used = gates.kinematic_update(st, y=y, r_k=r_k, kinematic_gate=cfg.kinematic_gate)
        kin = None if mean_velocity is None else np.asarray(mean_velocity, dtype=float)
        self._step = StepRecord(match=match, r_t=r_t, mean_velocity=kin, r_k=r_k, predicted=predicted)

    def _kinematics(
        self, y: np.ndarray, r_k: np.ndarray, match: tuple[float, float] | None, predicted: Saved
    ) -> bool:
        """The mean velocity ``y`` after the template update; where it fails its gate there but the step had
        a match, at the prediction instead: the two disagree, and the mean velocity that the prediction holds
        wins (the match is the outlier, e.g. a step that holds two gaits and was matched as neither)."""
        st, gate = self._state, self.settings.kinematic_gate
        if gates.kinematic_update(st, y=y, r_k=r_k, kinematic_gate=gate):
            return True
        if match is None:
            return False
        after = st.save()
        st.load((predicted[0].copy(), predicted[1].copy(), predicted[2].copy()))
        if gates.kinematic_update(st, y=y, r_k=r_k, kinematic_gate=gate):
            return True
        st.load(after)
        return False

    def step_fit(self, intent: tuple[float, float] | None = None) -> StepFit | None:
        """How well the latest step's measurements fit the updated intent (``intent`` None), or ``intent``
        (library units) put in the prediction's place, with its template error, biases and covariance (None
        before the first step, and for ``intent`` at the first step, which has no prediction)."""
        step = self._step
        if step is None:
            return None
        if intent is None:
            return gates.fit_of(self._state, x=self.x, p_err=self._state.p_err, step=step)
        if step.predicted is None:
            return None
        x = step.predicted[0].copy()
        x[INTENT] = intent
        return gates.fit_of(self._state, x=x, p_err=step.predicted[2], step=step)
