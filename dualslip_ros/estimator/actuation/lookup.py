"""The actuation lookup: the matched gait's reference for both legs at a CoM stamp, or nothing.

A reference is given only while the estimate is settled (the assessment's verdict), every stream is live,
both legs' contact states are known and agree with their latest events (stance after a touchdown, swing
after a lift-off) and the matched gait is finite. The gait is interpolated when the actuation first asks
for it after a step, so that the estimate is returned (and published) without waiting for it.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.actuation.reference import (
    ActuationReference,
    LegActuation,
    MatchedGait,
    free_length_bounds,
)
from dualslip_ros.estimator.gait_members import GaitMembers
from dualslip_ros.estimator.scaling import Similarity
from dualslip_ros.estimator.segmentation.gait_events import LIFTOFF, SIDES, TOUCHDOWN
from dualslip_ros.estimator.segmentation.input_gate import ProblemLog
from dualslip_ros.estimator.segmentation.segmenter import StepSegmenter
from dualslip_ros.library.gait_library import GaitLibrary


class ActuationLookup:
    """The matched gait of the latest settled estimate and its per-sample reference."""

    def __init__(
        self,
        lib: GaitLibrary,
        members: GaitMembers,
        threshold_events: np.ndarray,
        sim: Similarity,
        stiffness: float,
        log: ProblemLog,
    ) -> None:
        self._lib = lib
        self._members = members
        self._bounds = free_length_bounds(lib, members)
        self._threshold_events = threshold_events
        self._sim = sim
        self._stiffness = stiffness
        self._log = log
        self.clear()

    def clear(self) -> None:
        self.locked = False
        self._matched: MatchedGait | None = None
        self._matched_at: tuple[float, float, float | None] | None = (
            None  # (speed, slope, member) to interpolate
        )

    def follow(self, speed: float, slope: float, settled: bool, member: float | None = None) -> None:
        """The estimate of the latest step (library units, the family's member coordinate or None for the
        default gait) and whether the actuation may follow it."""
        self.locked = settled
        self._matched = None
        self._matched_at = (speed, slope, member)

    def matched_gait(self) -> MatchedGait | None:
        """The library's gait at the latest estimate (interpolated once per step, on first use)."""
        if self._matched is None and self._matched_at is not None:
            speed, slope, member = self._matched_at
            self._matched_at = None
            try:
                self._matched = MatchedGait.at(
                    self._lib,
                    self._threshold_events,
                    speed,
                    slope,
                    self._sim,
                    self._stiffness,
                    member,
                    self._members,
                    self._bounds,
                )
            except Exception as exc:  # noqa: BLE001 - a bad interpolation must only cost the actuation
                self.locked = False
                self._log.note(f"matched gait unavailable ({exc})")
        return self._matched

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
