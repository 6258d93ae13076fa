"""The straightforward transcription of the paper's method, kept as the benchmark's baseline.

MATLAB's ``ode45`` + ``fmincon`` become scipy's ``solve_ivp`` (adaptive Dormand-Prince with terminal
event location at tight tolerance) and ``minimize(method="SLSQP")`` with its own finite-difference
gradients, one full simulation per parameter per gradient. Same equations (Eqs 1-16) and the same
event definitions as :mod:`dualslip_ros.model.dual_slip`; nothing is shared with the fast path except the
parameter layout, so the two are an independent check of each other.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from dualslip_ros.errors import GaitNotFound
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters
from dualslip_ros.model.optimiser import OptimiserSettings

RTOL = 1e-11
ATOL = 1e-12


def _rhs(model: DualSlipModel, slope: float, p: np.ndarray, phase: int, t_td: float, d: float):
    m, k, g = model.mass, model.stiffness, model.gravity
    sn, cs = math.sin(slope), math.cos(slope)

    def f(t: float, s: np.ndarray) -> list[float]:
        x, y, vx, vy = s
        ax, ay = -g * sn, -g * cs
        if phase != 2:
            r = math.hypot(x, y)
            force = k * ((p[3] + p[8] * t) / r - 1.0)  # Eqs 3-4
            ax += force * x / m
            ay += force * y / m
        if phase != 0:
            r = math.hypot(d - x, y)
            force = k * ((p[4] + p[9] * (t - t_td)) / r - 1.0)  # Eqs 8-9
            ax -= force * (d - x) / m
            ay += force * y / m
        return [vx, vy, ax, ay]

    return f


def simulate_events(model: DualSlipModel, p: np.ndarray, slope: float) -> tuple[float, float, float, float, np.ndarray]:
    """t_TD, t_LO, t_END, d and the final state; raises GaitNotFound when an event is missing."""
    y_td = p[5] * math.sin(p[10])

    def touchdown(t: float, s: np.ndarray) -> float:
        return s[1] - y_td  # Eq 5

    def liftoff(t: float, s: np.ndarray) -> float:
        return math.hypot(s[0], s[1]) - p[7]  # Eq 11

    def midstance(t: float, s: np.ndarray) -> float:
        return s[3]

    touchdown.terminal, touchdown.direction = True, -1
    liftoff.terminal, liftoff.direction = True, 1
    midstance.terminal, midstance.direction = True, -1
    opts = {"method": "RK45", "rtol": RTOL, "atol": ATOL}
    s0 = np.array([p[0], p[1], p[2], 0.0])
    a = solve_ivp(_rhs(model, slope, p, 0, 0.0, 0.0), (0.0, model.t_max), s0, events=touchdown, **opts)
    if not a.t_events[0].size:
        raise GaitNotFound("no touchdown")
    t_td, s_td = float(a.t_events[0][0]), a.y_events[0][0]
    d = s_td[0] + p[5] * math.cos(p[10])  # Eq 10
    b = solve_ivp(_rhs(model, slope, p, 1, t_td, d), (t_td, model.t_max), s_td, events=liftoff, **opts)
    if not b.t_events[0].size:
        raise GaitNotFound("no lift-off")
    t_lo, s_lo = float(b.t_events[0][0]), b.y_events[0][0]
    c = solve_ivp(_rhs(model, slope, p, 2, t_td, d), (t_lo, model.t_max), s_lo, events=midstance, **opts)
    if not c.t_events[0].size:
        raise GaitNotFound("no mid-stance")
    return t_td, t_lo, float(c.t_events[0][0]), d, c.y_events[0][0]


def constraints(model: DualSlipModel, p: np.ndarray, slope: float, speed: float) -> np.ndarray:
    """The six equalities of :mod:`dualslip_ros.model.optimiser`, large where the step fails."""
    try:
        t_td, t_lo, t_end, d, s = simulate_events(model, p, slope)
    except GaitNotFound:
        return np.ones(6)
    return np.array([
        s[1] - p[1], (s[0] - p[0]) - d, s[2] - p[2], d / t_end - speed,
        p[3] + p[8] * t_lo - p[6], p[4] + p[9] * (t_end - t_td) - p[3],
    ])


def solve_gait(
    model: DualSlipModel, speed: float, slope: float, seed: GaitParameters,
    settings: OptimiserSettings | None = None,
) -> tuple[GaitParameters, int]:
    """SLSQP with scipy's finite differences on the paper's cost (Eq 16); returns params, evaluations."""
    settings = settings or OptimiserSettings()
    x0 = np.clip(seed.as_array(), settings.lower, settings.upper)
    count = [0]

    def eq(x: np.ndarray) -> np.ndarray:
        count[0] += 1
        return constraints(model, x, slope, speed)

    def ineq(x: np.ndarray) -> np.ndarray:
        return np.array([x[3] - math.hypot(x[0], x[1]), x[4] - x[5], x[6] - x[7]])

    res = minimize(
        lambda x: (x[4] - x[5]) + (x[6] - x[7]), x0, method="SLSQP",
        bounds=list(zip(settings.lower, settings.upper)),
        constraints=[{"type": "eq", "fun": eq}, {"type": "ineq", "fun": ineq}],
        options={"maxiter": settings.max_iterations, "ftol": settings.ftol},
    )
    residual = float(np.max(np.abs(constraints(model, res.x, slope, speed))))
    if not residual < 1e-6:
        raise GaitNotFound(f"baseline: residual {residual:.1e} ({res.message})")
    return GaitParameters.from_array(res.x), count[0]
