"""The estimator's asynchronous mode: its step path on a worker thread, and the samples held meanwhile.

With :meth:`~.intent_estimator.IntentEstimator.start_worker` each step's match runs on a
:class:`~.step_worker.StepWorker`. :class:`AsyncMode` is the sample path's side of it: which samples may
wait while a job is in flight (:meth:`AsyncMode.hold_grf`, :meth:`AsyncMode.hold_com`), and which of them
would be judged out of turn by the input gate if they waited (a reset, a gap, a sample out of order: those
wait for the worker instead, so they come in stamp order).

Contract: a held sample is replayed, in arrival order, by the estimator's ``replay`` once the jobs before it
are done (:meth:`AsyncMode.released` when a held GRF sample is replayed); a sample that is not held is the
caller's to process at once, the worker idle by then. ``lock`` guards everything the sample path and the
jobs share; every method but :meth:`close` is called with it held.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.estimator.segmentation.gait_events import SIDES
from dualslip_ros.estimator.step_worker import Job, StepWorker


class AsyncMode:
    """The worker thread and the stamps of the samples held for it (see the module docstring)."""

    def __init__(
        self,
        run: Callable[[Job], IntentEstimate | None],
        replay: Callable[[tuple[Any, ...]], None],
        on_estimate: Callable[[IntentEstimate, object], None],
        *,
        last_stamp: Callable[[str], float | None],
        gap_reset: float,
    ) -> None:
        """``run``, ``replay`` and ``on_estimate``: the worker's (:class:`~.step_worker.StepWorker`);
        ``last_stamp(stream)``: the input gate's latest accepted stamp of ``stream``; ``gap_reset`` (s): the
        silence after which the gate restarts the segmentation."""
        self.worker: StepWorker[IntentEstimate] = StepWorker(run, replay, on_estimate)
        self.lock = self.worker.lock
        self._last_stamp = last_stamp
        self._gap_reset = gap_reset
        self._held_last: dict[str, float] = {}  # stream -> the stamp of its latest held sample

    @property
    def on_worker_thread(self) -> bool:
        """Whether the caller is the worker's thread (a replayed entry: in order already)."""
        return self.worker.on_worker_thread

    def hold_grf(self, stamp: float, side: str, force: Sequence[float]) -> bool:
        """Hold a GRF sample while a job is in flight (its normal force needs the slope the job publishes);
        whether it was held. Not held: no job is in flight, or the worker has been waited for."""
        worker = self.worker
        if not worker.busy:
            return False
        if side in SIDES and worker.room and self._holdable("grf/" + side, stamp):
            worker.hold(("grf", stamp, side, force))
            return True
        worker.wait_idle()
        return False

    def hold_com(self, t: float, tag: object) -> bool:
        """Hold what an accepted CoM sample at ``t`` decides about steps (which are due, the timeout: it needs
        the job's events) while a job is in flight; whether it was held."""
        worker = self.worker
        if not worker.busy:
            return False
        if worker.room:
            worker.hold(("com", t, tag))
            return True
        worker.wait_idle()  # a feed faster than the matches: keep pace with them
        return False

    def released(self, stream: str, stamp: float) -> None:
        """A held sample of ``stream`` at ``stamp`` is being replayed."""
        if self._held_last.get(stream) == stamp:
            del self._held_last[stream]

    def submit(self, job: Job) -> None:
        """Queue ``job`` on the worker."""
        self.worker.submit(job)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until no job is in flight and nothing is held (released while waiting)."""
        return self.worker.wait_idle(timeout)

    def close(self) -> None:
        """Stop the worker after the jobs in flight."""
        self.worker.close()

    def _holdable(self, stream: str, stamp: float) -> bool:
        """Whether a sample of ``stream`` may wait for the job in flight: its stamp follows the stream's
        previous one plainly (no reset, gap or reordering for the input gate to judge out of turn)."""
        try:
            t = float(stamp)
        except (TypeError, ValueError):
            return False
        prev = self._held_last.get(stream, self._last_stamp(stream))
        if prev is not None and not prev < t <= prev + self._gap_reset:
            return False
        self._held_last[stream] = t
        return True
