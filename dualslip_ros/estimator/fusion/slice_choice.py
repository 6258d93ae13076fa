"""Which stiffness slice a step is matched against and measured by, and its match carried to the wearer's
stiffness.

Given a stiffness set (:mod:`dualslip_ros.library.stiffness_set`), every step is matched against every
slice on the slices' common grid until the stiffness estimate has settled, then against the two slices that
bracket it (:meth:`SliceChoice.bracket`); the slice whose fit is best (its ``chi2`` and its speed against the
step's measured mean speed) is continued along the stiffness axis (:mod:`..matching.stiffness_secant`),
which measures the step's ``log k~`` for the stiffness state (:mod:`.measures.stiffness_fit`). The step's
measurement is the match of the slice :meth:`SliceChoice.measuring_slice` names (at full resolution where that
slice is the primary library), carried to the estimated stiffness by the same fit's ``d(speed, slope)/du``. A
set of one slice is the library's own match, its stiffness not fitted.

Contract: :meth:`SliceChoice.match` gives the step's match (or why there is none) and updates the stiffness
estimate (:attr:`SliceChoice.estimate`) and the slice the step path follows (:attr:`SliceChoice.slice`,
whose templates are :attr:`SliceChoice.bank`); :meth:`SliceChoice.match_so_far` matches the step so far
against that slice's prefix templates and changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.measures.stiffness_fit import StiffnessEstimate, StiffnessState
from dualslip_ros.estimator.fusion.slice_banks import SliceBanks
from dualslip_ros.estimator.matching.observation import Measurement, Observation
from dualslip_ros.estimator.matching.search_layout import Prior
from dualslip_ros.estimator.matching.stiffness_secant import stiffness_offset
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.part_settings import NoiseModel
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
from dualslip_ros.library.stiffness_set import StiffnessSet
from dualslip_ros.model.similarity import Similarity, WearerScaling

Match = tuple[Measurement, Observation] | str  # a step's match, or why there is none

# Steps of stiffness evidence after which a step is matched against the two slices bracketing the estimate
# only (once its sd is also within a quarter of the slices' least spacing): the estimate on the evaluation
# set's wearer walks is within 1-3 % of the walker's after 10 steps, and the far slices' matches changed no
# estimate (test_stiffness_fit), only the cost
SETTLED_STEPS = 5
# Fractions of the slices' least spacing in log k~: the estimate has settled when its sd is within a quarter
# of it, and the slice nearest the estimate measures when it lies within a quarter of it (the carry is then
# short); farther, the better fitting of the two bracketing slices measures (the k~ 28 walker carried from
# 25.5 was 0.046 m/s off, from 31, which fits it better, 0.006)
SETTLED_SPACING = 0.25
NEAR_SPACING = 0.25
# A carry along the stiffness axis within this many of the estimate's own sds is noise: the slice's match is
# taken as it is (on the library's own wearer the carry only added the estimate's noise: family_spread_1.50
# 0.0109 m/s with it, 0.0050 without; doc/stiffness.md)
CARRY_SDS = 2.0


def template_velocity(cv: np.ndarray, scale: float) -> np.ndarray:
    """The CoM velocity (world ``(v_x, v_z)``, m/s) the templates are matched on, from the CoM samples
    ``cv`` (n, 4: position x, z, velocity x, z): the horizontal corrected by the scale estimate ``scale``,
    the vertical as measured (the filter models how the match moves with a vertical offset, its coupling,
    whole: a fed-back offset estimate would close a loop that, with the coupling near 1, hardly restores a
    wrong estimate)."""
    vel = cv[:, 2:4].copy()
    vel[:, 0] /= 1.0 + scale
    return vel


class SliceChoice:
    """The slices' templates, the wearer's stiffness state and the slice the step path follows."""

    def __init__(
        self,
        banks: SliceBanks,
        stiffness_set: StiffnessSet,
        *,
        config: EstimatorConfig,
        sim: Similarity,
        wearer: WearerScaling,
        noise: NoiseModel,
    ) -> None:
        """``sim``: from the primary library to the wearer; ``wearer`` and ``noise``: what a step is observed
        with (:meth:`.TemplateBank.match`)."""
        self._banks = banks
        self._wearer, self._noise = wearer, noise
        prior = None
        if config.stiffness_prior_sd > 0.0:
            prior = (wearer.dimensionless_stiffness, config.stiffness_prior_sd)
        self._state = StiffnessState(
            stiffness_set.stiffness, stiffness_set.primary, memory=config.stiffness_memory, prior=prior
        )
        # How far the templates' speed may lie from the step's measured mean speed (library m/s): their own
        # error, the mean's, and the CoM's horizontal scale at the library's top speed. It weighs the slices'
        # fits (which slice the stiffness is measured from), never the estimate.
        library = stiffness_set.primary_library
        self._speed_sd = math.hypot(
            config.model_error_speed / sim.speed,
            config.kinematic_noise / sim.speed,
            config.bias_scale_sd * float(library.speeds[-1]),
        )
        self.clear()

    def clear(self) -> None:
        """Forget the steps' stiffness evidence (a reset)."""
        self._state.clear()
        self.estimate: StiffnessEstimate = self._state.estimate()
        self.slice = self.estimate.slice  # the slice whose gaits are matched and actuated

    @property
    def size(self) -> int:
        """How many slices."""
        return self._banks.size

    @property
    def bank(self) -> TemplateBank:
        """The templates of the slice the step path follows (full resolution)."""
        return self._banks.full[self.slice]

    def _run(
        self,
        bank: TemplateBank,
        win: StepWindow,
        com: Window,
        grf: tuple[Window, Window],
        prior: Prior | None,
        gate: float,
    ) -> Match:
        return bank.match(
            win=win,
            com=com,
            grf_a=grf[0],
            grf_b=grf[1],
            wearer=self._wearer,
            noise=self._noise,
            prior=prior,
            gate=gate,
        )

    def match_so_far(
        self,
        phases: int,
        win: StepWindow,
        com: Window,
        grf: tuple[Window, Window],
        *,
        prior: Prior | None,
        gate: float,
    ) -> Match:
        """The step so far, its first ``phases`` phases, against the followed slice's prefix templates
        (:meth:`.TemplateBank.prefix`); no stiffness evidence is taken from it."""
        return self._run(self.bank.prefix(phases), win=win, com=com, grf=grf, prior=prior, gate=gate)

    def match(
        self, win: StepWindow, com: Window, grf: tuple[Window, Window], *, prior: Prior | None, gate: float
    ) -> Match:
        """The step's match against the templates of the stiffness slice that fits it best, carried to the
        wearer's stiffness estimate, after that slice's measurement of the stiffness has been added to its
        state (module docstring); ``prior`` and ``gate`` those of the grid search."""
        banks = self._banks
        if banks.size == 1:
            return self._run(banks.full[0], win=win, com=com, grf=grf, prior=prior, gate=gate)

        def run(bank: TemplateBank) -> Match:
            return self._run(bank, win=win, com=com, grf=grf, prior=prior, gate=gate)

        def fit_of(g: Match, bank: TemplateBank) -> float:
            """A slice's fit: its features' chi2 and its speed against the step's measured mean speed."""
            if isinstance(g, str):
                return math.inf
            v_kin = bank.kinematic_speed(g[1], self._wearer)
            return g[0].chi2 + (((g[0].speed - v_kin) / self._speed_sd) ** 2 if math.isfinite(v_kin) else 0.0)

        active = self.bracket()
        got: list[Match] = [
            run(bank) if q in active else "not matched" for q, bank in enumerate(banks.comparable)
        ]
        if all(isinstance(got[q], str) for q in active):  # the bracket matched nothing: every slice
            got = [g if q in active else run(banks.comparable[q]) for q, g in enumerate(got)]
        chi2 = [fit_of(g, bank) for g, bank in zip(got, banks.comparable)]
        q = int(np.argmin(chi2))
        fit = got[q]
        log_k = self._state.log_k
        secant = None
        if not isinstance(fit, str):
            secant = stiffness_offset(banks=banks.comparable, log_k=log_k, s=q, meas=fit[0], obs=fit[1])
            if secant is not None:
                self._state.add(float(log_k[q]) + secant.offset, secant.var)
        self.estimate = est = self._state.estimate()
        if isinstance(fit, str):  # no slice matched the step
            return fit
        q = self.slice = self.measuring_slice(est, chi2)
        if q not in active and got[q] == "not matched":
            got[q] = run(banks.comparable[q])
        if q != int(np.argmin(chi2)):
            fit = got[q]
            if isinstance(fit, str):
                return fit
            secant = stiffness_offset(banks=banks.comparable, log_k=log_k, s=q, meas=fit[0], obs=fit[1])
        match = fit if banks.full[q] is banks.comparable[q] else run(banks.full[q])
        delta = math.log(est.value) - float(log_k[q])
        if isinstance(match, str) or secant is None or not abs(delta) > CARRY_SDS * est.sd / est.value:
            return match  # a carry within twice the estimate's own uncertainty is noise: the slice's as is
        # the slice's match carried to the estimated stiffness between the slices (stiffness_secant)
        meas = match[0]
        moved = replace(
            meas,
            speed=meas.speed + secant.speed_per_u * delta,
            slope=meas.slope + secant.slope_per_u * delta,
        )
        return moved, match[1]

    def bracket(self) -> range:
        """The slices a step is matched against: every one until the stiffness estimate has settled
        (``SETTLED_STEPS`` steps, its sd within ``SETTLED_SPACING`` of the slices' least spacing in
        ``log k~``), then the two that bracket it (at an end, the two there); the measuring slice
        (:meth:`measuring_slice`) too if it is neither. The stiffness secant needs the features only: the far
        slices' matches changed nothing but the cost."""
        log_k = self._state.log_k
        est = self._state.estimate()
        every = range(log_k.size)
        settled = est.sd <= SETTLED_SPACING * est.value * float(np.min(np.diff(log_k)))
        if est.steps < SETTLED_STEPS or not settled:
            return every
        lo = int(np.clip(np.searchsorted(log_k, math.log(est.value)) - 1, 0, log_k.size - 2))
        return range(lo, lo + 2)

    def measuring_slice(self, est: StiffnessEstimate, chi2: list[float]) -> int:
        """The slice whose match is the step's measurement: the one nearest the stiffness estimate when that
        lies within ``NEAR_SPACING`` of the slices' spacing of it (the carry along the stiffness axis is then
        short), else the better fitting of the two that bracket the estimate."""
        log_k = self._state.log_k
        u = math.log(est.value)
        near = int(np.argmin(np.abs(log_k - u)))
        if est.steps == 0:
            return int(np.argmin(chi2))
        if log_k.size == 1 or abs(log_k[near] - u) <= NEAR_SPACING * float(np.min(np.diff(log_k))):
            return near
        lo = int(np.clip(np.searchsorted(log_k, u) - 1, 0, log_k.size - 2))
        return lo if chi2[lo] <= chi2[lo + 1] else lo + 1
