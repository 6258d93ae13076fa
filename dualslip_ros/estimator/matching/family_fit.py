"""The step's match over the whole gait family: the two directions the library does not sample, and the
member coordinate, as nuisances of a linear fit at every grid node near the match.

The periodic gaits at one (speed, slope) form a three-dimensional family (:mod:`dualslip_ros.library
.family_measure`); the library samples one coordinate of it, the step duration (its members). A walker's
gait lies anywhere in the other two, and there its features differ from every member's by more than the
difference a change of speed or slope makes: the match of :meth:`.template_bank.TemplateBank.refine` then
lands at another (speed, slope) whose member happens to look alike (the evaluation's base gait b, 1.42 m/s
and -5.3 deg, at 1.35 m/s and -5.9 deg). With the library's tangents (:mod:`dualslip_ros.library
.family_tangents`: ``D``, the features' derivatives along the two directions at every member) and the
derivative along the member axis (central differences of neighbouring members), the template at node ``n``
is ``h_n + D_n^T a`` with ``a`` = (the two tangent coordinates, the member offset) and the prior
``a ~ N(0, diag(s_t^2, s_t^2, s_m^2))``. Per node the minimum over ``a`` is linear least squares:

    chi2_n = r^T W r - g^T (A + P)^-1 g,   r = z - h_n,  g = D_n W r,  A = D_n W D_n^T,  P = prior^-1

with ``W`` the features' inverse variances (sensor noise of the bin averages plus the library's model
error; Huber weights from the centre node's residuals, one IRLS pass). The member direction is the central
difference of the neighbouring members, one-sided at the family's last feasible member (a walker's gait
may lie beyond it: at 1.2 m/s on level ground the library's family ends at +4 % step time, the evaluation's
gait is at +7 %). The window is the plain match's node +-``WINDOW_SPEEDS`` speed rows, +-``WINDOW_SLOPES``
slope columns and its member +-1; the member is profiled out (the least ``chi2`` at each (speed, slope)).
A best node on the window's border moves the window, up to ``WINDOW_MOVES`` times: the GRF and timing
place the slope less sharply than the speed, and the profile's minimum can lie several windows' widths of
slope away from the plain match's node.

From the least node one Gauss-Newton step over (speed, slope) and the nuisances jointly (the residual's
derivatives in speed and slope taken between neighbouring nodes) gives the continuous estimate; its
information is the Schur complement of the normal matrix on (speed, slope), the marginal information over
the nuisances, so it carries their correlation with the slope and speed. Where that step leaves its cell
(the linearisation does not hold over it), the estimate is the minimum of the quadratic fitted (least
squares) to the profiled ``chi2`` at the nodes within ``PROFILE_SPEEDS`` rows and ``PROFILE_SLOPES`` columns
of the least one, leaving out nodes ``PROFILE_JUMP`` above it (another member's bowl), and its information
half that quadratic's Hessian: the curvature of the profile likelihood, again marginal over the nuisances.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.matching import _family_kernels as _family
from dualslip_ros.estimator.matching.template_grid import TemplateGrid, contiguous
from dualslip_ros.estimator.part_settings import FamilyFitSettings

# The window around the plain match's node: +-2 speed rows and +-8 slope columns (2 deg on the shipped
# 0.25 deg grid), moved up to 4 times (8 deg of slope in all) while its least node lies on its border: the
# GRF and timing place the slope less sharply than the speed: the plain match put the evaluation set's base
# gait b (1.42 m/s, -5.3 deg) at 1.35 m/s and -5.9 deg, 0.07 m/s and 0.6 deg off
WINDOW_SPEEDS = 2
WINDOW_SLOPES = 8
WINDOW_MOVES = 4
# nodes either side of the profile's least one that its quadratic is fitted to: 3 x 5 nodes, the fewest that
# determine a quadratic in two variables (6 coefficients) with a node's worth of margin on each side
PROFILE_SPEEDS = 1
PROFILE_SLOPES = 2
# chi2 above the least node's beyond which a node is left out of the quadratic: neighbouring speed rows sit
# 20-70 above it, a node where another member is feasible or the tangents are missing 300 and more
PROFILE_JUMP = 150.0


class FamilyFit:
    """The linear fit over the family's nuisance directions near a node (see the module docstring)."""

    def __init__(self, grid: TemplateGrid, tangents: np.ndarray, settings: FamilyFitSettings) -> None:
        """``grid``: the features of every member over the grid and their model error; ``tangents``
        (ns, nt, nm, 2, nf) the features' derivatives along the family's two other directions (NaN: none
        there); ``settings``: the priors' sds and Huber's threshold."""
        self.settings = settings
        features, feasible = grid.features, grid.feasible
        ns, nt, nm, nf = features.shape
        member = np.zeros((ns, nt, nm, nf))
        ok = feasible[..., None] & np.isfinite(features)
        f = np.where(ok, features, 0.0)
        for k in range(nm):
            # Central differences where both neighbours are feasible, one-sided at the family's feasible end
            # (a walker's gait may lie beyond the library's last feasible member there).
            lo, hi = max(k - 1, 0), min(k + 1, nm - 1)
            here = ok[:, :, k]
            up, down = ok[:, :, hi] & (hi > k), ok[:, :, lo] & (lo < k)
            central = (f[:, :, hi] - f[:, :, lo]) / max(hi - lo, 1)
            member[:, :, k] = np.where(
                up & down,
                central,
                np.where(
                    here & up, f[:, :, hi] - f[:, :, k], np.where(here & down, f[:, :, k] - f[:, :, lo], 0.0)
                ),
            )
        directions = np.concatenate([np.nan_to_num(tangents, nan=0.0), member[:, :, :, None, :]], axis=3)
        self.directions = contiguous(directions)  # (ns, nt, nm, 3, nf)
        self.features = contiguous(features)
        self.feasible = np.ascontiguousarray(feasible, dtype=np.bool_)
        self.model_var = contiguous(grid.model_var)
        self.speeds = contiguous(grid.speeds)
        self.slopes = contiguous(grid.slopes)
        t_sd, m_sd = settings.tangent_sd, settings.member_sd
        self.prior = contiguous(np.diag([1.0 / t_sd**2, 1.0 / t_sd**2, 1.0 / max(m_sd, 1e-3) ** 2]))
        self.huber = float(settings.huber)

    def profile(
        self, z: np.ndarray, var: np.ndarray, rows: range, cols: range, members: range, weight: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``chi2`` profiled over the nuisances and the member: (len(rows), len(cols)), with the member index
        and the fitted member offset at each node (inf where no member is feasible). The per-node fit is
        :func:`._family_kernels.family_profile`."""
        chi2, coef = _family.family_profile(
            z=contiguous(z),
            var=contiguous(var),
            weight=contiguous(weight),
            model_var=self.model_var,
            features=self.features,
            directions=self.directions,
            feasible=self.feasible,
            prior=self.prior,
            i_lo=rows.start,
            i_hi=rows.stop,
            j_lo=cols.start,
            j_hi=cols.stop,
            k_lo=members.start,
            k_hi=members.stop,
        )
        best = np.argmin(chi2, axis=2)
        take = np.take_along_axis
        return (
            take(chi2, best[..., None], axis=2)[..., 0],
            best + members.start,
            take(coef[..., 2], best[..., None], axis=2)[..., 0],
        )

    def fit(
        self, z: np.ndarray, var: np.ndarray, node: tuple[int, int], member: int
    ) -> tuple[float, float, np.ndarray, float, tuple[int, int], int, float] | None:
        """``(speed, slope, information (2, 2), chi2, node, member index, member coordinate)`` of the fit near
        ``node`` = (speed row, slope column) and ``member`` (library units); None without a usable minimum.
        ``z``, ``var`` (nt, nf): the observation's features and their sensor variances per candidate slope."""
        ns, nt, nm = self.feasible.shape
        z, var = contiguous(z), contiguous(var)
        i0, j0 = node
        centre = (i0, j0, member)
        weight = np.ones_like(z)
        weighted = np.zeros(nt, dtype=bool)
        for _ in range(WINDOW_MOVES + 1):
            rows = range(max(i0 - WINDOW_SPEEDS, 0), min(i0 + WINDOW_SPEEDS + 1, ns))
            cols = range(max(j0 - WINDOW_SLOPES, 0), min(j0 + WINDOW_SLOPES + 1, nt))
            members = range(max(member - 1, 0), min(member + 2, nm))
            self._huber_weight(z, var, centre=centre, cols=cols, weight=weight, weighted=weighted)
            chi2, best_member, offset = self.profile(
                z, var, rows=rows, cols=cols, members=members, weight=weight
            )
            if not np.any(np.isfinite(chi2)):
                return None
            a, b = np.unravel_index(int(np.argmin(chi2)), chi2.shape)
            i, j = rows.start + int(a), cols.start + int(b)
            inner = rows.start < i < rows.stop - 1 or i in (0, ns - 1)
            inner &= cols.start < j < cols.stop - 1 or j in (0, nt - 1)
            if inner:
                break
            i0, j0, member = i, j, int(best_member[a, b])
        k = int(best_member[a, b])
        got = self._gauss_newton(z, var, weight=weight, i=i, j=j, k=k)
        if got is not None and math.isfinite(got[4]):
            speed, slope, info, offset_m, cost = got
            m = k + float(np.clip(offset_m, -0.5, 0.5))
            return speed, slope, info, min(cost, float(chi2[a, b])), (i, j), k, m
        # The linearised step left the cell (or had no minimum): the profile's own quadratic.
        m = k + float(np.clip(offset[a, b], -0.5, 0.5))
        quad = self._profile_minimum(chi2, a=int(a), b=int(b), rows=rows, cols=cols)
        if quad is not None:
            speed, slope, info, cost = quad
            return speed, slope, info, min(cost, float(chi2[a, b])), (i, j), k, m
        if got is None:
            return None
        speed, slope, info, offset_m, _ = got
        return speed, slope, info, float(chi2[a, b]), (i, j), k, k + float(np.clip(offset_m, -0.5, 0.5))

    def _profile_minimum(
        self, chi2: np.ndarray, a: int, b: int, rows: range, cols: range
    ) -> tuple[float, float, np.ndarray, float] | None:
        """The minimum of the quadratic fitted to the profiled ``chi2`` at the nodes within
        ``PROFILE_SPEEDS`` rows and ``PROFILE_SLOPES`` columns of its least node ``(a, b)`` (window indices):
        ``(speed, slope, information, chi2)``, the information half the quadratic's Hessian (the profile's
        curvature: the marginal information over the nuisances); None where the quadratic has no minimum
        or too few nodes are feasible."""
        ra = range(max(a - PROFILE_SPEEDS, 0), min(a + PROFILE_SPEEDS + 1, chi2.shape[0]))
        cb = range(max(b - PROFILE_SLOPES, 0), min(b + PROFILE_SLOPES + 1, chi2.shape[1]))
        if len(ra) < 3 or len(cb) < 3:
            return None
        u, v = np.meshgrid(np.arange(ra.start, ra.stop) - a, np.arange(cb.start, cb.stop) - b, indexing="ij")
        c = chi2[ra.start : ra.stop, cb.start : cb.stop]
        # A node whose chi2 jumps (another member feasible there, no tangents of its own) is not on the
        # minimum's quadratic bowl.
        ok = np.isfinite(c) & (c - chi2[a, b] < PROFILE_JUMP)
        if np.count_nonzero(ok) < 6:
            return None
        u, v, c = u[ok].astype(float), v[ok].astype(float), c[ok]
        basis = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
        coef, *_ = np.linalg.lstsq(basis, c, rcond=None)
        hess = np.array([[2.0 * coef[3], coef[4]], [coef[4], 2.0 * coef[5]]])
        if not (hess[0, 0] > 0.0 and np.linalg.det(hess) > 0.0):
            return None
        delta = np.clip(-np.linalg.solve(hess, coef[1:3]), -1.0, 1.0)
        cost = float(coef[0] + coef[1:3] @ delta + 0.5 * delta @ hess @ delta)
        i, j = rows.start + a, cols.start + b
        ns, nt = self.speeds.size, self.slopes.size
        ds = float(self.speeds[min(i + 1, ns - 1)] - self.speeds[max(i - 1, 0)]) / 2.0
        dt = float(self.slopes[min(j + 1, nt - 1)] - self.slopes[max(j - 1, 0)]) / 2.0
        scale = np.array([1.0 / ds, 1.0 / dt])
        info = 0.5 * hess * np.outer(scale, scale)
        return (
            float(self.speeds[i] + delta[0] * ds),
            float(self.slopes[j] + delta[1] * dt),
            info,
            max(cost, 0.0),
        )

    def _gauss_newton(
        self, z: np.ndarray, var: np.ndarray, weight: np.ndarray, i: int, j: int, k: int
    ) -> tuple[float, float, np.ndarray, float, float] | None:
        """One Gauss-Newton step from node ``(i, j)`` of member ``k`` over ``x = (speed, slope, a)``:
        ``r(x) = r_0 + J_v dv + J_t dt - D^T a`` (``J`` central differences of the residual ``z_j - h_ij``
        between the neighbouring nodes, one-sided at a border), minimising ``r^T W r + a^T P a``. Returns
        ``(speed, slope, information, member offset, chi2)``: the step limited to one grid spacing, the
        information the Schur complement of the normal matrix on (speed, slope), i.e. marginal over the
        nuisances, ``chi2`` the linearised minimum's (inf when the step was limited); None where there is
        no step (:func:`._family_kernels.family_step`)."""
        ok, speed, slope, info, offset, cost = _family.family_step(
            z=contiguous(z),
            var=contiguous(var),
            weight=contiguous(weight),
            model_var=self.model_var,
            features=self.features,
            directions=self.directions,
            feasible=self.feasible,
            prior=self.prior,
            speeds=self.speeds,
            slopes=self.slopes,
            i=i,
            j=j,
            k=k,
        )
        return (float(speed), float(slope), info, float(offset), float(cost)) if ok else None

    def _huber_weight(
        self,
        z: np.ndarray,
        var: np.ndarray,
        centre: tuple[int, int, int],
        cols: range,
        weight: np.ndarray,
        weighted: np.ndarray,
    ) -> None:
        """Huber's weight ``min(1, c / |u|)`` of the residual ``u`` (in sigmas) against the template of the
        ``centre`` node (speed row, slope column, member; one IRLS pass) into ``weight`` (candidate slope,
        feature) for the columns ``cols`` not ``weighted`` yet (only the window's are needed; ones without
        Huber or without a feasible centre)."""
        i, j, k = centre
        if not math.isfinite(self.huber) or not self.feasible[i, j, k]:
            return
        template = self.features[i, j, k]
        _family.huber_columns(
            z=z,
            var=var,
            model_var=self.model_var,
            template=template,
            huber=self.huber,
            c_lo=cols.start,
            c_hi=cols.stop,
            weight=weight,
            weighted=weighted,
        )


def huber_weight(u: np.ndarray, c: float) -> np.ndarray:
    """Huber's IRLS weight ``min(1, c / |u|)`` of residuals ``u`` in sigmas (1 where ``u`` is not finite)."""
    return np.where(np.isfinite(u) & (u > c), c / np.maximum(u, 1e-300), 1.0)
