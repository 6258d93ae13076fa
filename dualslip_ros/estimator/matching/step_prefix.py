"""The step so far: the features a gait event has seen, for a provisional match within the step.

A step's features (:mod:`dualslip_ros.library.template_features`) are laid out per signal (CoM velocity
``x, y``; leg A's GRF ``x, y``; leg B's ``x, y``) over the three phases' bins (SS_A from mid-stance A, DS,
SS_B to mid-stance B), then the three phase durations. At leg B's touchdown the first phase has been
walked, at leg A's lift-off the first two: the *prefix* of ``phases`` phases. Its features are the
walked phases' bins and durations, with the CoM velocity bins centred on their own time-weighted mean
(the whole step's mean is not known yet; the templates' are re-centred alike, each with its own phase
durations as weights). The other features are set to zero on both sides, so that they add nothing to a
``chi2`` and the family's directions have no component along them.

The maps are linear in the features for given weights, so the family's tangents are mapped with the
weights of the member they belong to (the weights' own derivative along the family is left out: a
provisional match's approximation).
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.library.template_features import N_SIGNALS

PHASES = 3  # SS_A, DS, SS_B: a prefix of 3 phases is the whole step
VELOCITY_SIGNALS = 2  # the first two signals are the CoM velocity's, centred on their mean


def prefix_mask(bins: int, phases: int) -> np.ndarray:
    """``(nf,)`` True at the features of the first ``phases`` phases (their bins and durations)."""
    if not 1 <= phases <= PHASES:
        raise ParameterError(f"a step prefix holds 1 to {PHASES} phases, not {phases}")
    nb = PHASES * bins
    mask = np.zeros(N_SIGNALS * nb + PHASES, dtype=bool)
    for signal in range(N_SIGNALS):
        mask[signal * nb : signal * nb + phases * bins] = True
    mask[N_SIGNALS * nb : N_SIGNALS * nb + phases] = True
    return mask


def prefix_weights(durations: np.ndarray, bins: int, phases: int) -> np.ndarray:
    """``(..., phases bins)`` the time weights of the walked bins (summing to 1) from the phase durations
    ``(..., >= phases)``: a phase's bins share its duration equally."""
    d = np.repeat(np.asarray(durations, dtype=float)[..., :phases] / bins, bins, axis=-1)
    return d / np.sum(d, axis=-1, keepdims=True)


def restrict(values: np.ndarray, weights: np.ndarray, bins: int, phases: int) -> np.ndarray:
    """A copy of ``values`` (..., nf) (features, or their derivatives) as the prefix sees them: the walked
    CoM velocity bins less their ``weights``-mean (weights broadcast against ``values[..., :phases bins]``),
    every unwalked feature zero."""
    out = np.array(values, dtype=float, copy=True)
    nb = PHASES * bins
    walked = phases * bins
    for signal in range(VELOCITY_SIGNALS):
        block = out[..., signal * nb : signal * nb + walked]
        block -= np.sum(block * weights, axis=-1, keepdims=True)
    out[..., ~prefix_mask(bins, phases)] = 0.0
    return out


def durations_of(features: np.ndarray, bins: int) -> np.ndarray:
    """The three phase durations ``(..., 3)`` held at the end of features ``(..., nf)``."""
    start = N_SIGNALS * PHASES * bins
    return features[..., start : start + PHASES]


def prefix_arrays(
    features: np.ndarray, tangents: np.ndarray | None, feasible: np.ndarray, bins: int, phases: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """A bank's features (ns, nt, nm, nf) and family tangents (ns, nt, nm, 2, nf; None: none) as the prefix
    of ``phases`` phases sees them, each member with its own phase durations as weights; infeasible
    members NaN."""
    w = prefix_weights(durations_of(features, bins), bins, phases)
    out = restrict(features, w, bins=bins, phases=phases)
    out[~feasible] = np.nan
    return out, None if tangents is None else restrict(tangents, w[..., None, :], bins=bins, phases=phases)


def void_unwalked(z: np.ndarray, var: np.ndarray, bins: int, phases: int) -> None:
    """An observation's features ``z`` and their variances ``var`` (n, nf) of the step so far, in place:
    the features not walked yet zero (the templates' are too) with unit variance."""
    if phases < PHASES:
        unwalked = ~prefix_mask(bins, phases)
        z[:, unwalked] = 0.0
        var[:, unwalked] = 1.0
