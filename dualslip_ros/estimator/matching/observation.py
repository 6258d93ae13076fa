"""What a step's match is made of: the step observed per candidate slope, and its continuous measurement.

Contract: an :class:`Observation` holds, for every candidate slope ``theta_j`` of the library's grid, the
step's features in that candidate's ground frame and their sensor-noise variances
(:meth:`.template_bank.TemplateBank.observe`); a :class:`Measurement` is the match's continuous
``(speed, slope)`` in library units with its Fisher information, marginal over the gait family's nuisances,
and the grid node and member it was refined from (:meth:`.template_bank.TemplateBank.match`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    member: float = 0.0  # continuous member coordinate of the gait family (index units; 0 without a family)
    member_index: int = 0  # the member whose fit (speed, slope) are
