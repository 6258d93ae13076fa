"""Periodic gaits of the actuated dual-SLIP model by constrained optimisation (paper, Table 1, Eqs 14-16).

Unknowns ``p`` (11): the ten parameters of Table 1 plus ``x_i`` (kept free, as in the paper's Results).

Equalities (zero at a periodic gait at speed ``v``)::

    y_f - y_i,  (x_f - x_i) - d,  xdot_f - xdot_i,  d / t_END - v,
    l_MS + beta_A t_LO - l_LO  (Eq 14),  l_TD + beta_B (t_END - t_TD) - l_MS  (Eq 15)

Inequalities (>= 0): free minus actual leg length at mid-stance, touchdown and lift-off.

A member of the gait family (doc/gait_family.md) adds one equality, the step duration
``t_END - T = 0``: the periodic gaits at one speed and slope form a manifold, and fixing ``T`` picks
the member a walker with that cadence walks.

Objective: the paper's cost ``f = (l_TD - L_TD) + (l_LO - L_LO)`` (Eq 16) plus ``w * tie_break(p)``.
Many gaits reach ``f = 0`` (the zero-cost set is a manifold, which is why the paper's parameters
scatter), so a small, switchable tie-break selects one of them:

* ``"warm-start"`` (default): no penalty term; the zero-cost gait is the one SLSQP reaches from the
  seed, the previous slope's gait. This implicit smallest-change selection keeps the library smooth
  (3-4 SLSQP iterations per 0.25 deg) and, measured, reaches -10..+10 deg where the explicit
  penalties below stop earlier (their solutions run into a pulling leg and are discarded);
* ``"neighbour"``: ``sum(((p - p_seed) / scale)^2)``, the explicit smallest change from the seed;
* ``"effort"``: ``(beta_A^2 + beta_B^2) / (g L0) + ((l_MS - L0) / L0)^2``, the least actuation rate.

Gradients are forward differences of the compiled step simulation; after SLSQP a Gauss-Newton
projection polishes the equalities (and the active inequalities) to below 1e-10. Solutions whose
normal ground reaction force becomes negative anywhere (a leg in tension) are discarded, as in the
paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares, minimize

from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, StepResult, simulate_step

TIE_BREAKS = ("warm-start", "neighbour", "effort")

# Typical magnitudes of the parameters, for the neighbour tie-break and finite-difference steps.
PARAM_SCALE = np.array([0.05, 0.05, 0.1, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.1, 0.05])

# Walk ratio of healthy adults, step length over cadence: about 0.0065 m per (step/min)
# (Sekiya & Nagasaki). It picks the passive seed out of the one-parameter family of passive gaits
# that every speed has: step time = sqrt(60 W / v).
WALK_RATIO = 0.0065
# Step times (fractions of the walk ratio's) tried in turn for a passive seed where none of the walk ratio's
# step time exists: nearest first, shorter before longer (stiff legs walk with short steps).
SEED_STEP_TIME_FACTORS = (1.0, 0.95, 1.05, 0.9, 1.1, 0.85, 1.15, 0.8, 1.2, 0.75, 0.7)

# Gauss-Newton steps with a refreshed Jacobian when the predictor's chord steps fail: a member next to
# its seed converges in 2-3 (quadratically); more only spend Jacobians on a seed too far away.
NEWTON_ITERATIONS = 8


@dataclass(frozen=True)
class OptimiserSettings:
    """Settings of one gait solve (defaults are those the shipped library was built with)."""

    tie_break: str = "warm-start"
    tie_break_weight: float = 1e-2
    max_iterations: int = 200
    ftol: float = 1e-12
    residual_tolerance: float = 1e-8
    inequality_tolerance: float = 1e-10
    grf_tolerance: float = 1e-9
    fd_step: float = 1e-7
    # Family members: give up when the predictor finds no descent instead of running SLSQP from the
    # seed (which then wanders for max_iterations); the continuation halves its step instead.
    predictor_only: bool = False
    neighbour_scale: tuple[float, ...] = tuple(PARAM_SCALE)
    lower: tuple[float, ...] = (-0.5, 0.7, 0.2, 0.7, 0.7, 0.7, 0.7, 0.7, -3.0, -3.0, math.radians(40.0))
    upper: tuple[float, ...] = (0.5, 1.3, 3.0, 1.3, 1.3, 1.3, 1.3, 1.3, 3.0, 3.0, math.radians(89.0))

    def __post_init__(self) -> None:
        if self.tie_break not in TIE_BREAKS:
            raise ParameterError(f"tie_break must be one of {TIE_BREAKS}, got {self.tie_break!r}")
        if not self.tie_break_weight >= 0.0:
            raise ParameterError("tie_break_weight must be >= 0")
        if len(self.lower) != 11 or len(self.upper) != 11:
            raise ParameterError("lower and upper need one bound per gait parameter (11)")

    def for_leg_length(self, nominal_length: float) -> OptimiserSettings:
        """These settings with the bounds scaled to a leg of ``nominal_length`` (m).

        Lengths and ``x_i`` scale with ``L0``, speeds and actuation rates with ``sqrt(L0)`` (Froude
        similarity), angles not at all; ``L0 = 1`` returns the same bounds.
        """
        scale = np.array([1.0, 1.0, 0.5, 1, 1, 1, 1, 1, 0.5, 0.5, 0.0])
        factor = float(nominal_length) ** scale
        return replace(
            self,
            lower=tuple(float(v) for v in np.asarray(self.lower) * factor),
            upper=tuple(float(v) for v in np.asarray(self.upper) * factor),
        )


@dataclass(frozen=True)
class GaitSolution:
    """A periodic gait at (speed, slope) and how well it satisfies the problem."""

    speed: float
    slope: float
    params: GaitParameters
    step: StepResult
    cost: float
    tie_break_value: float
    residual_eq: np.ndarray = field(repr=False)
    residual_ineq: np.ndarray = field(repr=False)
    iterations: int = 0

    @property
    def max_residual(self) -> float:
        return float(np.max(np.abs(self.residual_eq)))


def _evaluate(model: DualSlipModel, p: np.ndarray, slope: float, speed: float) -> tuple[int, np.ndarray]:
    out = np.empty(K.N_EVAL)
    status = K.evaluate(p, model.consts(slope), speed, model.step_size, model.t_max, out)
    return status, out


class _Problem:
    """Caches one simulation and its finite-difference Jacobian per point, for SLSQP's callbacks.

    The Jacobian (11 more simulations) is computed only where a Jacobian is asked for: SLSQP's line
    search asks for values alone.
    """

    def __init__(
        self,
        model: DualSlipModel,
        speed: float,
        slope: float,
        seed: np.ndarray,
        s: OptimiserSettings,
        step_time: float | None = None,
    ):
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


def _polish(problem: _Problem, x: np.ndarray, iterations: int = 8) -> np.ndarray:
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


def _predict(problem: _Problem, seed: np.ndarray, iterations: int = 25) -> np.ndarray | None:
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
        _, out = _evaluate(problem.model, x, problem.slope, problem.speed)
        violated = out[7:10] < -1e-12
        if not np.any(violated & ~active):
            return x
        active = active | violated
    return None


def _chord(
    problem: _Problem,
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
            status, out = _evaluate(problem.model, trial, problem.slope, problem.speed)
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


def solve_gait(
    model: DualSlipModel,
    speed: float,
    slope: float,
    seed: GaitParameters,
    settings: OptimiserSettings = OptimiserSettings(),
    step_time: float | None = None,
) -> GaitSolution:
    """Find the periodic gait at ``speed`` (m/s) on ``slope`` (rad) from ``seed``; raise GaitNotFound.

    With ``step_time`` (s) the step duration is an added equality, ``t_END = step_time``: the
    member of the gait family with that duration.
    """
    if step_time is not None and not (math.isfinite(step_time) and step_time > 0.0):
        raise ParameterError(f"step_time must be a positive number of seconds, got {step_time!r}")
    x0 = np.clip(seed.as_array(), settings.lower, settings.upper)
    problem = _Problem(model, speed, slope, x0, settings, step_time)
    if step_time is not None:
        # Predictor: damped minimum-norm Gauss-Newton steps from the seed onto the new duration, with
        # the seed's active inequalities held; SLSQP then starts on (or next to) the family.
        predicted = _predict(problem, x0)
        if predicted is not None:
            x0 = predicted
        elif settings.predictor_only:
            raise GaitNotFound(
                f"speed {speed:.3f} m/s, slope {math.degrees(slope):+.3f} deg: no gait with step duration "
                f"{step_time:.4f} s next to the seed (the predictor found no descent)"
            )
    res = minimize(
        problem.objective,
        x0,
        jac=True,
        method="SLSQP",
        bounds=list(zip(settings.lower, settings.upper)),
        constraints=[
            {"type": "eq", "fun": problem.eq, "jac": problem.eq_jac},
            {"type": "ineq", "fun": problem.ineq, "jac": problem.ineq_jac},
        ],
        options={"maxiter": settings.max_iterations, "ftol": settings.ftol},
    )
    x = _polish(problem, np.asarray(res.x, dtype=float))
    return _verify(model, speed, slope, x, problem, int(res.nit), str(res.message))


def _verify(
    model: DualSlipModel, speed: float, slope: float, x: np.ndarray, problem: _Problem, nit: int, message: str
) -> GaitSolution:
    s = problem.s
    status, val = _evaluate(model, x, slope, speed)
    step = simulate_step(model, x, slope)
    where = f"speed {speed:.3f} m/s, slope {math.degrees(slope):+.3f} deg"
    if status != K.OK:
        raise GaitNotFound(f"{where}: {step.status.reason} (optimiser: {message})")
    residual = float(np.max(np.abs(val[1:7])))
    if not residual < s.residual_tolerance:
        raise GaitNotFound(f"{where}: periodicity residual {residual:.2e} (optimiser: {message})")
    if np.min(val[7:10]) < -s.inequality_tolerance:
        raise GaitNotFound(
            f"{where}: a leg is longer than its free length at MS/TD/LO ({np.min(val[7:10]):.2e})"
        )
    if problem.step_time is not None and not abs(val[10] - problem.step_time) < s.residual_tolerance:
        raise GaitNotFound(f"{where}: step duration {val[10]:.6f} s, asked {problem.step_time:.6f} s")
    if step.min_normal_grf_margin < -s.grf_tolerance:
        raise GaitNotFound(
            f"{where}: negative normal GRF (a leg in tension by {-step.min_normal_grf_margin:.2e} m)"
        )
    tb, _ = problem.tie_break(x)
    return GaitSolution(
        speed=speed,
        slope=slope,
        params=GaitParameters.from_array(x),
        step=step,
        cost=float(val[0]),
        tie_break_value=tb,
        residual_eq=val[1:7].copy(),
        residual_ineq=val[7:10].copy(),
        iterations=nit,
    )


@dataclass(frozen=True)
class PassiveSeed:
    """The passive (traditional dual-SLIP) level gait chosen as seed at one speed, or why there is none."""

    speed: float
    params: GaitParameters | None
    step_time_target: float
    problem: str = ""

    @property
    def valid(self) -> bool:
        return self.params is not None and not self.problem


def passive_seed(model: DualSlipModel, speed: float) -> PassiveSeed:
    """The passive level gait at ``speed`` whose step time matches the human walk ratio, or the nearest one.

    Passive gaits at one speed form a one-parameter family (energy is conserved, so one periodicity
    condition is implied by the others); the walk ratio fixes the member. All lengths equal the
    nominal free length, betas are zero and ``x_i = 0`` by symmetry. A member with its mid-stance
    height above the free length (a pulling leg) is not a valid seed: ``problem`` says so.

    A stiff leg has no passive gait of the walk ratio's step time (k L / (m g) = 34: none at 1.0-1.4 m/s,
    while 10 % shorter steps exist), so where none is *found* the step times of
    :data:`SEED_STEP_TIME_FACTORS` are tried in turn and the first found is the seed. Where one is found
    but pulls, that answer stands (the caller seeds from a neighbouring speed).
    """
    walk_ratio_time = math.sqrt(60.0 * WALK_RATIO * model.nominal_length * speed) / speed  # W scales with L
    for factor in SEED_STEP_TIME_FACTORS:
        seed = _passive_gait(model, speed, walk_ratio_time * factor)
        if seed.params is not None:
            return seed
    lo, hi = min(SEED_STEP_TIME_FACTORS), max(SEED_STEP_TIME_FACTORS)
    return PassiveSeed(
        speed,
        None,
        walk_ratio_time,
        f"no passive gait with step time {lo * walk_ratio_time:.3f}-{hi * walk_ratio_time:.3f} s found",
    )


def _passive_gait(model: DualSlipModel, speed: float, target: float) -> PassiveSeed:
    """The passive level gait at ``speed`` with step time ``target``: valid, pulling, or none found."""
    length = model.nominal_length

    def residuals(z: np.ndarray) -> np.ndarray:
        gait = GaitParameters.passive(z[0], z[1], z[2], length)
        st, val = _evaluate(model, gait.as_array(), 0.0, speed)
        if st != K.OK:
            return np.full(5, 1.0)
        step = simulate_step(model, gait, 0.0)
        return np.array([val[1], val[2], val[3], val[4], (step.t_end - target) / target])

    best: np.ndarray | None = None
    best_norm = np.inf
    for alpha_deg in (68.0, 64.0, 72.0, 60.0):
        guess = np.array([0.98 * length, 0.9 * speed, math.radians(alpha_deg)])
        sol = least_squares(
            residuals,
            guess,
            bounds=([0.8 * length, 0.2, 0.7], [1.3 * length, 3.0, 1.55]),
            xtol=1e-15,
            ftol=1e-15,
        )
        norm = float(np.max(np.abs(sol.fun)))
        if norm < best_norm:
            best, best_norm = sol.x, norm
        if norm < 1e-10:
            break
    if best is None or best_norm > 1e-8:
        return PassiveSeed(speed, None, target, f"no passive gait with step time {target:.3f} s found")
    gait = GaitParameters.passive(best[0], best[1], best[2], length)
    if math.hypot(gait.x_i, gait.y_i) > length:
        return PassiveSeed(
            speed,
            gait,
            target,
            f"the passive gait's mid-stance height {gait.y_i:.4f} m exceeds the free length {length:.3f} m "
            "(a leg in tension)",
        )
    return PassiveSeed(speed, gait, target)
