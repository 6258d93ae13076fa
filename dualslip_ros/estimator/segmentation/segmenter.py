"""The step segmenter: contact events of both legs in time order, and the steps and non-steps they close.

Each leg's contact detector (:mod:`.gait_events`) is fed the GRF normal to the ground
estimate. The step logic compares the two legs' states, so the samples are released to the detectors in
stamp order across both streams whatever their order of arrival: a sample goes once the other leg's stream
has passed its stamp (at most one sample of delay when the streams are in step), or once it is
``stale_timeout`` older than the newest GRF sample (a dead stream is not waited for).

Four alternating events ``LO_B, TD_B, LO_A, TD_A`` close a walking step; a touchdown after both legs were
off the ground for more than 10 ms closes a flight phase (running), and ``step_timeout`` without a step a
"no_steps" interval (standing). A lift-off followed within ``min_swing_time`` by the same leg's touchdown is
a dip of the normal force in mid-stance, not a swing, and is undone. Items wait in ``pending`` until the CoM
stream has passed their end.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.segmentation.gait_events import (
    LIFTOFF,
    SIDES,
    TOUCHDOWN,
    ContactDetector,
    GaitEvent,
    PartialStep,
    StepWindow,
    partial_steps,
    walking_step,
)
from dualslip_ros.estimator.segmentation.input_gate import ProblemLog

MAX_PENDING = 16  # items: 4 steps with their steps so far


@dataclass(frozen=True)
class NonWalk:
    """An interval that is not a walking step (flight phase or no steps), with its flag."""

    start: float
    end: float
    flag: str


class StepSegmenter:
    """Contact detection, gait events and step windows (see the module docstring)."""

    def __init__(self, config: EstimatorConfig, log: ProblemLog) -> None:
        self._cfg = config
        self._log = log
        on = config.contact_threshold
        self.detector = {
            s: ContactDetector(
                s,
                threshold_on=on,
                threshold_off=on * config.contact_hysteresis,
                debounce=config.debounce_samples,
            )
            for s in SIDES
        }
        self.last_step_end: float | None = None
        self.restart()

    def restart(self) -> None:
        """Forget the events and the pending steps (after a gap or a reset); the detectors start unknown."""
        self.events: list[GaitEvent] = []
        self._summary: tuple[dict[str, GaitEvent | None], float] | None = None
        self.pending: list[StepWindow | NonWalk | PartialStep] = []
        self._flight_since: float | None = None
        for d in self.detector.values():
            d.reset()
        self._queue: dict[str, deque[tuple[float, float]]] = {s: deque() for s in SIDES}

    def add(self, side: str, t: float, f_n: float, t_left: float | None, t_right: float | None) -> None:
        """Queue leg ``side``'s normal force ``f_n`` at ``t`` and release what is ready (``t_left``,
        ``t_right``:
        the streams' latest stamps)."""
        self._queue[side].append((t, f_n))
        left, right = self._queue["left"], self._queue["right"]
        if t_left is None and t_right is None:
            return
        stale = self._cfg.stale_timeout
        if t_left is None or t_right is None:  # one stream not seen yet: only the stale rule releases
            mark = (t_right if t_left is None else t_left) - stale  # type: ignore[operator]
        else:
            mark = max(min(t_left, t_right), max(t_left, t_right) - stale)
        while True:  # the older ready head first (left on a tie)
            left_ready = bool(left) and left[0][0] <= mark
            if left_ready and not (right and right[0][0] < left[0][0]):
                s, queue = "left", left
            elif right and right[0][0] <= mark:
                s, queue = "right", right
            else:
                return
            ts, fs = queue.popleft()
            event = self.detector[s].update(ts, fs)
            if event is not None:
                self._on_event(event)

    def _on_event(self, ev: GaitEvent) -> None:
        cfg = self._cfg
        if ev.kind == TOUCHDOWN and self.events:
            prev = self.events[-1]
            if prev.side == ev.side and prev.kind == LIFTOFF and ev.time - prev.time < cfg.min_swing_time:
                self.events.pop()
                self._summary = None
                if self._flight_since == prev.time:
                    self._flight_since = None
                # the steps so far that lift-off opened
                self.pending = [
                    p
                    for p in self.pending
                    if not (isinstance(p, PartialStep) and p.window.lo_a == prev.time and p.phases > 1)
                ]
                return
        self.events.append(ev)
        del self.events[:-8]
        self._summary = None
        other = self.detector["right" if ev.side == "left" else "left"]
        if ev.kind == LIFTOFF and other.known and not other.in_contact:
            self._flight_since = ev.time
        if ev.kind != TOUCHDOWN:
            self._add_partial()
            return
        # a step closes: the steps so far it outlives are not due any more
        self.pending = [p for p in self.pending if not (isinstance(p, PartialStep) and p.end > ev.time)]
        if self._flight_since is not None:
            start = self._flight_since
            self._flight_since = None
            if ev.time - start > 0.01:
                self.pending.append(NonWalk(max(start - 0.3, ev.time - 1.0), ev.time, "flight_phase"))
                del self.pending[:-4]
                return
        win = walking_step(self.events)
        if win is not None and win.duration <= cfg.max_step_time:
            self.pending.append(win)
        self._add_partial()  # after the step it closes: the next step's first phase
        if len(self.pending) > MAX_PENDING:  # the CoM stream lags far behind: keep the latest steps only
            del self.pending[:-MAX_PENDING]
            self._log.note("steps dropped: the com stream lags the grf streams")

    def _add_partial(self) -> None:
        """Queue the steps so far the latest event opens (with ``provisional`` set)."""
        cfg = self._cfg
        if cfg.provisional:
            self.pending.extend(partial_steps(self.events, cfg.midstance_wait, cfg.provisional_touchdown))

    def due(self, t: float) -> list[StepWindow | NonWalk | PartialStep]:
        """The pending items that end at or before ``t`` (the CoM stream's stamp), oldest first; a step so far
        only alone (one estimate per CoM sample: it waits for the next one after another item)."""
        out: list[StepWindow | NonWalk | PartialStep] = []
        while self.pending:
            item = self.pending[0]
            end = item.td_a_next if isinstance(item, StepWindow) else item.end
            if end > t or (isinstance(item, PartialStep) and out):
                break
            out.append(self.pending.pop(0))
            if isinstance(item, PartialStep):
                break
        return out

    def timed_out(self, t: float) -> NonWalk | None:
        """A "no_steps" interval ending at ``t`` when no step ended for ``step_timeout``."""
        if self.last_step_end is not None and t - self.last_step_end > self._cfg.step_timeout:
            return NonWalk(t - self._cfg.step_timeout, t, "no_steps")
        return None

    def latest_events(self) -> tuple[dict[str, GaitEvent | None], float]:
        """Each leg's latest contact event and the latest touchdown time (-inf if none), cached until the
        events change: the actuation asks for them at every com sample."""
        if self._summary is None:
            latest = {
                side: next((e for e in reversed(self.events) if e.side == side), None) for side in SIDES
            }
            last_td = max((e.time for e in self.events if e.kind == TOUCHDOWN), default=-math.inf)
            self._summary = (latest, last_td)
        return self._summary
