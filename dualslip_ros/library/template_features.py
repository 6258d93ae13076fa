"""The step features of one template trajectory: what the estimator compares an observed step with.

A template (one step of a library gait, mid-stance A to mid-stance B, Fig. 2) is cut at the instants where
its normal leg forces cross the detector's contact thresholds (TD of the leading leg B, LO of the trailing
leg A), so that detection delays cancel against the observed step's; each of the three phases is cut into
``bins`` equal bins. Per bin the time averages of the CoM velocity ``(xdot, ydot) / sqrt(g L)`` and of both
legs' GRF ``(F_x, F_y) / (m g)`` in the ground frame, the velocity with its step mean removed (that mean is
the estimator's kinematic measurement, with its own error model), then the three phase durations
``/ sqrt(L / g)``.
:mod:`dualslip_ros.estimator.matching.template_bank` builds the same features from measured data.

It lives with the library because the library's family tangents (:mod:`.family_tangents`) are derivatives
of these features; the estimator imports it from here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

FEATURE_CHANNELS = ("t", "xdot", "ydot", "force_a_x", "force_a_y", "force_b_x", "force_b_y")
N_SIGNALS = len(FEATURE_CHANNELS) - 1  # xdot, ydot, force_a_x, force_a_y, force_b_x, force_b_y


def feature_count(bins: int) -> int:
    """Features per step: six signals x three phases x ``bins``, and the three phase durations."""
    return N_SIGNALS * 3 * bins + 3


@dataclass(frozen=True)
class FeatureUnits:
    """The library's units of the features: weight ``m g`` (N), speed ``sqrt(g L)`` (m/s), time
    ``sqrt(L / g)`` (s)."""

    weight: float
    speed: float
    time: float

    @classmethod
    def of(cls, mass: float, gravity: float, nominal_length: float) -> FeatureUnits:
        return cls(mass * gravity, math.sqrt(gravity * nominal_length), math.sqrt(nominal_length / gravity))


def template_features(
    signals: np.ndarray,
    t_end: float,
    phase_samples: Sequence[int],
    units: FeatureUnits,
    threshold_on_bw: float,
    threshold_off_bw: float,
    bins: int,
) -> tuple[np.ndarray, tuple[float, float]]:
    """The features (``feature_count(bins)``,) of one template and its threshold instants ``(tau_td,
    tau_lo)`` (s).

    ``signals`` (7, n): the template's rows :data:`FEATURE_CHANNELS` (time, CoM velocity, both legs'
    forces, library units); ``t_end`` its step duration; ``phase_samples`` its samples per phase.
    """
    n1, n2, _ = (int(v) for v in phase_samples)
    t = np.asarray(signals[0], dtype=float)
    scale = np.array([units.speed, units.speed, units.weight, units.weight, units.weight, units.weight])
    sig = np.asarray(signals[1:], dtype=float) / scale[:, None]
    tau_td = first_rise(t, sig[5], threshold_on_bw, n1, n1 + n2 + 1)
    tau_lo = last_fall(t, sig[3], threshold_off_bw, n1 + n2 - 1)
    tau_lo = max(tau_lo, tau_td + 1e-4)
    u = np.linspace(0.0, 1.0, bins + 1)
    edges = np.concatenate(
        [tau_td * u, tau_td + (tau_lo - tau_td) * u[1:], tau_lo + (t_end - tau_lo) * u[1:]]
    )
    row = np.empty(feature_count(bins))
    row[:-3] = bin_means(t, sig, edges).reshape(-1)
    centre_velocity(row[None], np.diff(edges)[None], bins)
    row[-3:] = np.array([tau_td, tau_lo - tau_td, t_end - tau_lo]) / units.time
    return row, (tau_td, tau_lo)


def centre_velocity(z: np.ndarray, widths: np.ndarray, bins: int) -> None:
    """Remove from the CoM velocity bins of each row of ``z`` (n, nf) their time-weighted mean over the step
    (bin widths ``widths`` (n, 3 bins)), in place.

    The step's mean CoM velocity is measured separately, with its own error model (the bias states of
    :mod:`dualslip_ros.estimator.fusion.filter.intent_filter`):
    the templates then see the velocity's fluctuation within
    the step only, which no constant offset of the CoM velocity changes.
    """
    nb = 3 * bins
    w = widths / np.sum(widths, axis=1, keepdims=True)
    for ch in range(2):
        block = z[:, ch * nb : (ch + 1) * nb]
        block -= np.sum(block * w, axis=1, keepdims=True)


def cumulative(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral of each column of ``v`` (n, k) over ``t``."""
    out = np.zeros_like(v, dtype=float)
    out[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)
    return out


def bin_means(t: np.ndarray, sig: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Time averages of each row of ``sig`` (k, n) over the bins between ``edges`` (nb+1,); returns (k, nb).

    Zero-width sample intervals (a repeated instant, as at the template's phase boundaries) add
    nothing, so a jump in the signal is integrated exactly.
    """
    cum = cumulative(t, sig.T)
    width = np.maximum(np.diff(edges), 1e-12)
    return np.stack([np.diff(np.interp(edges, t, cum[:, k])) / width for k in range(sig.shape[0])])


def first_rise(t: np.ndarray, f: np.ndarray, level: float, start: int, stop: int) -> float:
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


def last_fall(t: np.ndarray, f: np.ndarray, level: float, last: int) -> float:
    """Last instant up to sample ``last`` where ``f`` is still at ``level`` (interpolated)."""
    above = np.nonzero(f[: last + 1] >= level)[0]
    if above.size == 0:
        return float(t[0])
    k = int(above[-1])
    if k == last or f[k + 1] == f[k]:
        return float(t[k])
    x = (f[k] - level) / (f[k] - f[k + 1])
    return float(t[k] + x * (t[k + 1] - t[k]))
