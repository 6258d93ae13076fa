"""The model-free kinematic baseline on signals whose answer is known by construction (no model, no
library)."""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.tools.accuracy.kinematic_baseline import stride_velocities, time_mean, touchdown_times

WEIGHT = 800.0
STRIDE = 1.1  # s
RATE = 500.0


def _foot(t: np.ndarray, phase: float) -> np.ndarray:
    """Vertical force of one foot: stance for 60 % of each stride from ``phase`` on (a half-sine, 1 BW)."""
    local = np.mod(t - phase, STRIDE) / (0.6 * STRIDE)
    return np.where(local < 1.0, WEIGHT * np.sin(np.pi * np.clip(local, 0.0, 1.0)), 0.0)


def _walk(speed: float, slope: float, seconds: float = 8.0) -> tuple[np.ndarray, np.ndarray, list]:
    t = np.arange(0.0, seconds, 1.0 / RATE)
    wobble = 0.08 * np.sin(2 * np.pi * 2 * t / STRIDE)  # two bumps per stride, zero mean over a stride
    v = np.zeros((t.size, 3))
    v[:, 0] = speed * math.cos(slope) + wobble
    v[:, 2] = speed * math.sin(slope) + 0.5 * wobble
    touchdowns = sorted(
        (s, side)
        for side, phase in (("left", 0.2), ("right", 0.2 + STRIDE / 2))
        for s in touchdown_times(t, _foot(t, phase), WEIGHT)
    )
    return t, v, touchdowns


def test_touchdowns_are_found_once_per_stride_and_not_at_the_first_sample() -> None:
    t = np.arange(0.0, 5.0, 1.0 / RATE)
    found = touchdown_times(t, _foot(t, 0.0), WEIGHT)  # starts in stance: no event at t = 0
    assert len(found) == 4
    assert np.allclose(np.diff(found), STRIDE, atol=2.0 / RATE)
    assert found[0] > 0.5


def test_a_dip_shorter_than_a_swing_is_not_a_touchdown() -> None:
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    fz = np.full(t.size, WEIGHT)
    fz[(t > 1.0) & (t < 1.03)] = 0.0  # 30 ms below the release threshold: noise in stance
    assert touchdown_times(t, fz, WEIGHT) == []
    fz[(t > 1.0) & (t < 1.3)] = 0.0  # 300 ms: a swing
    assert len(touchdown_times(t, fz, WEIGHT)) == 1


def test_time_mean_bridges_gaps_instead_of_counting_samples() -> None:
    t = np.linspace(0.0, 1.0, 101)
    x = t.copy()
    keep = (t < 0.2) | (t > 0.9)  # most samples of the rising part lost
    assert math.isclose(time_mean(t[keep], x[keep], 0.0, 1.0), 0.5, rel_tol=1e-9)
    assert not math.isclose(float(np.mean(x[keep])), 0.5, rel_tol=1e-2)  # a sample mean would be wrong


def test_stride_means_recover_speed_and_slope() -> None:
    speed, slope = 1.23, math.radians(-4.0)
    t, v, touchdowns = _walk(speed, slope)
    strides = stride_velocities(t, v, touchdowns)
    assert len(strides) >= 10
    for s in strides:
        assert abs(s.speed - speed) < 2e-3 and abs(s.slope - slope) < math.radians(0.1), s


def test_dropouts_leave_the_stride_means_unbiased() -> None:
    speed, slope = 1.4, math.radians(6.0)
    t, v, touchdowns = _walk(speed, slope)
    keep = np.random.default_rng(3).random(t.size) > 0.2
    strides = stride_velocities(t[keep], v[keep], touchdowns)
    err = np.array([[s.speed - speed, s.slope - slope] for s in strides])
    assert np.all(np.abs(err[:, 0]) < 5e-3) and np.all(np.abs(err[:, 1]) < math.radians(0.2))
