"""Walking-intent estimator: speed and slope from GRF and CoM streams with the actuated dual-SLIP.

Per sample (``add_grf``, ``add_com``): the sample is checked (finite, plausible, stamp after the
stream's last one), stored, and the GRF normal to the current ground estimate drives each leg's
contact detector (:mod:`dualslip_ros.estimator.gait_events`). Four alternating contact events close one
step of the paper (mid-stance of leg A to mid-stance of leg B, leg A = the leg that lifts off).

Per step: the step is compared with every library gait (:mod:`dualslip_ros.estimator.matching`), giving a
continuous measurement ``m = (speed, slope)`` with covariance ``R = (J^T J)^-1 max(1, chi2/dof)``
plus a floor. Intent is modelled as a random walk between steps, ``x_k = x_{k-1} + w``,
``w ~ N(0, Q)``, and filtered by a Kalman update ``x = x^- + K (m - x^-)``,
``K = P^- (P^- + R)^-1``, ``P^- = P + Q``. A measurement beyond the gate
``(m - x^-)^T (P^- + R)^-1 (m - x^-) > change_gate`` is a change of intent and replaces the prior
(an interacting-model filter with a uniform jump component reduces to this), so a slope step is
followed within one or two steps while steady walking averages.

Safety: nothing raises out of ``add_*``/``actuation``; NaN never leaves; walks the library cannot
explain (running, standing, backwards, too steep, too fast) give estimates clamped to the
library's feasible region, flagged, with low confidence and an inflated covariance, and the
actuation reference is withheld unless the estimator is locked on an in-library walk and all
streams are live.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.actuation import ActuationReference, LegActuation, MatchedGait
from dualslip_ros.estimator.gait_events import (
    LIFTOFF,
    SIDES,
    TOUCHDOWN,
    ContactDetector,
    GaitEvent,
    StepWindow,
    walking_step,
)
from dualslip_ros.estimator.matching import Measurement, NoiseModel, TemplateBank
from dualslip_ros.estimator.sample_buffer import SampleBuffer
from dualslip_ros.estimator.scaling import Similarity, WearerScaling
from dualslip_ros.library.gait_library import GaitLibrary

__all__ = [
    "ActuationReference",
    "EstimatorConfig",
    "EstimatorStatus",
    "IntentEstimate",
    "IntentEstimator",
    "LegActuation",
    "WearerScaling",
]

STREAMS: tuple[str, str, str] = ("com", "grf/left", "grf/right")


@dataclass(frozen=True)
class EstimatorConfig:
    """Tuning of the estimator (SI units; ``*_deg`` in degrees)."""

    contact_threshold: float = 60.0  # N, on the GRF component normal to the ground estimate
    stale_timeout: float = 0.25  # s without samples on a stream -> actuation withheld
    contact_hysteresis: float = 0.5  # contact ends below this fraction of contact_threshold
    debounce_samples: int = 3  # consecutive samples beyond a threshold that confirm a contact change
    backwards_reset: float = 0.5  # s; a stamp jump further back resets the estimator (looped bag)
    gap_reset: float = 1.0  # s of silence on a stream after which step segmentation restarts
    step_timeout: float = 2.0  # s without a completed step -> a flagged "no_steps" estimate
    max_step_time: float = 2.5  # s; longer event windows are not a step
    min_swing_time: float = 0.1  # s; a lift-off followed this soon by the same leg's touchdown is a GRF dip
    bins_per_phase: int = 10  # bins per gait phase in the step features
    grf_noise: float = 0.02  # GRF noise std assumed, fraction of body weight
    velocity_noise: float = 0.02  # CoM velocity noise std assumed, m/s
    event_time_noise: float = 0.004  # gait-event time jitter assumed, s
    model_error_scale: float = 1.0  # scales the library's interpolation-error estimate
    process_speed: float = 0.03  # m/s per step: random-walk std of the intended speed
    process_slope_deg: float = 0.5  # deg per step: random-walk std of the slope
    change_gate: float = 16.0  # squared Mahalanobis distance that is a change of intent
    speed_floor: float = 0.004  # m/s, floor on the per-step measurement std
    slope_floor_deg: float = 0.08  # deg, floor on the per-step measurement std
    fit_tolerance: float = 4.0  # reduced chi2 above 1 + this: the walk is unlike the library
    kinematic_speed_tolerance: float = 0.02  # m/s between the estimate and the step's mean CoM velocity
    kinematic_slope_tolerance_deg: float = 0.5  # deg between the estimate and the mean CoM velocity direction
    lock_steps: int = 3  # steps before the estimator can lock
    lock_confidence: float = 0.5  # confidence needed to lock
    stiffness_tolerance: float = 0.25  # relative difference of k L/(m g) to the library's that is flagged
    max_force_bw: float = 10.0  # GRF components above this many body weights are rejected
    max_pull_bw: float = 0.5  # GRF normal components below minus this many body weights are rejected (the ground only pushes)
    max_velocity: float = 15.0  # m/s; faster CoM samples are rejected
    max_position: float = 1.0e5  # m; CoM positions further out are rejected
    max_position_jump: float = 0.5  # m; a CoM position this far from the previous one advanced by the velocities is rejected
    buffer_samples: int = 16384  # samples kept per stream

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"EstimatorConfig.{f.name} must be a positive finite number, got {v!r}")
        if self.contact_hysteresis >= 1.0:
            raise ParameterError("EstimatorConfig.contact_hysteresis must be below 1")
        if self.buffer_samples < 256:
            raise ParameterError("EstimatorConfig.buffer_samples must be at least 256")


@dataclass(frozen=True)
class IntentEstimate:
    """Estimated intent after a step: speed along the ground (m/s), slope (rad, + uphill)."""

    stamp: float
    speed: float
    slope: float
    covariance: np.ndarray  # 2x2 over (speed, slope)
    confidence: float  # 0..1
    steps: int  # steps used since the last reset
    in_library: bool  # False: clamped to the library range / walk not like the library
    flags: tuple[str, ...]


@dataclass(frozen=True)
class EstimatorStatus:
    """State for diagnostics: ``waiting`` | ``tracking`` | ``locked`` | ``stale``."""

    state: str
    steps_seen: int
    rejected_samples: int
    resets: int
    last_problem: str
    dimensionless_stiffness: float
    library_dimensionless_stiffness: float


@dataclass(frozen=True)
class _NonWalk:
    """An interval that is not a walking step (flight phase or no steps), with its flag."""

    start: float
    end: float
    flag: str


class IntentEstimator:
    """Speed and slope intent from GRF and CoM samples (see the module docstring)."""

    def __init__(
        self, library: GaitLibrary, wearer: WearerScaling | None = None, config: EstimatorConfig | None = None
    ) -> None:
        wearer = WearerScaling() if wearer is None else wearer
        config = EstimatorConfig() if config is None else config
        self._lib = library
        self._wearer = wearer
        self._cfg = config
        self._sim = Similarity.between(wearer, library.mass, library.nominal_length, library.gravity)
        on = config.contact_threshold / wearer.weight
        self._bank = TemplateBank(
            library, on, on * config.contact_hysteresis, config.bins_per_phase, config.model_error_scale
        )
        self._noise = NoiseModel(config.grf_noise, config.velocity_noise, config.event_time_noise)
        self._speed_range = library.speed_range
        self._half_cell = (
            0.5 * _spacing(library.speeds),
            0.5 * _spacing(library.slopes),
        )
        self._q = np.diag([config.process_speed / self._sim.speed, math.radians(config.process_slope_deg)]) ** 2
        self._floor = np.diag([config.speed_floor / self._sim.speed, math.radians(config.slope_floor_deg)]) ** 2
        self._com = SampleBuffer(4, config.buffer_samples)
        self._grf = {s: SampleBuffer(2, config.buffer_samples) for s in SIDES}
        self._detector = {
            s: ContactDetector(s, config.contact_threshold, config.contact_threshold * config.contact_hysteresis,
                               config.debounce_samples)
            for s in SIDES
        }
        self._rejected = 0
        self._resets = 0
        self._steps_seen = 0
        self._problem = ""
        k_w, k_l = wearer.dimensionless_stiffness, library.dimensionless_stiffness
        self._stiffness_far = abs(k_w / k_l - 1.0) > config.stiffness_tolerance
        if self._stiffness_far:
            self._problem = (
                f"wearer's dimensionless stiffness k L/(m g) = {k_w:.1f} is far from the library's {k_l:.1f}: "
                "the library's gaits may not be the wearer's"
            )
        self._clear()

    # ---- state -----------------------------------------------------------------------------
    def _clear(self) -> None:
        self._com.clear()
        for b in self._grf.values():
            b.clear()
        for d in self._detector.values():
            d.reset()
        self._contact_queue: dict[str, deque[tuple[float, float]]] = {s: deque() for s in SIDES}
        self._last: dict[str, float | None] = dict.fromkeys(STREAMS)
        self._first: float | None = None
        self._latest = -math.inf
        self._com_ref: tuple[float, float, float, float, float] | None = None  # last accepted (t, px, pz, vx, vz)
        self._com_jump: tuple[float, float, float, float, float] | None = None  # last sample rejected as a jump
        self._events: list[GaitEvent] = []
        self._event_summary: tuple[dict[str, GaitEvent | None], float] | None = None  # see _latest_events
        self._pending: list[StepWindow | _NonWalk] = []
        self._flight_since: float | None = None
        self._mean: np.ndarray | None = None
        self._cov = np.eye(2)
        self._steps = 0
        self._estimate: IntentEstimate | None = None
        self._matched: MatchedGait | None = None
        self._matched_at: tuple[float, float] | None = None  # (speed, slope) not yet interpolated
        self._locked = False
        self._last_step_end: float | None = None
        self._cos, self._sin = 1.0, 0.0

    def reset(self, reason: str) -> None:
        """Forget everything learnt from the streams (counters of rejects and resets are kept)."""
        self._resets += 1
        self._problem = f"reset: {reason}"
        self._clear()

    @property
    def estimate(self) -> IntentEstimate | None:
        return self._estimate

    @property
    def library(self) -> GaitLibrary:
        return self._lib

    @property
    def wearer(self) -> WearerScaling:
        return self._wearer

    @property
    def config(self) -> EstimatorConfig:
        return self._cfg

    @property
    def status(self) -> EstimatorStatus:
        if self._first is None:
            state = "waiting"
        elif self.stale_streams(self._latest):
            state = "stale"
        elif self._locked:
            state = "locked"
        elif self._estimate is not None:
            state = "tracking"
        else:
            state = "waiting"
        return EstimatorStatus(
            state=state,
            steps_seen=self._steps_seen,
            rejected_samples=self._rejected,
            resets=self._resets,
            last_problem=self._problem,
            dimensionless_stiffness=self._wearer.dimensionless_stiffness,
            library_dimensionless_stiffness=self._lib.dimensionless_stiffness,
        )

    def stale_streams(self, now: float) -> tuple[str, ...]:
        """Streams silent for more than ``stale_timeout`` at ``now`` (never-seen ones count from the first sample)."""
        try:
            now = float(now)
        except (TypeError, ValueError):
            return STREAMS
        if self._first is None or not math.isfinite(now):
            return STREAMS if self._first is not None else ()
        out = []
        for s in STREAMS:
            last = self._last[s]
            ref = self._first if last is None else last
            if now - ref > self._cfg.stale_timeout:
                out.append(s)
        return tuple(out)

    # ---- input -------------------------------------------------------------------------------
    def _reject(self, why: str) -> None:
        self._rejected += 1
        self._problem = why

    def _accept_stamp(self, stream: str, t: float) -> bool:
        last = self._last[stream]
        if last is not None:
            if t <= last:
                if last - t > self._cfg.backwards_reset:
                    self.reset(f"stamps of {stream} jumped back {last - t:.3f} s (a looped or restarted source)")
                else:
                    self._reject(f"{stream}: stamp {t:.6f} not after the previous {last:.6f} (out of order or duplicate)")
                    return False
            elif t - last > self._cfg.gap_reset:
                self._restart_segmentation(f"{stream} was silent for {t - last:.3f} s")
        self._last[stream] = t
        if self._first is None:
            self._first = t
            self._last_step_end = t
        self._latest = max(self._latest, t)
        return True

    def _release_contacts(self) -> None:
        """Feed the legs' contact detectors in stamp order across both GRF streams.

        The step and flight-phase logic compare the two legs' states, so events must come in time
        order whatever the order of arrival: a sample is released once the other leg's stream has
        passed its stamp (at most one sample of delay when the streams are in step), or once it is
        ``stale_timeout`` older than the newest GRF sample (a dead stream is not waited for).
        """
        left, right = self._contact_queue["left"], self._contact_queue["right"]
        t_left, t_right = self._last["grf/left"], self._last["grf/right"]
        if t_left is None and t_right is None:
            return
        if t_left is None or t_right is None:  # one stream not seen yet: only the stale rule releases
            mark = (t_right if t_left is None else t_left) - self._cfg.stale_timeout
        else:
            mark = max(min(t_left, t_right), max(t_left, t_right) - self._cfg.stale_timeout)
        while True:  # the older ready head first (left on a tie)
            left_ready = bool(left) and left[0][0] <= mark
            if left_ready and not (right and right[0][0] < left[0][0]):
                side, queue = "left", left
            elif right and right[0][0] <= mark:
                side, queue = "right", right
            else:
                return
            t, f_n = queue.popleft()
            event = self._detector[side].update(t, f_n)
            if event is not None:
                self._on_event(event)

    def _restart_segmentation(self, why: str) -> None:
        self._problem = f"gait events restarted: {why}"
        self._events.clear()
        self._event_summary = None
        self._pending.clear()
        self._flight_since = None
        for d in self._detector.values():
            d.reset()
        for q in self._contact_queue.values():
            q.clear()
        self._locked = False

    def add_grf(self, stamp: float, side: str, force: Sequence[float]) -> None:
        """One GRF sample of leg ``side`` ("left"/"right"): world-frame (fx, fy, fz) in N."""
        try:
            if side not in SIDES:
                self._reject(f"grf: unknown side {side!r}")
                return
            t = float(stamp)
            if len(force) != 3:
                self._reject(f"grf/{side}: force needs 3 components, got {len(force)}")
                return
            fx, fz = float(force[0]), float(force[2])
            limit = self._cfg.max_force_bw * self._wearer.weight
            if not (math.isfinite(t) and math.isfinite(fx) and math.isfinite(fz)):
                self._reject(f"grf/{side}: non-finite sample")
                return
            if abs(fx) > limit or abs(fz) > limit:
                self._reject(f"grf/{side}: force ({fx:.0f}, {fz:.0f}) N beyond {self._cfg.max_force_bw:g} body weights")
                return
            f_n = -fx * self._sin + fz * self._cos
            if f_n < -self._cfg.max_pull_bw * self._wearer.weight:
                self._reject(f"grf/{side}: normal force {f_n:.0f} N pulls into the ground "
                             f"(below -{self._cfg.max_pull_bw:g} body weights)")
                return
            if not self._accept_stamp("grf/" + side, t):
                return
            self._grf[side].append(t, (fx, fz))
            self._contact_queue[side].append((t, f_n))
            self._release_contacts()
        except Exception as exc:  # noqa: BLE001 - the safety net: a bad sample must never stop the node
            self._reject(f"grf: sample dropped ({type(exc).__name__}: {exc})")

    def add_com(self, stamp: float, position: Sequence[float], velocity: Sequence[float]) -> IntentEstimate | None:
        """One CoM sample (world frame); returns the new estimate if this sample completed a step."""
        try:
            t = float(stamp)
            if len(position) != 3 or len(velocity) != 3:
                self._reject("com: position and velocity need 3 components")
                return None
            px, pz = float(position[0]), float(position[2])
            vx, vz = float(velocity[0]), float(velocity[2])
            if not all(math.isfinite(v) for v in (t, px, pz, vx, vz)):
                self._reject("com: non-finite sample")
                return None
            if abs(vx) > self._cfg.max_velocity or abs(vz) > self._cfg.max_velocity:
                self._reject(f"com: velocity ({vx:.2f}, {vz:.2f}) m/s beyond {self._cfg.max_velocity:g} m/s")
                return None
            if abs(px) > self._cfg.max_position or abs(pz) > self._cfg.max_position:
                self._reject("com: position beyond the plausible range")
                return None
            sample = (t, px, pz, vx, vz)
            jump = self._position_error(self._com_ref, sample)
            if jump is not None and jump > self._cfg.max_position_jump:
                # Odometry is continuous (REP 105): a lone jump is a glitch. Two consecutive samples that
                # agree with each other but not with the past are a real jump (a restarted source): accept.
                again = self._position_error(self._com_jump, sample)
                if again is None or again > self._cfg.max_position_jump:
                    self._com_jump = sample
                    self._reject(f"com: position ({px:.2f}, {pz:.2f}) m is {jump:.2f} m from where the "
                                 f"previous sample and the velocities put it (limit {self._cfg.max_position_jump:g} m)")
                    return None
            if not self._accept_stamp("com", t):
                return None
            self._com_ref, self._com_jump = sample, None
            self._com.append(t, (px, pz, vx, vz))
            return self._advance(t)
        except Exception as exc:  # noqa: BLE001 - the safety net
            self._reject(f"com: sample dropped ({type(exc).__name__}: {exc})")
            return None

    def _position_error(self, ref: tuple[float, float, float, float, float] | None,
                        sample: tuple[float, float, float, float, float]) -> float | None:
        """Distance (m) of ``sample``'s position from ``ref``'s moved on by the mean velocity; None if the two
        are not comparable (no reference, stamps not increasing, or further apart than gap_reset)."""
        if ref is None:
            return None
        dt = sample[0] - ref[0]
        if not 0.0 < dt <= self._cfg.gap_reset:
            return None  # stamp order and long gaps are judged elsewhere
        ex = sample[1] - ref[1] - 0.5 * (sample[3] + ref[3]) * dt
        ez = sample[2] - ref[2] - 0.5 * (sample[4] + ref[4]) * dt
        return math.hypot(ex, ez)

    # ---- events and steps --------------------------------------------------------------------
    def _on_event(self, ev: GaitEvent) -> None:
        if ev.kind == TOUCHDOWN and self._events:
            prev = self._events[-1]
            if prev.side == ev.side and prev.kind == LIFTOFF and ev.time - prev.time < self._cfg.min_swing_time:
                # A dip of the normal GRF in mid-stance (fast gaits), not a swing: undo the lift-off.
                self._events.pop()
                self._event_summary = None
                if self._flight_since == prev.time:
                    self._flight_since = None
                return
        self._events.append(ev)
        del self._events[:-8]
        self._event_summary = None
        other = self._detector["right" if ev.side == "left" else "left"]
        if ev.kind == LIFTOFF and other.known and not other.in_contact:
            self._flight_since = ev.time
        if ev.kind != TOUCHDOWN:
            return
        if self._flight_since is not None:
            start = self._flight_since
            self._flight_since = None
            if ev.time - start > 0.01:
                self._pending.append(_NonWalk(max(start - 0.3, ev.time - 1.0), ev.time, "flight_phase"))
                del self._pending[:-4]
                return
        win = walking_step(self._events)
        if win is not None and win.duration <= self._cfg.max_step_time:
            self._pending.append(win)
        if len(self._pending) > 4:  # the CoM stream lags far behind: keep the latest steps only
            del self._pending[:-4]
            self._problem = "steps dropped: the com stream lags the grf streams"


    def _advance(self, t: float) -> IntentEstimate | None:
        result = None
        while self._pending:
            item = self._pending[0]
            end = item.td_a_next if isinstance(item, StepWindow) else item.end
            if end > t:
                break
            self._pending.pop(0)
            est = self._step(item, t) if isinstance(item, StepWindow) else self._non_walk(item, t)
            if est is not None:
                result = est
        if result is None and self._last_step_end is not None and t - self._last_step_end > self._cfg.step_timeout:
            result = self._non_walk(_NonWalk(t - self._cfg.step_timeout, t, "no_steps"), t)
        return result

    def _step(self, win: StepWindow, stamp: float) -> IntentEstimate | None:
        ct, cv = self._com.window(win.lo_b_prev, win.td_a_next)
        obs = self._bank.observe(
            win, (ct, cv[:, 2:4]), self._grf[win.side_a].window(win.lo_b_prev, win.td_a_next),
            self._grf[win.side_b].window(win.lo_b_prev, win.td_a_next), self._wearer, self._noise,
        )
        if obs is None:
            self._problem = f"step ending {win.td_a_next:.3f} s skipped: too few samples in it"
            return None
        chi2 = self._bank.chi2(obs)
        node = self._bank.best_node(chi2, self._prior(), self._cfg.change_gate)
        if node is None:
            self._problem = "step skipped: no library gait could be compared"
            return None
        meas = self._bank.refine(obs, node, chi2)
        if not (math.isfinite(meas.speed) and math.isfinite(meas.slope) and np.all(np.isfinite(meas.information))):
            self._problem = "step skipped: the match gave no finite estimate"
            return None
        self._steps_seen += 1
        self._last_step_end = win.td_a_next
        return self._update(stamp, meas, obs)

    def _prior(self) -> tuple[float, float, tuple[tuple[float, float], tuple[float, float]]] | None:
        """The predicted intent and the inverse of its covariance ``P + Q`` (None before the first step).

        Each grid node is then charged ``min(d^2, gate)``: a Gaussian prior with a floor for a jump.
        """
        if self._mean is None:
            return None
        a, b, d = _sym_inv(*_sym(self._cov + self._q))
        return float(self._mean[0]), float(self._mean[1]), ((a, b), (b, d))

    def _update(self, stamp: float, meas: Measurement, obs: object) -> IntentEstimate:
        cfg = self._cfg
        red = meas.chi2 / max(meas.dof, 1)
        # The 2 x 2 algebra in floats (a symmetric matrix as (a, b, d) = [[a, b], [b, d]]): numpy's calls
        # would cost more than the arithmetic.
        scale = max(1.0, red)
        ja, jb, jd = _sym(meas.information)
        ia, ib, id_ = _sym_inv(ja + 1e-12, jb, jd + 1e-12)
        fa, _, fd = _sym(self._floor)
        r = (ia * scale + fa, ib * scale, id_ * scale + fd)
        if self._mean is None or not self._kalman(meas.speed, meas.slope, r, cfg.change_gate):
            self._mean = np.array([meas.speed, meas.slope])
            self._cov = np.array([[r[0], r[1]], [r[1], r[2]]])
        self._steps += 1
        flags: list[str] = []
        # Kinematics that need no model: the step's mean CoM velocity lies along the ground.
        j = int(np.argmin(np.abs(self._lib.slopes - self._mean[1])))
        mv = obs.mean_velocity[j]  # type: ignore[attr-defined]
        kin_speed, kin_slope = self._kinematics(mv)
        self._range_flags(kin_speed, kin_slope, flags)
        if red > 1.0 + cfg.fit_tolerance:
            flags.append("unlike_library")
        speed, slope, clamped = self._lib.clamp(float(self._mean[0]), float(self._mean[1]))
        if abs(kin_speed - speed) * self._sim.speed > cfg.kinematic_speed_tolerance or abs(
            kin_slope - slope
        ) > math.radians(cfg.kinematic_slope_tolerance_deg):
            # The model-free average velocity disagrees: no library gait explains this walk.
            flags.append("kinematics_disagree")
        if clamped and (abs(speed - self._mean[0]) > self._half_cell[0] or abs(slope - self._mean[1]) > self._half_cell[1]):
            flags.append("clamped")
        in_library = not flags
        cov = self._cov.copy()
        if not in_library:
            # No library gait explains the step: report the model-free kinematics clamped into the
            # library's region, with a covariance that covers both them and the best match.
            k_speed, k_slope, _ = self._lib.clamp(kin_speed, kin_slope)
            spread = np.array([
                max(abs(kin_speed - k_speed), abs(speed - k_speed)) ** 2 + self._half_cell[0] ** 2,
                max(abs(kin_slope - k_slope), abs(slope - k_slope)) ** 2 + self._half_cell[1] ** 2,
            ])
            cov = cov + np.diag(spread)
            speed, slope = k_speed, k_slope
        if self._stiffness_far:
            flags.append("stiffness_mismatch")
        conf = self._confidence(red, cov, in_library)
        est = self._publish(stamp, speed, slope, cov, conf, in_library, flags)
        self._locked = in_library and conf >= cfg.lock_confidence and self._steps >= cfg.lock_steps
        # The matched gait is interpolated when the actuation first asks for it, so that the estimate
        # is returned (and published) without waiting for it.
        self._matched = None
        self._matched_at = (speed, slope)
        self._cos, self._sin = math.cos(slope), math.sin(slope)
        return est

    def _kalman(self, speed: float, slope: float, r: tuple[float, float, float], gate: float) -> bool:
        """Kalman update of the intent by the measurement ``(speed, slope)`` with covariance ``r``.

        ``P^- = P + Q``, ``S = P^- + R``, ``K = P^- S^-1``, ``x = x^- + K (m - x^-)``, ``P = (I - K) P^-``
        (symmetrised). Returns False, changing nothing, when ``(m - x^-)^T S^-1 (m - x^-) > gate``: a change
        of intent, which the caller answers by restarting from the measurement.
        """
        pa, pb, pd = _sym(self._cov + self._q)
        sa, sb, sd = _sym_inv(pa + r[0], pb + r[1], pd + r[2])
        m0, m1 = float(self._mean[0]), float(self._mean[1])  # type: ignore[index]
        d0, d1 = speed - m0, slope - m1
        if d0 * (sa * d0 + sb * d1) + d1 * (sb * d0 + sd * d1) > gate:
            return False
        k00, k01 = pa * sa + pb * sb, pa * sb + pb * sd
        k10, k11 = pb * sa + pd * sb, pb * sb + pd * sd
        self._mean = np.array([m0 + k00 * d0 + k01 * d1, m1 + k10 * d0 + k11 * d1])
        c00 = (1.0 - k00) * pa - k01 * pb
        c01 = (1.0 - k00) * pb - k01 * pd
        c10 = -k10 * pa + (1.0 - k11) * pb
        c11 = -k10 * pb + (1.0 - k11) * pd
        off = 0.5 * (c01 + c10)
        self._cov = np.array([[c00, off], [off, c11]])
        return True

    def _kinematics(self, mean_velocity: np.ndarray) -> tuple[float, float]:
        """Model-free speed (library units, negative when walking backwards) and slope (rad).

        Over a whole periodic step the CoM returns to its height above the ground, so its mean
        velocity ``(vx, vz)`` lies along the ground: slope ``atan2(vz, |vx|)``, speed ``|v|``.
        """
        vx, vz = float(mean_velocity[0]), float(mean_velocity[1])
        v = math.hypot(vx, vz)
        if v < 0.1 * self._sim.speed:  # hardly moving: the direction is noise, call it level
            return v / self._sim.speed, 0.0
        return (v if vx > 0 else -v) / self._sim.speed, math.atan2(vz, abs(vx))

    def _range_flags(self, kin_speed: float, kin_slope: float, flags: list[str]) -> None:
        lo, hi = self._speed_range
        if not (lo - self._half_cell[0] <= kin_speed <= hi + self._half_cell[0]):
            flags.append("outside_speed_range")
        s_lo, s_hi = self._lib.slope_range(kin_speed)
        if not (s_lo - self._half_cell[1] <= kin_slope <= s_hi + self._half_cell[1]):
            flags.append("outside_slope_range")

    def _confidence(self, red: float, cov: np.ndarray, in_library: bool) -> float:
        cfg = self._cfg
        fit = 1.0 / (1.0 + max(0.0, red - 1.0) / cfg.fit_tolerance)
        steps = min(1.0, self._steps / cfg.lock_steps)
        sd_speed = math.sqrt(max(cov[0, 0], 0.0)) * self._sim.speed
        sd_slope = math.sqrt(max(cov[1, 1], 0.0))
        precision = math.exp(-0.5 * ((sd_speed / 0.05) ** 2 + (sd_slope / math.radians(1.0)) ** 2))
        conf = fit * steps * precision
        if not in_library:
            conf = min(conf, 0.2)
        return float(min(max(conf, 0.0), 1.0)) if math.isfinite(conf) else 0.0

    def _publish(
        self, stamp: float, speed: float, slope: float, cov: np.ndarray, conf: float, in_library: bool, flags: list[str]
    ) -> IntentEstimate:
        g = np.diag([self._sim.speed, 1.0])
        c = g @ cov @ g
        if not np.all(np.isfinite(c)):
            c = np.diag([1.0, 1.0])
        est = IntentEstimate(
            stamp=float(stamp),
            speed=float(speed * self._sim.speed),
            slope=float(slope),
            covariance=0.5 * (c + c.T),
            confidence=conf,
            steps=self._steps,
            in_library=in_library,
            flags=tuple(flags),
        )
        self._estimate = est
        return est

    def _non_walk(self, item: _NonWalk, stamp: float) -> IntentEstimate | None:
        """A flagged, clamped, zero-confidence estimate for an interval that is not a walking step."""
        self._last_step_end = item.end
        t, v = self._com.window(item.start, item.end)
        if t.size >= 2:
            mv = v[:, 2:4].mean(axis=0)
        else:
            mv = np.zeros(2)
        kin_speed, kin_slope = self._kinematics(mv)
        flags = [item.flag]
        self._range_flags(kin_speed, kin_slope, flags)
        speed, slope, _ = self._lib.clamp(kin_speed, kin_slope)
        lo, hi = self._speed_range
        cov = np.diag([(kin_speed - speed) ** 2 + (0.5 * (hi - lo)) ** 2, (kin_slope - slope) ** 2 + math.radians(5) ** 2])
        if self._stiffness_far:
            flags.append("stiffness_mismatch")
        self._locked = False
        self._problem = f"not a walking step ({item.flag}) between {item.start:.3f} and {item.end:.3f} s"
        return self._publish(stamp, speed, slope, cov, 0.0, False, flags)

    def _matched_gait(self) -> MatchedGait | None:
        """The library's gait at the latest estimate (interpolated once per step, on first use)."""
        if self._matched is None and self._matched_at is not None:
            speed, slope = self._matched_at
            self._matched_at = None
            try:
                self._matched = MatchedGait.at(
                    self._lib, self._bank.threshold_events, speed, slope, self._sim, self._wearer.leg_stiffness
                )
            except Exception as exc:  # noqa: BLE001 - a bad interpolation must only cost the actuation
                self._locked = False
                self._problem = f"matched gait unavailable ({exc})"
        return self._matched

    def _latest_events(self) -> tuple[dict[str, GaitEvent | None], float]:
        """Each leg's latest contact event and the latest touchdown time (-inf if none), cached until the
        events change: the actuation asks for them at every com sample."""
        if self._event_summary is None:
            latest = {side: next((e for e in reversed(self._events) if e.side == side), None) for side in SIDES}
            last_td = max((e.time for e in self._events if e.kind == TOUCHDOWN), default=-math.inf)
            self._event_summary = (latest, last_td)
        return self._event_summary

    # ---- output ------------------------------------------------------------------------------
    def actuation(self, stamp: float) -> ActuationReference | None:
        """Reference actuation of both legs at ``stamp``; None until locked or while a stream is stale."""
        try:
            t = float(stamp)
            if not math.isfinite(t) or not self._locked or self.stale_streams(t):
                return None
            gait = self._matched_gait()
            if gait is None:
                return None
            latest, last_td = self._latest_events()
            legs: dict[str, LegActuation] = {}
            for side in SIDES:
                ev = latest[side]
                det = self._detector[side]
                if ev is None or not det.known:
                    return None
                if det.in_contact and ev.kind == TOUCHDOWN:
                    legs[side] = gait.stance_leg(t - ev.time)
                elif not det.in_contact and ev.kind == LIFTOFF:
                    legs[side] = gait.swing_leg(t - ev.time)
                else:
                    return None
            if not math.isfinite(last_td):
                return None
            ref = ActuationReference(
                stamp=t,
                left=legs["left"],
                right=legs["right"],
                phase=gait.phase(t - last_td),
                next_touchdown_angle=gait.touchdown_angle,
                next_free_length_td=gait.free_length_td,
                next_free_length_lo=gait.free_length_lo,
            )
            return ref if _finite_reference(ref) else None
        except Exception as exc:  # noqa: BLE001 - the safety net
            self._problem = f"actuation withheld ({type(exc).__name__}: {exc})"
            return None


def _finite_reference(ref: ActuationReference) -> bool:
    """All numbers of ``ref`` finite: their sum is (NaN and +-inf propagate; only a sum beyond 1e308 of
    finite values would also be refused, and such a reference is absurd anyway)."""
    left, right = ref.left, ref.right
    return math.isfinite(
        ref.phase + ref.next_touchdown_angle + ref.next_free_length_td + ref.next_free_length_lo
        + left.free_length + left.free_length_rate + left.axial_force
        + right.free_length + right.free_length_rate + right.axial_force
    )


def _sym(m: np.ndarray) -> tuple[float, float, float]:
    """``(a, b, d)`` of a symmetric 2 x 2 matrix ``[[a, b], [b, d]]`` (b: the mean of the off-diagonals)."""
    return float(m[0, 0]), 0.5 * (float(m[0, 1]) + float(m[1, 0])), float(m[1, 1])


def _sym_inv(a: float, b: float, d: float) -> tuple[float, float, float]:
    """Inverse of the symmetric 2 x 2 ``[[a, b], [b, d]]`` as ``(a, b, d)``; ZeroDivisionError if singular."""
    det = a * d - b * b
    return d / det, -b / det, a / det


def _spacing(grid: np.ndarray) -> float:
    return float(np.min(np.diff(grid))) if grid.size > 1 else 1.0
