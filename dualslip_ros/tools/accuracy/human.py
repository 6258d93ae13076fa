"""Walks built from measured human ground reaction forces (GT24 via LocoHub, ensemble means).

The data (``dualslip_ros/data/human_gt24_*.csv``, copied unchanged from the LocoHub files named in
``human_gt24_README.md`` beside them; Molinaro et al., Nature 2024) are one gait cycle of both feet's
forces in body weights, gravity-aligned axes, pooled over +5/+10 deg (incline) or -5/-10 deg
(decline) treadmill walking labelled 1.2 m/s. A walk is built as that README says:

* forces: ``F = BW * m g`` per foot, the contralateral fore-aft force the ipsilateral one shifted by
  half a cycle; ipsilateral = left; each stride ``stride_time`` long;
* CoM velocity: ``v(t) = integral of (F_left + F_right) / m - g`` over the cycle, made periodic (the
  cycle-mean acceleration removed, as the treadmill averages exactly that), its cycle mean replaced by
  ``v (cos theta, sin theta)``; the CoM position is its integral;
* truth: ``v`` = 1.2 m/s and ``theta`` = +-7.5 deg (the pools' middle; the real slope is 5 or 10 deg,
  so a slope error up to 2.5 deg is within the truth's own uncertainty).
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np

from dualslip_ros.bags.walk_synthesis import StepCondition, SynthesisedWalk
from dualslip_ros.errors import ParameterError
from dualslip_ros.model.similarity import WearerScaling

FILES = {"incline": "human_gt24_incline_grf_mean.csv", "decline": "human_gt24_decline_grf_mean.csv"}
MEAN_SUBJECT_MASS = 78.5  # kg, the 22 subjects' mean (locohub_gt24_subject_masses.csv)
NOMINAL_SPEED = 1.2  # m/s, LocoHub's label of the ramp trials
NOMINAL_SLOPE_DEG = 7.5
STRIDE_TIME = 1.1  # s, a stride that fits 1.2 m/s


def load_cycle(which: str) -> dict[str, np.ndarray]:
    """The mean cycle's columns (``phase_pct`` and ``*_BW_mean``) of ``which`` (incline or decline)."""
    if which not in FILES:
        raise ParameterError(f"human walk {which!r}: choose from {', '.join(FILES)}")
    path = resources.files("dualslip_ros") / "data" / FILES[which]
    with path.open() as fh:
        header = fh.readline().strip().split(",")
        data = np.loadtxt(fh, delimiter=",")
    return {name: data[:, i] for i, name in enumerate(header)}


def human_walk(
    which: str,
    strides: int,
    rate_hz: float,
    wearer: WearerScaling,
    speed: float = NOMINAL_SPEED,
    stride_time: float = STRIDE_TIME,
    start_time: float = 1.0,
) -> SynthesisedWalk:
    """``strides`` repeated mean cycles of ``which`` sampled at ``rate_hz`` (clean: add noise separately)."""
    cyc = load_cycle(which)
    slope = math.radians(NOMINAL_SLOPE_DEG if which == "incline" else -NOMINAL_SLOPE_DEG)
    phase = cyc["phase_pct"][:-1] / 100.0  # the last point repeats phase 0

    def col(name: str) -> np.ndarray:
        return cyc[f"grf_{name}_BW_mean"][:-1]

    t = np.arange(start_time, start_time + strides * stride_time, 1.0 / rate_hz)
    ph = ((t - start_time) / stride_time) % 1.0

    def at(values: np.ndarray, shift: float = 0.0) -> np.ndarray:
        return np.interp((ph + shift) % 1.0, phase, values, period=1.0)

    weight = wearer.weight
    left = (
        np.stack([at(col("anterior_ipsi")), at(col("lateral_ipsi")), at(col("vertical_ipsi"))], axis=1)
        * weight
    )
    right = (
        np.stack(
            [at(col("anterior_ipsi"), 0.5), at(col("lateral_contra")), at(col("vertical_contra"))], axis=1
        )
        * weight
    )
    left[at(col("vertical_ipsi")) <= 0.0] = 0.0  # swing: exactly no force
    right[at(col("vertical_contra")) <= 0.0] = 0.0
    vel = _periodic_velocity(t, left + right, wearer, stride_time, start_time)
    vel += speed * np.array([math.cos(slope), 0.0, math.sin(slope)])
    pos = np.zeros_like(vel)
    pos[1:] = np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(t)[:, None], axis=0)
    pos[:, 2] += wearer.leg_length
    n_steps = 2 * strides
    cond = StepCondition(speed, slope)
    ones = np.ones(t.size, dtype=bool)
    return SynthesisedWalk(
        t=t,
        com_position=pos,
        com_velocity=vel,
        grf_left=left,
        grf_right=right,
        com_valid=ones,
        left_valid=ones.copy(),
        right_valid=ones.copy(),
        truth_speed=np.full(t.size, speed),
        truth_slope=np.full(t.size, slope),
        step_start=start_time + 0.5 * stride_time * np.arange(n_steps),
        conditions=(cond,) * n_steps,
        wearer=wearer,
        stiffness=float("nan"),
    )


def _periodic_velocity(
    t: np.ndarray, force: np.ndarray, wearer: WearerScaling, stride_time: float, start_time: float
) -> np.ndarray:
    """Zero-mean periodic CoM velocity of ``force`` over each stride: the cycle-mean acceleration removed."""
    acc = force / wearer.body_mass - np.array([0.0, 0.0, wearer.gravity])
    cycle = (t - start_time) < stride_time - 1e-12
    acc = acc - acc[cycle].mean(axis=0)
    dt = np.diff(t)
    vel = np.zeros_like(acc)
    vel[1:] = np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dt[:, None], axis=0)
    return vel - vel[cycle].mean(axis=0)
