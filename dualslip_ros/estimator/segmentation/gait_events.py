"""Gait events from the ground reaction forces: contact on/off with hysteresis and debouncing.

A leg is in contact when the GRF component normal to the (estimated) ground,
``F_n = -F_x sin(theta) + F_z cos(theta)`` (the ground frame's ``y``, Fig. 1), rises above
``threshold_on`` for ``debounce`` consecutive samples, and out of contact when it stays below
``threshold_off`` as long. The event time is the interpolated threshold crossing at the start of that
run, so debouncing delays the detection but not the time stamped on the event. Noise of a few
percent of body weight therefore neither chatters the contact state nor shifts events by more than
its crossing jitter.

:class:`ContactDetector` is the package's one touchdown detector: the estimator's segmenter runs it on
``F_n`` with ``contact_threshold`` and its hysteresis, and the kinematic baseline of ``accuracy``
(:mod:`dualslip_ros.tools.accuracy.kinematic_baseline`) on the vertical GRF through
:func:`touchdown_times`, with its own thresholds in body weights and the three rules in which the two
differ given as options: a minimum swing before a touchdown counts, event times at the samples'
stamps rather than interpolated, and the first sample deciding the initial state.

A walking step of the paper (mid-stance of leg A to mid-stance of leg B) is bracketed by the event
pattern ``LO_B, TD_B, LO_A, TD_A`` (leg B's previous lift-off, its touchdown, leg A's lift-off, leg
A's next touchdown): the single support of A, which holds leg A's mid-stance, lies between the first
two, double support between the middle two, and the single support of B (mid-stance of B) between
the last two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TOUCHDOWN = "td"
LIFTOFF = "lo"
SIDES: tuple[str, str] = ("left", "right")


@dataclass(frozen=True)
class GaitEvent:
    """A contact change of one leg at ``time`` (s): ``kind`` is ``"td"`` or ``"lo"``."""

    time: float
    kind: str
    side: str


@dataclass(frozen=True)
class StepWindow:
    """The events that bracket one walking step; leg A trails (lifts off at ``lo_a``)."""

    lo_b_prev: float  # lift-off of leg B before the step (start of single support A)
    td_b: float  # touchdown of leg B (start of double support)
    lo_a: float  # lift-off of leg A (start of single support B)
    td_a_next: float  # next touchdown of leg A (end of single support B)
    side_a: str
    side_b: str

    @property
    def duration(self) -> float:
        return self.td_a_next - self.lo_b_prev


@dataclass(frozen=True)
class PartialStep:
    """The step so far at a gait event, for a provisional estimate: the first ``phases`` phases walked.
    ``window``'s events not yet seen are the last one seen (the convention of the match's observation): at
    leg B's touchdown (1) ``lo_a = td_a_next = td_b``; at leg A's lift-off (2) ``td_a_next = lo_a``; at the
    candidate mid-stance of leg B (3, the whole step) ``td_a_next = end``. ``end`` (s): the CoM stream's
    stamp from which it is due."""

    window: StepWindow
    phases: int
    end: float


class ContactDetector:
    """Hysteresis + debounce contact state of one leg on its contact force ``F_n`` (N).

    Contact begins when the force stays above ``threshold_on`` for ``debounce`` consecutive samples and
    ends when it stays below ``threshold_off`` as long; each change is a :class:`GaitEvent` (``"td"``,
    ``"lo"``). The options (keyword-only; the defaults are the estimator's rule):

    * ``min_swing`` (s): a touchdown less than this after the leg's contact ended changes the state but
      is no event (a short dip of the force in stance, not a swing). A swing counts from the lift-off
      event, or from the sample at which the detector first knew the leg out of contact. 0: every
      touchdown is an event.
    * ``interpolate``: an event's time is the interpolated threshold crossing at the start of its run
      (True), or the stamp of the run's first sample (False).
    * ``first_sample_decides``: the first sample sets the state, in contact above ``threshold_on`` and
      out of contact otherwise (True), instead of the first full debounce run outside the band between
      the thresholds (False: until then the state is not :attr:`known`).
    """

    def __init__(
        self,
        side: str,
        threshold_on: float,
        threshold_off: float,
        debounce: int,
        *,
        min_swing: float = 0.0,
        interpolate: bool = True,
        first_sample_decides: bool = False,
    ) -> None:
        self.side = side
        self.on, self.off, self.debounce = threshold_on, threshold_off, max(int(debounce), 1)
        self.min_swing = min_swing
        self.interpolate = interpolate
        self.first_sample_decides = first_sample_decides
        self.in_contact = False
        self.known = False  # False until the first sample or debounce run decided the state
        self._run = 0
        self._run_start = 0.0
        self._swing_start = -math.inf  # s: when the current swing began (-inf: before anything was seen)
        self._prev_t = float("nan")
        self._prev_f = float("nan")

    def reset(self) -> None:
        self.in_contact = False
        self.known = False
        self._run = 0
        self._swing_start = -math.inf
        self._prev_t = self._prev_f = float("nan")

    def update(self, t: float, f_n: float) -> GaitEvent | None:
        """Feed one sample; return the event it confirmed, if any."""
        level = self.off if self.in_contact else self.on
        beyond = f_n < level if self.in_contact else f_n > level
        if not self.known:
            self._decide(t, f_n)
            self._prev_t, self._prev_f = t, f_n
            return None
        event = None
        if beyond:
            if self._run == 0:
                self._run_start = self._crossing(t, f_n, level) if self.interpolate else t
            self._run += 1
            if self._run >= self.debounce:
                self.in_contact = not self.in_contact
                self._run = 0
                event = self._event()
        else:
            self._run = 0
        self._prev_t, self._prev_f = t, f_n
        return event

    def _decide(self, t: float, f_n: float) -> None:
        """The first state: whatever the first sample says (``first_sample_decides``) or the signal says
        for a debounce run outside the band; no event for it."""
        if self.first_sample_decides:
            self.in_contact = f_n > self.on
            self.known = True
        else:
            want = f_n > self.on
            if want or f_n < self.off:
                self._run = self._run + 1 if (self._run and self.in_contact == want) else 1
                self.in_contact = want
                if self._run >= self.debounce:
                    self.known = True
                    self._run = 0
            else:
                self._run = 0
        if self.known and not self.in_contact:
            self._swing_start = t

    def _event(self) -> GaitEvent | None:
        """The event of the contact change just confirmed at ``_run_start``; None for a touchdown after a
        swing shorter than ``min_swing``."""
        at = self._run_start
        if not self.in_contact:
            self._swing_start = at
            return GaitEvent(at, LIFTOFF, self.side)
        if self.min_swing > 0.0 and at - self._swing_start < self.min_swing:
            return None
        return GaitEvent(at, TOUCHDOWN, self.side)

    def _crossing(self, t: float, f: float, level: float) -> float:
        """Time at which the straight line between the previous and this sample crosses ``level``."""
        pt, pf = self._prev_t, self._prev_f
        if math.isnan(pt) or pf == f:
            return t
        u = (level - pf) / (f - pf)
        return pt + min(max(u, 0.0), 1.0) * (t - pt)


def touchdown_times(
    t: np.ndarray,
    f_n: np.ndarray,
    threshold_on: float,
    threshold_off: float,
    *,
    debounce: int = 1,
    min_swing: float = 0.0,
    interpolate: bool = True,
    first_sample_decides: bool = False,
) -> list[float]:
    """The touchdown times (s) a :class:`ContactDetector` of these thresholds (N) and options finds in one
    leg's contact force ``f_n`` (N) sampled at ``t`` (s), in time order."""
    detector = ContactDetector(
        "",
        threshold_on,
        threshold_off,
        debounce,
        min_swing=min_swing,
        interpolate=interpolate,
        first_sample_decides=first_sample_decides,
    )
    times = []
    for stamp, force in zip(t.tolist(), f_n.tolist()):
        event = detector.update(stamp, force)
        if event is not None and event.kind == TOUCHDOWN:
            times.append(event.time)
    return times


def walking_step(events: list[GaitEvent]) -> StepWindow | None:
    """The step that the last four events close, if they are ``LO_q, TD_q, LO_r, TD_r`` with q != r."""
    if len(events) < 4:
        return None
    e0, e1, e2, e3 = events[-4:]
    if (e0.kind, e1.kind, e2.kind, e3.kind) != (LIFTOFF, TOUCHDOWN, LIFTOFF, TOUCHDOWN):
        return None
    if not (e0.side == e1.side and e2.side == e3.side and e0.side != e2.side):
        return None
    if not (e0.time < e1.time < e2.time < e3.time):
        return None
    return StepWindow(e0.time, e1.time, e2.time, e3.time, side_a=e2.side, side_b=e1.side)


def partial_steps(
    events: list[GaitEvent], midstance_wait: float, touchdown: bool = False
) -> list[PartialStep]:
    """The steps so far that the last event opens: at ``LO_A`` after ``LO_B, TD_B`` the whole step, due
    ``midstance_wait`` times single support A's duration after ``LO_A`` (leg B's mid-stance has passed by
    then in a symmetric gait: it lies halfway through single support); with ``touchdown``, at ``TD_B``
    after ``TD_A, LO_B`` the first phase too. The first two phases at ``LO_A`` are not queued: on the
    evaluation set's training transitions that prefix's slope was up to 2.5 deg off on steady ground
    (doc/estimator.md, section 5)."""
    if len(events) < 3:
        return []
    e0, e1, e2 = events[-3:]
    if not e0.time < e1.time < e2.time:
        return []
    if (
        touchdown
        and (e0.kind, e1.kind, e2.kind) == (TOUCHDOWN, LIFTOFF, TOUCHDOWN)
        and e0.side != e1.side == e2.side
    ):
        t = e2.time
        return [PartialStep(StepWindow(e1.time, t, t, t, side_a=e0.side, side_b=e2.side), 1, t)]
    if (e0.kind, e1.kind, e2.kind) == (LIFTOFF, TOUCHDOWN, LIFTOFF) and e0.side == e1.side != e2.side:
        lo_b, td_b, lo_a = e0.time, e1.time, e2.time
        end = lo_a + midstance_wait * (td_b - lo_b)
        return [PartialStep(StepWindow(lo_b, td_b, lo_a, end, side_a=e2.side, side_b=e1.side), 3, end)]
    return []
