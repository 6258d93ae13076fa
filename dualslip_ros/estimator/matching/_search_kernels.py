"""Compiled search of the step matching over the library's gaits (numba). Private: use
:mod:`.template_bank`; the observation it searches with is :mod:`._match_kernels`'.

* :func:`chi2_grid` and :func:`chi2_window`: ``sum_f rho((z_jf - h_ijf)^2 / (s_jf^2 + m_f^2))`` (Huber)
  over the whole grid or a window of it (every column, or every ``j_step``-th), and :func:`best_node`, its
  minimum with the estimator's prior added;
* :func:`solve_cells` and :func:`solve_near`: Gauss-Newton on the bilinear residual
  ``r(u, v) = a + b u + c v + d u v`` of several grid cells, through the Gram matrix of ``(a, b, c, d)``.

Layouts and input types as in :mod:`._match_kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.matching._match_kernels import _compiled


@_compiled(fastmath={"reassoc", "contract"})  # reassociation lets the sum vectorise; no nnan/ninf
def chi2_grid(
    z: np.ndarray,
    var: np.ndarray,
    model_var: np.ndarray,
    features: np.ndarray,
    feasible: np.ndarray,
    huber: float,
) -> np.ndarray:
    """``chi2`` (ns, nt) of the observation against every cell; inf where infeasible or not finite.

    :func:`chi2_window` over the whole grid.
    """
    return chi2_window(
        z, var, model_var, features, feasible, huber, 0, features.shape[0], 0, features.shape[1], 1
    )


@_compiled(fastmath={"reassoc", "contract"})  # reassociation lets the sum vectorise; no nnan/ninf
def chi2_window(
    z: np.ndarray,
    var: np.ndarray,
    model_var: np.ndarray,
    features: np.ndarray,
    feasible: np.ndarray,
    huber: float,
    i_lo: int,
    i_hi: int,
    j_lo: int,
    j_hi: int,
    j_step: int,
) -> np.ndarray:
    """``chi2`` (ns, nt) of the observation against the cells ``i_lo <= i < i_hi``, ``j_lo <= j < j_hi`` with
    ``j`` a multiple of ``j_step`` from ``max(j_lo, 0)`` (1: every column); inf elsewhere, where infeasible
    or not finite.

    Each feature's ``q = r^2 / (s^2 + m^2)`` counts as Huber's ``rho(q) = q`` for ``q <= c^2`` and
    ``2 c sqrt(q) - c^2`` beyond (``c = huber``; inf: plain least squares), so that a transient no model
    holds (a heel strike) pulls on the match with a bounded force.

    ``features`` may be float32 (half the memory traffic of the largest array of a step; its rounding,
    1e-7 of a feature, is far below the noise); the sums are accumulated in float64.
    """
    ns, nt, nf = features.shape
    j0, j1, step = max(j_lo, 0), min(j_hi, nt), max(j_step, 1)
    # 1 / sigma per feature, for the searched columns only
    inv_sd = np.empty((nt, nf))
    for j in range(j0, j1, step):
        for f in range(nf):
            inv_sd[j, f] = 1.0 / math.sqrt(var[j, f] + model_var[f])
    out = np.full((ns, nt), math.inf)
    for i in range(max(i_lo, 0), min(i_hi, ns)):
        for j in range(j0, j1, step):
            if not feasible[i, j]:
                continue
            acc = 0.0
            for f in range(nf):
                # rho(u^2) = u^2 - max(|u| - c, 0)^2 is Huber's q (|u| <= c) and 2 c |u| - c^2 (beyond):
                # no branch, so the loop vectorises
                u = abs(z[j, f] - np.float64(features[i, j, f])) * inv_sd[j, f]
                e = max(u - huber, 0.0)
                acc += u * u - e * e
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
