"""The intent filter's Gaussian state and the algebra of its updates.

:class:`IntentState` holds the mean ``x`` (:mod:`.measurement_model`'s layout), two covariances and the
template match's measurement matrix of the step being fused:

* ``P``, the covariance the gains are computed from, which holds the CoM biases as known unless the filter
  estimates them;
* ``P_err``, the covariance of the estimate's error under the full model (the biases with their priors and
  walks), carried through every operation with ``P``'s gains: what is published and what the gates judge;
* ``H_T`` and ``b_z,used``: the template match's ``H`` with its coupling column, and the vertical offset the
  match's velocity was corrected by.

Contract, each operation's effect (``F = diag(1, 1, 1, 1, phi, phi)``):

* :meth:`~IntentState.predict` - ``x = F x``, ``P = F P F^T + Q`` and the template error's noise
  ``(1 - phi^2) E`` on its diagonal (both covariances, each with its own ``Q``);
* :meth:`~IntentState.kalman` - the linear update ``x += K nu``, ``K = P H^T S^-1``, both covariances in
  Joseph form (:func:`.linalg2.joseph`) with that ``K``;
* :meth:`~IntentState.kinematic_update` - the iterated EKF update by a mean velocity (Gauss-Newton on the
  linearisation point, up to 4 iterations to 1e-10), the covariances in Joseph form at the last gain;
* :meth:`~IntentState.restart_intent` - the intent from a measurement ``m`` with covariance ``cov``,
  uncorrelated with the rest, and the templates' error from its prior (:meth:`~IntentState.restart_error`);
  after a restart from a match, :meth:`~IntentState.error_from_match` ties the intent's error to the biases'
  (``P_IB = -c P_zB``), and :meth:`~IntentState.error_with_bias` any measurement's whose error is ``G``
  times the biases'.

Nothing here decides: which update a step gets, and when, is the filter's (:mod:`.intent_filter`) and its
gates' (:mod:`.gates`).
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.fusion.filter.linalg2 import inv2, joseph
from dualslip_ros.estimator.fusion.filter.measurement_model import (
    BIASES,
    ERRORS,
    INTENT,
    TEMPLATE_H,
    N,
    kinematic_jacobian,
    kinematic_model,
)

Saved = tuple[np.ndarray, np.ndarray, np.ndarray]  # (x, P, P_err)


class IntentState:
    """``x``, ``P``, ``P_err`` and the template match's ``H_T`` and ``b_z,used`` (module docstring)."""

    def __init__(self, bias_prior: np.ndarray, estimate_biases: bool) -> None:
        """The state before any step: all zero, the biases' prior ``bias_prior`` (2, 2) in ``P_err`` (and in
        ``P`` when ``estimate_biases``)."""
        self.x = np.zeros(N)
        self.p = np.zeros((N, N))
        self.h_t = TEMPLATE_H.copy()
        self.b_used = 0.0
        if estimate_biases:
            self.p[BIASES, BIASES] = bias_prior
        self.p_err = self.p.copy()
        self.p_err[BIASES, BIASES] = bias_prior

    def save(self) -> Saved:
        """``(x, P, P_err)`` as they are (the arrays themselves: an update replaces them, it does not write
        into them, except :meth:`predict` and the restarts)."""
        return self.x, self.p, self.p_err

    def copies(self) -> Saved:
        """Copies of ``(x, P, P_err)``."""
        return self.x.copy(), self.p.copy(), self.p_err.copy()

    def load(self, saved: Saved) -> None:
        """``(x, P, P_err)`` from ``saved`` (the arrays themselves)."""
        self.x, self.p, self.p_err = saved

    def set_template_model(self, coupling: np.ndarray | None, b_used: float) -> None:
        """The template match's ``H_T`` for this step: ``coupling`` (2,) its ``b_z`` column where given and
        finite; ``b_used`` the vertical offset its velocity was corrected by."""
        self.b_used = b_used
        self.h_t = TEMPLATE_H.copy()
        if coupling is not None and np.all(np.isfinite(coupling)):
            self.h_t[:, 2] = coupling

    def match_prediction(self) -> np.ndarray:
        """``(v + e_v, theta + e_theta) + c (b_z - b_z,used)``: the template match the state predicts."""
        return self.h_t @ self.x - self.h_t[:, 2] * self.b_used

    def gate_cov(self, h: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``H P_err H^T + R``: the innovation's covariance by the estimate's real error."""
        return h @ self.p_err @ h.T + r

    def predict(self, error_var: np.ndarray, q: np.ndarray, q_err: np.ndarray, phi: float) -> None:
        """``x = F x``, ``P = F P F^T + Q`` with ``F = diag(1, 1, 1, 1, phi, phi)`` and the template error's
        noise ``(1 - phi^2) E``, ``E = error_var`` (2,); ``q`` is ``P``'s ``Q``, ``q_err`` ``P_err``'s."""
        self.x[ERRORS] *= phi
        for p, qq in ((self.p, q), (self.p_err, q_err)):
            p[ERRORS, :] *= phi
            p[:, ERRORS] *= phi
            p += qq
            p[4, 4] += (1.0 - phi * phi) * error_var[0]
            p[5, 5] += (1.0 - phi * phi) * error_var[1]

    def kalman(self, nu: np.ndarray, h: np.ndarray, r: np.ndarray, s: np.ndarray) -> None:
        """The update by the innovation ``nu`` of a measurement ``H x + n``, ``n ~ N(0, r)``, with
        ``s = H P H^T + r``."""
        k = (inv2(s) @ (h @ self.p)).T
        self.x = self.x + k @ nu
        self.p, self.p_err = joseph(a=np.eye(N) - k @ h, k=k, r=r, covs=(self.p, self.p_err))

    def kinematic_update(self, y: np.ndarray, r_k: np.ndarray) -> None:
        """Iterated EKF update by the mean velocity ``y`` (covariance ``r_k``): Gauss-Newton on the
        linearisation point (the template can place the prediction far from where the kinematics put the
        walk, e.g. on a human walk), the first iteration at the prediction."""
        x0, p0 = self.x.copy(), self.p
        jac = kinematic_jacobian(x0[0], x0[1], x0[3])
        jp = jac @ p0
        s_inv = inv2(jp @ jac.T + r_k)
        xi = x0
        for it in range(4):
            if it:  # the first iteration linearises at the prediction
                jac = kinematic_jacobian(xi[0], xi[1], xi[3])
                jp = jac @ p0
                s_inv = inv2(jp @ jac.T + r_k)
            k = (s_inv @ jp).T
            xn = x0 + k @ (y - kinematic_model(xi) - jac @ (x0 - xi))
            done = float(np.max(np.abs(xn - xi))) < 1e-10
            xi = xn
            if done:
                break
        self.x = xi
        self.p, self.p_err = joseph(a=np.eye(N) - k @ jac, k=k, r=r_k, covs=(p0, self.p_err))

    def restart_intent(
        self, m: np.ndarray, cov: np.ndarray, error_var: np.ndarray, from_match: bool = True
    ) -> None:
        """The intent from ``m`` (covariance ``cov``), the template error from its prior (``from_match``:
        ``m`` is a template match, which holds that error; else the mean velocity, independent of it)."""
        self.x[INTENT] = m
        for p in (self.p, self.p_err):
            p[INTENT, :], p[:, INTENT] = 0.0, 0.0
            p[INTENT, INTENT] = cov
        self.restart_error(error_var, from_match)

    def restart_error(self, var: np.ndarray, from_match: bool = True) -> None:
        """The template error from its prior ``var`` (2,). After the intent was set from a match
        ``m = x_I + e`` the intent carries the error's variance too, anticorrelated with it (the template then
        predicts itself to within its noise); an intent set from the mean velocity is independent of it, so
        the next match is predicted to within the templates' error as well."""
        self.x[ERRORS] = 0.0
        e = np.diag(var)
        for p in (self.p, self.p_err):
            p[ERRORS, :], p[:, ERRORS] = 0.0, 0.0
            p[ERRORS, ERRORS] = e
            if from_match:
                p[INTENT, INTENT] += e
                p[INTENT, ERRORS] = p[ERRORS, INTENT] = -e

    def error_from_match(self) -> None:
        """``P_err`` after the intent restarted from a match ``m = x_I + e + c b_z + n``: the intent holds the
        bias's share ``c b_z`` too, which the gains' ``P`` leaves out (the match is taken as the intent), so
        its error moves with the bias's: ``P_IB = -c P_zB``, ``P_II += c c^T P_zz``."""
        self.error_with_bias(-np.outer(self.h_t[:, 2], [1.0, 0.0]))

    def error_with_bias(self, g: np.ndarray) -> None:
        """``P_err`` of an intent restarted from a measurement whose error is ``g`` (2, 2) times the biases'
        estimation error (and independent of it otherwise)."""
        p_bb = self.p_err[BIASES, BIASES]
        self.p_err[INTENT, INTENT] += g @ p_bb @ g.T
        self.p_err[INTENT, BIASES] += g @ p_bb
        self.p_err[BIASES, INTENT] = self.p_err[INTENT, BIASES].T
