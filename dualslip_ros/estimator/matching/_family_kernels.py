"""Compiled inner loops of the family fit (numba). Private: use :mod:`.family_fit`,
whose module docstring states the maths.

* :func:`family_profile`: per node of a window, the least squares over the family's three nuisance
  coordinates in closed form (a 3 x 3 adjugate);
* :func:`family_step`: one Gauss-Newton step over (speed, slope) and the nuisances from a node, with the
  Schur complement of its normal matrix on (speed, slope);
* :func:`huber_columns`: Huber's IRLS weights of the observation against one template, for the columns not
  weighted yet.

Layouts and input types as in :mod:`._match_kernels` (C-contiguous float64, features channel-major).
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.matching._match_kernels import _compiled


@_compiled(fastmath={"reassoc", "contract"})  # reassociation lets the sums vectorise; no nnan/ninf
def family_profile(
    z: np.ndarray,
    var: np.ndarray,
    weight: np.ndarray,
    model_var: np.ndarray,
    features: np.ndarray,
    directions: np.ndarray,
    feasible: np.ndarray,
    prior: np.ndarray,
    i_lo: int,
    i_hi: int,
    j_lo: int,
    j_hi: int,
    k_lo: int,
    k_hi: int,
) -> tuple[np.ndarray, np.ndarray]:
    """``chi2`` (ni, nj, nk) of the nodes ``i_lo <= i < i_hi``, ``j_lo <= j < j_hi``, ``k_lo <= k < k_hi``
    minimised over the three nuisance coordinates ``a`` of the template ``h + D^T a`` with the prior
    ``a^T P a``, and the minimising ``a`` (ni, nj, nk, 3); inf where infeasible.

    Per node, with ``w_f = weight_jf / (s_jf^2 + m_f^2)`` and ``r = z_j - h``: ``chi2 = sum w r^2 - g^T
    (A + P)^-1 g``, ``g = sum w D r``, ``A = sum w D D^T`` (:mod:`.family_fit`).
    ``directions`` (ns, nt, nm, 3, nf), ``prior`` (3, 3) symmetric positive definite.
    """
    ni, nj, nk = i_hi - i_lo, j_hi - j_lo, k_hi - k_lo
    nf = z.shape[1]
    out = np.full((ni, nj, nk), np.inf)
    coef = np.zeros((ni, nj, nk, 3))
    # The weights and observed features of the window's columns once; a feature that is not finite has
    # weight 0 (and, below, so has a template feature that is not), so the feature loop has no branch.
    w_col = np.zeros((nj, nf))
    z_col = np.zeros((nj, nf))
    for b in range(nj):
        j = j_lo + b
        for f in range(nf):
            w = weight[j, f] / (var[j, f] + model_var[f])
            if math.isfinite(w) and math.isfinite(z[j, f]):
                w_col[b, f] = w
                z_col[b, f] = z[j, f]
    for a in range(ni):
        i = i_lo + a
        for b in range(nj):
            j = j_lo + b
            for c in range(nk):
                k = k_lo + c
                if not feasible[i, j, k]:
                    continue
                s = 0.0
                g0 = g1 = g2 = 0.0
                a00, a01, a02 = prior[0, 0], prior[0, 1], prior[0, 2]
                a11, a12, a22 = prior[1, 1], prior[1, 2], prior[2, 2]
                for f in range(nf):
                    h = features[i, j, k, f]
                    ok = math.isfinite(h)
                    w = w_col[b, f] if ok else 0.0
                    r = z_col[b, f] - h if ok else 0.0
                    wr = w * r
                    d0 = directions[i, j, k, 0, f]
                    d1 = directions[i, j, k, 1, f]
                    d2 = directions[i, j, k, 2, f]
                    s += wr * r
                    g0 += d0 * wr
                    g1 += d1 * wr
                    g2 += d2 * wr
                    a00 += w * d0 * d0
                    a01 += w * d0 * d1
                    a02 += w * d0 * d2
                    a11 += w * d1 * d1
                    a12 += w * d1 * d2
                    a22 += w * d2 * d2
                # (A + P)^-1 g by the adjugate of the symmetric 3 x 3
                c00 = a11 * a22 - a12 * a12
                c01 = a02 * a12 - a01 * a22
                c02 = a01 * a12 - a02 * a11
                c11 = a00 * a22 - a02 * a02
                c12 = a01 * a02 - a00 * a12
                c22 = a00 * a11 - a01 * a01
                det = a00 * c00 + a01 * c01 + a02 * c02
                if not det > 0.0:
                    continue
                x0 = (c00 * g0 + c01 * g1 + c02 * g2) / det
                x1 = (c01 * g0 + c11 * g1 + c12 * g2) / det
                x2 = (c02 * g0 + c12 * g1 + c22 * g2) / det
                chi2 = s - (g0 * x0 + g1 * x1 + g2 * x2)
                if math.isfinite(chi2):
                    out[a, b, c] = chi2
                    coef[a, b, c, 0] = x0
                    coef[a, b, c, 1] = x1
                    coef[a, b, c, 2] = x2
    return out, coef


@_compiled()
def _solve(a: np.ndarray, b: np.ndarray) -> tuple[bool, np.ndarray]:
    """``a^-1 b`` by Gaussian elimination with partial pivoting (``a`` (n, n), ``b`` (n, m), both copied);
    False where a pivot is zero or not finite (``a`` singular), like numpy's ``LinAlgError``."""
    n, m = b.shape
    a = a.copy()
    x = b.copy()
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if not (abs(a[p, c]) > 0.0 and math.isfinite(a[p, c])):
            return False, x
        if p != c:
            for q in range(n):
                a[c, q], a[p, q] = a[p, q], a[c, q]
            for q in range(m):
                x[c, q], x[p, q] = x[p, q], x[c, q]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for q in range(c, n):
                a[r, q] -= f * a[c, q]
            for q in range(m):
                x[r, q] -= f * x[c, q]
    for c in range(n - 1, -1, -1):
        for q in range(m):
            acc = x[c, q]
            for r in range(c + 1, n):
                acc -= a[c, r] * x[r, q]
            x[c, q] = acc / a[c, c]
    return True, x


@_compiled()
def _derivative(
    z: np.ndarray,
    features: np.ndarray,
    feasible: np.ndarray,
    grid: np.ndarray,
    i: int,
    j: int,
    k: int,
    axis: int,
    out: np.ndarray,
) -> bool:
    """The residual's ``z_j - h_ijk`` derivative along ``axis`` (0 speed, 1 slope) at node ``(i, j, k)`` into
    ``out``: the central difference of the neighbouring nodes, one-sided where one of them is missing
    (outside the grid or infeasible); False where both are."""
    ns, nt = feasible.shape[0], feasible.shape[1]
    at = i if axis == 0 else j
    size = ns if axis == 0 else nt
    lo_ok = at >= 1 and (feasible[i - 1, j, k] if axis == 0 else feasible[i, j - 1, k])
    hi_ok = at + 1 < size and (feasible[i + 1, j, k] if axis == 0 else feasible[i, j + 1, k])
    if not (lo_ok or hi_ok):
        return False
    lo_i, lo_j = (i - 1, j) if axis == 0 else (i, j - 1)
    hi_i, hi_j = (i + 1, j) if axis == 0 else (i, j + 1)
    nf = z.shape[1]
    for f in range(nf):
        r0 = z[j, f] - features[i, j, k, f]
        lo = z[lo_j, f] - features[lo_i, lo_j, k, f] if lo_ok else 0.0
        hi = z[hi_j, f] - features[hi_i, hi_j, k, f] if hi_ok else 0.0
        if lo_ok and hi_ok:
            out[f] = (hi - lo) / (grid[at + 1] - grid[at - 1])
        elif hi_ok:
            out[f] = (hi - r0) / (grid[at + 1] - grid[at])
        else:
            out[f] = (r0 - lo) / (grid[at] - grid[at - 1])
    return True


@_compiled()
def family_step(
    z: np.ndarray,
    var: np.ndarray,
    weight: np.ndarray,
    model_var: np.ndarray,
    features: np.ndarray,
    directions: np.ndarray,
    feasible: np.ndarray,
    prior: np.ndarray,
    speeds: np.ndarray,
    slopes: np.ndarray,
    i: int,
    j: int,
    k: int,
) -> tuple[bool, float, float, np.ndarray, float, float]:
    """One Gauss-Newton step from node ``(i, j)`` of member ``k`` over ``x = (speed, slope, a)``:
    ``r(x) = r_0 + J_v dv + J_t dt - D^T a`` (:func:`_derivative`), minimising ``r^T W r + a^T P a`` with
    ``W = weight / (s^2 + m^2)`` over the features where everything is finite.

    Returns ``(ok, speed, slope, information, member offset, chi2)``: the step limited to one grid spacing,
    the information the Schur complement of the normal matrix on (speed, slope) (marginal over the
    nuisances), ``chi2`` the linearised minimum's (inf when the step was limited); ``ok`` False where the
    node is infeasible, a derivative is missing, the normal matrix is singular or the Schur complement is
    not positive definite.
    """
    ns, nt = feasible.shape[0], feasible.shape[1]
    nf = z.shape[1]
    info = np.zeros((2, 2))
    if not feasible[i, j, k]:
        return False, math.nan, math.nan, info, math.nan, math.inf
    jac = np.empty((2, nf))
    if not _derivative(z, features, feasible, speeds, i, j, k, 0, jac[0]):
        return False, math.nan, math.nan, info, math.nan, math.inf
    if not _derivative(z, features, feasible, slopes, i, j, k, 1, jac[1]):
        return False, math.nan, math.nan, info, math.nan, math.inf
    normal = np.zeros((5, 5))
    grad = np.zeros((5, 1))
    row = np.empty(5)
    rwr = 0.0
    for f in range(nf):
        r0 = z[j, f] - features[i, j, k, f]
        w = weight[j, f] / (var[j, f] + model_var[f])
        row[0], row[1] = jac[0, f], jac[1, f]
        for q in range(3):
            row[2 + q] = -directions[i, j, k, q, f]
        ok = math.isfinite(r0) and math.isfinite(w)
        for p in range(5):
            ok = ok and math.isfinite(row[p])
        if not ok:
            continue
        rwr += r0 * w * r0
        for p in range(5):
            wp = w * row[p]
            grad[p, 0] += wp * r0
            for q in range(5):
                normal[p, q] += wp * row[q]
    for p in range(3):
        for q in range(3):
            normal[2 + p, 2 + q] += prior[p, q]
    ok, x = _solve(normal, grad)
    if not ok:
        return False, math.nan, math.nan, info, math.nan, math.inf
    ok, y = _solve(normal[2:, 2:], normal[2:, :2])  # _solve copies its arguments
    if not ok:
        return False, math.nan, math.nan, info, math.nan, math.inf
    schur = np.empty((2, 2))
    for p in range(2):
        for q in range(2):
            acc = normal[p, q]
            for r in range(3):
                acc -= normal[p, 2 + r] * y[r, q]
            schur[p, q] = acc
    finite = True
    for p in range(5):
        x[p, 0] = -x[p, 0]
        finite = finite and math.isfinite(x[p, 0])
    if not (finite and schur[0, 0] > 0.0 and schur[0, 0] * schur[1, 1] - schur[0, 1] * schur[1, 0] > 0.0):
        return False, math.nan, math.nan, info, math.nan, math.inf
    ds = (speeds[min(i + 1, ns - 1)] - speeds[max(i - 1, 0)]) / 2.0
    dt = (slopes[min(j + 1, nt - 1)] - slopes[max(j - 1, 0)]) / 2.0
    speed = speeds[i] + min(max(x[0, 0], -ds), ds)
    slope = slopes[j] + min(max(x[1, 0], -dt), dt)
    cost = math.inf
    if abs(x[0, 0]) <= ds and abs(x[1, 0]) <= dt:
        gx = 0.0
        for p in range(5):
            gx += grad[p, 0] * x[p, 0]
        cost = max(rwr + gx, 0.0)
    for p in range(2):
        for q in range(2):
            info[p, q] = 0.5 * (schur[p, q] + schur[q, p])
    return True, speed, slope, info, x[4, 0], cost


@_compiled()
def huber_columns(
    z: np.ndarray,
    var: np.ndarray,
    model_var: np.ndarray,
    template: np.ndarray,
    huber: float,
    c_lo: int,
    c_hi: int,
    weight: np.ndarray,
    weighted: np.ndarray,
) -> None:
    """Huber's weight ``min(1, c / |u|)`` (1 where ``u`` is not finite) of ``u = (z_jf - h_f) / sqrt(s_jf^2 +
    m_f^2)`` against ``template`` ``h`` into ``weight`` for the columns ``c_lo <= j < c_hi`` not
    ``weighted`` yet, which it then marks."""
    nf = z.shape[1]
    for j in range(c_lo, c_hi):
        if weighted[j]:
            continue
        for f in range(nf):
            u = abs(z[j, f] - template[f]) / math.sqrt(var[j, f] + model_var[f])
            weight[j, f] = huber / u if (math.isfinite(u) and u > huber) else 1.0
        weighted[j] = True
