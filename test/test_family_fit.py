"""The match over the gait family's unsampled directions: the compiled per-node fit against numpy, and the
fit recovering a known speed, slope and nuisance on features that are linear in them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualslip_ros.estimator.matching import _family_kernels as F
from dualslip_ros.estimator.matching.family_fit import FamilyFit, huber_weight
from dualslip_ros.estimator.matching.template_grid import TemplateGrid
from dualslip_ros.estimator.part_settings import BankSettings, FamilyFitSettings


def _family_fit(
    features: np.ndarray,
    feasible: np.ndarray,
    tangents: np.ndarray,
    model_var: np.ndarray,
    speeds: np.ndarray,
    slopes: np.ndarray,
    tangent_sd: float,
    member_sd: float,
    huber: float,
) -> FamilyFit:
    """A FamilyFit of these arrays and priors, its grid and settings built as the template bank does."""
    grid = TemplateGrid(
        features=features,
        feasible=feasible,
        speeds=speeds,
        slopes=slopes,
        model_var=model_var,
        observed=features.shape[-1],
    )
    return FamilyFit(
        grid, tangents, FamilyFitSettings(tangent_sd=tangent_sd, member_sd=member_sd, huber=huber)
    )


def _reference(z, var, weight, model_var, features, directions, feasible, prior):
    """``family_profile`` in numpy: per node the least squares over the nuisances in closed form."""
    w = weight[None, :, None, :] / (var[None, :, None, :] + model_var)
    r = z[None, :, None, :] - features
    ok = np.isfinite(r) & np.isfinite(w)
    w, r = np.where(ok, w, 0.0), np.where(ok, r, 0.0)
    g = np.einsum("abckf,abcf->abck", directions, w * r)
    a = np.einsum("abckf,abclf->abckl", directions * w[..., None, :], directions) + prior
    x = np.linalg.solve(a, g[..., None])[..., 0]
    chi2 = np.einsum("abcf,abcf->abc", w * r, r) - np.einsum("abck,abck->abc", g, x)
    return np.where(feasible, chi2, np.inf), x


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_profile_is_the_closed_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ns, nt, nm, nf = 3, 4, 2, 13
    z = rng.normal(size=(nt, nf))
    z[1, 3] = np.nan  # a feature the observation lacks
    var = rng.uniform(0.1, 1.0, size=(nt, nf))
    weight = rng.uniform(0.5, 1.0, size=(nt, nf))
    model_var = rng.uniform(0.01, 0.1, size=nf)
    features = rng.normal(size=(ns, nt, nm, nf))
    directions = rng.normal(size=(ns, nt, nm, 3, nf))
    feasible = rng.uniform(size=(ns, nt, nm)) > 0.2
    prior = np.diag([1.0, 4.0, 0.5])
    chi2, coef = F.family_profile(
        z, var, weight, model_var, features, directions, feasible, prior, 0, ns, 0, nt, 0, nm
    )
    ref, x = _reference(z, var, weight, model_var, features, directions, feasible, prior)
    np.testing.assert_allclose(chi2, ref, rtol=1e-10)
    np.testing.assert_allclose(coef[feasible], x[feasible], rtol=1e-9, atol=1e-12)
    # a window is the same numbers
    sub, _ = F.family_profile(
        z, var, weight, model_var, features, directions, feasible, prior, 1, 3, 1, 3, 1, 2
    )
    np.testing.assert_allclose(sub, ref[1:3, 1:3, 1:2], rtol=1e-10)


def _step_reference(
    z, var, weight, model_var, features, directions, feasible, prior, speeds, slopes, i, j, k
):
    """``family_step`` in numpy: the residual's neighbour differences, the 5 x 5 normal equations and the
    Schur complement on (speed, slope)."""
    ns, nt = feasible.shape[:2]

    def resid(ii, jj):
        ok = 0 <= ii < ns and 0 <= jj < nt and feasible[ii, jj, k]
        return z[jj] - features[ii, jj, k] if ok else None

    r0, cols = resid(i, j), []
    for (lo, hi), grid, at in (
        ((resid(i - 1, j), resid(i + 1, j)), speeds, i),
        ((resid(i, j - 1), resid(i, j + 1)), slopes, j),
    ):
        if lo is not None and hi is not None:
            cols.append((hi - lo) / (grid[at + 1] - grid[at - 1]))
        elif hi is not None:
            cols.append((hi - r0) / (grid[at + 1] - grid[at]))
        else:
            cols.append((r0 - lo) / (grid[at] - grid[at - 1]))
    m = np.column_stack([*cols, -directions[i, j, k].T])
    w = weight[j] / (var[j] + model_var)
    ok = np.isfinite(r0) & np.isfinite(w) & np.all(np.isfinite(m), axis=1)
    mw = m[ok] * w[ok, None]
    normal = m[ok].T @ mw
    normal[2:, 2:] += prior
    grad = mw.T @ r0[ok]
    x = -np.linalg.solve(normal, grad)
    schur = normal[:2, :2] - normal[:2, 2:] @ np.linalg.solve(normal[2:, 2:], normal[2:, :2])
    cost = float(r0[ok] @ (w[ok] * r0[ok]) + grad @ x)
    return x, schur, cost


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_gauss_newton_step_is_the_normal_equations(seed: int) -> None:
    """The compiled step against numpy at an inner node, at a node whose lower slope neighbour is infeasible
    (one-sided difference) and with features the observation or a template lacks (left out)."""
    rng = np.random.default_rng(10 + seed)
    ns, nt, nm, nf = 4, 5, 2, 17
    speeds, slopes = np.linspace(1.0, 1.15, ns), np.radians(np.linspace(-1.0, 1.0, nt))
    z = rng.normal(size=(nt, nf))
    z[2, 4] = np.nan
    var = rng.uniform(0.1, 1.0, size=(nt, nf))
    weight = rng.uniform(0.5, 1.0, size=(nt, nf))
    model_var = rng.uniform(0.01, 0.1, size=nf)
    features = rng.normal(size=(ns, nt, nm, nf)) * 0.01
    features[1, 3, 1, 6] = np.nan
    directions = rng.normal(size=(ns, nt, nm, 3, nf))
    feasible = np.ones((ns, nt, nm), dtype=bool)
    feasible[2, 1, 0] = False
    prior = np.diag([1.0, 1.0, 0.5])
    for i, j, k in ((1, 2, 0), (2, 2, 0), (1, 2, 1)):
        ok, speed, slope, info, offset, cost = F.family_step(
            z, var, weight, model_var, features, directions, feasible, prior, speeds, slopes, i, j, k
        )
        x, schur, ref_cost = _step_reference(
            z, var, weight, model_var, features, directions, feasible, prior, speeds, slopes, i, j, k
        )
        assert ok
        np.testing.assert_allclose(info, 0.5 * (schur + schur.T), rtol=1e-9)
        assert offset == pytest.approx(x[4], rel=1e-9, abs=1e-12)
        ds, dt = (speeds[i + 1] - speeds[i - 1]) / 2, (slopes[j + 1] - slopes[j - 1]) / 2
        assert speed == pytest.approx(speeds[i] + np.clip(x[0], -ds, ds), rel=1e-12)
        assert slope == pytest.approx(slopes[j] + np.clip(x[1], -dt, dt), rel=1e-9, abs=1e-12)
        inside = abs(x[0]) <= ds and abs(x[1]) <= dt
        assert cost == (pytest.approx(max(ref_cost, 0.0), rel=1e-9) if inside else math.inf)
    # an infeasible node, and one with no feasible neighbour along speed, give no step
    assert not F.family_step(
        z, var, weight, model_var, features, directions, feasible, prior, speeds, slopes, 2, 1, 0
    )[0]
    lonely = feasible.copy()
    lonely[0, 2, 0] = lonely[2, 2, 0] = False
    assert not F.family_step(
        z, var, weight, model_var, features, directions, lonely, prior, speeds, slopes, 1, 2, 0
    )[0]


def test_fit_recovers_speed_slope_and_the_nuisance_of_linear_features() -> None:
    """Features linear in speed, slope and the nuisances (an exact model): the fit lands on the truth between
    grid nodes, with the nuisance's coordinate, whichever node it starts from."""
    rng = np.random.default_rng(3)
    speeds, slopes = np.linspace(1.0, 1.6, 13), np.radians(np.linspace(-4.0, 4.0, 33))
    ns, nt, nm, nf = speeds.size, slopes.size, 3, 40
    a_v, a_t, a_m = rng.normal(size=nf), rng.normal(size=nf) * 20.0, rng.normal(size=nf)
    base = rng.normal(size=nf)
    tang = rng.normal(size=(2, nf)) * 0.5
    vv, tt, mm = np.meshgrid(speeds, slopes, np.arange(nm), indexing="ij")
    features = base + vv[..., None] * a_v + tt[..., None] * a_t + mm[..., None] * a_m
    tangents = np.broadcast_to(tang, (ns, nt, nm, 2, nf)).copy()
    feasible = np.ones((ns, nt, nm), dtype=bool)
    truth_v, truth_t, eta = 1.33, math.radians(1.1), np.array([0.4, -0.3])
    z_row = base + truth_v * a_v + truth_t * a_t + 1.0 * a_m + eta @ tang  # member 1 exactly
    z = np.broadcast_to(z_row, (nt, nf)).copy()  # the observation does not depend on the candidate slope
    var = np.full((nt, nf), 1e-4)
    fit = _family_fit(features, feasible, tangents, np.full(nf, 1e-6), speeds, slopes, 100.0, 100.0, math.inf)
    for start in ((6, 16), (5, 12), (8, 20)):
        got = fit.fit(z, var, start, 1)
        assert got is not None
        speed, slope, info, chi2, node, k, m = got
        assert speed == pytest.approx(truth_v, abs=1e-6)
        assert slope == pytest.approx(truth_t, abs=1e-7)
        assert k == 1 and m == pytest.approx(1.0, abs=1e-6)
        assert chi2 == pytest.approx(0.0, abs=1e-4)  # the prior's share: eta^T P eta = 3e-5
        cov = np.linalg.inv(info)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
    # the profile's nuisance estimate is the truth at the node nearest it
    chi2, best, offset = fit.profile(z, var, range(6, 7), range(20, 21), range(0, 3), np.ones_like(z))
    assert best[0, 0] == 1


def _linear_family(rng: np.random.Generator, nm: int = 3) -> tuple:
    """Features linear in speed, slope and member over a 13 x 33 grid (the test above's model)."""
    speeds, slopes = np.linspace(1.0, 1.6, 13), np.radians(np.linspace(-4.0, 4.0, 33))
    nf = 40
    a_v, a_t, a_m = rng.normal(size=nf), rng.normal(size=nf) * 20.0, rng.normal(size=nf)
    base = rng.normal(size=nf)
    vv, tt, mm = np.meshgrid(speeds, slopes, np.arange(nm), indexing="ij")
    features = base + vv[..., None] * a_v + tt[..., None] * a_t + mm[..., None] * a_m
    return speeds, slopes, features, (base, a_v, a_t, a_m)


def test_the_member_direction_is_one_sided_at_the_familys_last_feasible_member() -> None:
    """Where a neighbouring member is infeasible the member direction is the difference to the feasible one
    (it was zero, and a gait beyond the family's feasible end could not be reached), central elsewhere."""
    speeds, slopes, features, (_, _, _, a_m) = _linear_family(np.random.default_rng(4))
    ns, nt, nm, nf = features.shape
    feasible = np.ones((ns, nt, nm), dtype=bool)
    feasible[:, :5, 2] = False  # the last member infeasible on the first slope columns
    fit = _family_fit(
        features, feasible, np.zeros((ns, nt, nm, 2, nf)), np.ones(nf), speeds, slopes, 1.0, 1.0, math.inf
    )
    member_dir = fit.directions[..., 2, :]
    np.testing.assert_allclose(
        member_dir[:, :5, 1], np.broadcast_to(a_m, (ns, 5, nf)), atol=1e-12
    )  # one-sided
    np.testing.assert_allclose(member_dir[:, 5:, 1], np.broadcast_to(a_m, (ns, nt - 5, nf)), atol=1e-12)
    np.testing.assert_allclose(member_dir[:, :, 0], np.broadcast_to(a_m, (ns, nt, nf)), atol=1e-12)
    assert np.all(member_dir[:, :5, 2] == 0.0)  # an infeasible member has none


def test_a_gait_beyond_the_last_feasible_member_is_reached() -> None:
    """The walk is member 2.6 where member 2 is the family's last feasible one: the fit extrapolates along the
    one-sided member direction and lands on the truth's speed and slope (the prior on the offset is wide)."""
    speeds, slopes, features, (base, a_v, a_t, a_m) = _linear_family(np.random.default_rng(5), nm=4)
    ns, nt, nm, nf = features.shape
    feasible = np.ones((ns, nt, nm), dtype=bool)
    feasible[..., 3] = False
    truth_v, truth_t = 1.27, math.radians(-0.7)
    z = np.broadcast_to(base + truth_v * a_v + truth_t * a_t + 2.6 * a_m, (nt, nf)).copy()
    var = np.full((nt, nf), 1e-4)
    fit = _family_fit(
        features,
        feasible,
        np.zeros((ns, nt, nm, 2, nf)),
        np.full(nf, 1e-6),
        speeds,
        slopes,
        1.0,
        100.0,
        math.inf,
    )
    got = fit.fit(z, var, (5, 16), 2)
    assert got is not None
    speed, slope, _, chi2, _, k, _ = got
    assert k == 2
    assert speed == pytest.approx(truth_v, abs=1e-6) and slope == pytest.approx(truth_t, abs=1e-7)
    assert chi2 == pytest.approx(0.0, abs=1e-3)


def test_the_profiles_quadratic_gives_its_minimum_and_curvature() -> None:
    """On a profiled chi2 that is a quadratic bowl in (speed, slope) the fallback returns its minimum between
    nodes and half its Hessian, in library units, as the information; a node far above the bowl (another
    member's) is left out; a saddle has no minimum."""
    speeds, slopes = np.linspace(1.0, 1.6, 13), np.radians(np.linspace(-4.0, 4.0, 33))
    nf = 4
    fit = _family_fit(
        np.zeros((13, 33, 1, nf)),
        np.ones((13, 33, 1), dtype=bool),
        np.zeros((13, 33, 1, 2, nf)),
        np.ones(nf),
        speeds,
        slopes,
        1.0,
        1.0,
        math.inf,
    )
    rows, cols = range(3, 8), range(10, 27)
    dv, dt = speeds[1] - speeds[0], slopes[1] - slopes[0]
    v0, t0 = 1.27, math.radians(0.3)
    info = np.array([[900.0, 1500.0], [1500.0, 40000.0]])  # positive definite, correlated
    vv, tt = np.meshgrid(speeds[3:8], slopes[10:27], indexing="ij")
    d = np.stack([vv - v0, tt - t0], axis=-1)
    chi2 = 5.0 + np.einsum("abi,ij,abj->ab", d, info, d)
    a, b = np.unravel_index(int(np.argmin(chi2)), chi2.shape)
    chi2_jump = chi2.copy()
    chi2_jump[a + 1, b - 1] += 500.0  # another member's node beside the least one
    for c in (chi2, chi2_jump):
        got = fit._profile_minimum(c, int(a), int(b), rows, cols)
        assert got is not None
        speed, slope, information, cost = got
        assert speed == pytest.approx(v0, abs=1e-9) and slope == pytest.approx(t0, abs=1e-9)
        np.testing.assert_allclose(information, info, rtol=1e-8)
        assert cost == pytest.approx(5.0, abs=1e-8)
    saddle = 5.0 + (vv - v0) ** 2 / dv**2 - (tt - t0) ** 2 / dt**2
    assert fit._profile_minimum(saddle, int(a), int(b), rows, cols) is None


def test_huber_weights_are_filled_for_the_windows_columns_once() -> None:
    """The centre node's Huber weights, column by column as the window moves: on the asked columns the full
    array's, ones elsewhere, and a column already weighted is left as it is."""
    rng = np.random.default_rng(6)
    speeds, slopes, features, _ = _linear_family(rng)
    ns, nt, nm, nf = features.shape
    fit = _family_fit(
        features,
        np.ones((ns, nt, nm), dtype=bool),
        np.zeros((ns, nt, nm, 2, nf)),
        np.full(nf, 0.01),
        speeds,
        slopes,
        1.0,
        1.0,
        3.0,
    )
    z = features[6, :, 1] + rng.normal(scale=0.5, size=(nt, nf))
    var = np.full((nt, nf), 0.01)
    full = huber_weight(np.abs(z - features[6, 16, 1]) / np.sqrt(var + 0.01), 3.0)
    assert np.any(full < 1.0)
    weight, weighted = np.ones_like(z), np.zeros(nt, dtype=bool)
    fit._huber_weight(z, var, (6, 16, 1), range(10, 20), weight, weighted)
    # Exact: the kernel (no fastmath) and numpy do the same correctly rounded operations in the same order.
    np.testing.assert_array_equal(weight[10:20], full[10:20])
    assert np.all(weight[:10] == 1.0) and np.all(weight[20:] == 1.0)
    weight[12] = 0.5  # a weighted column is not computed again
    fit._huber_weight(z, var, (6, 16, 1), range(12, 25), weight, weighted)
    assert np.all(weight[12] == 0.5)
    np.testing.assert_array_equal(weight[20:25], full[20:25])
    assert weighted[10:25].all() and not weighted[:10].any()


def test_fit_without_a_feasible_node_is_none() -> None:
    ns, nt, nm, nf = 3, 3, 1, 8
    fit = _family_fit(
        np.zeros((ns, nt, nm, nf)),
        np.zeros((ns, nt, nm), dtype=bool),
        np.zeros((ns, nt, nm, 2, nf)),
        np.ones(nf),
        np.linspace(1.0, 1.2, ns),
        np.linspace(-0.1, 0.1, nt),
        1.0,
        1.0,
        3.0,
    )
    assert fit.fit(np.zeros((nt, nf)), np.ones((nt, nf)), (1, 1), 0) is None


def test_the_bank_fits_the_family_only_where_the_library_has_matching_tangents() -> None:
    from dualslip_ros.estimator.matching.template_bank import TemplateBank
    from dualslip_ros.library.gait_library import load_library

    lib = load_library(None)
    on = 60.0 / (lib.mass * lib.gravity)
    fit = FamilyFitSettings(tangent_sd=1.0, member_sd=0.5, huber=math.inf)

    def bank(bins: int, family: FamilyFitSettings | None) -> TemplateBank:
        return TemplateBank.of(
            lib, BankSettings(threshold_on_bw=on, threshold_off_bw=0.5 * on, bins=bins, family=family)
        )

    assert bank(10, fit).family_fit is not None
    assert bank(10, None).family_fit is None  # asked not to
    assert bank(8, fit).family_fit is None  # tangents are of 10 bins
