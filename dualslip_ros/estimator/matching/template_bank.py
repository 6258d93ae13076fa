"""Comparing one observed step with every gait of the library (the measurement of the estimator).

Features (all dimensionless, see :mod:`dualslip_ros.estimator.scaling`): the step is cut into its three phases
(SS_A, DS, SS_B, Fig. 2) at the observed gait events and each phase into ``nb`` equal bins; per bin the time
averages of the CoM velocity ``(xdot, ydot) / sqrt(g L)`` and of both legs' GRF ``(F_x, F_y) / (m g)`` in
the ground frame, plus the three phase durations ``/ sqrt(L / g)``.

The ground frame depends on the slope, so the observation is built once per candidate slope ``theta_j`` of
the grid: world vectors are rotated by ``R(-theta_j)`` (``x_g = x cos + z sin``, ``y_g = -x sin + z cos``),
and mid-stance, where the ground-normal CoM velocity ``ydot_g`` crosses zero downwards (the start and end of
the paper's step), is found per candidate on a polynomial fit of the world velocity over each single-support
phase. The library side is cut at the instants where the template's normal leg force crosses the same
contact thresholds as the detector (not at the model's exact TD/LO), so detection delays cancel.

Likelihood: ``chi2_ij = sum_f (z_jf - h_ijf)^2 / (s_noise_jf^2 + s_model_f^2)`` with the sensor noise of a
bin average (``sigma^2 / samples in the bin``) and a model-error term estimated from the library itself: the
RMS second difference of each feature between neighbouring grid cells over sqrt(6), which is what linear
interpolation between cells cannot follow (curvature and solver jitter). Huber's rho bounds what one
feature far off its template can add.

Search and refinement (:meth:`TemplateBank.match`): ``chi2`` on every ``COARSE_STRIDE``-th slope column of
every member (the whole grid), then in full on the ``FINE_SPEEDS`` x ``FINE_SLOPES`` window around the coarse
minimum; the best node adds the prior's Mahalanobis distance, capped at the gate. From that node the
continuous match is, where the library ships the family's tangents, :mod:`.family_fit` (one Gauss-Newton step
over speed, slope and the family's three nuisance coordinates, or the profile's quadratic where that step
leaves its cell); otherwise :meth:`TemplateBank.refine`: per member, Gauss-Newton on the bilinear
interpolation of the features in the cells around the node, and a parabola through three members' minima for
the member coordinate. Either way the information returned is the marginal one on (speed, slope) over the
nuisances, and gives the measurement covariance.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.matching import _match_kernels as _kernels
from dualslip_ros.estimator.matching import _search_kernels as _search
from dualslip_ros.estimator.matching.family_fit import FamilyFit, huber_weight
from dualslip_ros.estimator.matching.step_prefix import PHASES, prefix_arrays, prefix_mask, void_unwalked
from dualslip_ros.estimator.matching.warm_up import compile_kernels
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.library.template_features import (
    FEATURE_CHANNELS,
    FeatureUnits,
    centre_velocity,
    feature_count,
    template_features,
)
from dualslip_ros.model.similarity import WearerScaling

_FLOOR = np.array([1e-3, 1e-3, 3e-3, 3e-3, 3e-3, 3e-3])  # model-error floors per channel (dimensionless)
_DURATION_FLOOR = 2e-3
COARSE_STRIDE = 4  # slope columns between the coarse search's (1 deg on the shipped 0.25 deg grid)
FINE_SPEEDS = 1  # speed rows either side of the coarse search's best node searched in full
FINE_SLOPES = 6  # slope columns either side (1.5 deg on the shipped grid: the coarse stride and a half)
# member spacings: least prior sd of the member offset in the family fit, so that a small member_sd (the
# single-member match's floor) does not pin the fit to one member
FAMILY_MEMBER_SD_FLOOR = 0.5


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise the likelihood assumes (white, per sample)."""

    grf_noise: float = 0.02  # std of each GRF component, fraction of body weight
    velocity_noise: float = 0.02  # std of each CoM velocity component, m/s
    event_time_noise: float = 0.004  # std of a detected gait-event time, s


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


class TemplateBank:
    """The library's step features, computed once for the wearer's contact thresholds.

    Features are kept per member of the gait family (:mod:`dualslip_ros.estimator.gait_members`):
    ``features`` (ns, nt, nm, nf). The grid search sees the members as extra rows, ``(i, k) -> i nm + k``
    (the observation depends on the candidate slope only), the refinement runs per member near the best one.
    """

    def __init__(
        self,
        lib: GaitLibrary,
        threshold_on_bw: float,
        threshold_off_bw: float,
        bins: int,
        model_error_scale: float = 1.0,
        huber: float = math.inf,
        member_sd: float = 0.0,
        tangent_sd: float = 0.0,
        offset_free: bool = False,
    ) -> None:
        """``tangent_sd`` > 0: the match fits the gait family's two unsampled directions too (prior sd in
        scaled parameter units, :mod:`.family_fit`) where the library has their tangents for ``bins``.
        ``offset_free``: mid-stance on the CoM velocity's fluctuation about the step's mean (see
        :func:`._match_kernels.observe`), so that no feature holds a constant CoM velocity offset: the match
        is then what the GRF, the gait timing and the velocity's fluctuation alone say."""
        self.lib = lib
        self.offset_free = bool(offset_free)
        self.member_var_floor = float(member_sd) ** 2
        self.members = members = GaitMembers.of(lib)
        self.huber = float(huber)
        self.model_error_scale = float(model_error_scale)
        self.bins = int(bins)
        ns, nt = lib.shape
        nm = members.count
        nf = feature_count(self.bins)
        self.nf = nf
        self.feasible = members.feasible.copy()
        self.features = np.full((ns, nt, nm, nf), np.nan)
        # Template instants where the detector would see TD of B and LO of A (library seconds).
        self.threshold_events = np.full((ns, nt, nm, 2), np.nan)
        ch = [lib.channel(c) for c in FEATURE_CHANNELS]
        phases = tuple(int(v) for v in lib.template_phase_samples)
        units = FeatureUnits.of(lib.mass, lib.gravity, lib.nominal_length)
        for i, j, k in zip(*np.nonzero(self.feasible)):
            self.features[i, j, k], self.threshold_events[i, j, k] = template_features(
                members.templates[i, j, k][ch],
                float(members.events[i, j, k, 2]),
                phases,
                units,
                threshold_on_bw,
                threshold_off_bw,
                self.bins,
            )
        self.phases = PHASES  # the whole step; prefix() gives the templates of the step so far
        self.observed = nf  # the features an observation holds (a prefix's fewer)
        self._tangent_sd, self._member_sd = tangent_sd, max(member_sd, FAMILY_MEMBER_SD_FLOOR)
        self._prefixes: dict[int, TemplateBank] = {}
        fam = lib.family
        tangents = None
        if (
            tangent_sd > 0.0
            and nm > 1
            and fam is not None
            and fam.tangents is not None
            and fam.tangent_setup is not None
            and int(fam.tangent_setup[0]) == self.bins
        ):
            tangents = np.asarray(fam.tangents, dtype=float)
        self._index(tangents)
        # Per step constants: the candidate slopes' sines and cosines.
        self._cos_slopes = np.ascontiguousarray(np.cos(lib.slopes), dtype=np.float64)
        self._sin_slopes = np.ascontiguousarray(np.sin(lib.slopes), dtype=np.float64)
        self._slopes = _c(lib.slopes)
        compile_kernels()  # compile now, not in the first step

    def _index(self, tangents: np.ndarray | None) -> None:
        """What the search and the fits read, from ``features``: the model error, the family fit (with the
        family's ``tangents``, None: no family fit) and the search's layouts."""
        lib = self.lib
        ns, nt, nm, nf = self.features.shape
        self.model_var = self._model_variance()
        self.family_fit: FamilyFit | None = None
        if tangents is not None:
            self.family_fit = FamilyFit(
                self.features,
                self.feasible,
                tangents,
                self.model_var,
                _c(lib.speeds),
                _c(lib.slopes),
                self._tangent_sd,
                self._member_sd,
                self.huber,
            )
        # The grid search's layout: members as rows (float32: half the memory traffic, rounding far below
        # noise).
        self._rows32 = np.ascontiguousarray(
            self.features.transpose(0, 2, 1, 3).reshape(ns * nm, nt, nf), np.float32
        )
        self._rows_feasible = np.ascontiguousarray(self.feasible.transpose(0, 2, 1).reshape(ns * nm, nt))
        # The coarse search's columns on their own: read in one stream instead of a 183-feature run every
        # COARSE_STRIDE columns (the search is bound by memory: 4-5 times slower with a cold cache).
        self._coarse32 = np.ascontiguousarray(self._rows32[:, ::COARSE_STRIDE])
        self._coarse_feasible = np.ascontiguousarray(self._rows_feasible[:, ::COARSE_STRIDE])
        self._row_speeds = _c(np.repeat(lib.speeds, nm))
        # Per member: contiguous features for refine() and its usable cells (all four corners feasible).
        self._member_features = [_c(self.features[:, :, k]) for k in range(nm)]
        self._cell_ok = []
        for k in range(nm):
            ok = np.zeros((max(ns - 1, 1), max(nt - 1, 1)), dtype=bool)
            for i0 in range(ok.shape[0]):
                for j0 in range(ok.shape[1]):
                    i1, j1 = min(i0 + 1, ns - 1), min(j0 + 1, nt - 1)
                    ok[i0, j0] = bool(self.feasible[[i0, i1, i0, i1], [j0, j0, j1, j1], k].all())
            self._cell_ok.append(ok)

    def prefix(self, phases: int) -> TemplateBank:
        """The templates of the step so far, its first ``phases`` phases (:mod:`.step_prefix`): this bank for
        the whole step, else a bank of the prefix's features and tangents whose :meth:`observe` and
        :meth:`match` take the window of the step so far (built once, then kept)."""
        if phases == self.phases:
            return self
        if self.phases != PHASES:
            raise ParameterError("a prefix is taken of the whole step's templates")
        got = self._prefixes.get(phases)
        if got is None:
            got = copy.copy(self)  # the library, members and events shared; the arrays below its own
            got._prefixes, got.phases = {}, phases
            got.observed = int(np.count_nonzero(prefix_mask(self.bins, phases)))
            two = None if self.family_fit is None else self.family_fit.directions[..., :2, :]
            got.features, tangents = prefix_arrays(self.features, two, self.feasible, self.bins, phases)
            got._index(tangents)
            self._prefixes[phases] = got
        return got

    def _model_variance(self) -> np.ndarray:
        h = self.features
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
        var = self.model_error_scale**2 * (sum(parts) / 6.0 if parts else np.zeros(self.nf))
        floor = np.concatenate([np.repeat(_FLOOR, 3 * self.bins), np.full(3, _DURATION_FLOOR)])
        return var + floor**2

    # ---- the observation -------------------------------------------------------------------
    def observe(
        self,
        win: StepWindow,
        com: tuple[np.ndarray, np.ndarray],
        grf_a: tuple[np.ndarray, np.ndarray],
        grf_b: tuple[np.ndarray, np.ndarray],
        wearer: WearerScaling,
        noise: NoiseModel,
    ) -> Observation | None:
        """Features of the step in ``win`` for every candidate slope; None if the data are too thin.

        The work is one call of :func:`._match_kernels.observe` (see there for the
        maths).
        """
        ct, cv = com
        if ct.size < 12 or grf_a[0].size < 6 or grf_b[0].size < 6:
            return None
        if ct[0] > win.lo_b_prev or ct[-1] < win.td_a_next:
            return None
        ok, z, var, ms, mean_v = _kernels.observe(
            _c(ct), _c(cv), _c(grf_a[0]), _c(grf_a[1]), _c(grf_b[0]), _c(grf_b[1]),
            win.lo_b_prev, win.td_b, win.lo_a, win.td_a_next, self._sin_slopes, self._cos_slopes, self.bins,
            wearer.speed_unit, wearer.weight, wearer.time_unit,
            noise.velocity_noise, noise.grf_noise, noise.event_time_noise, self.offset_free,
        )  # fmt: skip
        if not ok:
            return None
        widths = np.repeat(
            np.stack(
                [win.td_b - ms[:, 0], np.full(ms.shape[0], win.lo_a - win.td_b), ms[:, 1] - win.lo_a], axis=1
            )
            / self.bins,
            self.bins,
            axis=1,
        )
        if self.phases < PHASES:  # the step so far: its walked bins centred on their own mean, the rest void
            widths[:, self.phases * self.bins :] = 0.0
        centre_velocity(z, widths, self.bins)
        void_unwalked(z, var, self.bins, self.phases)
        return Observation(z=z, var=var, ms_a=ms[:, 0], ms_b=ms[:, 1], mean_velocity=mean_v)

    # ---- the likelihood over the grid ------------------------------------------------------
    def chi2(self, obs: Observation) -> np.ndarray:
        """``chi2`` (ns nm, nt) of the observation against every gait (row ``i nm + k``); inf where
        infeasible."""
        return _search.chi2_grid(
            obs.z, obs.var, self.model_var, self._rows32, self._rows_feasible, self.huber
        )

    def kinematic_speed(self, obs: Observation, wearer: WearerScaling) -> float:
        """The step's mean CoM speed, mid-stance to mid-stance (library m/s): the median over the candidate
        slopes' windows of the mean velocity's magnitude (the speed along the ground whatever the slope,
        hardly moved by a vertical CoM offset)."""
        v = np.hypot(obs.mean_velocity[:, 0], obs.mean_velocity[:, 1])
        v = v[np.isfinite(v)]
        unit = wearer.speed_unit / math.sqrt(self.lib.gravity * self.lib.nominal_length)
        return float(np.median(v)) / unit if v.size else math.nan

    def chi2_near(
        self, obs: Observation, prior: tuple[float, float, Sequence[Sequence[float]]] | None, gate: float
    ) -> np.ndarray:
        """:meth:`chi2` where the match can be, inf elsewhere (coarse to fine): every member and speed row at
        every ``COARSE_STRIDE``-th slope column first, its best node with the prior; then every member within
        ``FINE_SPEEDS`` speed rows and ``FINE_SLOPES`` slope columns of it, every column.

        Every member enters the coarse stage (doc/estimator.md, section 3). Without a family: :meth:`chi2`.
        """
        nm = self.members.count
        if nm == 1:
            return self.chi2(obs)
        ns, nt = self._rows_feasible.shape
        every = slice(None, None, COARSE_STRIDE)
        coarse = np.full((ns, nt), math.inf)
        coarse[:, every] = _search.chi2_window(
            _c(obs.z[every]), _c(obs.var[every]), self.model_var, self._coarse32, self._coarse_feasible,
            self.huber, 0, ns, 0, self._coarse_feasible.shape[1], 1,
        )  # fmt: skip
        node = self.best_node(coarse, prior, gate)
        if node is None:
            return self.chi2(obs)
        i, j = node[0] // nm, node[1]
        return _search.chi2_window(
            obs.z, obs.var, self.model_var, self._rows32, self._rows_feasible, self.huber,
            (i - FINE_SPEEDS) * nm, (i + FINE_SPEEDS + 1) * nm, j - FINE_SLOPES, j + FINE_SLOPES + 1, 1,
        )  # fmt: skip

    def best_node_of(
        self,
        chi2_grid: np.ndarray,
        speeds: np.ndarray,
        prior: tuple[float, float, Sequence[Sequence[float]]] | None,
        gate: float,
    ) -> tuple[int, int] | None:
        """:meth:`best_node` on a grid whose rows have the speeds ``speeds``."""
        if prior is None:
            packed = np.zeros(0)
        else:
            inv = prior[2]
            packed = np.array([prior[0], prior[1], inv[0][0], inv[0][1], inv[1][1]], dtype=np.float64)
        i, j = _search.best_node(chi2_grid, _c(speeds), self._slopes, packed, float(gate))
        return None if i < 0 else (int(i), int(j))

    def best_node(
        self, chi2_grid: np.ndarray, prior: tuple[float, float, Sequence[Sequence[float]]] | None, gate: float
    ) -> tuple[int, int] | None:
        """The gait ``(row, j)`` minimising ``chi2 + min(d^2, gate)``, ``d^2`` the Mahalanobis distance of its
        (speed, slope) from the prior ``(speed, slope, P^-1)`` (library units, ``P^-1`` a symmetric 2 x 2; the
        member is not in the prior); None if no gait could be compared."""
        return self.best_node_of(chi2_grid, self._row_speeds, prior, gate)

    def refine(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """Continuous minimum of ``chi2`` over speed, slope and the member coordinate near ``node``.

        Per member ``k - 1, k, k + 1`` around the best one: the bilinear minimum over the cells that span two
        speed rows and eight slope columns around the node (speed and slope are correlated in the features,
        so the best grid node can sit a few slope cells away from the cell that holds the continuous
        minimum). Across members: (speed, slope) are the best member's; the parabola through the three minima
        gives the member coordinate ``m``. The information is the marginal one over the member (a nuisance):
        the best member's, widened along the direction in which the best fit moves with the member by the
        member's own variance (at least the 1/12 of a member spacing that picking a member leaves).
        """
        nm = self.members.count
        row, j = node
        i, k = divmod(row, nm)
        fits = [
            (kk, *self._refine_member(obs, i, j, kk, float(chi2_grid[i * nm + kk, j])))
            for kk in (k - 1, k, k + 1)
            if 0 <= kk < nm
        ]
        best = min(fits, key=lambda f: f[1])
        kb, cost, speed, slope, info = best
        member = float(kb)
        if len(fits) == 1:
            return Measurement(speed, slope, info, float(cost), self.observed - 2, (i, j), member, kb)
        # The member is a nuisance: the information about (speed, slope) is the marginal one,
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
        return Measurement(speed, slope, info, float(cost), self.observed - 3, (i, j), member, kb)

    def refit(self, obs: Observation, meas: Measurement) -> tuple[float, float]:
        """``(speed, slope)`` of ``meas``'s member refined again near its node on another observation of the
        same step (no search: how the match moves with a change of the observation)."""
        if self.family_fit is not None:
            got = self.family_fit.fit(obs.z, obs.var, meas.node, meas.member_index)
            if got is not None:
                return got[0], got[1]
        _, speed, slope, _ = self._refine_member(obs, *meas.node, meas.member_index, meas.chi2)
        return speed, slope

    def fit_node(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """The continuous match near the grid search's best ``node`` (row ``i nm + k``, column): over the
        family's unsampled directions too (:mod:`.family_fit`) where the library has their tangents, else
        (or without a usable minimum there) :meth:`refine`."""
        if self.family_fit is not None:
            i, k = divmod(node[0], self.members.count)
            got = self.family_fit.fit(obs.z, obs.var, (i, node[1]), k)
            if got is not None:
                speed, slope, info, chi2, cell, kb, m = got
                return Measurement(speed, slope, info, chi2, self.observed - 5, cell, m, kb)
        return self.refine(obs, node, chi2_grid)

    def _refine_member(
        self, obs: Observation, i: int, j: int, k: int, node_chi2: float
    ) -> tuple[float, float, float, np.ndarray]:
        """``(cost, speed, slope, information)`` of the bilinear minimum of member ``k`` near node ``(i, j)``
        (``node_chi2``: the grid's chi2 there)."""
        lib = self.lib
        features = self._member_features[k]
        model_var = self.model_var
        if math.isfinite(self.huber) and np.isfinite(features[i, j, 0]):
            # Huber by reweighting (one IRLS pass): a feature beyond c sigma of the node's template
            # counts with weight c / |u|, i.e. its total variance divided by that.
            total = obs.var[j] + model_var
            weight = huber_weight(np.abs(obs.z[j] - features[i, j]) / np.sqrt(total), self.huber)
            model_var = np.ascontiguousarray(
                np.where(np.isfinite(weight), total / weight - obs.var[j], model_var)
            )
        i0, i1, j0, j1, cost, u, v, jtj = _search.solve_near(
            obs.z, obs.var, model_var, features, self._cell_ok[k], i, j
        )
        if i0 < 0:
            # No fully feasible cell near the node: the node itself, curvature from the spacing.
            d = np.array([spacing(lib.speeds), spacing(lib.slopes)])
            return node_chi2, float(lib.speeds[i]), float(lib.slopes[j]), np.diag(1.0 / d**2)
        s0, s1 = float(lib.speeds[i0]), float(lib.speeds[i1])
        t0, t1 = float(lib.slopes[j0]), float(lib.slopes[j1])
        ds, dt = (s1 - s0) or 1.0, (t1 - t0) or 1.0  # J^T J is per unit u, v of the cell
        info = np.array(
            [[jtj[0, 0] / (ds * ds), jtj[0, 1] / (ds * dt)], [jtj[1, 0] / (ds * dt), jtj[1, 1] / (dt * dt)]]
        )
        return float(cost), s0 + u * (s1 - s0), t0 + v * (t1 - t0), info

    def match(
        self,
        win: StepWindow,
        com: tuple[np.ndarray, np.ndarray],
        grf_a: tuple[np.ndarray, np.ndarray],
        grf_b: tuple[np.ndarray, np.ndarray],
        wearer: WearerScaling,
        noise: NoiseModel,
        prior: tuple[float, float, Sequence[Sequence[float]]] | None,
        gate: float,
    ) -> tuple[Measurement, Observation] | str:
        """The step's measurement and observation (:meth:`observe`, :meth:`chi2_near`, :meth:`best_node`,
        :meth:`fit_node`), or why there is none."""
        obs = self.observe(win, com, grf_a, grf_b, wearer, noise)
        if obs is None:
            return f"step ending {win.td_a_next:.3f} s skipped: too few samples in it"
        chi2 = self.chi2_near(obs, prior, gate)
        node = self.best_node(chi2, prior, gate)
        if node is None:
            return "step skipped: no library gait could be compared"
        meas = self.fit_node(obs, node, chi2)
        if not (
            math.isfinite(meas.speed) and math.isfinite(meas.slope) and np.all(np.isfinite(meas.information))
        ):
            return "step skipped: the match gave no finite estimate"
        return meas, obs


def spacing(grid: np.ndarray) -> float:
    """The smallest spacing of a grid (1 for a single point)."""
    return float(np.min(np.diff(grid))) if grid.size > 1 else 1.0


def _c(a: np.ndarray) -> np.ndarray:
    """``a`` as C-contiguous float64 (the kernels' layout); no copy when it already is."""
    return np.ascontiguousarray(a, dtype=np.float64)
