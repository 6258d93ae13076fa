"""One walking step measured against the templates and fused into the intent: the estimator's step path.

:class:`StepFusion` is given a step's samples and reads nothing else, so the estimator may run it on its
worker thread (:mod:`dualslip_ros.estimator.step_worker`) or in a process of its own
(:mod:`dualslip_ros.estimator.step_process`). It holds the step path's parts and runs them in order:

* :mod:`.slice_choice` - the step's match against the stiffness slice that fits it, carried to the wearer's
  stiffness estimate;
* :mod:`.measures.coupling` - how that match moves with a vertical CoM velocity offset;
* :mod:`.filter.intent_filter` - the intent, CoM-bias and template-error states, updated by the match and the
  step's mean CoM velocity;
* :mod:`.measures.online_measures` - the templates' error, the kinematics' scatter, the intent's drift, the
  legs' asymmetry and the CoM's horizontal scale against the GRF impulse, measured on the walker's steps;
* :mod:`.assessment` - the verdict's flags, confidence and whether the actuation may follow it, and
  :mod:`..actuation.transition` which gait it follows;
* :mod:`.provisional` - the provisional estimates about the step so far, from the same parts.

Contract: :meth:`StepFusion.measure` per walking step (the verdict, the actuation's choice and the fields
published beside it, or why the step was skipped); :meth:`StepFusion.provisional` per step so far;
:meth:`StepFusion.non_walk` per interval that is not a step; :meth:`StepFusion.publish` the verdict as an
:class:`~..results.IntentEstimate`; :meth:`StepFusion.clear` forgets what the steps taught. Between calls
``steps_seen``, ``member`` (the family member of the latest match) and ``stiffness_slice`` (the slice whose
gaits the actuation follows) say where the walk is.
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.actuation.transition import Choice, choose_gait
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.assessment import Assessment, Verdict
from dualslip_ros.estimator.fusion.estimate_fields import estimate_fields
from dualslip_ros.estimator.fusion.filter.intent_filter import IntentFilter
from dualslip_ros.estimator.fusion.measures.com_scale import grf_step_scale
from dualslip_ros.estimator.fusion.measures.coupling import Coupling
from dualslip_ros.estimator.fusion.measures.online_measures import OnlineMeasures
from dualslip_ros.estimator.fusion.measures.stiffness_fit import StiffnessEstimate
from dualslip_ros.estimator.fusion.measures.template_error import misfit_variance
from dualslip_ros.estimator.fusion.provisional import ProvisionalPath
from dualslip_ros.estimator.fusion.slice_banks import SliceBanks
from dualslip_ros.estimator.fusion.slice_choice import Match, SliceChoice, template_velocity
from dualslip_ros.estimator.matching.observation import Measurement
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.part_settings import filter_settings, noise_model
from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
from dualslip_ros.library.stiffness_set import StiffnessSet
from dualslip_ros.model.similarity import Similarity, WearerScaling


class StepFusion:
    """The step path: :meth:`measure` per walking step (see the module docstring)."""

    def __init__(
        self,
        stiffness_set: StiffnessSet,
        wearer: WearerScaling,
        config: EstimatorConfig,
        *,
        banks: SliceBanks,
        stiffness_far: bool,
    ) -> None:
        """``banks``: every slice's templates for the wearer (:func:`.slice_banks.slice_banks`);
        ``stiffness_far``: the wearer's told stiffness is far from a single library's (a flag)."""
        library = stiffness_set.primary_library
        self.wearer, self.config = wearer, config
        self._sim = sim = Similarity.between(
            wearer, mass=library.mass, length=library.nominal_length, gravity=library.gravity
        )
        noise = noise_model(config)
        settings = filter_settings(config, sim, estimate_biases=banks.offset_free)
        self._filter = IntentFilter(settings)
        self._slices = SliceChoice(banks, stiffness_set, config=config, sim=sim, wearer=wearer, noise=noise)
        self._measures = OnlineMeasures(
            config,
            model_error=np.diag(settings.model_error),
            drift_prior=np.diag(settings.process),
            speed_unit=sim.speed,
        )
        self._bias_coupling = Coupling(wearer, noise, sim.speed)
        self.assess = Assessment(library, sim, config, stiffness_far=stiffness_far)
        self._provisional = ProvisionalPath(
            flt=self._filter,
            slices=self._slices,
            measures=self._measures,
            coupling=self._bias_coupling,
            assess=self.assess,
            config=config,
            sim=sim,
        )
        self.steps_seen = 0
        self.clear()

    @property
    def _bank(self) -> TemplateBank:
        """The templates of the slice nearest the wearer's stiffness estimate."""
        return self._slices.bank

    @property
    def stiffness(self) -> StiffnessEstimate:
        """The wearer's stiffness estimate as it stands."""
        return self._slices.estimate

    @property
    def stiffness_slice(self) -> int:
        """The slice whose gaits are matched and actuated."""
        return self._slices.slice

    def clear(self) -> None:
        """Forget what the steps taught (a reset)."""
        self._filter.reset()
        self._measures.clear()
        self._slices.clear()
        self._bias_coupling.clear()
        self.member: float | None = None  # the family's member coordinate of the latest match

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
        grf = grf_a, grf_b
        self._measure_scale(ct, cv, grf)
        scale = self._filter.bias[1]
        vel = template_velocity(cv, scale)
        got = self._match(win, (ct, vel), grf)
        if isinstance(got, str):
            return got
        meas, obs = got
        self.steps_seen += 1
        red = meas.chi2 / max(meas.dof, 1)
        flt, sim, measures, cfg = self._filter, self._sim, self._measures, self.config
        kin = measures.kinematics(meas, obs, ct, scale=scale, side_b=win.side_b, slopes=self._bank.lib.slopes)
        step_v, (start, end) = kin.step_velocity, kin.span
        # the noise of what the filter is given, measured on the walker's own steps
        contiguous = measures.follows(start, end)
        measures.kinematic_scatter.add(step_v / sim.speed, np.diag(kin.noise), restart=not contiguous)
        r_k = np.diag(measures.kinematic_scatter.value(np.diag(kin.noise)))
        edge = self._bank.lib.on_edge(meas.speed, meas.slope)
        r_t = flt.template_covariance(meas.information, max(1.0, red))
        error_var = measures.template_error.value
        if not edge:
            measures.prefix_error.settle(win.td_b, np.array([meas.speed, meas.slope]), np.diag(r_t))
        flt.set_process(measures.drift.value)
        # A step the templates do not explain (a stumble, a half step between dropouts) tells nothing of the
        # CoM's bias: its match may move the intent, not the bias states. Offset-free templates do not move
        # with the offset at all (c = 0 by construction: nothing to measure).
        unexplained = edge or red > 1.0 + cfg.fit_tolerance or self._bank.offset_free
        flt.update(
            match=None if edge else (meas.speed, meas.slope),
            r_t=r_t,
            mean_velocity=step_v / sim.speed,
            r_k=r_k,
            misfit=misfit_variance(meas.information, meas.chi2 - meas.dof, cfg.model_error_misfit),
            coupling=None if unexplained else self._coupling(win=win, ct=ct, vel=vel, grf=grf, meas=meas),
            bias_used=0.0,
            model_error=error_var,
        )
        assert flt.mean is not None  # update() has set the state
        measures.drift.add(step_v / sim.speed, restart=not contiguous, changed=flt.jumped)
        measures.asymmetry.add(
            mean_velocity=kin.mean_velocity,
            side=win.side_b,
            start=start,
            end=end,
            changed=flt.jumped,
            noise_sd=np.sqrt(np.diag(r_k)) * sim.speed,
        )
        if not edge and not flt.jumped:  # the templates' error: the match against the mean velocity's intent
            velocity = flt.unbiased_velocity(step_v / sim.speed)
            measures.template_error.add_step(
                match=(meas.speed, meas.slope), r_t=r_t, velocity=velocity, r_k=r_k
            )
        verdict = self.assess.step(
            mean=flt.mean,
            cov=flt.error_cov,
            red=red,
            steps=flt.steps,
            mean_velocity=kin.mean_velocity,
            kinematics_used=flt.kinematics_used,
        )
        # the gait the actuation follows: the estimate, the one followed so far (on a change), or none
        choice = choose_gait(
            new=flt.step_fit(),
            old=flt.step_fit(followed) if flt.jumped and followed is not None else None,
            new_settled=verdict.settled,
            in_library=verdict.in_library,
            kinematic_gate=cfg.kinematic_gate,
        )
        self.member = meas.member if self._bank.members.count > 1 else None
        extra = estimate_fields(
            verdict=verdict,
            meas=meas,
            red=red,
            edge=edge,
            step_time=win.td_a_next - win.td_b,
            error_var=error_var,
            bias=flt.bias[:2],
            scale=measures.scale.verdict,
            members=self._bank.members,
            sim=sim,
            stiffness=self.stiffness,
        )
        return verdict, choice, {**extra, "observed_until": end}

    def provisional(
        self, win: StepWindow, data: tuple[Window, ...], phases: int
    ) -> tuple[Verdict, dict[str, object]] | str:
        """The provisional estimate about the step so far, its first ``phases`` phases (``win``: a
        ``PartialStep``'s), or why there is none (:meth:`.ProvisionalPath.estimate`); nothing the step path
        keeps changes."""
        return self._provisional.estimate(win, data, phases)

    def _match(self, win: StepWindow, com: Window, grf: tuple[Window, Window]) -> Match:
        """The step's match (:meth:`.SliceChoice.match`), the assessment told where the wearer's stiffness
        estimate lies when the set has slices."""
        got = self._slices.match(win, com, grf, prior=self._filter.prior(), gate=self.config.change_gate)
        if self._slices.size > 1:
            self.assess.stiffness_flag = "stiffness_outside_library" if self.stiffness.outside else ""
        return got

    def _measure_scale(self, ct: np.ndarray, cv: np.ndarray, grf: tuple[Window, Window]) -> None:
        """The step's horizontal CoM scale against the GRF impulse (:mod:`.measures.com_scale`), and the
        filter told the scale it corrects the kinematics by: the evidence's once identified, else none (its
        prior in the published covariance). Without a scale prior (a CoM source that is not scaled) nothing is
        measured."""
        prior = self.config.bias_scale_sd
        if prior <= 0.0 or self._bank.offset_free:  # offset-free templates: the filter estimates the scale
            return
        step = grf_step_scale(ct=ct, vx=cv[:, 2], grf=grf, body_mass=self.wearer.body_mass)
        verdict = self._measures.scale.add(step)
        if verdict.identified:
            self._filter.set_scale(verdict.scale, verdict.se**2)
        else:
            self._filter.set_scale(0.0, prior**2)

    def _coupling(
        self, win: StepWindow, ct: np.ndarray, vel: np.ndarray, grf: tuple[Window, Window], meas: Measurement
    ) -> np.ndarray | None:
        """The match's coupling ``d (speed, slope) / d b_z`` for this step (:mod:`.measures.coupling`, the CoM
        samples ``ct``, ``vel`` as the match saw them): measured when due (:meth:`.Coupling.due`, the previous
        step's change of intent included), else the last one measured."""
        part = self._bias_coupling
        if not part.due(self.steps_seen, self._filter.jumped):
            return part.latest
        return part.measure(self._bank, win=win, com=(ct, vel), grf=grf, meas=meas, step=self.steps_seen)
