"""Walking-intent estimator: speed and slope from GRF and CoM streams with the actuated dual-SLIP.

The facade fed sample by sample (``add_grf``, ``add_com``) over the parts of the package's subpackages:

* :mod:`.segmentation.input_gate` - validation, stamp order, staleness;
* :mod:`.segmentation.segmenter` - contact events of both legs in time order and the steps they close
  (mid-stance of leg A to mid-stance of leg B, leg A = the leg that lifts off);
* :mod:`.matching.template_bank` - the step against every library gait: a continuous measurement
  ``(speed, slope)`` with covariance ``R = (J^T J)^-1 max(1, chi2/dof)`` plus a floor;
* :mod:`.fusion.intent_filter` - the random-walk intent, its Kalman update and the change-of-intent gate,
  the CoM bias states and how the match moves with them (``coupling``);
* :mod:`.fusion.assessment` - flags, confidence, what is published for walks no gait explains;
* :mod:`.actuation.lookup` - the matched gait's reference actuation.

Safety: nothing raises out of ``add_*``/``actuation``; NaN never leaves; walks the library cannot explain
(running, standing, backwards, too steep, too fast) give flagged, clamped, low-confidence estimates, and the
actuation is withheld unless the estimate is settled on an in-library walk and all streams are live.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dualslip_ros.estimator.actuation.lookup import ActuationLookup
from dualslip_ros.estimator.actuation.reference import ActuationReference, LegActuation
from dualslip_ros.estimator.actuation.transition import Choice, choose_gait
from dualslip_ros.estimator.config import (
    STREAMS,
    EstimatorConfig,
    EstimatorStatus,
    IntentEstimate,
    stiffness_mismatch,
    with_com_source,
)
from dualslip_ros.estimator.fusion.assessment import Assessment, Verdict
from dualslip_ros.estimator.fusion.com_scale import ScaleEvidence, step_scale
from dualslip_ros.estimator.fusion.intent_filter import IntentFilter, inv2
from dualslip_ros.estimator.fusion.template_error import KinematicScatter, LegAsymmetry, TemplateError
from dualslip_ros.estimator.matching.template_bank import Measurement, NoiseModel, TemplateBank
from dualslip_ros.estimator.scaling import Similarity, WearerScaling
from dualslip_ros.estimator.segmentation.gait_events import SIDES, StepWindow
from dualslip_ros.estimator.segmentation.input_gate import InputGate, ProblemLog, Stamp
from dualslip_ros.estimator.segmentation.sample_buffer import SampleBuffer
from dualslip_ros.estimator.segmentation.segmenter import NonWalk, StepSegmenter
from dualslip_ros.library.gait_library import GaitLibrary

COUPLING_STEP = 0.01  # m/s: the vertical offset by which the match's dependence on the CoM bias is measured
STEP_GAP = 0.05  # s: a step that starts further from the previous one's end does not follow it
COUPLING_EVERY = 4  # steps between two measurements of that dependence

__all__ = [
    "STREAMS",
    "ActuationReference",
    "EstimatorConfig",
    "EstimatorStatus",
    "IntentEstimate",
    "IntentEstimator",
    "LegActuation",
    "WearerScaling",
    "with_com_source",
]


class IntentEstimator:
    """Speed and slope intent from GRF and CoM samples (see the module docstring)."""

    def __init__(
        self,
        library: GaitLibrary,
        wearer: WearerScaling | None = None,
        config: EstimatorConfig | None = None,
        offset_free: bool = False,
    ) -> None:
        """``offset_free``: templates that hold no constant CoM velocity offset
        (:class:`~.matching.template_bank.TemplateBank`'s), what the GRF and the gait timing alone
        know; an analysis setting (``accuracy``'s ``grf_only``), not the node's: their slope scatters by
        0.6-2.6 deg per step on the library's own gaits with 2 % BW GRF noise, against 0.04-0.15 deg for
        templates that see the measured velocity (doc/estimator.md, section 4)."""
        self.wearer = wearer = WearerScaling() if wearer is None else wearer
        self.config = cfg = EstimatorConfig() if config is None else config
        self.library = library
        self._sim = sim = Similarity.between(wearer, library.mass, library.nominal_length, library.gravity)
        on = cfg.contact_threshold / wearer.weight
        self._bank = TemplateBank(
            library,
            on,
            on * cfg.contact_hysteresis,
            cfg.bins_per_phase,
            cfg.model_error_scale,
            cfg.outlier_threshold,
            cfg.member_sd,
            cfg.tangent_sd,
            offset_free,
        )
        self._noise = NoiseModel(cfg.grf_noise, cfg.velocity_noise, cfg.event_time_noise)
        self._log = ProblemLog()
        self._gate = InputGate(cfg, wearer.weight, self._log)
        self._segmenter = StepSegmenter(cfg, self._log)
        q = np.diag([cfg.process_speed / sim.speed, math.radians(cfg.process_slope_deg)]) ** 2
        floor = np.diag([cfg.speed_floor / sim.speed, math.radians(cfg.slope_floor_deg)]) ** 2
        bias0 = np.diag([cfg.bias_vertical_sd / sim.speed, cfg.bias_scale_sd]) ** 2
        bias_q = np.diag([cfg.bias_vertical_walk / sim.speed, cfg.bias_scale_walk]) ** 2
        jump = np.diag([cfg.jump_speed_sd / sim.speed, math.radians(cfg.jump_slope_deg)]) ** 2
        model_error = (
            np.diag([cfg.model_error_speed / sim.speed, math.radians(cfg.model_error_slope_deg)]) ** 2
        )
        self._filter = IntentFilter(
            q,
            floor,
            cfg.change_gate,
            bias0,
            bias_q,
            cfg.kinematic_gate,
            jump,
            model_error,
            cfg.model_error_memory,
            estimate_biases=offset_free,
        )
        self._template_error = TemplateError(np.diag(model_error), memory=cfg.model_error_memory)
        self._kinematic_scatter = KinematicScatter(prior_steps=0.1, memory=cfg.model_error_memory)
        self._asymmetry = LegAsymmetry(cfg.model_error_memory, STEP_GAP)
        self._scale = ScaleEvidence(cfg.scale_z, cfg.scale_min_steps)
        k_w, k_l = wearer.dimensionless_stiffness, library.dimensionless_stiffness
        far = stiffness_mismatch(k_w, k_l, cfg.stiffness_tolerance)
        self._assess = Assessment(library, sim, cfg, far)
        self._lookup = ActuationLookup(
            library, self._bank.members, self._bank.threshold_events, sim, wearer.leg_stiffness, self._log
        )
        self._com = SampleBuffer(4, cfg.buffer_samples)
        self._grf = {s: SampleBuffer(2, cfg.buffer_samples) for s in SIDES}
        self._resets = self._steps_seen = 0
        if far:
            self._log.note(
                f"wearer's dimensionless stiffness k L/(m g) = {k_w:.1f} is far from the library's "
                f"{k_l:.1f}: the library's gaits may not be the wearer's"
            )
        self._clear()

    def _clear(self) -> None:
        for b in (self._com, *self._grf.values()):
            b.clear()
        self._gate.clear()
        self._segmenter.restart()
        self._segmenter.last_step_end = None
        self._filter.reset()
        self._template_error.clear()
        self._kinematic_scatter.clear()
        self._asymmetry.clear()
        self._scale.clear()
        self._last_mean: float | None = None  # the end (s) of the previous step's mean velocity
        self._lookup.clear()
        self.estimate: IntentEstimate | None = None
        self._member: float | None = None  # the family's member coordinate of the latest match
        self._coupling_at: tuple[int, np.ndarray] | None = None  # (step, d match / d b_z) last measured
        self._cos, self._sin = 1.0, 0.0

    def reset(self, reason: str) -> None:
        """Forget everything learnt from the streams (counters of rejects and resets are kept)."""
        self._resets += 1
        self._log.note(f"reset: {reason}")
        self._clear()

    @property
    def status(self) -> EstimatorStatus:
        gate = self._gate
        if gate.first is None:
            state = "waiting"
        elif gate.stale_streams(gate.latest):
            state = "stale"
        else:
            state = (
                "locked" if self._lookup.locked else ("tracking" if self.estimate is not None else "waiting")
            )
        est = self.estimate
        return EstimatorStatus(
            state,
            self._steps_seen,
            self._log.rejected,
            self._resets,
            self._log.last,
            self.wearer.dimensionless_stiffness,
            self.library.dimensionless_stiffness,
            est.cadence if est is not None else math.nan,
            est.velocity_bias if est is not None else (0.0, 0.0),
        )

    def stale_streams(self, now: float) -> tuple[str, ...]:
        """Streams silent for more than ``stale_timeout`` at ``now`` (never-seen ones count from the
        first sample)."""
        return self._gate.stale_streams(now)

    # ---- input -------------------------------------------------------------------------------
    def _stamp(self, stream: str, t: float) -> bool:
        verdict, why = self._gate.stamp(stream, t)
        if verdict is Stamp.REJECT:
            return False
        if verdict is Stamp.RESET:
            self.reset(why)
        elif verdict is Stamp.GAP:
            self._log.note(f"gait events restarted: {why}")
            self._segmenter.restart()
            self._lookup.locked = False
        if self._gate.record(stream, t):
            self._segmenter.last_step_end = t
        return True

    def add_grf(self, stamp: float, side: str, force: Sequence[float]) -> None:
        """One GRF sample of leg ``side`` ("left"/"right"): world-frame (fx, fy, fz) in N."""
        try:
            if side not in SIDES:
                self._log.reject(f"grf: unknown side {side!r}")
                return
            sample = self._gate.grf(stamp, side, force, self._cos, self._sin)
            if sample is None or not self._stamp("grf/" + side, sample[0]):
                return
            t, fx, fz, f_n = sample
            self._grf[side].append(t, (fx, fz))
            last = self._gate.last
            self._segmenter.add(side, t, f_n, last["grf/left"], last["grf/right"])
        except Exception as exc:  # noqa: BLE001 - the safety net: a bad sample must never stop the node
            self._log.reject(f"grf: sample dropped ({type(exc).__name__}: {exc})")

    def add_com(
        self, stamp: float, position: Sequence[float], velocity: Sequence[float]
    ) -> IntentEstimate | None:
        """One CoM sample (world frame); returns the new estimate if this sample completed a step."""
        try:
            sample = self._gate.com(stamp, position, velocity)
            if sample is None or not self._stamp("com", sample[0]):
                return None
            self._gate.com_accepted(sample)
            t = sample[0]
            self._com.append(t, sample[1:])
            result = None
            for item in self._segmenter.due(t):
                est = self._step(item, t) if isinstance(item, StepWindow) else self._non_walk(item, t)
                result = est if est is not None else result
            if result is None and (idle := self._segmenter.timed_out(t)) is not None:
                result = self._non_walk(idle, t)
            return result
        except Exception as exc:  # noqa: BLE001 - the safety net
            self._log.reject(f"com: sample dropped ({type(exc).__name__}: {exc})")
            return None

    # ---- steps -------------------------------------------------------------------------------
    def _step(self, win: StepWindow, stamp: float) -> IntentEstimate | None:
        lo, hi = win.lo_b_prev, win.td_a_next
        ct, cv = self._com.window(lo, hi)
        # The templates see the CoM velocity as measured in the vertical (the filter models how the match
        # moves with the offset, its coupling, whole: a fed-back bias estimate would close a loop that, with
        # the coupling near 1, hardly restores a wrong estimate) and corrected by the scale estimate.
        grf = self._grf[win.side_a].window(lo, hi), self._grf[win.side_b].window(lo, hi)
        self._measure_scale(ct, cv, grf)
        scale = self._filter.bias[1]
        vel = cv[:, 2:4].copy()
        vel[:, 0] /= 1.0 + scale
        got = self._bank.match(
            win,
            (ct, vel),
            *grf,
            self.wearer,
            self._noise,
            self._filter.prior(),
            self.config.change_gate,
        )
        if isinstance(got, str):
            self._log.note(got)
            return None
        meas, obs = got
        self._steps_seen += 1
        self._segmenter.last_step_end = hi
        red = meas.chi2 / max(meas.dof, 1)
        flt, sim = self._filter, self._sim
        j = int(np.argmin(np.abs(self.library.slopes - meas.slope)))
        mean_v = obs.mean_velocity[j] * np.array([1.0 + scale, 1.0])  # the measured mean again
        samples = max(int(np.count_nonzero((ct >= obs.ms_a[j]) & (ct <= obs.ms_b[j]))), 1)
        prior_k = np.full(2, (self.config.velocity_noise**2 / samples + self.config.kinematic_noise**2))
        r_k = np.diag(prior_k / sim.speed**2)  # the noise model of this step's mean
        start, end = float(obs.ms_a[j]), float(obs.ms_b[j])
        step_v = mean_v - self._asymmetry.correction(win.side_b)  # the legs' asymmetry taken off
        # the noise of what the filter is given, measured on the walker's own steps
        last, self._last_mean = self._last_mean, end
        contiguous = last is not None and abs(last - start) <= STEP_GAP
        scatter = self._kinematic_scatter
        scatter.add(step_v / sim.speed, np.diag(r_k), restart=not contiguous)
        r_k = np.diag(scatter.value(np.diag(r_k)))
        edge = self._at_edge(meas.speed, meas.slope)
        r_t = flt.template_covariance(meas.information, max(1.0, red))
        error_var = self._template_error.value
        flt.update(
            None if edge else (meas.speed, meas.slope),
            r_t,
            step_v / sim.speed,
            r_k,
            self._misfit(meas.information, meas.chi2 - meas.dof),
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
        noise_sd = np.sqrt(np.diag(r_k)) * sim.speed
        self._asymmetry.add(mean_v, win.side_b, start, end, flt.jumped, noise_sd)
        if not edge and not flt.jumped:
            self._disagreement((meas.speed, meas.slope), r_t, step_v / sim.speed, r_k)
        verdict = self._assess.step(
            flt.mean,
            flt.error_cov,
            red,
            flt.steps,
            mean_v,
            flt.kinematics_used,
        )
        # the gait the actuation follows: the estimate, the one followed so far (on a change), or none
        followed = self._lookup.followed if flt.jumped else None
        choice = choose_gait(
            flt.step_fit(),
            None if followed is None else flt.step_fit(followed),
            verdict.settled,
            verdict.in_library,
            self.config.kinematic_gate,
        )
        b_z, scale, _, _ = flt.bias
        sv = self._scale.verdict
        members = self._bank.members
        self._member = meas.member if members.count > 1 else None
        t_end = members.interpolate(members.events, verdict.speed, verdict.slope, meas.member)[2] * sim.time
        return self._publish(
            stamp,
            verdict,
            choice,
            win.td_a_next,
            cadence=60.0 / t_end if t_end > 0.0 else math.nan,
            step_time=float(win.td_a_next - win.td_b),
            reduced_chi2=float(red),
            family_member=math.nan if self._member is None else float(self._member),
            velocity_bias=(b_z * sim.speed, scale),
            template_error=(float(math.sqrt(error_var[0]) * sim.speed), float(math.sqrt(error_var[1]))),
            scale_evidence=(sv.scale, sv.z, sv.identified) if sv.steps else (math.nan, math.nan, False),
            template_speed=math.nan if edge else float(meas.speed * sim.speed),
            template_slope=math.nan if edge else float(meas.slope),
        )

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
        b_z, scale = self._filter.x[2], self._filter.x[3]
        vx, vz = mean_v[0] / (1.0 + scale), mean_v[1] - b_z
        v2 = max(vx * vx + vz * vz, 1e-12)
        kin = np.array([math.sqrt(v2), math.atan2(vz, abs(vx))])
        noise = np.diag(r_t) + np.array([r_k[0, 0], r_k[1, 1] / v2])
        self._template_error.add(np.asarray(match) - kin, noise)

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
            or self._steps_seen - self._coupling_at[0] >= COUPLING_EVERY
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
        self._coupling_at = (self._steps_seen, value)
        return value

    def _misfit(self, information: np.ndarray, excess: float) -> np.ndarray:
        """``kappa diag(J^-1) max(0, chi2 - dof)``: how far a misfit of that chi2 can move the match."""
        inv = inv2(0.5 * (information + information.T) + 1e-12 * np.eye(2))
        if not np.all(np.isfinite(inv)):
            return np.zeros(2)
        return self.config.model_error_misfit * np.abs(np.diag(inv)) * max(float(excess), 0.0)

    def _at_edge(self, speed: float, slope: float) -> bool:
        """Whether a match (library units) lies on the edge of the library's feasible region: the walk may be
        beyond it, so the match bounds the intent rather than measures it."""
        lo, hi = self.library.speed_range
        s_lo, s_hi = self.library.slope_range(speed)
        eps = 1e-6
        return min(speed - lo, hi - speed) < eps or min(slope - s_lo, s_hi - slope) < eps

    def _non_walk(self, item: NonWalk, stamp: float) -> IntentEstimate:
        self._segmenter.last_step_end = item.end
        t, v = self._com.window(item.start, item.end)
        verdict = self._assess.non_walk(item.flag, v[:, 2:4].mean(axis=0) if t.size >= 2 else np.zeros(2))
        self._log.note(f"not a walking step ({item.flag}) between {item.start:.3f} and {item.end:.3f} s")
        return self._publish(stamp, verdict, Choice.NONE)

    def _publish(
        self, stamp: float, verdict: Verdict, choice: Choice, since: float = math.inf, **extra: object
    ) -> IntentEstimate:
        """``choice``: what the actuation follows after the estimate; ``since``: the step's last touchdown."""
        self.estimate = self._assess.publish(stamp, verdict, self._filter.steps, **extra)
        self._lookup.take(choice, (verdict.speed, verdict.slope, self._member), since)
        self._cos, self._sin = math.cos(verdict.slope), math.sin(verdict.slope)
        return self.estimate

    # ---- output ------------------------------------------------------------------------------
    def actuation(self, stamp: float) -> ActuationReference | None:
        """Reference actuation of both legs at ``stamp``; None until settled or while a stream is stale."""
        try:
            t = float(stamp)
            if not math.isfinite(t) or not self._lookup.locked or self._gate.stale_streams(t):
                return None
            return self._lookup.reference(t, self._segmenter)
        except Exception as exc:  # noqa: BLE001 - the safety net
            self._log.note(f"actuation withheld ({type(exc).__name__}: {exc})")
            return None
