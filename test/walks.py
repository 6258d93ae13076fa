"""Test helpers: walks of the package's generator as the tests feed them, and walks it does not make.

:func:`make_walk` is :func:`~dualslip_ros.bags.walk_synthesis.synthesise` with the tests' defaults (1 kHz,
GRF noise 2 % body weight and CoM velocity noise 0.02 m/s, white, on every component; the walk starting at
10 s) and the conditions in the library model's speeds: the library's templates interpolated between its
grid cells, or with ``solved`` the gaits the optimiser solves at the exact condition seeded by them. Both
are the library's own gaits, so estimates on them measure consistency, not accuracy (accuracy is measured
on :mod:`dualslip_ros.tools.accuracy`'s evaluation set). :class:`Walk` holds the streams and the truth of
every step; :func:`mirrored`, :func:`rotated`, :func:`running` and :func:`standing` make walks the model
does not; :func:`feed` and its variants play them into an estimator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.walk_synthesis import (
    SensorModel,
    StepCondition,
    SynthesisedWalk,
    similar_wearer,
    synthesise,
)
from dualslip_ros.estimator.intent_estimator import IntentEstimator
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.similarity import Similarity, WearerScaling
from dualslip_ros.tools.accuracy.methods import play


@dataclass(frozen=True, repr=False)
class Walk:
    """Sample streams and the truth of every step (speed m/s, slope rad, step end time s)."""

    com_t: np.ndarray
    com_p: np.ndarray  # (n, 3)
    com_v: np.ndarray  # (n, 3)
    grf_t: np.ndarray
    grf_left: np.ndarray  # (m, 3)
    grf_right: np.ndarray  # (m, 3)
    step_end: np.ndarray
    step_speed: np.ndarray
    step_slope: np.ndarray
    free_left: np.ndarray | None = None  # (n,) true free length of the left leg at com_t, NaN in swing
    free_right: np.ndarray | None = None

    @classmethod
    def of(cls, walk: SynthesisedWalk) -> Walk:
        """The streams of a synthesised walk without dropped samples, each step's truth its condition, the
        legs' true free lengths where the walk knows them."""
        if not (walk.com_valid.all() and walk.left_valid.all() and walk.right_valid.all()):
            raise ValueError("a Walk holds streams without dropped samples")
        free = walk.actuation.free_length if walk.actuation is not None else None
        return cls(
            walk.t,
            walk.com_position,
            walk.com_velocity,
            walk.t.copy(),
            walk.grf_left,
            walk.grf_right,
            np.append(walk.step_start[1:], walk.end_time),
            np.array([c.speed for c in walk.conditions]),
            np.array([c.slope for c in walk.conditions]),
            None if free is None else free[:, 0],
            None if free is None else free[:, 1],
        )

    def __repr__(self) -> str:
        return (
            f"Walk({self.com_t.size} samples, {self.com_t[0]:.3f}-{self.com_t[-1]:.3f} s, "
            f"{self.step_end.size} steps)"
        )

    def truth_at(self, t: float) -> tuple[float, float]:
        """Truth of the step that ended last at or before ``t`` (the one an estimate at ``t`` is about)."""
        k = int(np.searchsorted(self.step_end, t + 1e-9, side="right")) - 1
        k = min(max(k, 0), self.step_end.size - 1)
        return float(self.step_speed[k]), float(self.step_slope[k])

    def samples(self) -> list[tuple[float, str, np.ndarray, np.ndarray | None]]:
        """All samples merged in stamp order: (stamp, stream, vector, velocity or None)."""
        out: list[tuple[float, str, np.ndarray, np.ndarray | None]] = []
        for i, t in enumerate(self.grf_t):
            out.append((float(t), "left", self.grf_left[i], None))
            out.append((float(t), "right", self.grf_right[i], None))
        for i, t in enumerate(self.com_t):
            out.append((float(t) + 1e-7, "com", self.com_p[i], self.com_v[i]))
        out.sort(key=lambda s: s[0])
        return out


def make_walk(
    lib: GaitLibrary,
    conditions: Sequence[tuple[float, float]],
    solved: bool = False,
    rate: float = 1000.0,
    grf_noise: float = 0.02,
    velocity_noise: float = 0.02,
    seed: int = 0,
    first_leg_a: str = "left",
    t0: float = 10.0,
    wearer: WearerScaling | None = None,
) -> Walk:
    """A walk of one step per ``(speed, slope)`` in ``conditions`` (the library model's m/s, rad).

    ``grf_noise`` is the GRF noise std as a fraction of body weight, ``velocity_noise`` in m/s.
    ``wearer`` (dynamically similar to the library's model, default its own walker) walks the library's
    gaits carried over; the truth speeds are then the walker's.
    """
    walker = wearer or similar_wearer(lib, lib.mass, lib.nominal_length)
    sim = Similarity.between(walker, lib.mass, lib.nominal_length, lib.gravity)
    conds = [StepCondition(speed * sim.speed, slope) for speed, slope in conditions]
    sensor = SensorModel(rate_hz=rate, grf_noise=grf_noise, com_velocity_noise=velocity_noise, seed=seed)
    return Walk.of(synthesise(lib, conds, sensor, walker, t0, solve=solved, first_leg_a=first_leg_a))


def mirrored(walk: Walk) -> Walk:
    """The same walk backwards: world x reversed for positions, velocities and forces."""
    flip = np.array([-1.0, 1.0, 1.0])
    return Walk(
        walk.com_t,
        walk.com_p * flip,
        walk.com_v * flip,
        walk.grf_t,
        walk.grf_left * flip,
        walk.grf_right * flip,
        walk.step_end,
        walk.step_speed,
        walk.step_slope,
    )


def rotated(walk: Walk, angle: float) -> Walk:
    """The walk with every world vector rotated by ``angle`` about y (a steeper or shallower ground)."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    return Walk(
        walk.com_t,
        walk.com_p @ rot.T,
        walk.com_v @ rot.T,
        walk.grf_t,
        walk.grf_left @ rot.T,
        walk.grf_right @ rot.T,
        walk.step_end,
        walk.step_speed,
        walk.step_slope + angle,
    )


def running(
    duration: float = 6.0, rate: float = 1000.0, speed: float = 3.0, mass: float = 80.0, seed: int = 1
) -> Walk:
    """Running with a flight phase: half-sine stance forces (0.25 s) alternating with 0.1 s flights."""
    t = np.arange(10.0, 10.0 + duration, 1.0 / rate)
    period, stance = 0.35, 0.25
    phase = (t - 10.0) % period
    k = ((t - 10.0) // period).astype(int)
    fz = np.where(phase < stance, 2.5 * mass * 9.81 * np.sin(np.pi * np.minimum(phase / stance, 1.0)), 0.0)
    fx = np.where(phase < stance, -0.3 * fz * np.cos(np.pi * phase / stance), 0.0)
    on_left = k % 2 == 0
    rng = np.random.default_rng(seed)
    left = np.stack([np.where(on_left, fx, 0), np.zeros_like(t), np.where(on_left, fz, 0)], axis=1)
    right = np.stack([np.where(~on_left, fx, 0), np.zeros_like(t), np.where(~on_left, fz, 0)], axis=1)
    left += rng.normal(0, 16.0, left.shape)
    right += rng.normal(0, 16.0, right.shape)
    vz = 0.4 * np.cos(2 * np.pi * phase / period)
    vel = np.stack([np.full_like(t, speed), np.zeros_like(t), vz], axis=1) + rng.normal(0, 0.02, (t.size, 3))
    pos = np.stack(
        [speed * (t - 10.0), np.zeros_like(t), 1.0 + 0.02 * np.sin(2 * np.pi * phase / period)], axis=1
    )
    n = int(duration / period)
    return Walk(
        t,
        pos,
        vel,
        t.copy(),
        left,
        right,
        10.0 + period * np.arange(1, n + 1),
        np.full(n, speed),
        np.zeros(n),
    )


def standing(duration: float = 6.0, rate: float = 500.0, mass: float = 80.0, seed: int = 2) -> Walk:
    """Standing still on both feet: half the body weight each, CoM at rest, noise on everything."""
    t = np.arange(10.0, 10.0 + duration, 1.0 / rate)
    rng = np.random.default_rng(seed)
    half = np.array([0.0, 0.0, 0.5 * mass * 9.81])
    left = half + rng.normal(0, 16.0, (t.size, 3))
    right = half + rng.normal(0, 16.0, (t.size, 3))
    vel = rng.normal(0, 0.02, (t.size, 3))
    pos = np.tile([0.0, 0.0, 1.0], (t.size, 1))
    return Walk(t, pos, vel, t.copy(), left, right, np.array([t[-1]]), np.zeros(1), np.zeros(1))


def feed(
    estimator: IntentEstimator, walk: Walk, actuation: bool = False, provisional: bool = False
) -> tuple[list, list]:
    """Play ``walk`` into ``estimator`` in stamp order; return the whole steps' estimates (``provisional``:
    the provisional ones within the steps too) and the actuation references."""
    return feed_samples(estimator, walk.samples(), actuation, provisional)


def feed_samples(
    estimator: IntentEstimator, samples: list, actuation: bool = False, provisional: bool = False
) -> tuple[list, list]:
    """Play ``(stamp, stream, vec, vel)`` samples in the given order (see :meth:`Walk.samples`)."""
    estimates, refs = [], []
    for stamp, stream, vec, vel in samples:
        if stream == "com":
            est = estimator.add_com(stamp, vec, vel)
            if est is not None and (provisional or not est.provisional):
                estimates.append(est)
            if actuation:
                ref = estimator.actuation(stamp)
                if ref is not None:
                    refs.append(ref)
        else:
            estimator.add_grf(stamp, stream, vec)
    return estimates, refs


def feed_synthesised(estimator: IntentEstimator, walk: SynthesisedWalk) -> tuple[list, list, list[float]]:
    """Play an evaluation walk into ``estimator`` (``accuracy``'s :func:`~dualslip_ros.tools.accuracy.methods
    .play`); return the estimates, and the actuation (None where withheld) at each CoM sample's stamp with
    those stamps."""
    estimates, refs, asked = [], [], []
    for t, est, ref in play(estimator, walk):
        if est is not None:
            estimates.append(est)
        refs.append(ref)
        asked.append(t)
    return estimates, refs, asked
