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
from dualslip_ros.model.gait_problem import PARAM_SCALE, GaitProblem, evaluate
from dualslip_ros.model.gait_projection import polish, predict

__all__ = [
    "PARAM_SCALE",
    "SEED_STEP_TIME_FACTORS",
    "TIE_BREAKS",
    "WALK_RATIO",
    "GaitSolution",
    "OptimiserSettings",
    "PassiveSeed",
    "passive_seed",
    "solve_gait",
]

TIE_BREAKS = ("warm-start", "neighbour", "effort")

# Walk ratio of healthy adults, step length over cadence: about 0.0065 m per (step/min)
# (Sekiya & Nagasaki). It picks the passive seed out of the one-parameter family of passive gaits
# that every speed has: step time = sqrt(60 W / v).
WALK_RATIO = 0.0065
# Step times (fractions of the walk ratio's) tried in turn for a passive seed where none of the walk ratio's
# step time exists: nearest first, shorter before longer (stiff legs walk with short steps).
SEED_STEP_TIME_FACTORS = (1.0, 0.95, 1.05, 0.9, 1.1, 0.85, 1.15, 0.8, 1.2, 0.75, 0.7)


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
    problem = GaitProblem(model, speed=speed, slope=slope, seed=x0, settings=settings, step_time=step_time)
    if step_time is not None:
        # Predictor: damped minimum-norm Gauss-Newton steps from the seed onto the new duration, with
        # the seed's active inequalities held; SLSQP then starts on (or next to) the family.
        predicted = predict(problem, x0)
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
    x = polish(problem, np.asarray(res.x, dtype=float))
    return _verify(problem, x, nit=int(res.nit), message=str(res.message))


def _verify(problem: GaitProblem, x: np.ndarray, *, nit: int, message: str) -> GaitSolution:
    """``x`` as the solution of ``problem`` after ``nit`` SLSQP iterations (its ``message``): simulated again
    and checked against the settings' tolerances; raises GaitNotFound naming what fails."""
    model, speed, slope = problem.model, problem.speed, problem.slope
    s = problem.s
    status, val = evaluate(model, x, slope, speed)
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
        st, val = evaluate(model, gait.as_array(), 0.0, speed)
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
