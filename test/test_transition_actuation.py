"""The actuation across a change of intent: which gait it follows, how a leg passes to the new one, and on
the evaluation set's test transitions that it is neither blacked out nor driven by an estimate its own
kinematics refute.

The decision (:func:`~dualslip_ros.estimator.actuation.transition.choose_gait`) on hand-made step fits; the
handover (:class:`~dualslip_ros.estimator.actuation.lookup.ActuationLookup`) on the shipped library with a
stand-in for the segmenter's contact events; then the estimator on two test-split transition walks, with
the kinematic baseline's figures beside its own.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from dualslip_ros.estimator.actuation.lookup import ActuationLookup, SliceGaits
from dualslip_ros.estimator.actuation.reference import ActuationReference, MatchedGait, free_length_bounds
from dualslip_ros.estimator.actuation.transition import Choice, choose_gait
from dualslip_ros.estimator.intent_estimator import EstimatorConfig, IntentEstimator
from dualslip_ros.estimator.segmentation.gait_events import LIFTOFF, TOUCHDOWN, GaitEvent
from dualslip_ros.estimator.segmentation.input_gate import ProblemLog
from dualslip_ros.estimator.step_fit import StepFit
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.model.similarity import Similarity, WearerScaling
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import kinematic_baseline
from dualslip_ros.tools.accuracy.metrics import step_of
from dualslip_ros.tools.accuracy.transitions import seconds_to_within, share_served, the_change

from walks import feed_synthesised

DEG = math.pi / 180.0
GATE = EstimatorConfig().kinematic_gate
NAN = math.nan


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


# ---- the decision ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("new", "old", "settled", "in_library", "expected"),
    [
        # not a change (no old gait to weigh): the estimate if settled and its own kinematics hold it
        (StepFit(0.5, 0.1), None, True, True, Choice.NEW),
        (StepFit(0.5, 0.1), None, False, True, Choice.NONE),
        (StepFit(0.5, 620.0), None, True, True, Choice.NONE),  # refuted by its own mean velocity
        (StepFit(30.0, 0.1), None, True, True, Choice.NEW),  # a template far off alone refutes nothing
        (StepFit(NAN, NAN), None, True, True, Choice.NEW),  # no measurement: nothing refutes it
        # a change: the more likely of the two that the kinematics hold
        (StepFit(0.4, 0.2), StepFit(30.0, 618.0), True, True, Choice.NEW),  # the old refuted
        (StepFit(0.4, 40.0), StepFit(30.0, 0.5), True, True, Choice.OLD),  # the new refuted, the old held
        (StepFit(0.4, 40.0), StepFit(30.0, 618.0), True, True, Choice.NONE),  # the kinematics hold neither
        (StepFit(0.4, 40.0), StepFit(30.0, 0.5), False, False, Choice.NONE),  # a walk the library lacks
        (StepFit(20.0, 3.0), StepFit(17.0, 1.0), True, True, Choice.OLD),  # both held: the smaller sum
        (StepFit(10.0, 3.0), StepFit(12.0, 1.0), True, True, Choice.NEW),  # a tie keeps the new
        (StepFit(10.0, 3.0), StepFit(12.0, 1.0), False, True, Choice.OLD),  # the new not settled yet
        (StepFit(NAN, 3.0), StepFit(NAN, 1.0), True, True, Choice.OLD),  # an edge match: kinematics alone
    ],
)
def test_the_actuation_follows_the_more_likely_gait_the_kinematics_hold(
    new: StepFit, old: StepFit | None, settled: bool, in_library: bool, expected: Choice
) -> None:
    assert choose_gait(new, old, settled, in_library, GATE) is expected


# ---- the handover ---------------------------------------------------------------------------------------
class _Contacts:
    """A stand-in for the segmenter: each leg's latest contact event and the contact state it leaves."""

    def __init__(self) -> None:
        self.latest: dict[str, GaitEvent | None] = {"left": None, "right": None}
        self.detector = {s: SimpleNamespace(known=True, in_contact=False) for s in ("left", "right")}

    def event(self, side: str, kind: str, time: float) -> None:
        self.latest[side] = GaitEvent(time, kind, side)
        self.detector[side].in_contact = kind == TOUCHDOWN

    def latest_events(self) -> tuple[dict[str, GaitEvent | None], float]:
        tds = [e.time for e in self.latest.values() if e is not None and e.kind == TOUCHDOWN]
        return dict(self.latest), max(tds, default=-math.inf)


def test_each_leg_takes_a_new_gait_at_its_own_next_contact_event(lib: GaitLibrary) -> None:
    """A change from level to +6 deg published at the touchdown of the right leg (1.40 s), the left leg at the
    end of its stance: the right leg's stance is the new gait's from the start, the left finishes its stance
    on the old gait and swings on the new one; the phase and the next touchdown are the new gait's. A withheld
    step leaves nothing to hand over from: the next gait is taken by both legs at once."""
    members = GaitMembers.of(lib)
    wearer = WearerScaling()
    sim = Similarity.between(wearer, lib.mass, lib.nominal_length, lib.gravity)
    thresholds = np.zeros((*members.events.shape[:3], 2))
    bounds = free_length_bounds(lib, members)

    def gait(slope_deg: float) -> MatchedGait:
        return MatchedGait.at(
            lib, thresholds, 1.2, slope_deg * DEG, sim, wearer.leg_stiffness, None, members, bounds
        )

    level, incline, decline = gait(0.0), gait(6.0), gait(-4.0)
    lookup = ActuationLookup([SliceGaits(lib, members, thresholds, wearer.leg_stiffness)], sim, ProblemLog())
    legs = _Contacts()

    def ref(t: float) -> ActuationReference:
        out = lookup.reference(t, legs)  # type: ignore[arg-type]
        assert out is not None
        return out

    legs.event("right", LIFTOFF, 0.95)
    legs.event("left", TOUCHDOWN, 1.00)
    lookup.take(Choice.NEW, (1.2, 0.0, None, 0), 1.00)
    r = ref(1.20)
    assert r.left.free_length == level.stance_leg(0.20).free_length
    assert r.right.free_length == level.swing_leg(0.25).free_length
    # the right leg touches down (seen by the actuation first, as when the CoM stream lags), then the step it
    # closed is published as a change of intent
    legs.event("right", TOUCHDOWN, 1.40)
    ref(1.40)
    lookup.take(Choice.NEW, (1.2, 6.0 * DEG, None, 0), 1.40)
    r = ref(1.42)
    assert r.right.free_length == incline.stance_leg(0.02).free_length
    assert r.left.free_length == level.stance_leg(0.42).free_length  # not switched within its stance ...
    assert abs(incline.stance_leg(0.42).free_length - r.left.free_length) > 1e-3  # ... which would step it
    assert r.next_touchdown_angle == incline.touchdown_angle and r.phase == incline.phase(0.02)
    legs.event("left", LIFTOFF, 1.50)
    r = ref(1.55)
    assert r.left.free_length == incline.swing_leg(0.05).free_length
    assert r.right.free_length == incline.stance_leg(0.15).free_length
    # the old gait kept through a change, then withheld: nothing is given
    lookup.take(Choice.OLD, (1.2, -4.0 * DEG, None, 0), 1.55)
    assert ref(1.56).right.free_length == incline.stance_leg(0.16).free_length
    lookup.take(Choice.NONE, (1.2, -4.0 * DEG, None, 0), 1.60)
    assert lookup.reference(1.61, legs) is None  # type: ignore[arg-type]
    lookup.take(Choice.NEW, (1.2, -4.0 * DEG, None, 0), 1.62)
    r = ref(1.63)
    assert r.right.free_length == decline.stance_leg(0.23).free_length
    assert r.left.free_length == decline.swing_leg(0.13).free_length


# ---- on the evaluation set's test transitions -------------------------------------------------------------
@pytest.fixture(scope="module")
def transitions() -> dict[str, EvalWalk]:
    return {w.name: w for w in evaluation_set("test") if w.kind == "transition"}


MAX_OFF_DEG = 2.0  # an estimate about a step on the new slope further off than this must not be actuated
LEAST_SHARE = 0.8  # of the CoM samples of the 3 steps from the change


@pytest.mark.parametrize("name", ["transition_slope_-6.6to+6.9_1.46", "transition_slope_0to-3.1_1.12"])
def test_a_change_of_intent_is_actuated_on_the_new_gait_and_never_on_a_refuted_one(
    lib: GaitLibrary, transitions: dict[str, EvalWalk], name: str
) -> None:
    """Over the 3 steps from the change the actuation is given at 80 % of the CoM samples or more (it was 67 %
    with a change withholding it for a step), never while the latest estimate, about a step on the new slope,
    is more than 2 deg off it (on -6.6 to +6.9 deg the first such estimate stayed at -6.2 deg, refuted by its
    step's mean velocity, and the old gait was actuated through two steps), and each leg's reference is
    continuous through every stance. The estimate about the first step on the new slope is within tolerance
    sooner than the kinematic baseline's, whose stride straddles the change."""
    w = transitions[name]
    walk = w.walk
    change = the_change(walk)
    assert change is not None
    got, refs, asked = feed_synthesised(IntentEstimator(lib, walk.wearer, EstimatorConfig()), walk)
    stamps = [e.stamp for e in got]
    speeds = [e.speed for e in got]
    slopes = [e.slope for e in got]
    whole = [not e.provisional for e in got]  # a whole step's estimate (the actuation follows those)
    st, at = np.array(stamps), np.array(asked)
    served = np.array([r is not None for r in refs])
    base = kinematic_baseline(walk)
    b_st = np.array([b.stamp for b in base])
    to_within = seconds_to_within(change, st, np.array(speeds), np.array(slopes)) / change.step_time
    base_within = (
        seconds_to_within(change, b_st, np.array([b.speed for b in base]), np.array([b.slope for b in base]))
        / change.step_time
    )
    share = share_served(at, served, change.time, change.window_end)
    beside = (
        f"{name}: actuation {share:.0%} of the 3 steps from the change; within tolerance after "
        f"{to_within:.2f} steps, the kinematic baseline after {base_within:.2f}"
    )
    assert share >= LEAST_SHARE, beside
    assert to_within < base_within, beside
    # no reference while the latest whole-step estimate is about a new step and more than MAX_OFF_DEG off its
    # slope (a provisional estimate is published, not actuated)
    keep = np.array(whole)
    st, slopes_whole = st[keep], np.array(slopes)[keep]
    about = step_of(w, st)
    truth = np.array([walk.conditions[min(k, len(walk.conditions) - 1)].slope for k in about])
    off = (about >= change.step) & (np.abs(np.degrees(slopes_whole - truth)) > MAX_OFF_DEG)
    latest = np.searchsorted(st, at, side="right") - 1
    driven = served & (latest >= 0) & off[np.maximum(latest, 0)]
    assert not driven.any(), f"{beside}; actuated on {int(driven.sum())} samples by an estimate off the slope"
    # each leg's free length within a stance: continuous (the rate times the sample interval, to 0.5 mm)
    for side in ("left", "right"):
        worst = 0.0
        for k in range(1, len(refs)):
            a, b = refs[k - 1], refs[k]
            if a is None or b is None or not (getattr(a, side).in_stance and getattr(b, side).in_stance):
                continue
            la, lb = getattr(a, side), getattr(b, side)
            drift = 0.5 * (la.free_length_rate + lb.free_length_rate) * (b.stamp - a.stamp)
            worst = max(worst, abs(lb.free_length - la.free_length - drift))
        assert worst < 5e-4, f"{beside}; the {side} leg's free length stepped {worst * 1e3:.2f} mm in stance"
