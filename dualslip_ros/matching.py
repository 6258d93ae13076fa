"""Comparing one observed step with every gait of the library (the measurement of the estimator).

Features (all dimensionless, see :mod:`dualslip_ros.scaling`): the step is cut into its three
phases (SS_A, DS, SS_B, Fig. 2) at the observed gait events and each phase into ``nb`` equal bins;
per bin the time averages of the CoM velocity ``(xdot, ydot) / sqrt(g L)`` and of both legs' GRF
``(F_x, F_y) / (m g)`` in the ground frame, plus the three phase durations ``/ sqrt(L / g)``.

The ground frame depends on the slope, so the observation is built once per candidate slope
``theta_j`` of the grid: world vectors are rotated by ``R(-theta_j)``
(``x_g = x cos + z sin``, ``y_g = -x sin + z cos``), and mid-stance, where the ground-normal CoM
velocity ``ydot_g`` crosses zero downwards (the start and end of the paper's step), is found per
candidate on a polynomial fit of the world velocity over each single-support phase. The library side
is cut at the instants where the template's normal leg force crosses the same contact thresholds
as the detector (not at the model's exact TD/LO), so detection delays cancel.

Likelihood: ``chi2_ij = sum_f (z_jf - h_ijf)^2 / (s_noise_jf^2 + s_model_f^2)`` with the sensor
noise of a bin average (``sigma^2 / samples in the bin``) and a model-error term estimated from
the library itself: the RMS second difference of each feature between neighbouring grid cells
over sqrt(6), which is what linear interpolation between cells cannot follow (curvature and
solver jitter). The continuous estimate minimises ``chi2`` over the bilinear interpolation of the
features in the cells around the best grid node (Gauss-Newton on two unknowns); its Fisher
information ``J^T J`` gives the measurement covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .gait_events import StepWindow
from .library import GaitLibrary
from .scaling import WearerScaling

N_CHANNELS = 6  # xdot, ydot, force_a_x, force_a_y, force_b_x, force_b_y
_FLOOR = np.array([1e-3, 1e-3, 3e-3, 3e-3, 3e-3, 3e-3])  # model-error floors per channel (dimensionless)
_DURATION_FLOOR = 2e-3
_MS_DEGREE = 7  # single support lasts up to half a second: a cubic misplaces mid-stance by ms
_MS_GRID = np.linspace(-1.0, 1.0, 161)  # where the fitted velocity is evaluated, on [-1, 1]
_MS_BASIS = np.polynomial.chebyshev.chebvander(_MS_GRID, _MS_DEGREE)


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise the likelihood assumes (white, per sample)."""

    grf_noise: float = 0.02  # std of each GRF component, fraction of body weight
    velocity_noise: float = 0.02  # std of each CoM velocity component, m/s
    event_time_noise: float = 0.004  # std of a detected gait-event time, s


@dataclass(frozen=True)
class Observation:
    """One observed step, per candidate slope ``j`` of the grid."""

    z: np.ndarray  # (nt, nf) features
    var: np.ndarray  # (nt, nf) sensor-noise variance of each feature
    ms_a: np.ndarray  # (nt,) mid-stance of leg A (s)
    ms_b: np.ndarray  # (nt,) mid-stance of leg B (s)
    mean_velocity: np.ndarray  # (nt, 2) world (vx, vz) averaged from ms_a to ms_b (m/s)


@dataclass(frozen=True)
class Measurement:
    """The continuous best match of one step (library units: m/s of the library, rad)."""

    speed: float
    slope: float
    information: np.ndarray  # (2, 2) Fisher information of (speed, slope)
    chi2: float
    dof: int
    node: tuple[int, int]


class TemplateBank:
    """The library's step features, computed once for the wearer's contact thresholds."""

    def __init__(
        self, lib: GaitLibrary, threshold_on_bw: float, threshold_off_bw: float, bins: int, model_error_scale: float = 1.0
    ) -> None:
        self.lib = lib
        self.model_error_scale = float(model_error_scale)
        self.bins = int(bins)
        ns, nt = lib.shape
        nf = N_CHANNELS * 3 * self.bins + 3
        self.nf = nf
        self.feasible = lib.feasible.copy()
        self.features = np.full((ns, nt, nf), np.nan)
        # Template instants where the detector would see TD of B and LO of A (library seconds).
        self.threshold_events = np.full((ns, nt, 2), np.nan)
        ch = [lib.channel(c) for c in ("t", "xdot", "ydot", "force_a_x", "force_a_y", "force_b_x", "force_b_y")]
        n1, n2, _ = (int(v) for v in lib.template_phase_samples)
        weight = lib.mass * lib.gravity
        vunit = math.sqrt(lib.gravity * lib.nominal_length)
        tunit = math.sqrt(lib.nominal_length / lib.gravity)
        scale = np.array([vunit, vunit, weight, weight, weight, weight])[:, None]
        u = np.linspace(0.0, 1.0, self.bins + 1)
        for i, j in zip(*np.nonzero(self.feasible)):
            tm = lib.templates[i, j].astype(float)
            t = tm[ch[0]]
            sig = tm[ch[1:]] / scale
            t_end = float(lib.events[i, j, 2])
            tau_td = _first_rise(t, sig[5], threshold_on_bw, n1, n1 + n2 + 1)
            tau_lo = _last_fall(t, sig[3], threshold_off_bw, n1 + n2 - 1)
            tau_lo = max(tau_lo, tau_td + 1e-4)
            self.threshold_events[i, j] = (tau_td, tau_lo)
            edges = np.concatenate([tau_td * u, tau_td + (tau_lo - tau_td) * u[1:], tau_lo + (t_end - tau_lo) * u[1:]])
            self.features[i, j, :-3] = _bin_means(t, sig, edges[None, :]).reshape(-1)
            self.features[i, j, -3:] = np.array([tau_td, tau_lo - tau_td, t_end - tau_lo]) / tunit
        self.model_var = self._model_variance()
        # Per step constants, computed once: the bin fractions and the cells of refine() that are usable
        # (all four corners feasible), indexed by their lower corner.
        self._u = np.linspace(0.0, 1.0, self.bins + 1)[None, :]
        self._cos_slopes = np.cos(lib.slopes)[:, None]
        self._sin_slopes = np.sin(lib.slopes)[:, None]
        self._cell_ok = np.zeros((max(ns - 1, 1), max(nt - 1, 1)), dtype=bool)
        for i0 in range(self._cell_ok.shape[0]):
            for j0 in range(self._cell_ok.shape[1]):
                i1, j1 = min(i0 + 1, ns - 1), min(j0 + 1, nt - 1)
                self._cell_ok[i0, j0] = bool(self.feasible[[i0, i1, i0, i1], [j0, j0, j1, j1]].all())

    def _model_variance(self) -> np.ndarray:
        h = self.features
        parts = []
        for axis in (0, 1):
            if h.shape[axis] < 3:
                continue
            a = np.moveaxis(h, axis, 0)
            d2 = a[2:] - 2 * a[1:-1] + a[:-2]
            ok = np.isfinite(d2)
            cnt = ok.sum(axis=(0, 1))
            parts.append(np.where(cnt > 0, np.nansum(np.where(ok, d2 * d2, 0.0), axis=(0, 1)) / np.maximum(cnt, 1), 0.0))
        var = self.model_error_scale**2 * (sum(parts) / 6.0 if parts else np.zeros(self.nf))
        floor = np.concatenate([np.repeat(_FLOOR, 3 * self.bins), np.full(3, _DURATION_FLOOR)])
        return var + floor**2

    # ---- the observation -------------------------------------------------------------------
    def observe(
        self,
        win: StepWindow,
        com: tuple[np.ndarray, np.ndarray],
        grf_a: tuple[np.ndarray, np.ndarray],
        grf_b: tuple[np.ndarray, np.ndarray],
        wearer: WearerScaling,
        noise: NoiseModel,
    ) -> Observation | None:
        """Features of the step in ``win`` for every candidate slope; None if the data are too thin."""
        ct, cv = com
        if ct.size < 12 or grf_a[0].size < 6 or grf_b[0].size < 6:
            return None
        if ct[0] > win.lo_b_prev or ct[-1] < win.td_a_next:
            return None
        slopes = self.lib.slopes
        ms_a = _midstance(ct, cv, win.lo_b_prev, win.td_b, slopes)
        ms_b = _midstance(ct, cv, win.lo_a, win.td_a_next, slopes)
        if ms_a is None or ms_b is None:
            return None
        eps = 1e-4
        ms_a = np.minimum(ms_a, win.td_b - eps)
        ms_b = np.maximum(ms_b, win.lo_a + eps)
        u = self._u
        nt = slopes.size
        ea = ms_a[:, None] + (win.td_b - ms_a)[:, None] * u
        ed = np.broadcast_to(win.td_b + (win.lo_a - win.td_b) * u[:, 1:], (nt, self.bins))
        eb = win.lo_a + (ms_b - win.lo_a)[:, None] * u[:, 1:]
        edges = np.concatenate([ea, ed, eb], axis=1)
        width = np.diff(edges, axis=1)
        cum = _cumulative(ct, cv)
        order = np.argsort(edges.ravel())  # shared by the three streams' bins
        vel = _bin_means(ct, cv.T, edges, cum, order)  # (2, nt, nbins)
        fa = _bin_means(grf_a[0], grf_a[1].T, edges, None, order)
        fb = _bin_means(grf_b[0], grf_b[1].T, edges, None, order)
        c, s = self._cos_slopes, self._sin_slopes

        def ground(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return w[0] * c + w[1] * s, -w[0] * s + w[1] * c

        vx, vy = ground(vel / wearer.speed_unit)
        fax, fay = ground(fa / wearer.weight)
        fbx, fby = ground(fb / wearer.weight)
        dur = np.stack([win.td_b - ms_a, np.full(nt, win.lo_a - win.td_b), ms_b - win.lo_a], axis=1)
        z = np.concatenate([vx, vy, fax, fay, fbx, fby, dur / wearer.time_unit], axis=1)
        n_com = np.maximum(width * _rate(ct), 1.0)
        n_grf = np.maximum(width * min(_rate(grf_a[0]), _rate(grf_b[0])), 1.0)
        v_var = (noise.velocity_noise / wearer.speed_unit) ** 2 / n_com
        f_var = noise.grf_noise**2 / n_grf
        t_var = np.full((nt, 3), 2.0 * (noise.event_time_noise / wearer.time_unit) ** 2)
        var = np.concatenate([v_var, v_var, f_var, f_var, f_var, f_var, t_var], axis=1)
        span = np.maximum(ms_b - ms_a, eps)
        mean_v = np.stack(
            [(np.interp(ms_b, ct, cum[:, k]) - np.interp(ms_a, ct, cum[:, k])) / span for k in (0, 1)], axis=1
        )
        return Observation(z=z, var=var, ms_a=ms_a, ms_b=ms_b, mean_velocity=mean_v)

    # ---- the likelihood over the grid ------------------------------------------------------
    def chi2(self, obs: Observation) -> np.ndarray:
        """``chi2`` (ns, nt) of the observation against every cell; inf where infeasible."""
        # One speed row at a time (the same arithmetic as on the whole grid, bit for bit): the row's
        # temporaries stay in cache, about three times faster than one pass over the (ns, nt, nf) block.
        den = obs.var + self.model_var
        ns, nt = self.features.shape[:2]
        out = np.empty((ns, nt))
        r = np.empty(obs.z.shape)
        q = np.empty(obs.z.shape)
        for i in range(ns):
            np.subtract(obs.z, self.features[i], out=r)
            np.divide(r, den, out=q)
            out[i] = np.einsum("jf,jf->j", r, q)
        return np.where(self.feasible & np.isfinite(out), out, np.inf)

    def refine(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """Continuous minimum of ``chi2`` over the bilinear features in the cells near ``node``.

        The cells searched span two speed rows and eight slope columns around the node: speed and
        slope are correlated in the features, so the best grid node can sit a few slope cells away
        from the cell that holds the continuous minimum.
        """
        lib = self.lib
        ns, nt = lib.shape
        i, j = node
        ia, ja = max(i - 2, 0), max(j - 4, 0)
        ok_i, ok_j = np.nonzero(self._cell_ok[ia : min(i + 2, max(ns - 1, 1)), ja : min(j + 4, max(nt - 1, 1))])
        i0s, j0s = ok_i + ia, ok_j + ja
        if i0s.size == 0:
            # No fully feasible cell near the node: the node itself, curvature from the spacing.
            d = np.array([_spacing(lib.speeds), _spacing(lib.slopes)])
            info = np.diag(1.0 / d**2)
            return Measurement(float(lib.speeds[i]), float(lib.slopes[j]), info, float(chi2_grid[i, j]), self.nf - 2, node)
        cells = np.stack([i0s, np.minimum(i0s + 1, ns - 1), j0s, np.minimum(j0s + 1, nt - 1)], axis=1)
        cost, speed, slope, info = self._solve_cells(obs, cells)
        return Measurement(speed, slope, info, cost, self.nf - 2, node)

    def _solve_cells(self, obs: Observation, cells: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        """Gauss-Newton on ``r(u, v) = a + b u + c v + d u v`` in every cell at once; the best cell wins.

        ``u, v`` in [0, 1] are the fractional speed and slope coordinates in the cell; ``r`` is the
        weighted residual of the bilinear template features against the observation interpolated
        linearly between the cell's two candidate slopes.
        """
        h = self.features
        i0, i1, j0, j1 = cells.T
        w = 1.0 / np.sqrt(0.5 * (obs.var[j0] + obs.var[j1]) + self.model_var)
        a = w * (obs.z[j0] - h[i0, j0])
        b = -w * (h[i1, j0] - h[i0, j0])
        c = w * ((obs.z[j1] - obs.z[j0]) - (h[i0, j1] - h[i0, j0]))
        d = -w * (h[i1, j1] - h[i1, j0] - h[i0, j1] + h[i0, j0])
        n = len(cells)
        u = np.full(n, 0.5)
        v = np.full(n, 0.5)
        # r, dr/du = b + d v and dr/dv = c + d u are all linear in the rows (a, b, c, d), so every dot
        # product of the iteration is a quadratic form of their Gram matrix G: one pass over the features,
        # then eight Gauss-Newton iterations on the 10 distinct entries of G per cell.
        rows = np.stack([a, b, c, d], axis=1)  # (n, 4, nf)
        gram = rows @ rows.transpose(0, 2, 1)
        g01, g02, g03 = gram[:, 0, 1:].T
        g11, g12, g13 = gram[:, 1, 1:].T
        g22, g23 = gram[:, 2, 2:].T
        g33 = gram[:, 3, 3]
        for _ in range(8):
            uv = u * v
            # G p_r, rows 1..3 (p_r = (1, u, v, uv)); then the quadratic forms with p_u = (0, 1, 0, v)
            # and p_v = (0, 0, 1, u).
            r1 = g01 + u * g11 + v * g12 + uv * g13
            r2 = g02 + u * g12 + v * g22 + uv * g23
            r3 = g03 + u * g13 + v * g23 + uv * g33
            huu = g11 + v * (2.0 * g13 + v * g33) + 1e-12
            hvv = g22 + u * (2.0 * g23 + u * g33) + 1e-12
            huv = g12 + u * g13 + v * g23 + uv * g33
            gu = r1 + v * r3
            gv = r2 + u * r3
            det = huu * hvv - huv * huv
            det = np.where(np.abs(det) > 1e-18, det, 1e-18)
            # np.minimum/np.maximum, not np.clip: the same values at a fifth of the call overhead
            un = np.minimum(np.maximum(u - (hvv * gu - huv * gv) / det, 0.0), 1.0)
            v = np.minimum(np.maximum(v - (huu * gv - huv * gu) / det, 0.0), 1.0)
            u = un
        r = a + b * u[:, None] + c * v[:, None] + d * (u * v)[:, None]
        cost = np.einsum("nf,nf->n", r, r)
        k = int(np.argmin(cost))
        ju = b[k] + d[k] * v[k]
        jv = c[k] + d[k] * u[k]
        jac = np.stack([ju, jv], axis=1)
        lib = self.lib
        ds = float(lib.speeds[i1[k]] - lib.speeds[i0[k]]) or 1.0
        dt = float(lib.slopes[j1[k]] - lib.slopes[j0[k]]) or 1.0
        info = (jac.T @ jac) / np.outer([ds, dt], [ds, dt])
        speed = float(lib.speeds[i0[k]] + u[k] * (lib.speeds[i1[k]] - lib.speeds[i0[k]]))
        slope = float(lib.slopes[j0[k]] + v[k] * (lib.slopes[j1[k]] - lib.slopes[j0[k]]))
        return float(cost[k]), speed, slope, info


def _spacing(grid: np.ndarray) -> float:
    return float(np.min(np.diff(grid))) if grid.size > 1 else 1.0


def _rate(t: np.ndarray) -> float:
    return (t.size - 1) / max(float(t[-1] - t[0]), 1e-9)


def _cumulative(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral of each column of ``v`` (n, k) over ``t``."""
    out = np.zeros_like(v, dtype=float)
    out[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)
    return out


def _bin_means(
    t: np.ndarray,
    sig: np.ndarray,
    edges: np.ndarray,
    cum: np.ndarray | None = None,
    order: np.ndarray | None = None,
) -> np.ndarray:
    """Time averages of each row of ``sig`` (k, n) over the bins between ``edges`` (m, nb+1).

    Returns (k, m, nb). Zero-width sample intervals (a repeated instant) add nothing, so a jump
    in the signal is integrated exactly. ``cum`` is ``_cumulative(t, sig.T)`` when the caller has it;
    ``order`` is ``np.argsort(edges.ravel())``: np.interp is evaluated at the edges in increasing order
    (several times faster than row by row, whose every row restarts the search) and put back in place.
    Each interpolated value is the same either way.
    """
    if cum is None:
        cum = _cumulative(t, sig.T)
    width = np.maximum(np.diff(edges, axis=1), 1e-12)
    out = np.empty((sig.shape[0], edges.shape[0], edges.shape[1] - 1))
    x = edges.ravel()
    if order is None:
        order = np.argsort(x)
    xs = x[order]
    ck = np.empty(x.size)
    for k in range(sig.shape[0]):
        ck[order] = np.interp(xs, t, cum[:, k])
        out[k] = np.diff(ck.reshape(edges.shape), axis=1) / width
    return out


def _first_rise(t: np.ndarray, f: np.ndarray, level: float, start: int, stop: int) -> float:
    """First instant in samples ``[start, stop)`` where ``f`` reaches ``level`` (interpolated)."""
    seg = f[start:stop]
    above = np.nonzero(seg >= level)[0]
    if above.size == 0:
        return float(t[min(stop, t.size) - 1])
    k = start + int(above[0])
    if k == start or f[k] == f[k - 1]:
        return float(t[k])
    x = (level - f[k - 1]) / (f[k] - f[k - 1])
    return float(t[k - 1] + x * (t[k] - t[k - 1]))


def _last_fall(t: np.ndarray, f: np.ndarray, level: float, last: int) -> float:
    """Last instant up to sample ``last`` where ``f`` is still at ``level`` (interpolated)."""
    above = np.nonzero(f[: last + 1] >= level)[0]
    if above.size == 0:
        return float(t[0])
    k = int(above[-1])
    if k == last or f[k + 1] == f[k]:
        return float(t[k])
    x = (f[k] - level) / (f[k] - f[k + 1])
    return float(t[k] + x * (t[k + 1] - t[k]))


def _midstance(t: np.ndarray, v: np.ndarray, t0: float, t1: float, slopes: np.ndarray) -> np.ndarray | None:
    """Per candidate slope, the instant in ``[t0, t1]`` where ``ydot_g`` crosses zero downwards.

    ``ydot_g = -vx sin(theta) + vz cos(theta)``; both world components are fitted with a degree-7
    polynomial over the single-support phase (least squares), which averages the sensor noise and
    places mid-stance within a fraction of a millisecond on noise-free model data. Without a downward
    crossing the instant of smallest ``|ydot_g|`` is used.
    """
    sel = (t >= t0) & (t <= t1)
    if np.count_nonzero(sel) < 2 * (_MS_DEGREE + 1) or t1 <= t0:
        return None
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    x = (t[sel] - mid) / half
    # Least squares by the normal equations in the Chebyshev basis on [-1, 1]: well conditioned at
    # degree 7 (unlike monomials), and an 8 x 8 solve is a tenth of the cost of an SVD-based lstsq.
    basis = np.polynomial.chebyshev.chebvander(x, _MS_DEGREE)
    coef = np.linalg.solve(basis.T @ basis, basis.T @ v[sel])
    xs = _MS_GRID
    p = _MS_BASIS @ coef  # (161, 2)
    yd = -np.sin(slopes)[:, None] * p[None, :, 0] + np.cos(slopes)[:, None] * p[None, :, 1]
    down = (yd[:, :-1] > 0) & (yd[:, 1:] <= 0)
    has = down.any(axis=1)
    k = np.argmax(down, axis=1)
    rows = np.arange(slopes.size)
    y0, y1 = yd[rows, k], yd[rows, k + 1]
    frac = np.where(y0 != y1, y0 / np.where(y0 != y1, y0 - y1, 1.0), 0.0)
    x_ms = xs[k] + frac * (xs[1] - xs[0])
    if not has.all():  # the fall-back only where there is no downward crossing
        x_ms = np.where(has, x_ms, xs[np.argmin(np.abs(yd), axis=1)])
    return mid + half * x_ms
