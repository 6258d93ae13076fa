"""The actuation lookup: the followed gait's reference for both legs at a CoM stamp, or nothing.

A reference is given only while a gait is followed (:mod:`.transition`'s choice after each step), every stream
is live, both legs' contact states are known and agree with their latest events (stance after a touchdown,
swing after a lift-off) and the gait is finite. A gait is interpolated when the actuation first asks for it
after a step, so that the estimate is returned (and published) without waiting for it.

**Handover.** When a gait was followed before the step, each leg keeps it until its own next contact event
from the touchdown that closed the step on, and takes the new gait there: a leg's reference never switches
gait within a stance or a swing (a switch in stance steps the leg's free length, and its force by ``k`` times
that: up to 0.7 mm a step on a clean walk of the evaluation set, 5.5 mm, 110 N at 20 kN/m, at the step
after its -6.6 to +6.9 deg change). The
estimate is returned at that touchdown, so the leg that made it starts its stance on the new gait at once;
the other leg, at the end of its stance, finishes it on the old gait and lifts off into the new one's swing,
one double support (about 0.1 s) later. The phase and the next touchdown's values are the new gait's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.actuation.reference import (
    ActuationReference,
    LegActuation,
    MatchedGait,
    free_length_bounds,
)
from dualslip_ros.estimator.actuation.transition import Choice
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.segmentation.gait_events import LIFTOFF, SIDES, TOUCHDOWN
from dualslip_ros.estimator.segmentation.input_gate import ProblemLog
from dualslip_ros.estimator.segmentation.segmenter import StepSegmenter
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.model.similarity import Similarity, WearerScaling

# (speed, slope, member or None, stiffness slice), library units
GaitAt = tuple[float, float, float | None, int]


@dataclass(frozen=True)
class SliceGaits:
    """What the lookup needs of one stiffness slice's library: its gaits, the member axis, the template
    instants the detector would see, and the leg stiffness of its gaits in the wearer's units (N/m)."""

    lib: GaitLibrary
    members: GaitMembers
    threshold_events: np.ndarray
    stiffness: float


def slice_gaits(
    libraries: Sequence[GaitLibrary], banks: Sequence[TemplateBank], wearer: WearerScaling
) -> list[SliceGaits]:
    """One :class:`SliceGaits` per stiffness slice (its library and templates, ``banks`` at full
    resolution), the legs' stiffness the slice's ``k~`` in the wearer's N/m; a single library's gaits get
    the wearer's told stiffness (the library's ``k~`` is not fitted then)."""
    if len(libraries) == 1:
        stiffness = [wearer.leg_stiffness]
    else:
        unit = wearer.weight / wearer.leg_length  # N/m per unit of k L/(m g)
        stiffness = [lib.dimensionless_stiffness * unit for lib in libraries]
    return [
        SliceGaits(lib=lib, members=bank.members, threshold_events=bank.threshold_events, stiffness=k)
        for lib, bank, k in zip(libraries, banks, stiffness)
    ]


class ActuationLookup:
    """The followed gait and its per-sample reference, with the handover between two gaits."""

    def __init__(self, slices: Sequence[SliceGaits], sim: Similarity, log: ProblemLog) -> None:
        """``slices``: one per stiffness slice, indexed as the ``at`` of :meth:`take` is."""
        self._slices = tuple(slices)
        self._bounds = [free_length_bounds(s.lib, s.members) for s in self._slices]
        self._sim = sim
        self._log = log
        self.clear()

    def clear(self) -> None:
        self.locked = False
        self._gait: _Gait | None = None  # the followed gait (the latest one taken)
        self._legs: dict[str, tuple[float, _Gait]] = {}  # side -> (its contact event's time, its gait)

    @property
    def followed(self) -> tuple[float, float] | None:
        """(speed, slope) of the gait followed (library units), None while withheld."""
        return (self._gait.at[0], self._gait.at[1]) if self.locked and self._gait is not None else None

    def take(self, choice: Choice, at: GaitAt, since: float) -> None:
        """After a step (``choice``, :func:`.transition.choose_gait`'s): follow the step's estimate ``at``,
        keep the gait followed, or withhold; ``since``: the touchdown that closed the step (s), from which
        each leg's next contact event takes the new gait (module docstring)."""
        if choice is Choice.OLD and self.locked:
            return
        if choice is not Choice.NEW:
            self.locked = False
            return
        new = _Gait(at)
        if self.locked:  # a leg whose latest event is the closing touchdown (or later) is on the new gait
            self._legs = {s: (t, new if t >= since else g) for s, (t, g) in self._legs.items()}
        else:  # nothing was followed: both legs take it at once
            self._legs = {}
        self._gait, self.locked = new, True

    def matched_gait(self) -> MatchedGait | None:
        """The library's gait the actuation follows (interpolated once per step, on first use)."""
        return None if self._gait is None else self._matched(self._gait)

    def _matched(self, gait: _Gait) -> MatchedGait | None:
        if not gait.tried:
            gait.tried = True
            speed, slope, member, k = gait.at
            sl = self._slices[k]
            try:
                gait.matched = MatchedGait.at(
                    sl.lib,
                    threshold_events=sl.threshold_events,
                    speed=speed,
                    slope=slope,
                    sim=self._sim,
                    stiffness=sl.stiffness,
                    member=member,
                    members=sl.members,
                    bounds=self._bounds[k],
                )
            except Exception as exc:  # noqa: BLE001 - a bad interpolation must only cost the actuation
                self.locked = False
                self._log.note(f"matched gait unavailable ({exc})")
        return gait.matched

    def _leg_gait(self, side: str, event_time: float) -> MatchedGait | None:
        """The gait of leg ``side`` whose latest contact event is at ``event_time``: the one it was given at
        that event, the followed one at a new event."""
        held = self._legs.get(side)
        if held is None or held[0] != event_time:
            assert self._gait is not None  # reference() is asked only while locked
            held = self._legs[side] = (event_time, self._gait)
        return self._matched(held[1])

    def reference(self, t: float, segmenter: StepSegmenter) -> ActuationReference | None:
        """Both legs' reference at ``t`` (the caller has checked the stamp and the streams' liveness)."""
        if not self.locked:
            return None
        gait = self.matched_gait()
        if gait is None:
            return None
        latest, last_td = segmenter.latest_events()
        legs: dict[str, LegActuation] = {}
        for side in SIDES:
            ev = latest[side]
            det = segmenter.detector[side]
            if ev is None or not det.known:
                return None
            leg_gait = self._leg_gait(side, ev.time)
            if leg_gait is None:
                return None
            if det.in_contact and ev.kind == TOUCHDOWN:
                legs[side] = leg_gait.stance_leg(t - ev.time)
            elif not det.in_contact and ev.kind == LIFTOFF:
                legs[side] = leg_gait.swing_leg(t - ev.time)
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


class _Gait:
    """A gait to follow: where in the library, and its interpolation once tried."""

    def __init__(self, at: GaitAt) -> None:
        self.at = at
        self.tried = False
        self.matched: MatchedGait | None = None


def _finite_reference(ref: ActuationReference) -> bool:
    """All numbers of ``ref`` finite: their sum is (NaN and +-inf propagate; only a sum beyond 1e308 of
    finite values would also be refused, and such a reference is absurd anyway)."""
    left, right = ref.left, ref.right
    return math.isfinite(
        ref.phase
        + ref.next_touchdown_angle
        + ref.next_free_length_td
        + ref.next_free_length_lo
        + left.free_length
        + left.free_length_rate
        + left.axial_force
        + right.free_length
        + right.free_length_rate
        + right.axial_force
    )
