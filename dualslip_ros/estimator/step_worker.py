"""The step's match off the sample path: a worker thread that runs the estimator's step work in order.

A step is matched when the CoM sample that completes it arrives; in the asynchronous mode
(:meth:`~dualslip_ros.estimator.intent_estimator.IntentEstimator.start_worker`) that sample's callback only
hands the step's samples (copies) to this worker and returns, so the samples queued behind it, and the
actuation they carry, do not wait the 2-4 ms of the match.

What the estimates are must not depend on when the worker finishes, so the samples that arrive while a job
is in flight are split by what they need from its result:

* CoM samples are validated and buffered at once, and the actuation keeps following the current gait;
  what the sample would decide about steps (which items are due, the step timeout) is *held*;
* GRF samples are held whole: their normal force and so the gait events depend on the slope the job
  publishes (:meth:`~dualslip_ros.estimator.segmentation.input_gate.InputGate.grf`).

When the job is done the held entries are replayed in arrival order under the same lock, as if the match
had taken no time: the estimates are those of the synchronous estimator, to the bit. A held entry whose
stamp the input gate would not take plainly (a reset, a gap, a sample out of order) first waits for the
worker (:meth:`StepWorker.wait_idle`), so those are judged in order too.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

T = TypeVar("T")  # what a job yields: the estimator's IntentEstimate
JOIN_TIMEOUT_S = 5.0  # s: close() waits this long for a job in flight
MAX_HELD = 64  # entries: a feed faster than the matches (a bag played fast) then waits for them


@dataclass(frozen=True)
class Job:
    """The work one CoM sample starts: its stamp ``t``, the due ``items`` each with its samples, and the
    caller's ``tag`` (returned with the estimate)."""

    t: float
    items: tuple[tuple[Any, Any], ...]
    tag: object = None


class StepWorker(Generic[T]):
    """One thread running :class:`Job` s in submission order, and the entries held until they are done.

    ``run(job)`` does the job's work (outside the lock; it takes ``lock`` itself for what the sample path
    reads) and returns its estimate or None; ``replay(entry)`` processes one held entry (under the lock; it
    may :meth:`submit` again); ``on_result(estimate, tag)`` is called on this thread after a job, outside the
    lock. ``lock`` guards everything the sample path and the jobs share; hold it to call :meth:`submit`,
    :meth:`hold` and :meth:`wait_idle`.
    """

    def __init__(
        self,
        run: Callable[[Job], T | None],
        replay: Callable[[tuple[Any, ...]], None],
        on_result: Callable[[T, object], None],
        name: str = "dualslip_step",
    ) -> None:
        self.lock = threading.Condition(threading.Lock())
        self._run, self._replay, self._on_result = run, replay, on_result
        self._jobs: deque[Job] = deque()
        self._held: deque[tuple[Any, ...]] = deque()
        self.in_flight = 0  # submitted jobs not yet done
        self.submitted = 0  # jobs ever submitted
        self._closed = False
        self.last_error = ""  # the last exception a job or the consumer raised
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        """A job is submitted or running: new samples must be held (read under the lock)."""
        return self.in_flight > 0

    @property
    def on_worker_thread(self) -> bool:
        """Whether the caller is this worker's thread (a replayed entry: in order already)."""
        return threading.current_thread() is self._thread

    @property
    def room(self) -> bool:
        """Whether another entry may be held (read under the lock); else the caller waits for the worker."""
        return len(self._held) < MAX_HELD

    def submit(self, job: Job) -> None:
        """Queue ``job`` (lock held)."""
        self.in_flight += 1
        self.submitted += 1
        self._jobs.append(job)
        self.lock.notify_all()

    def hold(self, entry: tuple[Any, ...]) -> None:
        """Keep ``entry`` until the jobs in flight are done (lock held)."""
        self._held.append(entry)

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait (lock held; released while waiting) until no job is in flight and nothing is held."""
        return self.lock.wait_for(lambda: self.in_flight == 0 and not self._held, timeout)

    def close(self) -> None:
        """Finish the jobs in flight (at most JOIN_TIMEOUT_S) and stop the thread."""
        with self.lock:
            self._closed = True
            self.lock.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(JOIN_TIMEOUT_S)

    def _loop(self) -> None:
        while True:
            with self.lock:
                self.lock.wait_for(lambda: self._jobs or self._closed)
                if not self._jobs:
                    return
                job = self._jobs.popleft()
            try:
                result = self._run(job)  # the estimator's safety net: it logs what it cannot do and returns
                if result is not None:  # first: the intent is the latency-critical output
                    self._on_result(result, job.tag)
            except Exception as exc:  # noqa: BLE001 - the thread must outlive a failing consumer
                self.last_error = f"{type(exc).__name__}: {exc}"
            finally:
                self._done()

    def _done(self) -> None:
        """The job is done: replay what was held for it, until another job goes in flight."""
        with self.lock:
            self.in_flight -= 1
            try:
                while self.in_flight == 0 and self._held:
                    self._replay(self._held.popleft())
            finally:
                self.lock.notify_all()
