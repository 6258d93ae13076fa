"""The compiled matching kernels held against straightforward numpy formulations of the same maths.

Each reference below is the textbook form (np.polynomial's least-squares fit, np.interp of a
trapezoidal running integral, an einsum, a brute-force grid search), written independently of the
kernels' loops, on random inputs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.estimator.matching import _match_kernels as K
from dualslip_ros.estimator.matching import _search_kernels as S

SLOPES = np.radians(np.linspace(-10.0, 10.0, 81))


def _walk_velocity(rng: np.random.Generator, n: int = 700) -> tuple[np.ndarray, np.ndarray]:
    """Irregular stamps over 0.7 s and a walking-like world CoM velocity (vx ~ 1.3, vz oscillating)."""
    t = np.cumsum(rng.uniform(0.6e-3, 1.4e-3, n))
    phase = 2.0 * np.pi * (t - t[0]) / 0.55
    vx = 1.3 + 0.08 * np.cos(phase) + 0.005 * rng.standard_normal(n)
    vz = -0.25 * np.sin(phase + 0.3) + 0.005 * rng.standard_normal(n)
    return t, np.stack([vx, vz], axis=1)


def _midstance_reference(
    t: np.ndarray, v: np.ndarray, t0: float, t1: float, mean: np.ndarray | None = None
) -> np.ndarray:
    """Downward zeros of ``ydot_g`` of the velocity less ``mean`` (world, zero if None) per slope."""
    sel = (t >= t0) & (t <= t1)
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    x = (t[sel] - mid) / half
    coef = np.polynomial.chebyshev.chebfit(x, v[sel], K.MS_DEGREE)
    grid = np.linspace(-1.0, 1.0, K.MS_POINTS)
    p = np.polynomial.chebyshev.chebval(grid, coef)  # (2, points)
    if mean is not None:
        p = p - np.asarray(mean, dtype=float)[:, None]
    out = np.empty(SLOPES.size)
    for j, theta in enumerate(SLOPES):
        y = -math.sin(theta) * p[0] + math.cos(theta) * p[1]
        down = np.nonzero((y[:-1] > 0) & (y[1:] <= 0))[0]
        if down.size:
            k = down[0]
            x_ms = grid[k] + y[k] / (y[k] - y[k + 1]) * (grid[1] - grid[0])
        else:
            x_ms = grid[np.argmin(np.abs(y))]
        out[j] = mid + half * x_ms
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_midstance_matches_the_least_squares_chebyshev_fit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t, v = _walk_velocity(rng)
    t0, t1 = t[20] + 1e-4, t[400]
    out = np.empty(SLOPES.size)
    assert K.midstance(t, v, t0, t1, np.sin(SLOPES), np.cos(SLOPES), out)
    np.testing.assert_allclose(out, _midstance_reference(t, v, t0, t1), rtol=0.0, atol=1e-9)
    assert np.all((out >= t0 - 1e-12) & (out <= t1 + 1e-12))  # up to rounding at the ends


def test_midstance_refuses_a_phase_with_too_few_samples() -> None:
    t, v = _walk_velocity(np.random.default_rng(3))
    out = np.full(SLOPES.size, -1.0)
    few = 2 * (K.MS_DEGREE + 1) - 1
    assert not K.midstance(t, v, t[10], t[10 + few - 1], np.sin(SLOPES), np.cos(SLOPES), out)
    assert not K.midstance(t, v, t[30], t[20], np.sin(SLOPES), np.cos(SLOPES), out)
    assert np.all(out == -1.0)  # nothing written on refusal


def _bin_mean_reference(t: np.ndarray, sig: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Time averages over [edges[k], edges[k+1]] by np.interp of the trapezoidal running integral."""
    cum = np.concatenate(
        [np.zeros((1, sig.shape[1])), np.cumsum(0.5 * (sig[1:] + sig[:-1]) * np.diff(t)[:, None], 0)]
    )
    at = np.stack([np.interp(edges, t, cum[:, c]) for c in range(sig.shape[1])], axis=1)
    return np.diff(at, axis=0) / np.diff(edges)[:, None]


@pytest.mark.parametrize(("seed", "offset_free"), [(0, False), (1, False), (2, True)])
def test_observe_features_are_rotated_bin_means_with_their_variances(seed: int, offset_free: bool) -> None:
    rng = np.random.default_rng(seed)
    ct, cv = _walk_velocity(rng, 900)
    # GRF streams with their own, different stamps (the kernel must not assume shared stamps).
    ta = np.sort(rng.uniform(ct[0] - 0.01, ct[-1] + 0.01, 850))
    tb = np.sort(rng.uniform(ct[0] - 0.01, ct[-1] + 0.01, 880))
    fa = rng.normal([20.0, 600.0], 60.0, (ta.size, 2))
    fb = rng.normal([-30.0, 500.0], 60.0, (tb.size, 2))
    events = np.array([ct[40], ct[330], ct[450], ct[800]])
    slopes = SLOPES[::8]
    bins, nt = 4, slopes.size
    nf = K.N_CHANNELS * 3 * bins + 3
    units = np.array([3.1, 686.7, 0.32])  # speed, weight, time units of a wearer
    noise = np.array([0.02, 0.02, 0.004])
    ok, z, var, ms, mean_v = K.observe(
        ct, cv, ta, fa, tb, fb, *events, np.sin(slopes), np.cos(slopes), bins, *units, *noise, offset_free
    )
    assert ok and z.shape == var.shape == (nt, nf)
    lo_b_prev, td_b, lo_a, td_a_next = events
    # offset_free: mid-stance on the fluctuation about the mean over one step period (TD_B to the next TD_A)
    step_mean = _bin_mean_reference(ct, cv, np.array([td_b, td_a_next]))[0] if offset_free else None
    ms_a = np.minimum(_midstance_reference(ct, cv, lo_b_prev, td_b, step_mean)[::8], td_b - 1e-4)
    ms_b = np.maximum(_midstance_reference(ct, cv, lo_a, td_a_next, step_mean)[::8], lo_a + 1e-4)
    np.testing.assert_allclose(ms, np.stack([ms_a, ms_b], axis=1), atol=1e-9)
    u = np.linspace(0.0, 1.0, bins + 1)
    rate_c = (ct.size - 1) / (ct[-1] - ct[0])
    rate_g = min((ta.size - 1) / (ta[-1] - ta[0]), (tb.size - 1) / (tb[-1] - tb[0]))
    for j, theta in enumerate(slopes):
        edges = np.concatenate(
            [ms_a[j] + (td_b - ms_a[j]) * u, td_b + (lo_a - td_b) * u[1:], lo_a + (ms_b[j] - lo_a) * u[1:]]
        )
        rot = np.array(
            [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
        )  # world -> ground
        parts = []
        for tt, sig, unit in ((ct, cv, units[0]), (ta, fa, units[1]), (tb, fb, units[1])):
            g = _bin_mean_reference(tt, sig, edges) @ rot / unit
            parts += [g[:, 0], g[:, 1]]
        durations = np.array([td_b - ms_a[j], lo_a - td_b, ms_b[j] - lo_a]) / units[2]
        np.testing.assert_allclose(z[j], np.concatenate(parts + [durations]), rtol=1e-9, atol=1e-12)
        width = np.diff(edges)
        v_var = (noise[0] / units[0]) ** 2 / np.maximum(width * rate_c, 1.0)
        f_var = noise[1] ** 2 / np.maximum(width * rate_g, 1.0)
        t_var = np.full(3, 2.0 * (noise[2] / units[2]) ** 2)
        np.testing.assert_allclose(var[j], np.concatenate([v_var, v_var] + [f_var] * 4 + [t_var]), rtol=1e-12)
        np.testing.assert_allclose(
            mean_v[j], _bin_mean_reference(ct, cv, np.array([ms_a[j], ms_b[j]]))[0], rtol=1e-9
        )


def test_offset_free_features_hold_no_constant_com_velocity_offset() -> None:
    """With ``offset_free`` an IMU-integrated CoM's offset (here 0.03 m/s vertical, 0.05 m/s horizontal)
    leaves mid-stance, the bins and the durations where they were (the velocity bins shift by the offset,
    which their centring removes); only ``mean_v``, the kinematic measurement, carries it. Without, the
    offset moves mid-stance."""
    rng = np.random.default_rng(7)
    ct, cv = _walk_velocity(rng, 900)
    ta = tb = ct
    fa = rng.normal([20.0, 600.0], 60.0, (ct.size, 2))
    fb = rng.normal([-30.0, 500.0], 60.0, (ct.size, 2))
    events = (ct[40], ct[330], ct[450], ct[800])
    args = (np.sin(SLOPES), np.cos(SLOPES), 4, 3.1, 686.7, 0.32, 0.02, 0.02, 0.004)
    offset = np.array([0.05, 0.03])
    ok0, z0, var0, ms0, mv0 = K.observe(ct, cv, ta, fa, tb, fb, *events, *args, True)
    ok1, z1, var1, ms1, mv1 = K.observe(ct, cv + offset, ta, fa, tb, fb, *events, *args, True)
    assert ok0 and ok1
    _, _, _, ms_measured, _ = K.observe(ct, cv, ta, fa, tb, fb, *events, *args, False)
    _, _, _, ms_offset, _ = K.observe(ct, cv + offset, ta, fa, tb, fb, *events, *args, False)
    assert np.max(np.abs(ms_offset - ms_measured)) > 1e-3  # s: the offset moves the plain mid-stance
    np.testing.assert_allclose(ms1, ms0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(var1, var0, rtol=1e-12)
    nb = 3 * 4
    np.testing.assert_allclose(z1[:, 2 * nb :], z0[:, 2 * nb :], rtol=1e-12, atol=1e-12)  # GRF, durations
    # the velocity bins shift by the rotated offset, which their centring removes (matching.observe)
    shift = np.stack([offset @ [math.cos(a), math.sin(a)] for a in SLOPES]) / 3.1
    np.testing.assert_allclose(z1[:, :nb] - z0[:, :nb], np.repeat(shift[:, None], nb, axis=1), atol=1e-12)
    np.testing.assert_allclose(mv1 - mv0, np.broadcast_to(offset, mv0.shape), atol=1e-12)


def test_chi2_grid_is_the_weighted_sum_of_squares_with_infeasible_cells_infinite() -> None:
    rng = np.random.default_rng(5)
    ns, nt, nf = 4, 7, 33
    features = rng.normal(size=(ns, nt, nf))
    feasible = rng.random((ns, nt)) > 0.25
    features[~feasible] = np.nan  # as in the library: no features where no gait
    z, var, model_var = rng.normal(size=(nt, nf)), rng.uniform(0.1, 1.0, (nt, nf)), rng.uniform(0.01, 0.1, nf)
    got = S.chi2_grid(z, var, model_var, features, feasible, math.inf)
    want = np.einsum("ijf,jf->ij", (z[None] - features) ** 2, 1.0 / (var + model_var))
    np.testing.assert_allclose(got[feasible], want[feasible], rtol=1e-12)
    assert np.all(np.isinf(got[~feasible]))


def _grid_problem(seed: int, ns: int, nt: int, nf: int) -> tuple[np.ndarray, ...]:
    """Random features (ns, nt, nf) of an all-feasible grid, and an observation (z, var, model_var)."""
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(ns, nt, nf))
    feasible = np.ones((ns, nt), dtype=bool)
    z, var, model_var = rng.normal(size=(nt, nf)), rng.uniform(0.1, 1.0, (nt, nf)), rng.uniform(0.01, 0.1, nf)
    return features, feasible, z, var, model_var


def test_chi2_grid_counts_large_residuals_by_hubers_rho() -> None:
    features, feasible, z, var, model_var = _grid_problem(6, 3, 4, 25)
    z[:, 3] += 40.0  # an outlier in one feature
    c = 2.5
    q = (z[None] - features) ** 2 / (var + model_var)
    rho = np.where(q <= c * c, q, 2.0 * c * np.sqrt(q) - c * c)
    got = S.chi2_grid(z, var, model_var, features, feasible, c)
    np.testing.assert_allclose(got, rho.sum(axis=2), rtol=1e-12)
    assert np.all(got < S.chi2_grid(z, var, model_var, features, feasible, math.inf))


def test_chi2_window_with_a_column_step_is_the_grid_on_those_columns_only() -> None:
    ns, nt = 5, 11
    features, feasible, z, var, model_var = _grid_problem(8, ns, nt, 21)
    full = S.chi2_grid(z, var, model_var, features, feasible, 3.0)
    got = S.chi2_window(z, var, model_var, features, feasible, 3.0, 1, 4, 2, 11, 4)
    cols = np.zeros(nt, dtype=bool)
    cols[[2, 6, 10]] = True  # every 4th from the window's first column
    rows = np.zeros(ns, dtype=bool)
    rows[1:4] = True
    inside = rows[:, None] & cols[None, :]
    np.testing.assert_array_equal(got[inside], full[inside])
    assert np.all(np.isinf(got[~inside]))


def _cell_problem(rng: np.random.Generator, ns: int = 3, nt: int = 4, nf: int = 40) -> tuple[np.ndarray, ...]:
    features = rng.normal(size=(ns, nt, nf))
    z = rng.normal(size=(nt, nf))
    var, model_var = rng.uniform(0.5, 1.0, (nt, nf)), rng.uniform(0.05, 0.1, nf)
    return z, var, model_var, features


def _residual(
    z: np.ndarray,
    var: np.ndarray,
    mv: np.ndarray,
    h: np.ndarray,
    cell: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """Weighted residual of the bilinear template at (u, v) against the observation linear in v
    (broadcast)."""
    i0, i1, j0, j1 = cell
    w = 1.0 / np.sqrt(0.5 * (var[j0] + var[j1]) + mv)
    u, v = u[..., None], v[..., None]
    obs = (1 - v) * z[j0] + v * z[j1]
    tmpl = (
        (1 - u) * (1 - v) * h[i0, j0] + u * (1 - v) * h[i1, j0] + (1 - u) * v * h[i0, j1] + u * v * h[i1, j1]
    )
    return w * (obs - tmpl)


def test_solve_cells_finds_an_exact_bilinear_minimum() -> None:
    rng = np.random.default_rng(7)
    z, var, mv, h = _cell_problem(rng)
    cell = np.array([1, 2, 1, 2])
    u_true, v_true = 0.3, 0.65
    # obs(v) - template(u_true, v) = (v_true - v) D: zero at (u_true, v_true) only (D, h random).
    t0 = (1 - u_true) * h[1, 1] + u_true * h[2, 1]
    t1 = (1 - u_true) * h[1, 2] + u_true * h[2, 2]
    d = rng.normal(size=z.shape[1])
    z[1] = t0 + v_true * d
    z[2] = t1 - (1 - v_true) * d
    k, cost, u, v, _ = S.solve_cells(z, var, mv, h, np.array([cell], dtype=np.int64))
    assert k == 0
    assert cost < 1e-20
    assert u == pytest.approx(u_true, abs=1e-9) and v == pytest.approx(v_true, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_solve_cells_picks_the_best_cell_and_is_no_worse_than_a_grid_search(seed: int) -> None:
    rng = np.random.default_rng(seed)
    z, var, mv, h = _cell_problem(rng)
    # A noisy observation near the template at (u, v) = (0.4, 0.7) of cell (0, 1, 1, 2), made as in
    # the exact test above.
    uu, vv = 0.4, 0.7
    d = rng.normal(size=z.shape[1])
    z[1] = (1 - uu) * h[0, 1] + uu * h[1, 1] + vv * d + 0.01 * rng.standard_normal(z.shape[1])
    z[2] = (1 - uu) * h[0, 2] + uu * h[1, 2] - (1 - vv) * d + 0.01 * rng.standard_normal(z.shape[1])
    cells = np.array([[0, 1, 0, 1], [0, 1, 1, 2], [1, 2, 1, 2], [0, 1, 2, 3]], dtype=np.int64)
    k, cost, u, v, info = S.solve_cells(z, var, mv, h, cells)
    g = np.linspace(0.0, 1.0, 201)
    gu, gv = np.meshgrid(g, g, indexing="ij")
    brute = [np.min(np.sum(_residual(z, var, mv, h, c, gu, gv) ** 2, axis=-1)) for c in cells]
    assert k == int(np.argmin(brute)) == 1
    assert cost <= min(brute) + 1e-9
    assert u == pytest.approx(uu, abs=0.05) and v == pytest.approx(vv, abs=0.05)
    r = _residual(z, var, mv, h, cells[k], np.array(u), np.array(v))
    assert cost == pytest.approx(float(np.sum(r * r)), rel=1e-12)

    # J^T J of the residual in (u, v), by central differences.
    def r_at(du: float, dv: float) -> np.ndarray:
        return _residual(z, var, mv, h, cells[k], np.array(u + du), np.array(v + dv))

    e = 1e-6
    ju, jv = (r_at(e, 0.0) - r_at(-e, 0.0)) / (2 * e), (r_at(0.0, e) - r_at(0.0, -e)) / (2 * e)
    jac = np.stack([ju, jv], axis=1)
    np.testing.assert_allclose(info, jac.T @ jac, rtol=1e-6)


def test_solve_near_searches_the_usable_cells_around_the_node() -> None:
    rng = np.random.default_rng(11)
    z, var, mv, h = _cell_problem(rng, ns=6, nt=12)
    cell_ok = np.ones((5, 11), dtype=np.bool_)
    cell_ok[2, 5] = False  # a cell with an infeasible corner is never tried
    i0, i1, j0, j1, cost, u, v, info = S.solve_near(z, var, mv, h, cell_ok, 3, 6)
    window = [(a, a + 1, b, b + 1) for a in range(1, 5) for b in range(2, 10) if cell_ok[a, b]]
    k, best, bu, bv, binfo = S.solve_cells(z, var, mv, h, np.array(window, dtype=np.int64))
    assert (i0, i1, j0, j1) == window[k] != (2, 3, 5, 6)
    assert (cost, u, v) == (best, bu, bv)
    np.testing.assert_array_equal(info, binfo)
    none_ok = np.zeros_like(cell_ok)
    assert S.solve_near(z, var, mv, h, none_ok, 3, 6)[0] == -1


def test_kernels_compile_without_a_cache_where_numba_has_nowhere_to_write_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[dict[str, object]] = []

    def fake_njit(**options: object) -> object:
        calls.append(options)
        if options.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file 'f.py'")
        return lambda function: function

    monkeypatch.setattr(K, "njit", fake_njit)

    def f(x: float) -> float:
        return 2.0 * x

    assert K._compiled(fastmath=True)(f)(3.0) == 6.0
    assert calls == [{"cache": True, "nogil": True, "fastmath": True}, {"nogil": True, "fastmath": True}]
