"""A bank's templates over the library's grid, and the model error the likelihood gives them.

Contract: a :class:`TemplateGrid` is what the grid search (:mod:`.search_layout`), the single-member
refinement (:mod:`.member_refinement`) and the family fit (:mod:`.family_fit`) read: the features of every
member at every (speed, slope) node of the whole step, or of a step prefix (:mod:`.step_prefix`), their
feasibility, the grid's axes and the features' model-error variance. :func:`model_variance` is that
variance's estimate from the library itself: what linear interpolation between grid cells cannot follow,
``s_model^2 = scale^2 mean((h_(i+1) - 2 h_i + h_(i-1))^2) / 6`` per feature over both grid axes (the RMS
second difference over sqrt(6): curvature and solver jitter), plus a floor per channel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Model-error floors per channel (CoM velocity x, y in sqrt(g L); the legs' GRF x, y in body weights) and
# of the phase durations (in sqrt(L / g)): for a 1 m leg and 80 kg 3 mm/s, 2.4 N and 0.6 ms, no feature
# weighed as surer than that; above the float16 resolution (5e-4 of the value) the compact slices store
# their templates in.
CHANNEL_FLOOR = np.array([1e-3, 1e-3, 3e-3, 3e-3, 3e-3, 3e-3])
DURATION_FLOOR = 2e-3


@dataclass(frozen=True, eq=False)
class TemplateGrid:
    """The templates' features over the grid (see the module docstring).

    Attributes
    ----------
    features : ndarray, shape (ns, nt, nm, nf)
        The features of member ``k`` at speed row ``i`` and slope column ``j`` (NaN where infeasible).
    feasible : ndarray of bool, shape (ns, nt, nm)
        Where the library holds a gait.
    speeds : ndarray, shape (ns,)
        The grid's speeds, library m/s.
    slopes : ndarray, shape (nt,)
        The grid's slopes, rad.
    model_var : ndarray, shape (nf,)
        The features' model-error variance (:func:`model_variance`).
    observed : int
        How many features an observation holds (all ``nf`` for the whole step, fewer for a prefix).
    """

    features: np.ndarray
    feasible: np.ndarray
    speeds: np.ndarray
    slopes: np.ndarray
    model_var: np.ndarray
    observed: int


def model_variance(features: np.ndarray, bins: int, scale: float) -> np.ndarray:
    """The features' model-error variance (nf,) from ``features`` (ns, nt, nm, nf) of ``bins`` bins per
    phase, the second-difference estimate times ``scale`` squared plus the floors (module docstring)."""
    h = features
    parts = []
    for axis in (0, 1):
        if h.shape[axis] < 3:
            continue
        a = np.moveaxis(h, axis, 0)
        d2 = a[2:] - 2 * a[1:-1] + a[:-2]
        ok = np.isfinite(d2)
        cnt = ok.sum(axis=(0, 1, 2))
        sq = np.nansum(np.where(ok, d2 * d2, 0.0), axis=(0, 1, 2))
        parts.append(np.where(cnt > 0, sq / np.maximum(cnt, 1), 0.0))
    var = scale**2 * (sum(parts) / 6.0 if parts else np.zeros(h.shape[3]))
    floor = np.concatenate([np.repeat(CHANNEL_FLOOR, 3 * bins), np.full(3, DURATION_FLOOR)])
    return var + floor**2


def contiguous(a: np.ndarray) -> np.ndarray:
    """``a`` as C-contiguous float64 (the kernels' layout); no copy when it already is."""
    return np.ascontiguousarray(a, dtype=np.float64)
