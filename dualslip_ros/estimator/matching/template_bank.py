"""Comparing one observed step with every gait of the library (the measurement of the estimator).

Features (all dimensionless, see :mod:`dualslip_ros.model.similarity`): the step is cut into its three phases
(SS_A, DS, SS_B, Fig. 2) at the observed gait events and each phase into ``nb`` equal bins; per bin the time
averages of the CoM velocity ``(xdot, ydot) / sqrt(g L)`` and of both legs' GRF ``(F_x, F_y) / (m g)`` in
the ground frame, plus the three phase durations ``/ sqrt(L / g)``.

The ground frame depends on the slope, so the observation is built once per candidate slope ``theta_j`` of
the grid: world vectors are rotated by ``R(-theta_j)`` (``x_g = x cos + z sin``, ``y_g = -x sin + z cos``,
:mod:`dualslip_ros.model.ground_frame`), and mid-stance, where the ground-normal CoM velocity ``ydot_g``
crosses zero downwards (the start and end of the paper's step), is found per candidate on a polynomial fit
of the world velocity over each single-support phase. The library side is cut at the instants where the
template's normal leg force crosses the same contact thresholds as the detector (not at the model's exact
TD/LO), so detection delays cancel.

Likelihood: ``chi2_ij = sum_f (z_jf - h_ijf)^2 / (s_noise_jf^2 + s_model_f^2)`` with the sensor noise of a
bin average (``sigma^2 / samples in the bin``) and the library's own model error
(:func:`.template_grid.model_variance`). Huber's rho bounds what one feature far off its template can add.

Contract of :class:`TemplateBank` (one per library and wearer; :meth:`TemplateBank.prefix` the step so far's):

* :meth:`~TemplateBank.observe` - the step's features for every candidate slope, or None where the data are
  too thin;
* :meth:`~TemplateBank.match` - the step's :class:`~.observation.Measurement` (continuous speed and slope,
  Fisher information marginal over the family's nuisances, ``chi2`` and ``dof``) with its observation, or
  why there is none: the grid search (:mod:`.search_layout`: ``chi2`` coarse to fine, the best node with the
  prior's Mahalanobis distance capped at the gate), then from that node the continuous match
  (:meth:`~TemplateBank.fit_node`: the family fit of :mod:`.family_fit` where the library ships the family's
  tangents, else the single-member refinement of :mod:`.member_refinement`);
* :meth:`~TemplateBank.refit` - the same member refined again on another observation of the same step (how
  the match moves with a change of the observation);
* :meth:`~TemplateBank.kinematic_speed` - the step's mean CoM speed, model-free.

The library's templates for one wearer (:class:`LibraryTemplates`) are computed once and shared by the whole
step's bank and its prefixes; each bank holds its own :class:`~.template_grid.TemplateGrid` and what the
search and the fits read of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.matching import _match_kernels as _kernels
from dualslip_ros.estimator.matching.family_fit import FamilyFit
from dualslip_ros.estimator.matching.member_refinement import MemberRefinement
from dualslip_ros.estimator.matching.observation import Measurement, Observation
from dualslip_ros.estimator.matching.search_layout import Prior, SearchLayout
from dualslip_ros.estimator.matching.step_prefix import (
    PHASES,
    prefix_arrays,
    prefix_mask,
    void_unwalked,
)
from dualslip_ros.estimator.matching.template_grid import TemplateGrid, contiguous, model_variance
from dualslip_ros.estimator.matching.warm_up import compile_kernels
from dualslip_ros.estimator.part_settings import BankSettings, NoiseModel
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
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


@dataclass(frozen=True, eq=False)
class LibraryTemplates:
    """The library's whole-step features for one wearer's contact thresholds (computed once).

    Attributes
    ----------
    lib : GaitLibrary
        The library.
    members : GaitMembers
        Its gaits as members of the gait family.
    settings : BankSettings
        The banks' settings (thresholds, bins, robust weights, the family fit's priors).
    features : ndarray, shape (ns, nt, nm, nf)
        Every feasible member's features (NaN elsewhere).
    feasible : ndarray of bool, shape (ns, nt, nm)
        Where the library holds a gait.
    threshold_events : ndarray, shape (ns, nt, nm, 2)
        The template instants where the detector would see TD of leg B and LO of leg A (library s).
    tangents : ndarray, shape (ns, nt, nm, 2, nf), or None
        The features' derivatives along the family's two unsampled directions, where the match fits them
        (the settings ask for it and the library has them for these bins); None otherwise.
    """

    lib: GaitLibrary
    members: GaitMembers
    settings: BankSettings
    features: np.ndarray
    feasible: np.ndarray
    threshold_events: np.ndarray
    tangents: np.ndarray | None

    @classmethod
    def of(cls, lib: GaitLibrary, settings: BankSettings) -> LibraryTemplates:
        """The templates of ``lib`` cut at the settings' thresholds; the matching kernels compiled now, not
        in the first step."""
        members = GaitMembers.of(lib)
        bins = int(settings.bins)
        ns, nt = lib.shape
        nm = members.count
        nf = feature_count(bins)
        feasible = members.feasible.copy()
        features = np.full((ns, nt, nm, nf), np.nan)
        threshold_events = np.full((ns, nt, nm, 2), np.nan)
        ch = [lib.channel(c) for c in FEATURE_CHANNELS]
        phases = tuple(int(v) for v in lib.template_phase_samples)
        units = FeatureUnits.of(lib.mass, lib.gravity, lib.nominal_length)
        for i, j, k in zip(*np.nonzero(feasible)):
            features[i, j, k], threshold_events[i, j, k] = template_features(
                signals=members.templates[i, j, k][ch],
                t_end=float(members.events[i, j, k, 2]),
                phase_samples=phases,
                units=units,
                threshold_on_bw=settings.threshold_on_bw,
                threshold_off_bw=settings.threshold_off_bw,
                bins=bins,
            )
        fam = lib.family
        tangents = None
        if (
            settings.family is not None
            and nm > 1
            and fam is not None
            and fam.tangents is not None
            and fam.tangent_setup is not None
            and int(fam.tangent_setup[0]) == bins
        ):
            tangents = np.asarray(fam.tangents, dtype=float)
        compile_kernels()
        return cls(
            lib=lib,
            members=members,
            settings=settings,
            features=features,
            feasible=feasible,
            threshold_events=threshold_events,
            tangents=tangents,
        )


class TemplateBank:
    """The match of a step, or of the step so far (its first ``phases`` phases), against a library's
    templates (see the module docstring).

    ``TemplateBank.of(lib, settings)`` is the whole step's; :meth:`prefix` gives the step so far's, built
    from the same :class:`LibraryTemplates` with the prefix's features (:func:`.step_prefix.prefix_arrays`).
    """

    def __init__(self, templates: LibraryTemplates, phases: int = PHASES) -> None:
        self.templates = templates
        self.lib, self.members, self.settings = templates.lib, templates.members, templates.settings
        self.phases = phases
        bins = int(self.settings.bins)
        tangents = templates.tangents
        if phases == PHASES:
            features, observed = templates.features, templates.features.shape[3]
        else:  # the prefix's features and tangents, mapped alike (the tangents as the family fit takes them)
            two = None if tangents is None else np.nan_to_num(tangents, nan=0.0)
            features, tangents = prefix_arrays(
                templates.features, two, templates.feasible, bins=bins, phases=phases
            )
            observed = int(np.count_nonzero(prefix_mask(bins, phases)))
        lib = self.lib
        self.grid = grid = TemplateGrid(
            features=features,
            feasible=templates.feasible,
            speeds=contiguous(lib.speeds),
            slopes=contiguous(lib.slopes),
            model_var=model_variance(features, bins, self.settings.model_error_scale),
            observed=observed,
        )
        family = self.settings.family
        self.family_fit = None if tangents is None or family is None else FamilyFit(grid, tangents, family)
        self._search = SearchLayout(grid, self.settings.huber)
        self._refinement = MemberRefinement(grid, self.settings.huber, self.settings.member_sd)
        # Per step constants: the candidate slopes' sines and cosines.
        self._cos_slopes = contiguous(np.cos(lib.slopes))
        self._sin_slopes = contiguous(np.sin(lib.slopes))
        self._prefixes: dict[int, TemplateBank] = {}

    @classmethod
    def of(cls, lib: GaitLibrary, settings: BankSettings) -> TemplateBank:
        """The whole step's bank of ``lib`` for ``settings``."""
        return cls(LibraryTemplates.of(lib, settings))

    # what the other parts read of the templates
    @property
    def features(self) -> np.ndarray:
        """(ns, nt, nm, nf): the features this bank matches (the whole step's or the prefix's)."""
        return self.grid.features

    @property
    def feasible(self) -> np.ndarray:
        return self.grid.feasible

    @property
    def model_var(self) -> np.ndarray:
        return self.grid.model_var

    @property
    def threshold_events(self) -> np.ndarray:
        return self.templates.threshold_events

    @property
    def huber(self) -> float:
        return self.settings.huber

    @property
    def offset_free(self) -> bool:
        return self.settings.offset_free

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
            got = self._prefixes[phases] = TemplateBank(self.templates, phases)
        return got

    # ---- the observation -------------------------------------------------------------------
    def observe(
        self,
        win: StepWindow,
        com: Window,
        grf_a: Window,
        grf_b: Window,
        wearer: WearerScaling,
        noise: NoiseModel,
    ) -> Observation | None:
        """Features of the step in ``win`` for every candidate slope; None if the data are too thin.

        The work is one call of :func:`._match_kernels.observe` (see there for the maths).
        """
        ct, cv = com
        if ct.size < 12 or grf_a[0].size < 6 or grf_b[0].size < 6:
            return None
        if ct[0] > win.lo_b_prev or ct[-1] < win.td_a_next:
            return None
        bins = int(self.settings.bins)
        ok, z, var, ms, mean_v = _kernels.observe(
            ct=contiguous(ct),
            cv=contiguous(cv),
            ta=contiguous(grf_a[0]),
            fa=contiguous(grf_a[1]),
            tb=contiguous(grf_b[0]),
            fb=contiguous(grf_b[1]),
            lo_b_prev=win.lo_b_prev,
            td_b=win.td_b,
            lo_a=win.lo_a,
            td_a_next=win.td_a_next,
            sin_s=self._sin_slopes,
            cos_s=self._cos_slopes,
            bins=bins,
            speed_unit=wearer.speed_unit,
            weight=wearer.weight,
            time_unit=wearer.time_unit,
            velocity_noise=noise.velocity_noise,
            grf_noise=noise.grf_noise,
            event_time_noise=noise.event_time_noise,
            offset_free=self.offset_free,
        )
        if not ok:
            return None
        durations = [win.td_b - ms[:, 0], np.full(ms.shape[0], win.lo_a - win.td_b), ms[:, 1] - win.lo_a]
        widths = np.repeat(np.stack(durations, axis=1) / bins, bins, axis=1)
        if self.phases < PHASES:  # the step so far: its walked bins centred on their own mean, the rest void
            widths[:, self.phases * bins :] = 0.0
        centre_velocity(z, widths, bins)
        void_unwalked(z, var, bins=bins, phases=self.phases)
        return Observation(z=z, var=var, ms_a=ms[:, 0], ms_b=ms[:, 1], mean_velocity=mean_v)

    # ---- the likelihood over the grid ------------------------------------------------------
    def chi2(self, obs: Observation) -> np.ndarray:
        """``chi2`` (ns nm, nt) of the observation against every gait (row ``i nm + k``); inf where
        infeasible (:meth:`.SearchLayout.chi2`)."""
        return self._search.chi2(obs)

    def chi2_near(self, obs: Observation, prior: Prior | None, gate: float) -> np.ndarray:
        """:meth:`chi2` where the match can be, inf elsewhere, coarse to fine
        (:meth:`.SearchLayout.chi2_near`; every member enters the coarse stage, doc/estimator.md, section 3).
        Without a family: :meth:`chi2`."""
        return self._search.chi2_near(obs, prior, gate)

    def best_node(self, chi2_grid: np.ndarray, prior: Prior | None, gate: float) -> tuple[int, int] | None:
        """The gait ``(row, j)`` minimising ``chi2 + min(d^2, gate)`` (:meth:`.SearchLayout.best_node`)."""
        return self._search.best_node(chi2_grid, prior, gate)

    def kinematic_speed(self, obs: Observation, wearer: WearerScaling) -> float:
        """The step's mean CoM speed, mid-stance to mid-stance (library m/s): the median over the candidate
        slopes' windows of the mean velocity's magnitude (the speed along the ground whatever the slope,
        hardly moved by a vertical CoM offset)."""
        v = np.hypot(obs.mean_velocity[:, 0], obs.mean_velocity[:, 1])
        v = v[np.isfinite(v)]
        unit = wearer.speed_unit / math.sqrt(self.lib.gravity * self.lib.nominal_length)
        return float(np.median(v)) / unit if v.size else math.nan

    # ---- the continuous match --------------------------------------------------------------
    def refine(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """The single-member refinement near ``node`` (:meth:`.MemberRefinement.refine`)."""
        return self._refinement.refine(obs, node, chi2_grid)

    def refit(self, obs: Observation, meas: Measurement) -> tuple[float, float]:
        """``(speed, slope)`` of ``meas``'s member refined again near its node on another observation of the
        same step (no search: how the match moves with a change of the observation)."""
        if self.family_fit is not None:
            got = self.family_fit.fit(obs.z, obs.var, node=meas.node, member=meas.member_index)
            if got is not None:
                return got[0], got[1]
        i, j = meas.node
        refined = self._refinement.refine_member(obs, i=i, j=j, k=meas.member_index, node_chi2=meas.chi2)
        _, speed, slope, _ = refined
        return speed, slope

    def fit_node(self, obs: Observation, node: tuple[int, int], chi2_grid: np.ndarray) -> Measurement:
        """The continuous match near the grid search's best ``node`` (row ``i nm + k``, column): over the
        family's unsampled directions too (:mod:`.family_fit`) where the library has their tangents, else
        (or without a usable minimum there) :meth:`refine`."""
        if self.family_fit is not None:
            i, k = divmod(node[0], self.members.count)
            got = self.family_fit.fit(obs.z, obs.var, node=(i, node[1]), member=k)
            if got is not None:
                speed, slope, info, chi2, cell, kb, m = got
                return Measurement(
                    speed=speed,
                    slope=slope,
                    information=info,
                    chi2=chi2,
                    dof=self.grid.observed - 5,
                    node=cell,
                    member=m,
                    member_index=kb,
                )
        return self.refine(obs, node, chi2_grid)

    def match(
        self,
        win: StepWindow,
        com: Window,
        grf_a: Window,
        grf_b: Window,
        wearer: WearerScaling,
        noise: NoiseModel,
        prior: Prior | None,
        gate: float,
    ) -> tuple[Measurement, Observation] | str:
        """The step's measurement and observation (:meth:`observe`, :meth:`chi2_near`, :meth:`best_node`,
        :meth:`fit_node`), or why there is none."""
        obs = self.observe(win=win, com=com, grf_a=grf_a, grf_b=grf_b, wearer=wearer, noise=noise)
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
