"""The grid search of a step's match: ``chi2`` of an observation against every template, coarse to fine.

Contract: :class:`SearchLayout` holds a :class:`~.template_grid.TemplateGrid` laid out for the search's
compiled kernels (:mod:`._search_kernels`): the members as extra rows, ``(i, k) -> i nm + k`` (the
observation depends on the candidate slope only), in float32 (half the memory traffic, rounding far below
the noise), and the coarse search's columns on their own. :meth:`~SearchLayout.chi2` is the whole grid's
``chi2``; :meth:`~SearchLayout.chi2_near` the same where the match can be, coarse to fine: every member and
speed row at every ``COARSE_STRIDE``-th slope column first, its best node with the prior, then every member
within ``FINE_SPEEDS`` speed rows and ``FINE_SLOPES`` slope columns of it, every column; inf elsewhere.
:meth:`~SearchLayout.best_node` is the node minimising ``chi2 + min(d^2, gate)`` with ``d^2`` the prior's
Mahalanobis distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dualslip_ros.estimator.matching import _search_kernels as _search
from dualslip_ros.estimator.matching.observation import Observation
from dualslip_ros.estimator.matching.template_grid import TemplateGrid, contiguous

# Slope columns between the coarse search's (1 deg on the shipped 0.25 deg grid), and the fine window
# around its best node: its speed row's neighbours and 6 columns either side (1.5 deg: the coarse stride
# and a half). With every member in the coarse stage the window holds the whole grid's minimum on the
# training family walks' steps (test_template_search: at least 90 % of them; the rest are steps the
# prior keeps a change of intent from)
COARSE_STRIDE = 4
FINE_SPEEDS = 1
FINE_SLOPES = 6

Prior = tuple[float, float, Sequence[Sequence[float]]]  # (speed, slope, P^-1), library units


class SearchLayout:
    """The search's layout of a template grid and the search over it (see the module docstring)."""

    def __init__(self, grid: TemplateGrid, huber: float) -> None:
        """``huber``: Huber's threshold in sigmas of a feature's residual (inf: plain least squares)."""
        features = grid.features
        ns, nt, nm, nf = features.shape
        self.members = nm
        self.model_var = grid.model_var
        self.huber = huber
        self.rows32 = np.ascontiguousarray(
            features.transpose(0, 2, 1, 3).reshape(ns * nm, nt, nf), np.float32
        )
        self.rows_feasible = np.ascontiguousarray(grid.feasible.transpose(0, 2, 1).reshape(ns * nm, nt))
        # The coarse search's columns on their own: read in one stream instead of a 183-feature run every
        # COARSE_STRIDE columns (the search is bound by memory: 4-5 times slower with a cold cache).
        self.coarse32 = np.ascontiguousarray(self.rows32[:, ::COARSE_STRIDE])
        self.coarse_feasible = np.ascontiguousarray(self.rows_feasible[:, ::COARSE_STRIDE])
        self.row_speeds = contiguous(np.repeat(grid.speeds, nm))
        self.slopes = contiguous(grid.slopes)

    def chi2(self, obs: Observation) -> np.ndarray:
        """``chi2`` (ns nm, nt) of the observation against every gait (row ``i nm + k``); inf where
        infeasible."""
        return _search.chi2_grid(
            z=obs.z,
            var=obs.var,
            model_var=self.model_var,
            features=self.rows32,
            feasible=self.rows_feasible,
            huber=self.huber,
        )

    def chi2_near(self, obs: Observation, prior: Prior | None, gate: float) -> np.ndarray:
        """:meth:`chi2` where the match can be, inf elsewhere (module docstring). Without a family: the whole
        grid."""
        nm = self.members
        if nm == 1:
            return self.chi2(obs)
        ns, nt = self.rows_feasible.shape
        every = slice(None, None, COARSE_STRIDE)
        coarse = np.full((ns, nt), math.inf)
        coarse[:, every] = _search.chi2_window(
            z=contiguous(obs.z[every]),
            var=contiguous(obs.var[every]),
            model_var=self.model_var,
            features=self.coarse32,
            feasible=self.coarse_feasible,
            huber=self.huber,
            i_lo=0,
            i_hi=ns,
            j_lo=0,
            j_hi=self.coarse_feasible.shape[1],
            j_step=1,
        )
        node = self.best_node(coarse, prior, gate)
        if node is None:
            return self.chi2(obs)
        i, j = node[0] // nm, node[1]
        return _search.chi2_window(
            z=obs.z,
            var=obs.var,
            model_var=self.model_var,
            features=self.rows32,
            feasible=self.rows_feasible,
            huber=self.huber,
            i_lo=(i - FINE_SPEEDS) * nm,
            i_hi=(i + FINE_SPEEDS + 1) * nm,
            j_lo=j - FINE_SLOPES,
            j_hi=j + FINE_SLOPES + 1,
            j_step=1,
        )

    def best_node(self, chi2_grid: np.ndarray, prior: Prior | None, gate: float) -> tuple[int, int] | None:
        """The gait ``(row, j)`` minimising ``chi2 + min(d^2, gate)``, ``d^2`` the Mahalanobis distance of its
        (speed, slope) from the prior ``(speed, slope, P^-1)`` (library units, ``P^-1`` a symmetric 2 x 2; the
        member is not in the prior); None if no gait could be compared."""
        if prior is None:
            packed = np.zeros(0)
        else:
            inv = prior[2]
            packed = np.array([prior[0], prior[1], inv[0][0], inv[0][1], inv[1][1]], dtype=np.float64)
        i, j = _search.best_node(
            chi2=chi2_grid, speeds=self.row_speeds, slopes=self.slopes, prior=packed, gate=float(gate)
        )
        return None if i < 0 else (int(i), int(j))
