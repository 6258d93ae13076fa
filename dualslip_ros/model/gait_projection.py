"""Gauss-Newton projections of a gait onto the periodicity equalities and the active inequalities.

Contract: :func:`polish` takes an optimiser's solution and moves it by minimum-norm Gauss-Newton steps (in
:data:`~.gait_problem.PARAM_SCALE` units, a fresh Jacobian each) until the equalities are below 1e-12 and
no inequality is violated, at most 8 steps; :func:`predict` moves a seed onto a family member's equalities
(the step duration's included) by damped chord steps with the seed's Jacobian, the active set grown by the
inequalities the result violates, or None where no step decreases the residual (a fold of the family).
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.model import _kernels as K
from dualslip_ros.model.gait_problem import PARAM_SCALE, GaitProblem, evaluate

# Gauss-Newton steps with a refreshed Jacobian when the predictor's chord steps fail: a member next to
# its seed converges in 2-3 (quadratically); more only spend Jacobians on a seed too far away.
NEWTON_ITERATIONS = 8


def polish(problem: GaitProblem, x: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Minimum-norm Gauss-Newton steps onto the equalities and the active inequalities."""
    s = problem.s
    lower, upper = np.array(s.lower), np.array(s.upper)
    for _ in range(iterations):
        val, jac = problem.jacobian(x)
        eq = val[problem.eq_rows] - problem.eq_offset
        active = val[7:10] < 1e-7
        rows = np.concatenate([eq, val[7:10][active]])
        mat = np.vstack([jac[problem.eq_rows], jac[7:10][active]])
        if np.max(np.abs(eq)) < 1e-12 and np.all(val[7:10] > -1e-12):
            break
        dx = np.linalg.lstsq(mat * PARAM_SCALE, -rows, rcond=None)[0] * PARAM_SCALE
        x = np.clip(x + dx, lower, upper)
    return x


def predict(problem: GaitProblem, seed: np.ndarray, iterations: int = 25) -> np.ndarray | None:
    """Damped chord (fixed-Jacobian Gauss-Newton) steps from ``seed`` onto the equalities and the active
    inequalities.

    The Jacobian is the seed's, computed once; each step is the minimum-norm solution of the
    linearised rows (in ``PARAM_SCALE`` units), halved until the largest residual decreases. An
    inequality that the converged point violates joins the active set and the steps start again
    from the seed (at most three times: there are three inequalities). ``None`` when no step
    decreases the residual or it is not below 1e-12 after ``iterations`` steps (a fold of the family
    or a failed step).
    """
    s = problem.s
    lower, upper = np.array(s.lower), np.array(s.upper)
    val0, jac = problem.jacobian(seed)
    if problem.status != K.OK:
        return None
    active = val0[7:10] < 1e-7
    for _ in range(4):
        x = _chord(problem, seed, val0, jac, active, lower, upper, iterations)
        if x is None:
            # The seed's Jacobian is too far off: Gauss-Newton with the Jacobian refreshed each step.
            x = _chord(problem, seed, val0, jac, active, lower, upper, NEWTON_ITERATIONS, refresh=True)
        if x is None:
            return None
        _, out = evaluate(problem.model, x, problem.slope, problem.speed)
        violated = out[7:10] < -1e-12
        if not np.any(violated & ~active):
            return x
        active = active | violated
    return None


def _chord(
    problem: GaitProblem,
    x: np.ndarray,
    val: np.ndarray,
    jac: np.ndarray,
    active: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int,
    refresh: bool = False,
) -> np.ndarray | None:
    def inverse(j: np.ndarray) -> np.ndarray:
        return np.linalg.pinv(np.vstack([j[problem.eq_rows], j[7:10][active]]) * PARAM_SCALE)

    pinv = inverse(jac)

    def rows(v: np.ndarray) -> np.ndarray:
        return np.concatenate([v[problem.eq_rows] - problem.eq_offset, v[7:10][active]])

    r = rows(val)
    norm = float(np.max(np.abs(r)))
    for _ in range(iterations):
        if norm < 1e-12:
            return x
        dx = -(pinv @ r) * PARAM_SCALE
        t = 1.0
        while True:
            trial = np.clip(x + t * dx, lower, upper)
            status, out = evaluate(problem.model, trial, problem.slope, problem.speed)
            r_trial = rows(out)
            n_trial = float(np.max(np.abs(r_trial)))
            if status == K.OK and n_trial < norm:
                x, r, norm = trial, r_trial, n_trial
                if refresh and norm >= 1e-12:
                    pinv = inverse(problem.jacobian(x)[1])
                break
            t *= 0.5
            if t < 1.0 / 64:
                return None
    return x if norm < 1e-12 else None
