"""The single-member refinement of a step's match: the continuous minimum near the grid search's best node.

Contract: :meth:`MemberRefinement.refine` gives the continuous ``(speed, slope)`` and the member coordinate
near a node, and the Fisher information marginal over the member. Per member ``k - 1, k, k + 1`` around the
best one: the bilinear minimum over the cells that span two speed rows and eight slope columns around the
node (Gauss-Newton, :func:`._search_kernels.solve_near`; one IRLS pass for Huber's weights). Across members:
(speed, slope) are the best member's; the parabola through the three minima gives the member coordinate
``m``; the information is the best member's widened along the direction ``g = d(speed, slope)/dm`` in which
the best fit moves with the member, ``Cov = J^-1 + var(m) g g^T``, ``var(m) = 2 / (d^2 chi2 / dm^2)`` (at
least the 1/12 of a member spacing that picking a member leaves, and at least ``member_sd^2``).
:meth:`MemberRefinement.refine_member` is one member's bilinear minimum.

The estimator uses it where the library has no family tangents (or the family fit has no minimum,
:mod:`.family_fit`).
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.matching import _search_kernels as _search
from dualslip_ros.estimator.matching.family_fit import huber_weight
from dualslip_ros.estimator.matching.observation import Measurement, Observation
from dualslip_ros.estimator.matching.template_grid import TemplateGrid, contiguous
from dualslip_ros.library.grid import spacing


class MemberRefinement:
    """Per member: contiguous features and its usable cells (all four corners feasible)."""

    def __init__(self, grid: TemplateGrid, huber: float, member_sd: float) -> None:
        """``huber``: Huber's threshold in sigmas (inf: none); ``member_sd`` (member spacings): the least sd
        of the member coordinate."""
        self._grid = grid
        self.huber = huber
        self.member_var_floor = float(member_sd) ** 2
        features, feasible = grid.features, grid.feasible
        ns, nt, nm, _ = features.shape
        self.members = nm
        self._member_features = [contiguous(features[:, :, k]) for k in range(nm)]
        self._cell_ok = []
        for k in range(nm):
            ok = np.zeros((max(ns - 1, 1), max(nt - 1, 1)), dtype=bool)
            for i0 in range(ok.shape[0]):
                for j0 in range(ok.shape[1]):
                    i1, j1 = min(i0 + 1, ns - 1), min(j0 + 1, nt - 1)
                    ok[i0, j0] = bool(feasible[[i0, i1, i0, i1], [j0, j0, j1, j1], k].all())
            self._cell_ok.append(ok)

    def refine(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """Continuous minimum of ``chi2`` over speed, slope and the member coordinate near ``node`` (row
        ``i nm + k``, column ``j``; module docstring). The member is a nuisance: the information about
        (speed, slope) is the marginal one."""
        nm = self.members
        observed = self._grid.observed
        row, j = node
        i, k = divmod(row, nm)
        fits = [
            (kk, *self.refine_member(obs, i=i, j=j, k=kk, node_chi2=float(chi2_grid[i * nm + kk, j])))
            for kk in (k - 1, k, k + 1)
            if 0 <= kk < nm
        ]
        best = min(fits, key=lambda f: f[1])
        kb, cost, speed, slope, info = best
        member = float(kb)
        if len(fits) == 1:
            return _measurement(
                speed, slope, info, cost=cost, dof=observed - 2, node=(i, j), member=member, index=kb
            )
        # Cov = J^-1 + var(m) g g^T with g = d(speed, slope)/dm along the profile of best fits and
        # var(m) = 2 / (d^2 chi2 / dm^2) from the parabola (that of the family's whole range where it has no
        # minimum, or the valley of equal fits along the member is flatter than that).
        g = np.array([fits[-1][2] - fits[0][2], fits[-1][3] - fits[0][3]]) / (fits[-1][0] - fits[0][0])
        var_m = wide = (nm - 1) ** 2 / 12.0  # no minimum among the three: anywhere in the family's range
        if len(fits) == 3 and kb == k:
            c0, c1, c2 = fits[0][1], fits[1][1], fits[2][1]
            curv = c0 - 2.0 * c1 + c2
            if curv > 0.0 and math.isfinite(curv):
                # chi2 is far from quadratic over a member spacing (4 % of step time): the parabola places the
                # member coordinate (reported as the cadence), but (speed, slope) stay the best member's,
                # which leaves at most half a spacing, variance 1/12, to the covariance below.
                member = k + min(max(0.5 * (c0 - c2) / curv, -0.5), 0.5)
                var_m = min(max(2.0 / curv, 1.0 / 12.0), wide)
        var_m = max(var_m, self.member_var_floor)
        try:
            cov = np.linalg.inv(0.5 * (info + info.T)) + var_m * np.outer(g, g)
            info = np.linalg.inv(cov) if np.all(np.isfinite(cov)) else info
        except np.linalg.LinAlgError:
            pass
        return _measurement(
            speed, slope, info, cost=cost, dof=observed - 3, node=(i, j), member=member, index=kb
        )

    def refine_member(
        self, obs: Observation, i: int, j: int, k: int, node_chi2: float
    ) -> tuple[float, float, float, np.ndarray]:
        """``(cost, speed, slope, information)`` of the bilinear minimum of member ``k`` near node ``(i, j)``
        (``node_chi2``: the grid's chi2 there)."""
        speeds, slopes = self._grid.speeds, self._grid.slopes
        features = self._member_features[k]
        model_var = self._grid.model_var
        if math.isfinite(self.huber) and np.isfinite(features[i, j, 0]):
            # Huber by reweighting (one IRLS pass): a feature beyond c sigma of the node's template
            # counts with weight c / |u|, i.e. its total variance divided by that.
            total = obs.var[j] + model_var
            weight = huber_weight(np.abs(obs.z[j] - features[i, j]) / np.sqrt(total), self.huber)
            model_var = np.ascontiguousarray(
                np.where(np.isfinite(weight), total / weight - obs.var[j], model_var)
            )
        i0, i1, j0, j1, cost, u, v, jtj = _search.solve_near(
            z=obs.z,
            var=obs.var,
            model_var=model_var,
            features=features,
            cell_ok=self._cell_ok[k],
            i=i,
            j=j,
        )
        if i0 < 0:
            # No fully feasible cell near the node: the node itself, curvature from the spacing.
            d = np.array([spacing(speeds), spacing(slopes)])
            return node_chi2, float(speeds[i]), float(slopes[j]), np.diag(1.0 / d**2)
        s0, s1 = float(speeds[i0]), float(speeds[i1])
        t0, t1 = float(slopes[j0]), float(slopes[j1])
        ds, dt = (s1 - s0) or 1.0, (t1 - t0) or 1.0  # J^T J is per unit u, v of the cell
        info = np.array(
            [[jtj[0, 0] / (ds * ds), jtj[0, 1] / (ds * dt)], [jtj[1, 0] / (ds * dt), jtj[1, 1] / (dt * dt)]]
        )
        return float(cost), s0 + u * (s1 - s0), t0 + v * (t1 - t0), info


def _measurement(
    speed: float,
    slope: float,
    info: np.ndarray,
    *,
    cost: float,
    dof: int,
    node: tuple[int, int],
    member: float,
    index: int,
) -> Measurement:
    """The refinement's :class:`~.observation.Measurement`."""
    return Measurement(
        speed=speed,
        slope=slope,
        information=info,
        chi2=float(cost),
        dof=dof,
        node=node,
        member=member,
        member_index=index,
    )
