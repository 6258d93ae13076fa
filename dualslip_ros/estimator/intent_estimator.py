"""Walking-intent estimator: speed and slope from GRF and CoM streams with the actuated dual-SLIP.

The facade fed sample by sample (``add_grf``, ``add_com``) over the parts of the package's subpackages:

* :mod:`.segmentation.input_gate` - validation, stamp order, staleness;
* :mod:`.segmentation.segmenter` - contact events of both legs in time order and the steps they close
  (mid-stance of leg A to mid-stance of leg B, leg A = the leg that lifts off);
* :mod:`.matching.template_bank` - the step against every library gait: a continuous measurement
  ``(speed, slope)`` with covariance ``R = (J^T J)^-1 max(1, chi2/dof)`` plus a floor;
* :mod:`.fusion.step_fusion` - one step's match fused into the intent: :mod:`.fusion.filter.intent_filter`
  (the random-walk intent, its Kalman update and the change-of-intent gate, the CoM bias states and how the
  match moves with them, ``coupling``), :mod:`.fusion.assessment` (flags, confidence, what is published for
  walks no gait explains);
* :mod:`.actuation.lookup` - the matched gait's reference actuation;
* :mod:`.async_mode` - with :meth:`IntentEstimator.start_worker`, the step path on a thread of its own
  (:mod:`.step_worker`), or in a process of its own (:mod:`.step_process`), and the samples held meanwhile.

Safety: nothing raises out of ``add_*``/``actuation``; NaN never leaves; walks the library cannot explain
(running, standing, backwards, too steep, too fast) give flagged, clamped, low-confidence estimates, and the
actuation is withheld unless the estimate is settled on an in-library walk and all streams are live.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.actuation.lookup import ActuationLookup, slice_gaits
from dualslip_ros.estimator.actuation.reference import ActuationReference, LegActuation
from dualslip_ros.estimator.actuation.transition import Choice
from dualslip_ros.estimator.async_mode import AsyncMode
from dualslip_ros.estimator.com_sources import with_com_source
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.assessment import Verdict
from dualslip_ros.estimator.fusion.slice_banks import slice_banks
from dualslip_ros.estimator.fusion.step_fusion import StepFusion
from dualslip_ros.estimator.part_settings import bank_settings
from dualslip_ros.estimator.results import EstimatorStatus, IntentEstimate
from dualslip_ros.estimator.segmentation.gait_events import SIDES, PartialStep, StepWindow
from dualslip_ros.estimator.segmentation.input_gate import STREAMS, InputGate, ProblemLog, Stamp
from dualslip_ros.estimator.segmentation.sample_buffer import StreamBuffers, Window
from dualslip_ros.estimator.segmentation.segmenter import NonWalk, StepSegmenter
from dualslip_ros.estimator.step_process import RemoteFusion
from dualslip_ros.estimator.step_worker import Job, StepWorker
from dualslip_ros.estimator.stiffness_check import stiffness_message, stiffness_mismatch
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.stiffness_set import StiffnessSet, as_stiffness_set
from dualslip_ros.model.similarity import Similarity, WearerScaling

Item = StepWindow | PartialStep | NonWalk  # what the segmenter hands the step path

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
        library: GaitLibrary | StiffnessSet,
        wearer: WearerScaling | None = None,
        config: EstimatorConfig | None = None,
        *,
        offset_free: bool = False,
    ) -> None:
        """``offset_free``: templates that hold no constant CoM velocity offset
        (:class:`~.matching.template_bank.TemplateBank`'s), what the GRF and the gait timing alone
        know; an analysis setting (``accuracy``'s ``grf_only``), not the node's: their slope scatters by
        0.6-2.6 deg per step on the library's own gaits with 2 % BW GRF noise, against 0.04-0.15 deg for
        templates that see the measured velocity (doc/estimator.md, section 4)."""
        self.wearer = wearer = WearerScaling() if wearer is None else wearer
        self.config = cfg = EstimatorConfig() if config is None else config
        # one library is a set of one: the wearer's stiffness is then the library's
        self.stiffness_set = stiffness_set = as_stiffness_set(library)
        self.library = library = stiffness_set.primary_library
        sim = Similarity.between(
            wearer, mass=library.mass, length=library.nominal_length, gravity=library.gravity
        )
        self._banks = slice_banks(stiffness_set, bank_settings(cfg, wearer, offset_free))
        self._bank = self._banks.full[stiffness_set.primary]
        self._log = ProblemLog()
        self._gate = InputGate(cfg, wearer.weight, self._log)
        self._segmenter = StepSegmenter(cfg, self._log)
        k_w, k_l = wearer.dimensionless_stiffness, library.dimensionless_stiffness
        # with slices the estimate is checked against their range (flag stiffness_outside_library)
        far = stiffness_set.size == 1 and stiffness_mismatch(k_w, k_l, cfg.stiffness_tolerance)
        self._stiffness_far = far
        self._fusion: StepFusion | RemoteFusion = StepFusion(
            stiffness_set, wearer, cfg, banks=self._banks, stiffness_far=far
        )
        slices = slice_gaits(stiffness_set.libraries, self._banks.full, wearer)
        self._lookup = ActuationLookup(slices, sim, self._log)
        self._buffers = StreamBuffers(cfg.buffer_samples)
        self._resets = 0
        self._async: AsyncMode | None = None  # the asynchronous mode's worker, once started
        self._shared: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
        if far:
            self._log.note(stiffness_message(k_w, k_l))
        self._clear()

    def _clear(self) -> None:
        self._buffers.clear()
        self._gate.clear()
        self._segmenter.restart()
        self._segmenter.last_step_end = None
        self._fusion.clear()
        self._lookup.clear()
        self.estimate: IntentEstimate | None = None
        self._ground = (1.0, 0.0)  # cos and sin of the slope the GRF are resolved against

    def reset(self, reason: str) -> None:
        """Forget everything learnt from the streams (counters of rejects and resets are kept)."""
        with self._shared:
            self._wait_idle()
            self._reset(reason)

    def _reset(self, reason: str) -> None:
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
        fitted = self.stiffness_set.size > 1
        told = self.wearer.dimensionless_stiffness
        k_est = est.stiffness if est is not None and math.isfinite(est.stiffness) else math.nan
        return EstimatorStatus(
            state=state,
            steps_seen=self._fusion.steps_seen,
            rejected_samples=self._log.rejected,
            resets=self._resets,
            last_problem=self._log.last,
            dimensionless_stiffness=(
                (k_est if math.isfinite(k_est) else self.library.dimensionless_stiffness) if fitted else told
            ),
            library_dimensionless_stiffness=self.library.dimensionless_stiffness,
            cadence=est.cadence if est is not None else math.nan,
            velocity_bias=est.velocity_bias if est is not None else (0.0, 0.0),
            stiffness_fitted=fitted,
            stiffness_sd=est.stiffness_sd if est is not None and fitted else math.nan,
            stiffness_range=self.stiffness_set.range,
        )

    @property
    def followed_library(self) -> GaitLibrary:
        """The library of the stiffness slice whose gaits the latest step was matched against."""
        return self.stiffness_set.libraries[self._fusion.stiffness_slice]

    def stale_streams(self, now: float) -> tuple[str, ...]:
        """Streams silent for more than ``stale_timeout`` at ``now`` (never-seen ones count from the
        first sample)."""
        return self._gate.stale_streams(now)

    # ---- asynchronous mode ---------------------------------------------------------------
    def start_worker(
        self, on_estimate: Callable[[IntentEstimate, object], None], process: bool = False
    ) -> None:
        """Match steps on a worker thread (:mod:`.async_mode`): ``add_com`` then returns None at once and
        ``on_estimate(estimate, tag)`` is called on that thread with what it would have returned, ``tag``
        being what the completing sample's ``add_com`` was given. The estimates are those of the synchronous
        mode; only ``actuation()`` follows a new gait a match's duration later. ``process``: the step path's
        state in a child process (:mod:`.step_process`, the node's choice), started with ``spawn``: the
        program's main module must import without side effects (``if __name__ == "__main__":``)."""
        if self._async is not None:
            raise ParameterError("the estimator's worker is already running: start_worker() once")
        if process:  # the step path's state in a child process (.step_process), before any step
            self._fusion = RemoteFusion(
                self.stiffness_set,
                self.wearer,
                self.config,
                offset_free=self._bank.offset_free,
                stiffness_far=self._stiffness_far,
            )
        self._async = AsyncMode(
            self._run_job,
            self._replay,
            on_estimate,
            last_stamp=lambda stream: self._gate.last[stream],
            gap_reset=self.config.gap_reset,
        )
        self._shared = self._async.lock

    @property
    def _worker(self) -> StepWorker[IntentEstimate] | None:
        """The asynchronous mode's worker thread (None in the synchronous mode)."""
        return None if self._async is None else self._async.worker

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until the worker has nothing in flight (True at once in the synchronous mode)."""
        if self._async is None:
            return True
        with self._async.lock:
            return self._async.wait_idle(timeout)

    def close(self) -> None:
        """Stop the worker after the jobs in flight (nothing to do in the synchronous mode)."""
        if self._async is not None:
            self._async.close()
        if isinstance(self._fusion, RemoteFusion):
            self._fusion.close()

    def _wait_idle(self) -> None:
        """Before a reset or a restart (lock held): let the worker finish and replay what it holds, so that
        they come in stamp order. Replayed entries are in order already."""
        if self._async is not None and not self._async.on_worker_thread:
            self._async.wait_idle()

    def _run_job(self, job: Job) -> IntentEstimate | None:
        """The worker's part: the job's steps, as ``add_com`` would have run them."""
        try:
            return self._run_items(job.t, job.items)
        except Exception as exc:  # noqa: BLE001 - the safety net, as in add_com
            with self._shared:
                self._log.reject(f"com: sample dropped ({type(exc).__name__}: {exc})")
                fusion = self._fusion
                if isinstance(fusion, RemoteFusion) and not fusion.alive:
                    # the step process is gone (killed, out of memory): go on in this process, from scratch
                    fusion.close()
                    self._fusion = StepFusion(
                        self.stiffness_set,
                        self.wearer,
                        self.config,
                        banks=self._banks,
                        stiffness_far=self._stiffness_far,
                    )
                    self._reset(f"the step process stopped ({exc}); steps are matched in this process")
            return None

    def _replay(self, entry: tuple[Any, ...]) -> None:
        """One held entry, in arrival order, once the jobs before it are done (lock held)."""
        if entry[0] == "grf":
            _, stamp, side, force = entry
            assert self._async is not None  # only the asynchronous mode holds entries
            self._async.released(f"grf/{side}", stamp)
            self._add_grf(stamp, side, force)
            return
        _, t, tag = entry
        try:
            self._com_due(float(t), tag)
        except Exception as exc:  # noqa: BLE001 - the safety net, as in add_com
            self._log.reject(f"com: sample dropped ({type(exc).__name__}: {exc})")

    # ---- input -------------------------------------------------------------------------------
    def _stamp(self, stream: str, t: float) -> bool:
        verdict, why = self._gate.stamp(stream, t)
        if verdict is Stamp.REJECT:
            return False
        if verdict is Stamp.RESET:
            self._wait_idle()
            self._reset(why)
        elif verdict is Stamp.GAP:
            self._wait_idle()
            self._log.note(f"gait events restarted: {why}")
            self._segmenter.restart()
            self._lookup.locked = False
        if self._gate.record(stream, t):
            self._segmenter.last_step_end = t
        return True

    def add_grf(self, stamp: float, side: str, force: Sequence[float]) -> None:
        """One GRF sample of leg ``side`` ("left"/"right"): world-frame (fx, fy, fz) in N."""
        with self._shared:
            if self._async is not None and self._async.hold_grf(stamp, side, force):
                return
            self._add_grf(stamp, side, force)

    def _add_grf(self, stamp: float, side: str, force: Sequence[float]) -> None:
        try:
            if side not in SIDES:
                self._log.reject(f"grf: unknown side {side!r}")
                return
            cos, sin = self._ground
            sample = self._gate.grf(stamp, side, force, cos=cos, sin=sin)
            if sample is None or not self._stamp("grf/" + side, sample[0]):
                return
            t, fx, fz, f_n = sample
            self._buffers.grf[side].append(t, (fx, fz))
            last = self._gate.last
            self._segmenter.add(side, t, f_n, t_left=last["grf/left"], t_right=last["grf/right"])
        except Exception as exc:  # noqa: BLE001 - the safety net: a bad sample must never stop the node
            self._log.reject(f"grf: sample dropped ({type(exc).__name__}: {exc})")

    def add_com(
        self, stamp: float, position: Sequence[float], velocity: Sequence[float], tag: object = None
    ) -> IntentEstimate | None:
        """One CoM sample (world frame); returns the new estimate if this sample completed a step (always
        None with the worker, which hands the estimate and ``tag`` to its ``on_estimate``)."""
        with self._shared:
            try:
                sample = self._gate.com(stamp, position, velocity)
                if sample is None or not self._stamp("com", sample[0]):
                    return None
                self._gate.com_accepted(sample)
                t = sample[0]
                self._buffers.com.append(t, sample[1:])
                if self._async is not None and self._async.hold_com(t, tag):
                    return None
                return self._com_due(t, tag)
            except Exception as exc:  # noqa: BLE001 - the safety net
                self._log.reject(f"com: sample dropped ({type(exc).__name__}: {exc})")
                return None

    def _com_due(self, t: float, tag: object) -> IntentEstimate | None:
        """What the CoM stream reaching ``t`` closes: run now, or handed to the worker with copies of the
        samples each item reads (the buffers move on meanwhile)."""
        items = self._segmenter.due(t)
        if self._async is None:
            return self._run_items(t, tuple((item, None) for item in items))
        if items or self._segmenter.timed_out(t) is not None:
            self._async.submit(Job(t, tuple((item, self._samples(item, until=t)) for item in items), tag))
        return None

    def _run_items(
        self, t: float, items: tuple[tuple[Item, tuple[Window, ...] | None], ...]
    ) -> IntentEstimate | None:
        result = None
        for item, data in items:
            if isinstance(item, StepWindow):
                est = self._step(item, t, data)
            elif isinstance(item, PartialStep):
                est = self._provisional(item, t, data)
            else:
                est = self._non_walk(item, t, data)
            result = est if est is not None else result
        if result is None and (idle := self._segmenter.timed_out(t)) is not None:
            result = self._non_walk(idle, t, self._timeout_samples(idle, t))
        return result

    def _samples(self, item: Item, until: float | None = None) -> tuple[Window, ...]:
        """The samples ``item`` reads: CoM, and for a step (or the step so far) both legs' GRF, over its
        span; with ``until`` copies for the worker, as ``add_com`` at ``until`` saw them (no CoM sample after
        it)."""
        if isinstance(item, StepWindow | PartialStep):
            return self._buffers.step(item if isinstance(item, StepWindow) else item.window, until)
        return self._buffers.com_between(item.start, item.end, until)

    def _timeout_samples(self, idle: NonWalk, t: float) -> tuple[Window, ...] | None:
        """The CoM samples of a timed-out interval ending at ``t`` as ``add_com`` at ``t`` saw them (None:
        read them now, synchronously); the worker's buffer has newer samples, which are left out."""
        if self._async is None:
            return None
        with self._shared:
            return self._buffers.com_between(idle.start, idle.end, until=t)

    # ---- steps -------------------------------------------------------------------------------
    def _step(
        self, win: StepWindow, stamp: float, data: tuple[Window, ...] | None = None
    ) -> IntentEstimate | None:
        with self._shared:  # the sample path's: only a job or a reset, not running now, changes it
            followed = self._lookup.followed
        got = self._fusion.measure(win, self._samples(win) if data is None else data, followed)
        if isinstance(got, str):
            self._log.note(got)
            return None
        self._segmenter.last_step_end = win.td_a_next
        verdict, choice, extra = got
        return self._publish(stamp, verdict, choice, since=win.td_a_next, **extra)

    def _provisional(
        self, item: PartialStep, stamp: float, data: tuple[Window, ...] | None = None
    ) -> IntentEstimate | None:
        """The provisional estimate about the step so far (:meth:`.StepFusion.provisional`): published, but
        neither the actuation nor the ground estimate the GRF are resolved in follows it."""
        samples = self._samples(item) if data is None else data
        got = self._fusion.provisional(item.window, samples, item.phases)
        if isinstance(got, str):
            return None  # a step so far without an estimate: the whole step's match follows
        verdict, extra = got
        estimate = self._fusion.publish(stamp, verdict, **extra)
        with self._shared:
            self.estimate = estimate
        return estimate

    def _non_walk(
        self, item: NonWalk, stamp: float, data: tuple[Window, ...] | None = None
    ) -> IntentEstimate:
        self._segmenter.last_step_end = item.end
        ((t, v),) = self._samples(item) if data is None else data
        verdict = self._fusion.non_walk(item.flag, v[:, 2:4].mean(axis=0) if t.size >= 2 else np.zeros(2))
        self._log.note(f"not a walking step ({item.flag}) between {item.start:.3f} and {item.end:.3f} s")
        return self._publish(stamp, verdict, Choice.NONE)

    def _publish(
        self, stamp: float, verdict: Verdict, choice: Choice, since: float = math.inf, **extra: object
    ) -> IntentEstimate:
        """``choice``: what the actuation follows after the estimate; ``since``: the step's last touchdown."""
        estimate = self._fusion.publish(stamp, verdict, **extra)
        with self._shared:  # what the sample path reads
            self.estimate = estimate
            at = (verdict.speed, verdict.slope, self._fusion.member, self._fusion.stiffness_slice)
            self._lookup.take(choice, at, since)
            self._ground = (math.cos(verdict.slope), math.sin(verdict.slope))
        return estimate

    # ---- output ------------------------------------------------------------------------------
    def actuation(self, stamp: float) -> ActuationReference | None:
        """Reference actuation of both legs at ``stamp``; None until settled or while a stream is stale."""
        with self._shared:
            try:
                t = float(stamp)
                if not math.isfinite(t) or not self._lookup.locked or self._gate.stale_streams(t):
                    return None
                return self._lookup.reference(t, self._segmenter)
            except Exception as exc:  # noqa: BLE001 - the safety net
                self._log.note(f"actuation withheld ({type(exc).__name__}: {exc})")
                return None
