"""One gait solve's problem (paper, Table 1, Eqs 14-16): the compiled step simulation evaluated once per point
and its finite-difference Jacobian, for the optimiser's callbacks and the Gauss-Newton projections.

Contract: :func:`evaluate` is one simulation's status and output row (the kernel's layout: cost, the
equalities 1..6, the inequalities 7..9, ``t_END`` 10); :class:`GaitProblem` holds one solve's speed, slope,
seed and settings, and answers the objective (Eq 16 plus the tie-break), the equalities (the step duration's
too for a family member), the inequalities and their Jacobians, each point simulated once and its Jacobian
(11 more simulations) only where one is asked for: SLSQP's line search asks for values alone.
:data:`PARAM_SCALE` is the parameters' typical magnitudes, the unit the neighbour tie-break, the
finite-difference steps and the projections measure them in.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dualslip_ros.model import _kernels as K
from dualslip_ros.model.dual_slip import DualSlipModel

if TYPE_CHECKING:
    from dualslip_ros.model.optimiser import OptimiserSettings

# Typical magnitudes of the parameters, for the neighbour tie-break and finite-difference steps.
PARAM_SCALE = np.array([0.05, 0.05, 0.1, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.1, 0.05])


def evaluate(model: DualSlipModel, p: np.ndarray, slope: float, speed: float) -> tuple[int, np.ndarray]:
    """``(status, output row)`` of one simulation of ``p`` on ``slope`` at ``speed``
    (:func:`._kernels.evaluate`)."""
    out = np.empty(K.N_EVAL)
    status = K.evaluate(p, model.consts(slope), speed, model.step_size, model.t_max, out)
    return status, out


class GaitProblem:
    """Caches one simulation and its finite-difference Jacobian per point, for SLSQP's callbacks.

    The Jacobian (11 more simulations) is computed only where a Jacobian is asked for: SLSQP's line
    search asks for values alone.
    """

    def __init__(
        self,
        model: DualSlipModel,
        *,
        speed: float,
        slope: float,
        seed: np.ndarray,
        settings: OptimiserSettings,
        step_time: float | None = None,
    ):
        s = settings
        self.model, self.speed, self.slope, self.seed, self.s = model, speed, slope, seed, s
        self.step_time = step_time
        # Rows of the equalities in the kernel's output: 1..6, plus t_END (row 10) for a family member.
        self.eq_rows = [1, 2, 3, 4, 5, 6] + ([] if step_time is None else [10])
        self.eq_offset = np.zeros(len(self.eq_rows))
        if step_time is not None:
            self.eq_offset[-1] = step_time
        self.consts = model.consts(slope)
        self.steps = s.fd_step * np.maximum(1.0, np.abs(seed))
        self._x: np.ndarray | None = None
        self._jac_x: np.ndarray | None = None
        self._val = np.empty(K.N_EVAL)
        self._jac = np.empty((K.N_EVAL, 11))
        self.evaluations = 0
        self.status = K.OK

    def _at(self, x: np.ndarray) -> None:
        if self._x is not None and np.array_equal(x, self._x):
            return
        val = np.empty(K.N_EVAL)
        status = K.evaluate(x, self.consts, self.speed, self.model.step_size, self.model.t_max, val)
        self._val = val
        self.status = int(status)
        self._x = x.copy()
        self.evaluations += 1

    def _jac_at(self, x: np.ndarray) -> None:
        if self._jac_x is not None and np.array_equal(x, self._jac_x):
            return
        status, val = K.evaluate_fd(
            x, self.consts, self.speed, self.model.step_size, self.model.t_max, self.steps, self._jac
        )
        self._val = val
        self.status = int(status)
        self._x = x.copy()
        self._jac_x = x.copy()

    def tie_break(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        s = self.s
        if s.tie_break == "neighbour":
            scale = np.asarray(s.neighbour_scale)
            z = (x - self.seed) / scale
            return float(z @ z), 2.0 * z / scale
        if s.tie_break == "effort":
            m = self.model
            gl = m.gravity * m.nominal_length
            grad = np.zeros(11)
            grad[8] = 2.0 * x[8] / gl
            grad[9] = 2.0 * x[9] / gl
            grad[3] = 2.0 * (x[3] - m.nominal_length) / m.nominal_length**2
            val = (x[8] ** 2 + x[9] ** 2) / gl + ((x[3] - m.nominal_length) / m.nominal_length) ** 2
            return float(val), grad
        return 0.0, np.zeros(11)  # warm-start: the seed alone selects the zero-cost gait

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self._at(x)
        tb, gtb = self.tie_break(x)
        w = self.s.tie_break_weight
        # Eq 16 is linear in the parameters: its gradient is exact.
        grad_f = np.zeros(11)
        grad_f[[4, 6]] = 1.0
        grad_f[[5, 7]] = -1.0
        return float(self._val[0]) + w * tb, grad_f + w * gtb

    def eq(self, x: np.ndarray) -> np.ndarray:
        self._at(x)
        return self._val[self.eq_rows] - self.eq_offset

    def eq_jac(self, x: np.ndarray) -> np.ndarray:
        self._jac_at(x)
        return self._jac[self.eq_rows].copy()

    def ineq(self, x: np.ndarray) -> np.ndarray:
        self._at(x)
        return self._val[7:10].copy()

    def ineq_jac(self, x: np.ndarray) -> np.ndarray:
        self._jac_at(x)
        return self._jac[7:10].copy()

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._jac_at(x)
        return self._val.copy(), self._jac.copy()
