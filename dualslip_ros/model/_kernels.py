"""Compiled inner loops of the step simulation (numba). Private: use :mod:`dualslip_ros.model.dual_slip`.

One step of the actuated dual-SLIP model (paper, Eqs 1-13) is integrated phase by phase with the
classical fourth-order Runge-Kutta method at a fixed step ``h``.  A phase ends at the root of its
event function ``g``: when ``g`` changes sign over a step of length ``h`` from state ``s0``, the
partial step length ``sigma`` with ``g(RK4(s0, sigma)) = 0`` is polished by safeguarded Newton
iterations, so the state at the event is itself an RK4 step and is smooth in the gait parameters
(what finite-difference gradients need).

Array layouts (shared with :mod:`dualslip_ros.model.dual_slip`, which names them):

``gait`` (11): x_i, y_i, xdot_i, free_length_ms, free_length_td, length_td, free_length_lo,
length_lo, beta_a, beta_b, touchdown_angle (rad).

``consts`` (4): mass, stiffness, gravity, slope (rad).

``result`` (RESULT_SIZE): status, t_td, t_lo, t_end, state at TD (x, y, xdot, ydot), state at LO,
state at END, d, min(l_A - |r_A|) over leg A's stance, min(l_B - |r_B|) over leg B's stance.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Status codes (mirrored by model.StepStatus).
OK = 0
NO_TOUCHDOWN = 1
NO_LIFTOFF = 2
NO_MIDSTANCE = 3
TOUCHDOWN_AT_START = 4
FLIGHT = 5
FELL = 6
INVALID_INPUT = 7

SS_A = 0
DS = 1
SS_B = 2

RESULT_SIZE = 19
N_EVAL = 11  # cost, 6 equalities, 3 inequalities, the step duration t_END


@njit(cache=True, inline="always")
def _accel(phase, t, x, y, m, k, g, sin_t, cos_t, l_ms, beta_a, l_td, beta_b, t_td, d):
    """CoM acceleration in the ground frame: Eqs 1-2 (SS_A), 6-7 (DS), 12-13 (SS_B)."""
    ax = -g * sin_t
    ay = -g * cos_t
    if phase != SS_B:
        r_a = math.sqrt(x * x + y * y)
        p = k * ((l_ms + beta_a * t) / r_a - 1.0)  # Eq 3 with Eq 4
        ax += p * x / m
        ay += p * y / m
    if phase != SS_A:
        dx = d - x
        r_b = math.sqrt(dx * dx + y * y)
        q = k * ((l_td + beta_b * (t - t_td)) / r_b - 1.0)  # Eq 8 with Eq 9
        ax -= q * dx / m
        ay += q * y / m
    return ax, ay


@njit(cache=True)
def _rk4(phase, t, x, y, vx, vy, h, m, k, g, sn, cs, l_ms, beta_a, l_td, beta_b, t_td, d):
    """One classical RK4 step of the planar point-mass dynamics in ``phase``."""
    a1x, a1y = _accel(phase, t, x, y, m, k, g, sn, cs, l_ms, beta_a, l_td, beta_b, t_td, d)
    hh = 0.5 * h
    x2 = x + hh * vx
    y2 = y + hh * vy
    v2x = vx + hh * a1x
    v2y = vy + hh * a1y
    a2x, a2y = _accel(phase, t + hh, x2, y2, m, k, g, sn, cs, l_ms, beta_a, l_td, beta_b, t_td, d)
    x3 = x + hh * v2x
    y3 = y + hh * v2y
    v3x = vx + hh * a2x
    v3y = vy + hh * a2y
    a3x, a3y = _accel(phase, t + hh, x3, y3, m, k, g, sn, cs, l_ms, beta_a, l_td, beta_b, t_td, d)
    x4 = x + h * v3x
    y4 = y + h * v3y
    v4x = vx + h * a3x
    v4y = vy + h * a3y
    a4x, a4y = _accel(phase, t + h, x4, y4, m, k, g, sn, cs, l_ms, beta_a, l_td, beta_b, t_td, d)
    h6 = h / 6.0
    return (
        x + h6 * (vx + 2.0 * v2x + 2.0 * v3x + v4x),
        y + h6 * (vy + 2.0 * v2y + 2.0 * v3y + v4y),
        vx + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
        vy + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
    )


@njit(cache=True, inline="always")
def _event(kind, x, y, vx, vy, ay, level):
    """Event function and its time derivative. kind 0: y - level (touchdown, Eq 5);
    1: |r_A| - level (lift-off, Eq 11); 2: ydot (mid-stance)."""
    if kind == 0:
        return y - level, vy
    if kind == 1:
        r = math.sqrt(x * x + y * y)
        return r - level, (x * vx + y * vy) / r
    return vy, ay


@njit(cache=True)
def _locate(kind, level, phase, t0, x, y, vx, vy, h, g0, g1, m, k, g, sn, cs, lms, ba, ltd, bb, ttd, d):
    """Partial step ``sigma`` in (0, h] at which the event function of ``kind`` vanishes."""
    lo = 0.0
    hi = h
    sigma = h * g0 / (g0 - g1)
    for _ in range(30):
        s = _rk4(phase, t0, x, y, vx, vy, sigma, m, k, g, sn, cs, lms, ba, ltd, bb, ttd, d)
        _, ay = _accel(phase, t0 + sigma, s[0], s[1], m, k, g, sn, cs, lms, ba, ltd, bb, ttd, d)
        gv, dg = _event(kind, s[0], s[1], s[2], s[3], ay, level)
        if (gv > 0.0) == (g0 > 0.0):
            lo = sigma
        else:
            hi = sigma
        step = gv / dg if dg != 0.0 else 0.0
        new = sigma - step
        if not (lo < new < hi) or dg == 0.0:
            new = 0.5 * (lo + hi)
        if abs(new - sigma) < 1e-15:
            sigma = new
            break
        sigma = new
    return sigma


@njit(cache=True)
def simulate_events(gait, consts, h, t_max):
    """Integrate one step; return the ``result`` array described in the module docstring."""
    out = np.full(RESULT_SIZE, np.nan)
    for i in range(11):
        if not math.isfinite(gait[i]):
            out[0] = INVALID_INPUT
            return out
    m, k, g, theta = consts[0], consts[1], consts[2], consts[3]
    sn = math.sin(theta)
    cs = math.cos(theta)
    x, y, vx, vy = gait[0], gait[1], gait[2], 0.0
    lms, ltd_free, ltd, llo = gait[3], gait[4], gait[5], gait[7]
    ba, bb, alpha = gait[8], gait[9], gait[10]
    y_td = ltd * math.sin(alpha)
    if y <= y_td or y <= 0.0 or h <= 0.0:
        out[0] = TOUCHDOWN_AT_START
        return out
    margin_a = lms - math.sqrt(x * x + y * y)
    margin_b = np.inf
    t = 0.0
    # --- single support A until touchdown of B (Eq 5) ---
    ttd = 0.0
    d = 0.0
    g_prev = y - y_td
    while True:
        if t > t_max:
            out[0] = NO_TOUCHDOWN
            return out
        s = _rk4(SS_A, t, x, y, vx, vy, h, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
        g_new = s[1] - y_td
        if g_new <= 0.0:
            sig = _locate(0, y_td, SS_A, t, x, y, vx, vy, h, g_prev, g_new,
                          m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            s = _rk4(SS_A, t, x, y, vx, vy, sig, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            t += sig
            x, y, vx, vy = s[0], s[1], s[2], s[3]
            y = y_td  # the root, to rounding
            break
        t += h
        x, y, vx, vy = s[0], s[1], s[2], s[3]
        if y <= 0.0 or not math.isfinite(x + y + vx + vy):
            out[0] = FELL
            return out
        margin_a = min(margin_a, lms + ba * t - math.sqrt(x * x + y * y))
        g_prev = g_new
    ttd = t
    d = x + ltd * math.cos(alpha)  # Eq 10
    out[1] = t
    out[4], out[5], out[6], out[7] = x, y, vx, vy
    margin_a = min(margin_a, lms + ba * t - math.sqrt(x * x + y * y))
    margin_b = ltd_free - ltd
    if math.sqrt(x * x + y * y) >= llo:
        out[0] = FLIGHT
        return out
    # --- double support until lift-off of A (Eq 11) ---
    g_prev = math.sqrt(x * x + y * y) - llo
    while True:
        if t > t_max:
            out[0] = NO_LIFTOFF
            return out
        s = _rk4(DS, t, x, y, vx, vy, h, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
        g_new = math.sqrt(s[0] * s[0] + s[1] * s[1]) - llo
        if g_new >= 0.0:
            sig = _locate(1, llo, DS, t, x, y, vx, vy, h, g_prev, g_new,
                          m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            s = _rk4(DS, t, x, y, vx, vy, sig, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            t += sig
            x, y, vx, vy = s[0], s[1], s[2], s[3]
            break
        t += h
        x, y, vx, vy = s[0], s[1], s[2], s[3]
        if y <= 0.0 or not math.isfinite(x + y + vx + vy):
            out[0] = FELL
            return out
        margin_a = min(margin_a, lms + ba * t - math.sqrt(x * x + y * y))
        dx = d - x
        margin_b = min(margin_b, ltd_free + bb * (t - ttd) - math.sqrt(dx * dx + y * y))
        g_prev = g_new
    out[2] = t
    out[8], out[9], out[10], out[11] = x, y, vx, vy
    margin_a = min(margin_a, lms + ba * t - llo)
    # --- single support B until mid-stance (ydot crosses zero downwards) ---
    g_prev = vy
    while True:
        if t > t_max:
            out[0] = NO_MIDSTANCE
            return out
        s = _rk4(SS_B, t, x, y, vx, vy, h, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
        g_new = s[3]
        if g_prev > 0.0 and g_new <= 0.0:
            sig = _locate(2, 0.0, SS_B, t, x, y, vx, vy, h, g_prev, g_new,
                          m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            s = _rk4(SS_B, t, x, y, vx, vy, sig, m, k, g, sn, cs, lms, ba, ltd_free, bb, ttd, d)
            t += sig
            x, y, vx, vy = s[0], s[1], s[2], s[3]
            break
        t += h
        x, y, vx, vy = s[0], s[1], s[2], s[3]
        if y <= 0.0 or not math.isfinite(x + y + vx + vy):
            out[0] = FELL
            return out
        dx = d - x
        margin_b = min(margin_b, ltd_free + bb * (t - ttd) - math.sqrt(dx * dx + y * y))
        g_prev = g_new
    dx = d - x
    margin_b = min(margin_b, ltd_free + bb * (t - ttd) - math.sqrt(dx * dx + y * y))
    out[0] = OK
    out[3] = t
    out[12], out[13], out[14], out[15] = x, y, vx, vy
    out[16] = d
    out[17] = margin_a
    out[18] = margin_b
    return out


@njit(cache=True)
def evaluate(gait, consts, speed, h, t_max, out):
    """Fill ``out`` (N_EVAL) with the optimisation problem at ``gait``; return the step status.

    out[0] = f (Eq 16); out[1:7] = equalities (periodicity, Eqs 14-15), zero at a gait;
    out[7:10] = inequalities (free minus actual length at MS, TD, LO), >= 0 when feasible;
    out[10] = t_END, the step duration (constrained to a member's duration in the gait family).
    """
    r = simulate_events(gait, consts, h, t_max)
    status = int(r[0])
    x_i, y_i, xd_i = gait[0], gait[1], gait[2]
    lms, ltd_f, ltd, llo_f, llo, ba, bb = gait[3], gait[4], gait[5], gait[6], gait[7], gait[8], gait[9]
    out[0] = (ltd_f - ltd) + (llo_f - llo)
    out[7] = lms - math.sqrt(x_i * x_i + y_i * y_i)
    out[8] = ltd_f - ltd
    out[9] = llo_f - llo
    if status != OK:
        # Keep the optimiser's arithmetic finite: a failed step is a large, smooth-free residual.
        for i in range(1, 7):
            out[i] = 1.0
        out[10] = t_max
        return status
    t_td, t_lo, t_end, d = r[1], r[2], r[3], r[16]
    out[1] = r[13] - y_i  # y_f = y_i
    out[2] = (r[12] - x_i) - d  # d = x_f - x_i
    out[3] = r[14] - xd_i  # xdot_f = xdot_i
    out[4] = d / t_end - speed  # d / t_END = xdot_avg
    out[5] = lms + ba * t_lo - llo_f  # Eq 14
    out[6] = ltd_f + bb * (t_end - t_td) - lms  # Eq 15
    out[10] = t_end
    return status


@njit(cache=True)
def evaluate_fd(gait, consts, speed, h, t_max, steps, jac):
    """Forward-difference Jacobian of :func:`evaluate` (rows: N_EVAL outputs, columns: 11)."""
    base = np.empty(N_EVAL)
    st = evaluate(gait, consts, speed, h, t_max, base)
    pert = gait.copy()
    col = np.empty(N_EVAL)
    for j in range(11):
        pert[j] = gait[j] + steps[j]
        evaluate(pert, consts, speed, h, t_max, col)
        for i in range(N_EVAL):
            jac[i, j] = (col[i] - base[i]) / steps[j]
        pert[j] = gait[j]
    return st, base


@njit(cache=True)
def dense_states(gait, consts, t_td, t_lo, t_end, d, n_per_phase, h_max):
    """States sampled uniformly in time within each phase, both ends included.

    Returns an array (sum(n_per_phase), 5): t, x, y, xdot, ydot. The first sample of a phase
    repeats the last of the previous one (same instant; the forces differ across the event).
    """
    m, k, g, theta = consts[0], consts[1], consts[2], consts[3]
    sn = math.sin(theta)
    cs = math.cos(theta)
    lms, ltd_free, ba, bb = gait[3], gait[4], gait[8], gait[9]
    total = n_per_phase[0] + n_per_phase[1] + n_per_phase[2]
    out = np.empty((total, 5))
    x, y, vx, vy = gait[0], gait[1], gait[2], 0.0
    bounds = (0.0, t_td, t_lo, t_end)
    row = 0
    for phase in range(3):
        n = n_per_phase[phase]
        ta = bounds[phase]
        tb = bounds[phase + 1]
        dt = (tb - ta) / (n - 1)
        sub = max(1, math.ceil(dt / h_max))
        hs = dt / sub
        t = ta
        out[row, 0], out[row, 1], out[row, 2], out[row, 3], out[row, 4] = t, x, y, vx, vy
        row += 1
        for j in range(1, n):
            for _ in range(sub):
                s = _rk4(phase, t, x, y, vx, vy, hs, m, k, g, sn, cs, lms, ba, ltd_free, bb, t_td, d)
                x, y, vx, vy = s[0], s[1], s[2], s[3]
                t += hs
            t = ta + j * dt
            out[row, 0], out[row, 1], out[row, 2], out[row, 3], out[row, 4] = t, x, y, vx, vy
            row += 1
    return out
