"""One walking step measured against the templates and fused into the intent: the estimator's step path.

:class:`StepFusion` holds what the steps teach: the filter (:mod:`.intent_filter`), the templates' error,
the kinematics' scatter and the legs' asymmetry measured online (:mod:`.template_error`), the CoM's
horizontal scale against the GRF impulse (:mod:`.com_scale`) and the assessment (:mod:`.assessment`). It is
given a step's samples and reads nothing else, so the estimator may run it on its worker thread
(:mod:`dualslip_ros.estimator.step_worker`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np

from dualslip_ros.estimator.actuation.transition import Choice, choose_gait
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.assessment import Assessment, Verdict
from dualslip_ros.estimator.fusion.com_scale import ScaleEvidence, step_scale
from dualslip_ros.estimator.fusion.intent_drift import IntentDrift
from dualslip_ros.estimator.fusion.intent_filter import IntentFilter
from dualslip_ros.estimator.fusion.provisional import at_predicted_speed
from dualslip_ros.estimator.fusion.slice_banks import SliceBanks
from dualslip_ros.estimator.fusion.stiffness_fit import StiffnessEstimate, StiffnessState
from dualslip_ros.estimator.fusion.template_error import (
    KinematicScatter,
    LegAsymmetry,
    PrefixError,
    TemplateError,
    misfit_variance,
)
from dualslip_ros.estimator.matching.observation import Measurement, Observation
from dualslip_ros.estimator.matching.step_prefix import PHASES
from dualslip_ros.estimator.matching.stiffness_secant import stiffness_offset
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.part_settings import filter_settings, noise_model
from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.estimator.scaling import Similarity, WearerScaling
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
from dualslip_ros.library.stiffness_set import StiffnessSet

COUPLING_STEP = 0.01  # m/s: the vertical offset by which the match's dependence on the CoM bias is measured
STEP_GAP = 0.05  # s: a step that starts further from the previous one's end does not follow it
COUPLING_EVERY = 4  # steps between two measurements of that dependence
# steps of stiffness evidence after which a step is matched against the two slices bracketing the estimate
# only (once its sd is also within a quarter of the slices' least spacing)
SETTLED_STEPS = 5


class StepFusion:
    """The step path: :meth:`measure` per walking step (see the module docstring)."""

    def __init__(
        self,
        stiffness_set: StiffnessSet,
        wearer: WearerScaling,
        config: EstimatorConfig,
        banks: SliceBanks,
        stiffness_far: bool,
    ) -> None:
        self.library, self.wearer, self.config = stiffness_set.primary_library, wearer, config
        self._banks = banks
        prior = None
        if config.stiffness_prior_sd > 0.0:
            prior = (wearer.dimensionless_stiffness, config.stiffness_prior_sd)
        # How far the templates' speed may lie from the step's measured mean speed (library m/s): their own
        # error, the mean's, and the CoM's horizontal scale at the library's top speed. It weighs the slices'
        # fits (_match: which slice the stiffness is measured from), never the estimate.
        library, cfg = self.library, config
        self._sim = sim = Similarity.between(wearer, library.mass, library.nominal_length, library.gravity)
        self._speed_sd = math.hypot(
            cfg.model_error_speed / sim.speed,
            cfg.kinematic_noise / sim.speed,
            cfg.bias_scale_sd * float(library.speeds[-1]),
        )
        self._stiffness = StiffnessState(
            stiffness_set.stiffness, stiffness_set.primary, config.stiffness_memory, prior
        )
        self._noise = noise_model(cfg)
        settings = filter_settings(cfg, sim, estimate_biases=banks.offset_free)
        self._filter = IntentFilter(settings)
        model_error = np.diag(settings.model_error)
        self._template_error = TemplateError(model_error, memory=cfg.model_error_memory)
        self._prefix_error = PrefixError(model_error, memory=cfg.model_error_memory)
        self._kinematic_scatter = KinematicScatter(prior_steps=0.1, memory=cfg.model_error_memory)
        self._drift = IntentDrift(np.diag(settings.process), prior_steps=0.01, memory=cfg.model_error_memory)
        self._asymmetry = LegAsymmetry(cfg.model_error_memory, STEP_GAP)
        self._scale = ScaleEvidence(cfg.scale_z, cfg.scale_min_steps)
        self.assess = Assessment(library, sim, cfg, stiffness_far)
        self.steps_seen = 0
        self.clear()

    @property
    def _bank(self) -> TemplateBank:
        """The templates of the slice nearest the wearer's stiffness estimate."""
        return self._banks.full[self.stiffness_slice]

    def clear(self) -> None:
        """Forget what the steps taught (a reset)."""
        self._filter.reset()
        self._template_error.clear()
        self._prefix_error.clear()
        self._kinematic_scatter.clear()
        self._drift.clear()
        self._asymmetry.clear()
        self._scale.clear()
        self._stiffness.clear()
        self.stiffness: StiffnessEstimate = self._stiffness.estimate()
        self.stiffness_slice = self.stiffness.slice  # the slice whose gaits are matched and actuated
        self._last_mean: float | None = None  # the end (s) of the previous step's mean velocity
        self.member: float | None = None  # the family's member coordinate of the latest match
        self._coupling_at: tuple[int, np.ndarray] | None = None  # (step, d match / d b_z) last measured

    @property
    def filter_steps(self) -> int:
        """Steps the filter has fused since its last restart."""
        return self._filter.steps

    def non_walk(self, flag: str, mean_velocity: np.ndarray) -> Verdict:
        """The verdict on an interval that is not a walking step (:meth:`.Assessment.non_walk`)."""
        return self.assess.non_walk(flag, mean_velocity)

    def publish(self, stamp: float, verdict: Verdict, **extra: object) -> IntentEstimate:
        """The verdict as the estimate in the wearer's units (:meth:`.Assessment.publish`), with the wearer's
        stiffness estimate as it stands (also on an interval that is not a walking step)."""
        extra.setdefault("stiffness", self.stiffness.value)
        extra.setdefault("stiffness_sd", self.stiffness.sd)
        return self.assess.publish(stamp, verdict, self._filter.steps, **extra)

    def measure(
        self, win: StepWindow, data: tuple[Window, ...], followed: tuple[float, float] | None = None
    ) -> tuple[Verdict, Choice, dict[str, object]] | str:
        """The step ``win`` with its samples ``data`` (CoM, GRF of leg A, of leg B): the match, the filter's
        update and the assessment; which gait the actuation follows after it (:mod:`..actuation.transition`;
        ``followed``: the (speed, slope) it follows now, library units); what is published beside the
        verdict; or why the step was skipped."""
        (ct, cv), grf_a, grf_b = data
        # The templates see the CoM velocity as measured in the vertical (the filter models how the match
        # moves with the offset, its coupling, whole: a fed-back bias estimate would close a loop that, with
        # the coupling near 1, hardly restores a wrong estimate) and corrected by the scale estimate.
        grf = grf_a, grf_b
        self._measure_scale(ct, cv, grf)
        scale = self._filter.bias[1]
        vel = cv[:, 2:4].copy()
        vel[:, 0] /= 1.0 + scale
        got = self._match(win, (ct, vel), grf)
        if isinstance(got, str):
            return got
        meas, obs = got
        self.steps_seen += 1
        red = meas.chi2 / max(meas.dof, 1)
        flt, sim = self._filter, self._sim
        mean_v, step_v, r_k, (start, end) = self._kinematics(meas, obs, ct, scale, win.side_b)
        # the noise of what the filter is given, measured on the walker's own steps
        last, self._last_mean = self._last_mean, end
        contiguous = last is not None and abs(last - start) <= STEP_GAP
        scatter = self._kinematic_scatter
        scatter.add(step_v / sim.speed, np.diag(r_k), restart=not contiguous)
        r_k = np.diag(scatter.value(np.diag(r_k)))
        edge = self._bank.lib.on_edge(meas.speed, meas.slope)
        r_t = flt.template_covariance(meas.information, max(1.0, red))
        error_var = self._template_error.value
        if not edge:
            self._prefix_error.settle(win.td_b, np.array([meas.speed, meas.slope]), np.diag(r_t))
        flt.set_process(self._drift.value)
        flt.update(
            None if edge else (meas.speed, meas.slope),
            r_t,
            step_v / sim.speed,
            r_k,
            misfit_variance(meas.information, meas.chi2 - meas.dof, self.config.model_error_misfit),
            # A step the templates do not explain (a stumble, a half step between dropouts) tells nothing of
            # the CoM's bias: its match may move the intent, not the bias states. Offset-free templates do not
            # move with the offset at all (c = 0 by construction: nothing to measure).
            None
            if edge or red > 1.0 + self.config.fit_tolerance or self._bank.offset_free
            else self._coupling(win, ct, vel, grf, meas),
            bias_used=0.0,
            model_error=error_var,
        )
        assert flt.mean is not None  # update() has set the state
        self._drift.add(step_v / sim.speed, restart=not contiguous, changed=flt.jumped)
        noise_sd = np.sqrt(np.diag(r_k)) * sim.speed
        self._asymmetry.add(mean_v, win.side_b, start, end, flt.jumped, noise_sd)
        if not edge and not flt.jumped:
            self._disagreement((meas.speed, meas.slope), r_t, step_v / sim.speed, r_k)
        verdict = self.assess.step(
            flt.mean,
            flt.error_cov,
            red,
            flt.steps,
            mean_v,
            flt.kinematics_used,
        )
        # the gait the actuation follows: the estimate, the one followed so far (on a change), or none
        choice = choose_gait(
            flt.step_fit(),
            flt.step_fit(followed) if flt.jumped and followed is not None else None,
            verdict.settled,
            verdict.in_library,
            self.config.kinematic_gate,
        )
        self.member = meas.member if self._bank.members.count > 1 else None
        step_time = win.td_a_next - win.td_b
        extra = self._diagnostics(verdict, meas, red, edge, step_time, error_var, flt)
        return verdict, choice, {**extra, "observed_until": end}

    def _kinematics(
        self, meas: Measurement, obs: Observation, ct: np.ndarray, scale: float, side_b: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float]]:
        """The step's mean CoM velocity from mid-stance to mid-stance at the match's slope (world m/s, the
        horizontal scale ``scale`` undone), that with the legs' asymmetry taken off (leg B ``side_b``
        touching down), its noise model (library units) and the span ``(ms_a, ms_b)`` (s)."""
        j = int(np.argmin(np.abs(self._bank.lib.slopes - meas.slope)))
        mean_v = obs.mean_velocity[j] * np.array([1.0 + scale, 1.0])  # the measured mean again
        samples = max(int(np.count_nonzero((ct >= obs.ms_a[j]) & (ct <= obs.ms_b[j]))), 1)
        prior_k = np.full(2, (self.config.velocity_noise**2 / samples + self.config.kinematic_noise**2))
        r_k = np.diag(prior_k / self._sim.speed**2)
        step_v = mean_v - self._asymmetry.correction(side_b)
        return mean_v, step_v, r_k, (float(obs.ms_a[j]), float(obs.ms_b[j]))

    def provisional(
        self, win: StepWindow, data: tuple[Window, ...], phases: int
    ) -> tuple[Verdict, dict[str, object]] | str:
        """The step so far, its first ``phases`` phases (``win``: a ``PartialStep``'s), matched against the
        templates' prefix (:meth:`.TemplateBank.prefix`) of the slice followed, fused into a filter copy
        with the step's mean velocity once leg B's mid-stance has passed (``phases`` 3): the provisional
        estimate, with that update's covariance and ``provisional`` set; nothing the step path keeps
        changes. Or why there is none (before the first step, on the library's edge, no gait fits it)."""
        flt = self._filter
        if not flt.started:
            return "no provisional estimate before the first step"
        (ct, cv), grf_a, grf_b = data
        vel = cv[:, 2:4].copy()
        vel[:, 0] /= 1.0 + flt.bias[1]  # the CoM scale as the whole step's match takes it
        bank = self._bank.prefix(phases)
        got = bank.match(
            win, (ct, vel), grf_a, grf_b, self.wearer, self._noise, flt.prior(), self.config.change_gate
        )
        if isinstance(got, str):
            return got
        meas, obs = got
        red = meas.chi2 / max(meas.dof, 1)
        if self._bank.lib.on_edge(meas.speed, meas.slope) or red > self.config.reject_fit:
            return "no provisional estimate: the step so far lies on the library's edge or fits no gait"
        # the whole step has its mean velocity; a shorter prefix tells the slope at the predicted speed, and
        # counts with the error its walker's prefixes have shown against their whole steps
        step_v = r_k = None
        mean_v, error_var, until = np.zeros(2), self._template_error.value, win.td_a_next
        if phases < PHASES:
            meas = at_predicted_speed(meas, flt.prior(), (self.config.jump_speed_sd / self._sim.speed) ** 2)
        r_t = flt.template_covariance(meas.information, max(1.0, red))
        if phases < PHASES:
            self._prefix_error.expect(win.td_b, np.array([meas.speed, meas.slope]), np.diag(r_t))
            error_var = error_var + self._prefix_error.value
        else:
            mean_v, step_v, r_k0, (_, until) = self._kinematics(meas, obs, ct, flt.bias[1], win.side_b)
            step_v = step_v / self._sim.speed
            r_k = np.diag(self._kinematic_scatter.value(np.diag(r_k0)))
        flt = copy.deepcopy(flt)
        flt.update(
            (meas.speed, meas.slope),
            r_t,
            step_v,
            r_k,
            misfit_variance(meas.information, meas.chi2 - meas.dof, self.config.model_error_misfit),
            None if self._coupling_at is None else self._coupling_at[1],
            bias_used=0.0,
            model_error=error_var,
        )
        assert flt.mean is not None  # update() has set the state
        if phases < PHASES and not flt.jumped:
            return "no provisional estimate: the step so far agrees with the prediction"
        # before leg B's mid-stance no mean velocity: the kinematics neither enter the update nor are judged
        used = flt.kinematics_used or step_v is None
        verdict = self.assess.step(flt.mean, flt.error_cov, red, flt.steps, mean_v, used)
        extra = self._diagnostics(verdict, meas, red, False, math.nan, error_var, flt)
        return replace(verdict, settled=False), {**extra, "provisional": True, "observed_until": until}

    def _diagnostics(
        self,
        verdict: Verdict,
        meas: Measurement,
        red: float,
        edge: bool,
        step_time: float,
        error_var: np.ndarray,
        flt: IntentFilter,
    ) -> dict[str, object]:
        """What is published beside ``verdict`` (the estimate's diagnostic fields), from the match ``meas``,
        the templates' error variance ``error_var`` it was fused with and the filter ``flt`` updated by it."""
        sim = self._sim
        b_z, scale, _, _ = flt.bias
        sv = self._scale.verdict
        members = self._bank.members
        member = meas.member if members.count > 1 else None
        t_end = members.interpolate(members.events, verdict.speed, verdict.slope, meas.member)[2] * sim.time
        return {
            "cadence": 60.0 / t_end if t_end > 0.0 else math.nan,
            "step_time": float(step_time),
            "reduced_chi2": float(red),
            "family_member": math.nan if member is None else float(member),
            "velocity_bias": (b_z * sim.speed, scale),
            "template_error": (
                float(math.sqrt(error_var[0]) * sim.speed),
                float(math.sqrt(error_var[1])),
            ),
            "scale_evidence": (sv.scale, sv.z, sv.identified) if sv.steps else (math.nan, math.nan, False),
            "template_speed": math.nan if edge else float(meas.speed * sim.speed),
            "template_slope": math.nan if edge else float(meas.slope),
            "stiffness": self.stiffness.value,
            "stiffness_sd": self.stiffness.sd,
        }

    def _match(
        self,
        win: StepWindow,
        com: Window,
        grf: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    ) -> tuple[Measurement, Observation] | str:
        """The step's match against the templates of the stiffness slice that fits it best, carried to the
        wearer's stiffness estimate, after that slice's measurement of the stiffness has been added to its
        state (:mod:`.stiffness_fit`, :mod:`..matching.stiffness_secant`)."""
        prior = self._filter.prior()
        gate, sd = self.config.change_gate, self._speed_sd

        def run(bank: TemplateBank) -> tuple[Measurement, Observation] | str:
            return bank.match(win, com, *grf, self.wearer, self._noise, prior, gate)

        def fit_of(g: tuple[Measurement, Observation] | str, bank: TemplateBank) -> float:
            """A slice's fit: its features' chi2 and its speed against the step's measured mean speed."""
            if isinstance(g, str):
                return math.inf
            v_kin = bank.kinematic_speed(g[1], self.wearer)
            return g[0].chi2 + (((g[0].speed - v_kin) / sd) ** 2 if math.isfinite(v_kin) else 0.0)

        banks = self._banks
        if banks.size == 1:
            return run(banks.full[0])
        active = self._bracket()
        got: list[tuple[Measurement, Observation] | str] = [
            run(bank) if q in active else "not matched" for q, bank in enumerate(banks.comparable)
        ]
        if all(isinstance(got[q], str) for q in active):  # the bracket matched nothing: every slice
            got = [g if q in active else run(banks.comparable[q]) for q, g in enumerate(got)]
        chi2 = [fit_of(g, bank) for g, bank in zip(got, banks.comparable)]
        q = int(np.argmin(chi2))
        fit = got[q]
        log_k = self._stiffness.log_k
        secant = None
        if not isinstance(fit, str):
            secant = stiffness_offset(banks.comparable, log_k, q, *fit)
            if secant is not None:
                self._stiffness.add(float(log_k[q]) + secant.offset, secant.var)
        self.stiffness = est = self._stiffness.estimate()
        self.assess.stiffness_flag = "stiffness_outside_library" if est.outside else ""
        if isinstance(fit, str):  # no slice matched the step
            return fit
        q = self.stiffness_slice = self._measuring_slice(est, chi2)
        if q not in active and got[q] == "not matched":
            got[q] = run(banks.comparable[q])
        if q != int(np.argmin(chi2)):
            fit = got[q]
            if isinstance(fit, str):
                return fit
            secant = stiffness_offset(banks.comparable, log_k, q, *fit)
        match = fit if banks.full[q] is banks.comparable[q] else run(banks.full[q])
        delta = math.log(est.value) - float(log_k[q])
        if isinstance(match, str) or secant is None or not abs(delta) > 2.0 * est.sd / est.value:
            return match  # a carry within twice the estimate's own uncertainty is noise: the slice's as is
        # the slice's match carried to the estimated stiffness between the slices (.stiffness_secant)
        meas = match[0]
        moved = replace(
            meas,
            speed=meas.speed + secant.speed_per_u * delta,
            slope=meas.slope + secant.slope_per_u * delta,
        )
        return moved, match[1]

    def _bracket(self) -> range:
        """The slices a step is matched against: every one until the stiffness estimate has settled
        (``SETTLED_STEPS`` steps, its sd within a quarter of the slices' least spacing in ``log k~``), then
        the two that bracket it (at an end, the two there); the measuring slice (:meth:`_measuring_slice`)
        too if it is neither. The stiffness secant needs the features only: the far slices' matches changed
        nothing but the cost."""
        log_k = self._stiffness.log_k
        est = self._stiffness.estimate()
        every = range(log_k.size)
        if est.steps < SETTLED_STEPS or not est.sd <= 0.25 * est.value * float(np.min(np.diff(log_k))):
            return every
        lo = int(np.clip(np.searchsorted(log_k, math.log(est.value)) - 1, 0, log_k.size - 2))
        return range(lo, lo + 2)

    def _measuring_slice(self, est: StiffnessEstimate, chi2: list[float]) -> int:
        """The slice whose match is the step's measurement: the one nearest the stiffness estimate when that
        lies within a quarter of the slices' spacing of it (the carry along the stiffness axis is then
        short), else the better fitting of the two that bracket the estimate (measured: the ``k~`` 28 walker
        carried from 25.5 is 0.046 m/s off, from 31, which fits it better, 0.006)."""
        log_k = self._stiffness.log_k
        u = math.log(est.value)
        near = int(np.argmin(np.abs(log_k - u)))
        if est.steps == 0:
            return int(np.argmin(chi2))
        if log_k.size == 1 or abs(log_k[near] - u) <= 0.25 * float(np.min(np.diff(log_k))):
            return near
        lo = int(np.clip(np.searchsorted(log_k, u) - 1, 0, log_k.size - 2))
        return lo if chi2[lo] <= chi2[lo + 1] else lo + 1

    def _measure_scale(
        self,
        ct: np.ndarray,
        cv: np.ndarray,
        grf: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    ) -> None:
        """The step's horizontal CoM scale against the GRF impulse (:mod:`.fusion.com_scale`), and the filter
        told the scale it corrects the kinematics by: the evidence's once identified, else none (its prior
        in the published covariance). Without a scale prior (a CoM source that is not scaled) nothing is
        measured."""
        prior = self.config.bias_scale_sd
        if prior <= 0.0 or self._bank.offset_free:  # offset-free templates: the filter estimates the scale
            return
        (ta, fa), (tb, fb) = grf
        got = None
        if ct.size >= 12 and ta.size >= 2 and tb.size >= 2:
            ax = (np.interp(ct, ta, fa[:, 0]) + np.interp(ct, tb, fb[:, 0])) / self.wearer.body_mass
            got = step_scale(ct, cv[:, 2], ax)
        verdict = self._scale.add(got)
        if verdict.identified:
            self._filter.set_scale(verdict.scale, verdict.se**2)
        else:
            self._filter.set_scale(0.0, prior**2)

    def _disagreement(
        self, match: tuple[float, float], r_t: np.ndarray, mean_v: np.ndarray, r_k: np.ndarray
    ) -> None:
        """The step's template match against the intent its mean velocity gives (library units, the
        velocity corrected by the filter's biases), for the templates' online error."""
        self._template_error.add_step(match, r_t, self._filter.unbiased_velocity(mean_v), r_k)

    def _coupling(
        self,
        win: StepWindow,
        ct: np.ndarray,
        vel: np.ndarray,
        grf: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
        meas: Measurement,
    ) -> np.ndarray | None:
        """``d (speed, slope) / d b_z`` of the match (library units): the step observed again with the CoM
        velocity offset vertically by ``COUPLING_STEP`` and refined near the same node (mid-stance, where the
        ground-normal velocity crosses zero, moves with an offset; no other feature does). It changes with
        the gait only, so it is measured every ``COUPLING_EVERY`` steps and after a change of intent
        (0.3-0.5 ms each) and kept in between."""
        due = (
            self._coupling_at is None
            or self._filter.jumped
            or self.steps_seen - self._coupling_at[0] >= COUPLING_EVERY
        )
        if not due:
            return self._coupling_at[1] if self._coupling_at is not None else None
        shifted = vel.copy()
        shifted[:, 1] += COUPLING_STEP
        obs = self._bank.observe(win, (ct, shifted), *grf, self.wearer, self._noise)
        if obs is None:
            return None
        speed, slope = self._bank.refit(obs, meas)
        value = np.array([speed - meas.speed, slope - meas.slope]) * (self._sim.speed / COUPLING_STEP)
        self._coupling_at = (self.steps_seen, value)
        return value
