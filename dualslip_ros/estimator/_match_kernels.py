"""Compiled inner loops of the step matching (numba). Private: use :mod:`dualslip_ros.estimator.matching`.

Each function does one pass of :class:`~dualslip_ros.estimator.matching.TemplateBank`'s per-step work in a
single call, so a step costs a few hundred microseconds instead of the milliseconds that numpy's
per-call overhead takes for the same few thousand small operations:

* :func:`observe`: mid-stance per candidate slope (degree-7 Chebyshev least squares of the world
  CoM velocity over a single-support phase, downward zero of ``ydot_g = -vx sin + vz cos``), the
  bin edges, the bin means of the CoM velocity and both GRFs from their trapezoidal running
  integrals, rotated into each candidate's ground frame, and the sensor-noise variance of each
  feature;
* :func:`chi2_grid`: ``sum_f rho((z_jf - h_ijf)^2 / (s_jf^2 + m_f^2))`` (Huber) over the whole grid, and
  :func:`best_node`, its minimum with the estimator's prior added;
* :func:`solve_cells`: Gauss-Newton on the bilinear residual ``r(u, v) = a + b u + c v + d u v`` of
  several grid cells, through the Gram matrix of ``(a, b, c, d)``.

The array layouts are those of :mod:`dualslip_ros.estimator.matching`: features channel-major
(``xdot, ydot, F_A,x, F_A,y, F_B,x, F_B,y`` by ``3 bins`` each, then the three phase durations).
Inputs must be C-contiguous float64 (the wrappers there make them so), matching the types that
:func:`dualslip_ros.estimator.matching._warm_up` compiles for.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

MS_DEGREE = 7  # single support lasts up to half a second: a cubic misplaces mid-stance by ms
MS_POINTS = 161  # where the fitted velocity is evaluated, evenly on [-1, 1]
N_CHANNELS = 6
_EPS = 1e-4  # s: mid-stance is kept this far inside its single-support phase


def _compiled(**options: object) -> Callable[[Callable[..., object]], Callable[..., object]]:
    """``njit`` with numba's on-disk cache where there is a writable place for it (beside this file, or
    the user's cache directory), else without: a read-only install run by a user without a home then
    compiles at every start (about 4 s) instead of failing to import."""

    def wrap(function: Callable[..., object]) -> Callable[..., object]:
        try:
            return njit(cache=True, **options)(function)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available for file ..."
            return njit(**options)(function)

    return wrap


@_compiled()
def _count_below(t: np.ndarray, x: float, inclusive: bool) -> int:
    """Number of ``t`` below ``x`` (``<= x`` when inclusive): np.searchsorted left / right."""
    lo, hi = 0, t.size
    while lo < hi:
        mid = (lo + hi) // 2
        if t[mid] < x or (inclusive and t[mid] == x):
            lo = mid + 1
        else:
            hi = mid
    return lo


@_compiled()
def _locate(t: np.ndarray, x: float, hint: int) -> int:
    """``i`` with ``t[i] <= x < t[i + 1]``, clipped to ``[0, t.size - 2]``, searched from ``hint``.

    The callers ask for nearby instants in turn (the same bin edge of the neighbouring candidate
    slope), so walking from the previous answer takes a step or two where bisection takes ten.
    """
    last = t.size - 2
    i = min(max(hint, 0), last)
    while i > 0 and t[i] > x:
        i -= 1
    while i < last and t[i + 1] <= x:
        i += 1
    return i


@_compiled()
def _integral(x: float, t: np.ndarray, v: np.ndarray, cum: np.ndarray, i: int, col: int) -> float:
    """The running integral ``cum`` (of :func:`cumulative`) at ``x``, given ``i = _locate(t, x, ...)``.

    Between samples ``i`` and ``i + 1`` the trapezoidal integral grows linearly at the mean of the
    two samples, so this is ``np.interp(x, t, cum[:, col])`` without a division; constant outside ``t``.
    """
    if x <= t[0]:
        return cum[0, col]
    if x >= t[t.size - 1]:
        return cum[t.size - 1, col]
    return cum[i, col] + (x - t[i]) * 0.5 * (v[i, col] + v[i + 1, col])


@_compiled()
def cumulative(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral of each column of ``v`` (n, k) over ``t``, zero at ``t[0]``."""
    n, k = v.shape
    out = np.zeros((n, k))
    for i in range(1, n):
        h = 0.5 * (t[i] - t[i - 1])
        for c in range(k):
            out[i, c] = out[i - 1, c] + h * (v[i, c] + v[i - 1, c])
    return out


@_compiled()
def _chebyshev(x: float, out: np.ndarray) -> None:
    """``T_0(x) .. T_MS_DEGREE(x)`` by the three-term recurrence."""
    out[0] = 1.0
    out[1] = x
    for d in range(2, MS_DEGREE + 1):
        out[d] = 2.0 * x * out[d - 1] - out[d - 2]


@_compiled()
def midstance(
    t: np.ndarray, v: np.ndarray, t0: float, t1: float, sin_s: np.ndarray, cos_s: np.ndarray, out: np.ndarray
) -> bool:
    """Per candidate slope, the instant in ``[t0, t1]`` where ``ydot_g`` crosses zero downwards.

    Both world velocity components (columns of ``v``) are fitted by least squares with Chebyshev
    polynomials of degree MS_DEGREE on ``x = (t - mid) / half`` (normal equations, solved by
    Cholesky: the basis is well conditioned on [-1, 1]); the fit is evaluated on MS_POINTS points
    and the first downward crossing of ``-vx sin(theta_j) + vz cos(theta_j)`` is interpolated
    linearly. Without a downward crossing the point of smallest ``|ydot_g|`` is used. False when the
    phase holds fewer than ``2 (MS_DEGREE + 1)`` samples.
    """
    nb = MS_DEGREE + 1
    if not t1 > t0:
        return False
    a = _count_below(t, t0, False)
    b = _count_below(t, t1, True)
    if b - a < 2 * nb:
        return False
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    gram = np.zeros((nb, nb))
    rhs = np.zeros((nb, 2))
    basis = np.empty(nb)
    for s in range(a, b):
        _chebyshev((t[s] - mid) / half, basis)
        for p in range(nb):
            rhs[p, 0] += basis[p] * v[s, 0]
            rhs[p, 1] += basis[p] * v[s, 1]
            for q in range(p + 1):
                gram[p, q] += basis[p] * basis[q]
    # Cholesky gram = L L^T in place (lower triangle), then two triangular solves per column.
    for p in range(nb):
        acc = gram[p, p]
        for q in range(p):
            acc -= gram[p, q] * gram[p, q]
        if not acc > 0.0:
            return False
        gram[p, p] = math.sqrt(acc)
        for r in range(p + 1, nb):
            acc = gram[r, p]
            for q in range(p):
                acc -= gram[r, q] * gram[p, q]
            gram[r, p] = acc / gram[p, p]
    coef = np.empty((nb, 2))
    for c in range(2):
        for p in range(nb):
            acc = rhs[p, c]
            for q in range(p):
                acc -= gram[p, q] * coef[q, c]
            coef[p, c] = acc / gram[p, p]
        for p in range(nb - 1, -1, -1):
            acc = coef[p, c]
            for q in range(p + 1, nb):
                acc -= gram[q, p] * coef[q, c]
            coef[p, c] = acc / gram[p, p]
    dx = 2.0 / (MS_POINTS - 1)
    px = np.empty(MS_POINTS)
    pz = np.empty(MS_POINTS)
    for g in range(MS_POINTS):
        _chebyshev(-1.0 + g * dx, basis)
        sx = sz = 0.0
        for p in range(nb):
            sx += basis[p] * coef[p, 0]
            sz += basis[p] * coef[p, 1]
        px[g], pz[g] = sx, sz
    for j in range(sin_s.size):
        s, c = sin_s[j], cos_s[j]
        x_ms = math.nan
        y1 = -s * px[0] + c * pz[0]
        best, best_abs = 0, abs(y1)
        for g in range(MS_POINTS - 1):
            y0 = y1
            y1 = -s * px[g + 1] + c * pz[g + 1]
            if y0 > 0.0 and y1 <= 0.0:
                frac = y0 / (y0 - y1) if y0 != y1 else 0.0
                x_ms = -1.0 + g * dx + frac * dx
                break
            if abs(y1) < best_abs:
                best, best_abs = g + 1, abs(y1)
        if math.isnan(x_ms):
            x_ms = -1.0 + best * dx
        out[j] = mid + half * x_ms
    return True


@_compiled()
def observe(
    ct: np.ndarray,
    cv: np.ndarray,
    ta: np.ndarray,
    fa: np.ndarray,
    tb: np.ndarray,
    fb: np.ndarray,
    lo_b_prev: float,
    td_b: float,
    lo_a: float,
    td_a_next: float,
    sin_s: np.ndarray,
    cos_s: np.ndarray,
    bins: int,
    speed_unit: float,
    weight: float,
    time_unit: float,
    velocity_noise: float,
    grf_noise: float,
    event_time_noise: float,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ok, z, var, ms, mean_v)``: features (nt, nf), their sensor variance, mid-stances (nt, 2), mean velocity.

    The events are the step's ``lo_b_prev, td_b, lo_a, td_a_next``; units and noise are the wearer's
    (speed, weight, time) and the assumed standard deviations (velocity, GRF / body weight, event time).
    Per candidate slope ``j`` the phases are cut at ``ms_a, td_b, lo_a, ms_b`` into ``bins`` equal bins
    each; a bin's mean is the difference of the running integral at its edges over its width, the
    variance of a bin mean is the sample variance over the samples in the bin (at least one), and each
    event time contributes twice its jitter variance to a duration. ``ok`` is False (the arrays
    unfilled) when a mid-stance cannot be found. ``mean_v`` is the world CoM velocity averaged from
    ``ms_a`` to ``ms_b``.
    """
    nt = sin_s.size
    nbins = 3 * bins
    nf = N_CHANNELS * nbins + 3
    z = np.empty((nt, nf))
    var = np.empty((nt, nf))
    ms = np.empty((nt, 2))
    mean_v = np.empty((nt, 2))
    ms_a = np.empty(nt)
    ms_b = np.empty(nt)
    if not midstance(ct, cv, lo_b_prev, td_b, sin_s, cos_s, ms_a):
        return False, z, var, ms, mean_v
    if not midstance(ct, cv, lo_a, td_a_next, sin_s, cos_s, ms_b):
        return False, z, var, ms, mean_v
    inv_speed, inv_weight = 1.0 / speed_unit, 1.0 / weight
    cum_v = cumulative(ct, cv)
    cum_a = cumulative(ta, fa)
    cum_b = cumulative(tb, fb)
    rate_c = (ct.size - 1) / max(ct[ct.size - 1] - ct[0], 1e-9)
    rate_a = (ta.size - 1) / max(ta[ta.size - 1] - ta[0], 1e-9)
    rate_b = (tb.size - 1) / max(tb[tb.size - 1] - tb[0], 1e-9)
    rate_g = min(rate_a, rate_b)
    v_var0 = (velocity_noise / speed_unit) ** 2
    f_var0 = grf_noise**2
    t_var = 2.0 * (event_time_noise / time_unit) ** 2
    edges = np.empty(nbins + 1)
    sums = np.empty((6, nbins + 1))
    hints = np.zeros((3, nbins + 1), dtype=np.int64)
    hint_ms = np.zeros(2, dtype=np.int64)
    for j in range(nt):
        ma = min(ms_a[j], td_b - _EPS)
        mb = max(ms_b[j], lo_a + _EPS)
        ms[j, 0], ms[j, 1] = ma, mb
        for q in range(bins + 1):
            u = q / bins
            edges[q] = ma + (td_b - ma) * u
            if q > 0:
                edges[bins + q] = td_b + (lo_a - td_b) * u
                edges[2 * bins + q] = lo_a + (mb - lo_a) * u
        for e in range(nbins + 1):
            x = edges[e]
            ic = hints[0, e] = _locate(ct, x, hints[0, e])
            ia = hints[1, e] = _locate(ta, x, hints[1, e])
            ib = hints[2, e] = _locate(tb, x, hints[2, e])
            sums[0, e] = _integral(x, ct, cv, cum_v, ic, 0)
            sums[1, e] = _integral(x, ct, cv, cum_v, ic, 1)
            sums[2, e] = _integral(x, ta, fa, cum_a, ia, 0)
            sums[3, e] = _integral(x, ta, fa, cum_a, ia, 1)
            sums[4, e] = _integral(x, tb, fb, cum_b, ib, 0)
            sums[5, e] = _integral(x, tb, fb, cum_b, ib, 1)
        s, c = sin_s[j], cos_s[j]
        for k in range(nbins):
            width = edges[k + 1] - edges[k]
            inv_w = 1.0 / max(width, 1e-12)
            for pair in range(3):
                scale = inv_w * (inv_speed if pair == 0 else inv_weight)
                wx = (sums[2 * pair, k + 1] - sums[2 * pair, k]) * scale
                wz = (sums[2 * pair + 1, k + 1] - sums[2 * pair + 1, k]) * scale
                z[j, (2 * pair) * nbins + k] = wx * c + wz * s
                z[j, (2 * pair + 1) * nbins + k] = -wx * s + wz * c
            v_var = v_var0 / max(width * rate_c, 1.0)
            f_var = f_var0 / max(width * rate_g, 1.0)
            var[j, k] = v_var
            var[j, nbins + k] = v_var
            for ch in range(2, N_CHANNELS):
                var[j, ch * nbins + k] = f_var
        base = N_CHANNELS * nbins
        z[j, base] = (td_b - ma) / time_unit
        z[j, base + 1] = (lo_a - td_b) / time_unit
        z[j, base + 2] = (mb - lo_a) / time_unit
        var[j, base] = var[j, base + 1] = var[j, base + 2] = t_var
        span = max(mb - ma, _EPS)
        ka = hint_ms[0] = _locate(ct, ma, hint_ms[0])
        kb = hint_ms[1] = _locate(ct, mb, hint_ms[1])
        for col in range(2):
            mean_v[j, col] = (_integral(mb, ct, cv, cum_v, kb, col) - _integral(ma, ct, cv, cum_v, ka, col)) / span
    return True, z, var, ms, mean_v


@_compiled(fastmath={"reassoc", "contract"})  # reassociation lets the sum vectorise; no nnan/ninf
def chi2_grid(
    z: np.ndarray, var: np.ndarray, model_var: np.ndarray, features: np.ndarray, feasible: np.ndarray,
    huber: float,
) -> np.ndarray:
    """``chi2`` (ns, nt) of the observation against every cell; inf where infeasible or not finite.

    :func:`chi2_window` over the whole grid.
    """
    return chi2_window(z, var, model_var, features, feasible, huber, 0, features.shape[0], 0, features.shape[1])


@_compiled(fastmath={"reassoc", "contract"})  # reassociation lets the sum vectorise; no nnan/ninf
def chi2_window(
    z: np.ndarray, var: np.ndarray, model_var: np.ndarray, features: np.ndarray, feasible: np.ndarray,
    huber: float, i_lo: int, i_hi: int, j_lo: int, j_hi: int,
) -> np.ndarray:
    """``chi2`` (ns, nt) of the observation against the cells ``i_lo <= i < i_hi``, ``j_lo <= j < j_hi``; inf
    elsewhere, where infeasible or not finite.

    Each feature's ``q = r^2 / (s^2 + m^2)`` counts as Huber's ``rho(q) = q`` for ``q <= c^2`` and
    ``2 c sqrt(q) - c^2`` beyond (``c = huber``; inf: plain least squares), so that a transient no model
    holds (a heel strike) pulls on the match with a bounded force.

    ``features`` may be float32 (half the memory traffic of the largest array of a step; its rounding,
    1e-7 of a feature, is far below the noise); the sums are accumulated in float64.
    """
    ns, nt, nf = features.shape
    c2 = huber * huber
    inv = np.empty((nt, nf))
    for j in range(nt):
        for f in range(nf):
            inv[j, f] = 1.0 / (var[j, f] + model_var[f])
    out = np.full((ns, nt), math.inf)
    for i in range(max(i_lo, 0), min(i_hi, ns)):
        for j in range(max(j_lo, 0), min(j_hi, nt)):
            if not feasible[i, j]:
                out[i, j] = math.inf
                continue
            acc = 0.0
            for f in range(nf):
                r = z[j, f] - np.float64(features[i, j, f])
                q = r * r * inv[j, f]
                acc += q if q <= c2 else 2.0 * huber * math.sqrt(q) - c2
            out[i, j] = acc if math.isfinite(acc) else math.inf
    return out


@_compiled()
def best_node(
    chi2: np.ndarray, speeds: np.ndarray, slopes: np.ndarray, prior: np.ndarray, gate: float
) -> tuple[int, int]:
    """The grid node minimising ``chi2 + min(d^2, gate)``, first in row-major order on ties; (-1, -1) if
    every ``chi2`` is infinite.

    ``d^2 = (x - mu)^T P^-1 (x - mu)`` with ``prior = (mu_speed, mu_slope, P^-1_00, P^-1_01, P^-1_11)``;
    an empty ``prior`` means no prior (the first step).
    """
    ns, nt = chi2.shape
    best_i, best_j, best = -1, -1, math.inf
    for i in range(ns):
        ds = speeds[i] - prior[0] if prior.size else 0.0
        for j in range(nt):
            c = chi2[i, j]
            if not c < math.inf:
                continue
            if prior.size:
                dt = slopes[j] - prior[1]
                c += min(prior[2] * ds * ds + 2.0 * prior[3] * ds * dt + prior[4] * dt * dt, gate)
            if c < best:
                best_i, best_j, best = i, j, c
    return best_i, best_j


@_compiled()
def solve_cells(
    z: np.ndarray, var: np.ndarray, model_var: np.ndarray, features: np.ndarray, cells: np.ndarray
) -> tuple[int, float, float, float, np.ndarray]:
    """Gauss-Newton in each cell ``(i0, i1, j0, j1)`` of ``cells``; returns the best (k, cost, u, v, J^T J).

    In a cell, with ``w = (0.5 (s_j0^2 + s_j1^2) + m^2)^-1/2``, the weighted residual of the bilinear
    template against the observation interpolated linearly between the two candidate slopes is
    ``r = a + b u + c v + d u v``:
    ``a = w (z_j0 - h_00)``, ``b = -w (h_10 - h_00)``, ``c = w ((z_j1 - z_j0) - (h_01 - h_00))``,
    ``d = -w (h_11 - h_10 - h_01 + h_00)``, ``u, v`` in [0, 1] the fractional speed and slope.
    ``r``, ``dr/du = b + d v`` and ``dr/dv = c + d u`` are linear in ``(a, b, c, d)``, so every dot
    product of an iteration is a quadratic form of their 4 x 4 Gram matrix: one pass over the
    features per cell, then eight clamped Gauss-Newton iterations from the cell centre. ``J^T J``
    is in cell units (per unit ``u``, ``v``).
    """
    nf = z.shape[1]
    n = cells.shape[0]
    rows = np.empty((4, nf))
    gram = np.empty((4, 4))
    best_k, best_cost, best_u, best_v = -1, math.inf, 0.5, 0.5
    info = np.zeros((2, 2))
    for k in range(n):
        i0, i1, j0, j1 = cells[k, 0], cells[k, 1], cells[k, 2], cells[k, 3]
        for f in range(nf):
            w = 1.0 / math.sqrt(0.5 * (var[j0, f] + var[j1, f]) + model_var[f])
            h00 = features[i0, j0, f]
            rows[0, f] = w * (z[j0, f] - h00)
            rows[1, f] = -w * (features[i1, j0, f] - h00)
            rows[2, f] = w * ((z[j1, f] - z[j0, f]) - (features[i0, j1, f] - h00))
            rows[3, f] = -w * (features[i1, j1, f] - features[i1, j0, f] - features[i0, j1, f] + h00)
        for p in range(4):
            for q in range(p, 4):
                acc = 0.0
                for f in range(nf):
                    acc += rows[p, f] * rows[q, f]
                gram[p, q] = acc
        g01, g02, g03 = gram[0, 1], gram[0, 2], gram[0, 3]
        g11, g12, g13 = gram[1, 1], gram[1, 2], gram[1, 3]
        g22, g23, g33 = gram[2, 2], gram[2, 3], gram[3, 3]
        u = v = 0.5
        for _ in range(8):
            uv = u * v
            r1 = g01 + u * g11 + v * g12 + uv * g13
            r2 = g02 + u * g12 + v * g22 + uv * g23
            r3 = g03 + u * g13 + v * g23 + uv * g33
            huu = g11 + v * (2.0 * g13 + v * g33) + 1e-12
            hvv = g22 + u * (2.0 * g23 + u * g33) + 1e-12
            huv = g12 + u * g13 + v * g23 + uv * g33
            gu = r1 + v * r3
            gv = r2 + u * r3
            det = huu * hvv - huv * huv
            if not abs(det) > 1e-18:
                det = 1e-18
            un = min(max(u - (hvv * gu - huv * gv) / det, 0.0), 1.0)
            v = min(max(v - (huu * gv - huv * gu) / det, 0.0), 1.0)
            u = un
        # The cost from the residual itself, not the Gram form, which cancels when r is small.
        cost = 0.0
        uv = u * v
        for f in range(nf):
            r = rows[0, f] + rows[1, f] * u + rows[2, f] * v + rows[3, f] * uv
            cost += r * r
        if cost < best_cost or best_k < 0:
            best_k, best_cost, best_u, best_v = k, cost, u, v
            juu = jvv = juv = 0.0
            for f in range(nf):
                ju = rows[1, f] + rows[3, f] * v
                jv = rows[2, f] + rows[3, f] * u
                juu += ju * ju
                jvv += jv * jv
                juv += ju * jv
            info[0, 0], info[0, 1], info[1, 0], info[1, 1] = juu, juv, juv, jvv
    return best_k, best_cost, best_u, best_v, info


@_compiled()
def solve_near(
    z: np.ndarray,
    var: np.ndarray,
    model_var: np.ndarray,
    features: np.ndarray,
    cell_ok: np.ndarray,
    i: int,
    j: int,
) -> tuple[int, int, int, int, float, float, float, np.ndarray]:
    """:func:`solve_cells` on the usable cells (``cell_ok``, by lower corner) of two speed rows and eight
    slope columns around node ``(i, j)``; returns ``(i0, i1, j0, j1, cost, u, v, J^T J)`` of the best,
    ``i0 = -1`` when there is no usable cell there."""
    ns, nt = features.shape[0], features.shape[1]
    ia, ib = max(i - 2, 0), min(i + 2, max(ns - 1, 1))
    ja, jb = max(j - 4, 0), min(j + 4, max(nt - 1, 1))
    cells = np.empty(((ib - ia) * (jb - ja), 4), dtype=np.int64)
    n = 0
    for i0 in range(ia, ib):
        for j0 in range(ja, jb):
            if cell_ok[i0, j0]:
                cells[n, 0], cells[n, 1] = i0, min(i0 + 1, ns - 1)
                cells[n, 2], cells[n, 3] = j0, min(j0 + 1, nt - 1)
                n += 1
    if n == 0:
        return -1, -1, -1, -1, math.inf, 0.5, 0.5, np.zeros((2, 2))
    k, cost, u, v, info = solve_cells(z, var, model_var, features, cells[:n])
    return cells[k, 0], cells[k, 1], cells[k, 2], cells[k, 3], cost, u, v, info
