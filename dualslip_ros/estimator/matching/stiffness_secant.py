"""One step's measurement of the wearer's leg stiffness: the match continued along the slices' stiffness axis.

The stiffness slices (:mod:`dualslip_ros.library.stiffness_set`) sample ``u = log k~`` coarsely (16-27 %
apart). At the node ``n`` = (speed row, slope column, member) of the step's match against slice ``s``, the
features' derivative along ``u`` is the central difference of the neighbouring slices' features at the same
node (one-sided at the set's ends), ``d_u = (h_{s+1} - h_{s-1}) / (u_{s+1} - u_{s-1})``: the slices share
their grid, and member ``k`` is the gait of the same relative step time in each. With the features'
derivatives in speed and slope (central differences between the node's grid neighbours) and the family's
nuisance directions ``D`` (:mod:`.family_fit`), the step's features near ``n`` are linear in

    beta = (d speed, d slope, d u, a_1, a_2, d member):   z ~ h_n + X beta,

and the weighted least squares with the nuisance prior ``P = diag(0, 0, 0, s_t^-2, s_t^-2, s_m^-2)``,
``beta = (X^T W X + P)^-1 X^T W r`` (``r = z - h_n``; ``W`` the inverse variances of the sensor noise and
the library's model error, Huber weights from ``r``), gives ``d u`` and its variance, the ``(3, 3)`` element
of ``(X^T W X + P)^-1`` times ``max(1, chi2 / dof)``: marginal over speed, slope and the nuisances, so what
a change of speed or of gait could explain as well is not taken for stiffness.

The same fit says how the match moves with the stiffness: holding ``d u`` at ``delta`` moves the least
squares' speed and slope by ``C_vu / C_uu delta`` and ``C_tu / C_uu delta`` (``C`` that inverse, the
conditional mean of a Gaussian), which carries a slice's match to the wearer's stiffness between slices.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.matching.observation import Measurement, Observation
from dualslip_ros.estimator.matching.template_bank import TemplateBank


@dataclass(frozen=True)
class StiffnessSecant:
    """A step's ``log k~`` offset from a slice and its variance, and the match's speed (m/s of the library)
    and slope (rad) per unit of ``log k~`` offset."""

    offset: float
    var: float
    speed_per_u: float
    slope_per_u: float


def stiffness_offset(
    banks: Sequence[TemplateBank],
    log_k: np.ndarray,
    s: int,
    meas: Measurement,
    obs: Observation,
) -> StiffnessSecant | None:
    """The step's ``log k~`` offset from slice ``s`` (its match ``meas``, ``obs`` on the slices' common grid),
    see the module docstring, the nuisances' prior that of the slice's family fit; None where the node's
    derivatives are not all defined."""
    bank = banks[s]
    i, j = meas.node
    k = meas.member_index
    h = bank.features[i, j, k]
    node = (i, j, k)
    d_u = _slice_derivative(banks, log_k, s=s, node=node)
    d_v = _grid_derivative(bank, node, axis=0)
    d_th = _grid_derivative(bank, node, axis=1)
    if d_u is None or d_v is None or d_th is None:
        return None
    cols = [d_v, d_th, d_u]
    prior = [0.0, 0.0, 0.0]
    fit = bank.family_fit
    if fit is not None:
        directions = fit.directions[i, j, k]  # (3, nf): the two tangents and the member direction
        cols += [directions[0], directions[1], directions[2]]
        t_sd, m_sd = fit.settings.tangent_sd, fit.settings.member_sd
        prior += [t_sd**-2, t_sd**-2, max(m_sd, 1e-3) ** -2]
    x = np.stack(cols, axis=1)  # (nf, p)
    r = obs.z[j] - h
    w = 1.0 / (obs.var[j] + bank.model_var)
    ok = np.isfinite(r) & np.isfinite(w) & np.all(np.isfinite(x), axis=1)
    if np.count_nonzero(ok) <= x.shape[1]:
        return None
    r, w, x = r[ok], w[ok], x[ok]
    if math.isfinite(bank.huber):  # one IRLS pass, as the match's
        u = np.abs(r) * np.sqrt(w)
        w = w * np.where(u > bank.huber, bank.huber / np.maximum(u, 1e-300), 1.0)
    normal = x.T @ (w[:, None] * x) + np.diag(prior)
    try:
        cov = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        return None
    beta = cov @ (x.T @ (w * r))
    res = r - x @ beta
    dof = max(r.size - x.shape[1], 1)
    red = float(np.sum(w * res * res)) / dof
    var = float(cov[2, 2]) * max(1.0, red)
    if not (math.isfinite(beta[2]) and math.isfinite(var) and var > 0.0):
        return None
    return StiffnessSecant(
        offset=float(beta[2]),
        var=var,
        speed_per_u=float(cov[0, 2] / cov[2, 2]),
        slope_per_u=float(cov[1, 2] / cov[2, 2]),
    )


REACH = 2  # grid steps (or slices) a derivative looks for a feasible neighbour on each side


def _difference(at: int, values: np.ndarray, node: Callable[[int], np.ndarray | None]) -> np.ndarray | None:
    """``d h / d value`` at index ``at`` of the axis ``values``: between the nearest feasible neighbours
    within ``REACH`` on each side (central), else one of them and the node itself (one-sided); ``node(q)``
    gives the features at index ``q`` or None where they are not defined."""
    here = node(at)
    if here is None:
        return None

    def neighbour(step: int) -> tuple[int, np.ndarray] | None:
        for q in range(at + step, at + step * (REACH + 1), step):
            if 0 <= q < values.size:
                f = node(q)
                if f is not None:
                    return q, f
        return None

    lo, hi = neighbour(-1), neighbour(+1)
    if lo is not None and hi is not None:
        return (hi[1] - lo[1]) / (values[hi[0]] - values[lo[0]])
    if hi is not None:
        return (hi[1] - here) / (values[hi[0]] - values[at])
    if lo is not None:
        return (here - lo[1]) / (values[at] - values[lo[0]])
    return None


def _features(bank: TemplateBank, node: tuple[int, int, int]) -> np.ndarray | None:
    """The features of ``bank`` at ``node`` = (speed row, slope column, member), None where it is outside
    the grid, infeasible or not finite."""
    i, j, k = node
    if (
        not (0 <= i < bank.feasible.shape[0] and 0 <= j < bank.feasible.shape[1])
        or not bank.feasible[i, j, k]
    ):
        return None
    f = bank.features[i, j, k]
    return f if np.all(np.isfinite(f)) else None


def _slice_derivative(
    banks: Sequence[TemplateBank], log_k: np.ndarray, *, s: int, node: tuple[int, int, int]
) -> np.ndarray | None:
    """``d h / d u`` at ``node`` (speed row, slope column, member) of slice ``s``, between the slices that
    have the node."""
    return _difference(s, log_k, lambda q: _features(banks[q], node))


def _grid_derivative(bank: TemplateBank, node: tuple[int, int, int], axis: int) -> np.ndarray | None:
    """``d h / d speed`` (axis 0, per m/s of the library) or ``d h / d slope`` (axis 1, per rad) at the node,
    between its grid neighbours where they are feasible."""
    i, j, k = node
    if axis == 0:
        return _difference(i, bank.lib.speeds, lambda q: _features(bank, (q, j, k)))
    return _difference(j, bank.lib.slopes, lambda q: _features(bank, (i, q, k)))
