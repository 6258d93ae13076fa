"""The one contact detector (estimator/segmentation/gait_events.py) under the estimator's rule and the
kinematic baseline's options."""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.segmentation.gait_events import (
    LIFTOFF,
    TOUCHDOWN,
    ContactDetector,
    touchdown_times,
)

RATE = 1000.0


def _force(t: np.ndarray, stance: list[tuple[float, float]], level: float = 800.0) -> np.ndarray:
    f = np.zeros(t.size)
    for a, b in stance:
        f[(t >= a) & (t < b)] = level
    return f


def test_the_estimators_rule_debounces_and_stamps_the_interpolated_crossing() -> None:
    det = ContactDetector("left", 60.0, 30.0, 3)
    events = []
    for stamp, force in (
        (0.0, 0.0),
        (0.001, 0.0),
        (0.002, 0.0),
        (0.003, 120.0),
        (0.004, 120.0),
        (0.005, 120.0),
    ):
        event = det.update(stamp, force)
        if event is not None:
            events.append(event)
    assert det.known and det.in_contact
    assert [(e.kind, e.side) for e in events] == [(TOUCHDOWN, "left")]
    assert abs(events[0].time - 0.0025) < 1e-12  # halfway between 0 and 120 N on the way to 60 N


def test_the_state_waits_for_a_debounce_run_outside_the_band_unless_the_first_sample_decides() -> None:
    det = ContactDetector("left", 60.0, 30.0, 1)
    det.update(0.0, 45.0)  # inside the band: not known yet
    assert not det.known
    first = ContactDetector("left", 60.0, 30.0, 1, first_sample_decides=True)
    first.update(0.0, 45.0)
    assert first.known and not first.in_contact


def test_min_swing_keeps_short_dips_from_being_touchdowns_and_sample_stamps_without_interpolation() -> None:
    t = np.arange(0.0, 2.0, 1.0 / RATE)
    f = _force(t, [(0.0, 0.5), (0.52, 1.0), (1.3, 2.0)])  # a 20 ms dip, then a 300 ms swing
    kw = {"min_swing": 0.1, "interpolate": False, "first_sample_decides": True}
    found = touchdown_times(t, f, 160.0, 40.0, **kw)
    assert found == [float(t[np.searchsorted(t, 1.3)])]
    assert len(touchdown_times(t, f, 160.0, 40.0)) == 2  # the estimator's rule: every touchdown counts
    det = ContactDetector("right", 160.0, 40.0, 1, **kw)
    kinds = [e.kind for stamp, force in zip(t.tolist(), f.tolist()) if (e := det.update(stamp, force))]
    assert kinds == [LIFTOFF, LIFTOFF, TOUCHDOWN]  # the dip's lift-off is an event, its touchdown is not
