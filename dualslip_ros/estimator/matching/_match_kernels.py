"""Compiled inner loops of the step matching (numba). Private: use :mod:`.template_bank`.

Each function does one pass of :class:`~.template_bank.TemplateBank`'s per-step work in a
single call, so a step costs a few hundred microseconds instead of the milliseconds that numpy's
per-call overhead takes for the same few thousand small operations:

* :func:`observe`: mid-stance per candidate slope (degree-7 Chebyshev least squares of the world
  CoM velocity over a single-support phase, downward zero of ``ydot_g = -vx sin + vz cos``, or of its
  fluctuation about the step period's mean, which no constant CoM velocity offset moves), the
  bin edges, the bin means of the CoM velocity and both GRFs from their trapezoidal running
  integrals, rotated into each candidate's ground frame, and the sensor-noise variance of each
  feature;
* the search over the library's gaits, chi2 and Gauss-Newton, is :mod:`._search_kernels`.

The array layouts are those of :mod:`.template_bank`: features channel-major
(``xdot, ydot, F_A,x, F_A,y, F_B,x, F_B,y`` by ``3 bins`` each, then the three phase durations).
Inputs must be C-contiguous float64 (the wrappers there make them so), matching the types that
:func:`.warm_up.compile_kernels` compiles for.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numba import njit

MS_DEGREE = 7  # single support lasts up to half a second: a cubic misplaces mid-stance by ms
MS_POINTS = 161  # where the fitted velocity is evaluated, evenly on [-1, 1]
N_CHANNELS = 6
_EPS = 1e-4  # s: mid-stance is kept this far inside its single-support phase
# A kernel keeps its Python signature for the callers' type checks (numba's dispatcher has the same one).
_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(**options: object) -> Callable[[_F], _F]:
    """``njit`` with numba's on-disk cache where there is a writable place for it (beside this file, or
    the user's cache directory), else without: a read-only install run by a user without a home then
    compiles at every start (about 4 s) instead of failing to import. ``nogil``: the step's match runs on
    the estimator's worker thread (:mod:`..step_worker`) while the node's sample path runs on its own; a
    kernel holding the GIL would stall the samples for its whole call."""

    def wrap(function: _F) -> _F:
        try:
            return njit(cache=True, nogil=True, **options)(function)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available for file ..."
            return njit(nogil=True, **options)(function)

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
    t: np.ndarray,
    v: np.ndarray,
    t0: float,
    t1: float,
    sin_s: np.ndarray,
    cos_s: np.ndarray,
    out: np.ndarray,
    mean_x: float = 0.0,
    mean_z: float = 0.0,
) -> bool:
    """Per candidate slope, the instant in ``[t0, t1]`` where ``ydot_g`` crosses zero downwards.

    Both world velocity components (columns of ``v``) are fitted by least squares with Chebyshev
    polynomials of degree MS_DEGREE on ``x = (t - mid) / half`` (normal equations, solved by
    Cholesky: the basis is well conditioned on [-1, 1]); the fit is evaluated on MS_POINTS points
    and the first downward crossing of ``-vx sin(theta_j) + vz cos(theta_j)``, the fitted velocity less
    ``(mean_x, mean_z)``, is interpolated linearly. Without a downward crossing the point of smallest
    ``|ydot_g|`` is used. False when the phase holds fewer than ``2 (MS_DEGREE + 1)`` samples.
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
        px[g], pz[g] = sx - mean_x, sz - mean_z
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
    offset_free: bool,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ok, z, var, ms, mean_v)``: features (nt, nf), their sensor variance, mid-stances (nt, 2), mean
    velocity.

    The events are the step's ``lo_b_prev, td_b, lo_a, td_a_next``; units and noise are the wearer's
    (speed, weight, time) and the assumed standard deviations (velocity, GRF / body weight, event time).
    Mid-stance is where the ground-normal velocity crosses zero; with ``offset_free`` where its fluctuation
    about its mean over ``td_b .. td_a_next`` does: over one step period a periodic gait's ground-normal
    velocity averages zero (the CoM returns to its height above the ground), so on the model's own gait
    that is the same instant, and an offset of the measured velocity (an IMU-integrated CoM's) moves it
    nowhere: with the velocity bins centred (the caller's), no feature then holds the offset.
    Per candidate slope ``j`` the phases are cut at ``ms_a, td_b, lo_a, ms_b`` into ``bins`` equal bins
    each; a bin's mean is the difference of the running integral at its edges over its width, the
    variance of a bin mean is the sample variance over the samples in the bin (at least one), and each
    event time contributes twice its jitter variance to a duration. ``ok`` is False (the arrays
    unfilled) when a mid-stance cannot be found. ``mean_v`` is the world CoM velocity averaged from
    ``ms_a`` to ``ms_b``. The step so far (a provisional match at a gait event): ``td_a_next <= lo_a`` ends
    it at ``lo_a`` (``ms_b = lo_a``), and ``lo_a = td_b`` too at ``td_b``; the bins of the phases not yet
    walked then have zero width, and the caller leaves them out.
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
    cum_v = cumulative(ct, cv)
    step_x = step_z = 0.0
    if offset_free:
        period = max(td_a_next - td_b, _EPS)
        i0, i1 = _locate(ct, td_b, 0), _locate(ct, td_a_next, 0)
        step_x = (_integral(td_a_next, ct, cv, cum_v, i1, 0) - _integral(td_b, ct, cv, cum_v, i0, 0)) / period
        step_z = (_integral(td_a_next, ct, cv, cum_v, i1, 1) - _integral(td_b, ct, cv, cum_v, i0, 1)) / period
    if not midstance(ct, cv, lo_b_prev, td_b, sin_s, cos_s, ms_a, step_x, step_z):
        return False, z, var, ms, mean_v
    if td_a_next > lo_a:
        if not midstance(ct, cv, lo_a, td_a_next, sin_s, cos_s, ms_b, step_x, step_z):
            return False, z, var, ms, mean_v
    else:  # the step so far ends at lo_a (or td_b): its later phases have no width, their bins are void
        ms_b[:] = lo_a
    inv_speed, inv_weight = 1.0 / speed_unit, 1.0 / weight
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
            mean_v[j, col] = (
                _integral(mb, ct, cv, cum_v, kb, col) - _integral(ma, ct, cv, cum_v, ka, col)
            ) / span
    return True, z, var, ms, mean_v
