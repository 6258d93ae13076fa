"""The straightforward transcription of the paper's method, kept as the benchmark's baseline.

MATLAB's ``ode45`` + ``fmincon`` become scipy's ``solve_ivp`` (adaptive Dormand-Prince with terminal
event location at tight tolerance) and ``minimize(method="SLSQP")`` with its own finite-difference
gradients, one full simulation per parameter per gradient. Same equations (Eqs 1-16) and the same
event definitions as :mod:`dualslip_ros.model.dual_slip`; nothing is shared with the fast path except the
parameter layout, so the two are an independent check of each other.

Beyond the paper, for walks that are other members of the gait family or another walker than the
model (the accuracy evaluation):

* ``step_time``: a seventh equality ``t_END = step_time`` picks a member of the family of
  zero-cost gaits at one (speed, slope) by its step duration;
* ``damping``: a viscous leg, leg force along the leg ``F = max(0, k (l - |r|) - c d|r|/dt)``
  (the damper cannot pull the foot off the ground), which the paper's model does not have;
* :func:`passive_seed` finds a passive level gait of a chosen step time with this integrator;
* :func:`sample_step` samples a solved step's CoM and leg forces at given times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, minimize

from dualslip_ros.errors import GaitNotFound
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters
from dualslip_ros.model.optimiser import OptimiserSettings

RTOL = 1e-11
ATOL = 1e-12


def _leg_force(k: float, c: float, free: float, rx: float, ry: float, vx: float, vy: float) -> float:
    """Leg force magnitude per unit leg vector: ``F / |r|`` with ``F = k (l - r) - c rdot``, clamped at 0."""
    r = math.hypot(rx, ry)
    force = k * (free - r)
    if c:
        force = max(0.0, force - c * (rx * vx + ry * vy) / r)
    return force / r


def _rhs(model: DualSlipModel, slope: float, p: np.ndarray, phase: int, t_td: float, d: float, c: float = 0.0):
    m, k, g = model.mass, model.stiffness, model.gravity
    sn, cs = math.sin(slope), math.cos(slope)

    def f(t: float, s: np.ndarray) -> list[float]:
        x, y, vx, vy = s
        ax, ay = -g * sn, -g * cs
        if phase != 2:
            force = _leg_force(k, c, p[3] + p[8] * t, x, y, vx, vy)  # Eqs 3-4
            ax += force * x / m
            ay += force * y / m
        if phase != 0:
            force = _leg_force(k, c, p[4] + p[9] * (t - t_td), x - d, y, vx, vy)  # Eqs 8-9
            ax += force * (x - d) / m
            ay += force * y / m
        return [vx, vy, ax, ay]

    return f


@dataclass(frozen=True)
class BaselineStep:
    """One simulated step: event times (s), foot B's position ``d`` (m) and the dense solution per phase."""

    t_td: float
    t_lo: float
    t_end: float
    d: float
    state_end: np.ndarray
    phases: tuple  # three scipy OdeSolution objects (single support A, double support, single support B)


def simulate(model: DualSlipModel, p: np.ndarray, slope: float, damping: float = 0.0,
             dense: bool = False) -> BaselineStep:
    """One step from mid-stance A to mid-stance B; raises GaitNotFound when an event is missing."""
    y_td = p[5] * math.sin(p[10])

    def touchdown(t: float, s: np.ndarray) -> float:
        return s[1] - y_td  # Eq 5

    def liftoff(t: float, s: np.ndarray) -> float:
        return math.hypot(s[0], s[1]) - p[7]  # Eq 11

    def midstance(t: float, s: np.ndarray) -> float:
        return s[3]

    touchdown.terminal, touchdown.direction = True, -1  # type: ignore[attr-defined]
    liftoff.terminal, liftoff.direction = True, 1  # type: ignore[attr-defined]
    midstance.terminal, midstance.direction = True, -1  # type: ignore[attr-defined]
    opts = {"method": "RK45", "rtol": RTOL, "atol": ATOL, "dense_output": dense}
    s0 = np.array([p[0], p[1], p[2], 0.0])
    a = solve_ivp(_rhs(model, slope, p, 0, 0.0, 0.0, damping), (0.0, model.t_max), s0, events=touchdown, **opts)
    if not a.t_events[0].size:
        raise GaitNotFound("no touchdown")
    t_td, s_td = float(a.t_events[0][0]), a.y_events[0][0]
    d = s_td[0] + p[5] * math.cos(p[10])  # Eq 10
    b = solve_ivp(_rhs(model, slope, p, 1, t_td, d, damping), (t_td, model.t_max), s_td, events=liftoff, **opts)
    if not b.t_events[0].size:
        raise GaitNotFound("no lift-off")
    t_lo, s_lo = float(b.t_events[0][0]), b.y_events[0][0]
    c = solve_ivp(_rhs(model, slope, p, 2, t_td, d, damping), (t_lo, model.t_max), s_lo, events=midstance, **opts)
    if not c.t_events[0].size:
        raise GaitNotFound("no mid-stance")
    return BaselineStep(t_td, t_lo, float(c.t_events[0][0]), d, c.y_events[0][0], (a.sol, b.sol, c.sol))


def simulate_events(model: DualSlipModel, p: np.ndarray, slope: float,
                    damping: float = 0.0) -> tuple[float, float, float, float, np.ndarray]:
    """t_TD, t_LO, t_END, d and the final state; raises GaitNotFound when an event is missing."""
    st = simulate(model, p, slope, damping)
    return st.t_td, st.t_lo, st.t_end, st.d, st.state_end


def constraints(model: DualSlipModel, p: np.ndarray, slope: float, speed: float,
                step_time: float | None = None, damping: float = 0.0) -> np.ndarray:
    """The six equalities of :mod:`dualslip_ros.model.optimiser` (plus ``t_END - step_time``), large on failure."""
    n = 6 if step_time is None else 7
    try:
        t_td, t_lo, t_end, d, s = simulate_events(model, p, slope, damping)
    except GaitNotFound:
        return np.ones(n)
    out = [s[1] - p[1], (s[0] - p[0]) - d, s[2] - p[2], d / t_end - speed,
           p[3] + p[8] * t_lo - p[6], p[4] + p[9] * (t_end - t_td) - p[3]]
    if step_time is not None:
        out.append(t_end - step_time)
    return np.array(out)


def solve_gait(
    model: DualSlipModel, speed: float, slope: float, seed: GaitParameters,
    settings: OptimiserSettings | None = None, step_time: float | None = None, damping: float = 0.0,
) -> tuple[GaitParameters, int]:
    """SLSQP with scipy's finite differences on the paper's cost (Eq 16); returns params, evaluations."""
    settings = settings or OptimiserSettings()
    x0 = np.clip(seed.as_array(), settings.lower, settings.upper)
    count = [0]

    def eq(x: np.ndarray) -> np.ndarray:
        count[0] += 1
        return constraints(model, x, slope, speed, step_time, damping)

    def ineq(x: np.ndarray) -> np.ndarray:
        return np.array([x[3] - math.hypot(x[0], x[1]), x[4] - x[5], x[6] - x[7]])

    res = minimize(
        lambda x: (x[4] - x[5]) + (x[6] - x[7]), x0, method="SLSQP",
        bounds=list(zip(settings.lower, settings.upper)),
        constraints=[{"type": "eq", "fun": eq}, {"type": "ineq", "fun": ineq}],
        options={"maxiter": settings.max_iterations, "ftol": settings.ftol},
    )
    residual = float(np.max(np.abs(constraints(model, res.x, slope, speed, step_time, damping))))
    if not residual < 1e-6:
        raise GaitNotFound(f"baseline: residual {residual:.1e} ({res.message})")
    if not float(np.min(ineq(res.x))) > -1e-7:
        raise GaitNotFound("baseline: a leg longer than its free length")
    return GaitParameters.from_array(res.x), count[0]


def passive_seed(model: DualSlipModel, speed: float, step_time: float) -> GaitParameters:
    """The passive level gait (all lengths ``L0``, no actuation) at ``speed`` with step duration ``step_time``.

    Solved with this module's integrator by least squares on the periodicity conditions and the
    step time, from a few touchdown angles; raises GaitNotFound when none converges.
    """
    length = model.nominal_length

    def residuals(z: np.ndarray) -> np.ndarray:
        gait = GaitParameters.passive(z[0], z[1], z[2], length).as_array()
        c = constraints(model, gait, 0.0, speed, step_time)
        return np.array([c[0], c[1] / length, c[2], c[3], c[6] / step_time])

    best, best_norm = None, math.inf
    for alpha_deg in (68.0, 64.0, 72.0):
        guess = np.array([0.98 * length, 0.9 * speed, math.radians(alpha_deg)])
        sol = least_squares(residuals, guess, bounds=([0.8 * length, 0.2, 0.7], [1.3 * length, 3.0, 1.55]),
                            xtol=1e-12, ftol=1e-12)
        norm = float(np.max(np.abs(sol.fun)))
        if norm < best_norm:
            best, best_norm = sol.x, norm
        if norm < 1e-8:
            break
    if best is None or best_norm > 1e-6:
        raise GaitNotFound(f"baseline: no passive gait at {speed:.3f} m/s with step time {step_time:.3f} s")
    return GaitParameters.passive(best[0], best[1], best[2], length)


def sample_step(model: DualSlipModel, p: np.ndarray, slope: float, local: np.ndarray,
                damping: float = 0.0) -> tuple[BaselineStep, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The step of gait ``p`` and, at local times ``local`` (s, 0 = mid-stance A), the ground-frame CoM
    position (relative to foot A) and velocity and the forces of legs A and B on the body (N), each (n, 2)."""
    st = simulate(model, p, slope, damping, dense=True)
    local = np.asarray(local, dtype=float)
    pos = np.empty((local.size, 2))
    vel = np.empty((local.size, 2))
    fa = np.zeros((local.size, 2))
    fb = np.zeros((local.size, 2))
    k = model.stiffness
    phase_of = np.searchsorted(np.array([st.t_td, st.t_lo]), local, side="right")
    for i, tau in enumerate(local):
        ph = int(phase_of[i])
        x, y, vx, vy = st.phases[ph](min(max(tau, 0.0), st.t_end))
        pos[i], vel[i] = (x, y), (vx, vy)
        if ph != 2:
            f = _leg_force(k, damping, p[3] + p[8] * tau, x, y, vx, vy)
            fa[i] = (f * x, f * y)
        if ph != 0:
            f = _leg_force(k, damping, p[4] + p[9] * (tau - st.t_td), x - st.d, y, vx, vy)
            fb[i] = (f * (x - st.d), f * y)
    return st, pos, vel, fa, fb
