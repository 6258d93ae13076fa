"""Test helper: world-frame GRF and CoM sample streams made from the library's own gait templates.

Walks made here are the library's gaits, so estimates on them measure consistency, not accuracy
(accuracy is measured on :mod:`dualslip_ros.tools.accuracy`'s evaluation set).

A walk is a sequence of steps of the periodic gait; step ``k`` is one template (ground frame of the
model, foot A at the origin), its legs alternating left/right, its origin moved to the foot placed
by the previous step and rotated by its slope into the world frame (x forward horizontal, z up):
``(x_g, y_g) -> (x_g cos th - y_g sin th, x_g sin th + y_g cos th)``. Samples are taken at a fixed
rate with white noise on every GRF and CoM velocity component.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.estimator.intent_estimator import IntentEstimator
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, trajectory
from dualslip_ros.model.optimiser import solve_gait
from dualslip_ros.model.similarity import Similarity
from dualslip_ros.tools.accuracy.methods import play

TemplateFn = Callable[[float, float], np.ndarray]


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


def library_templates(lib: GaitLibrary) -> TemplateFn:
    """Templates interpolated between the library's grid cells (exact at grid points)."""
    return lib.interpolate_template


def make_walk(
    lib: GaitLibrary,
    conditions: Sequence[tuple[float, float]],
    template: TemplateFn | None = None,
    rate: float = 1000.0,
    grf_noise: float = 0.02,
    velocity_noise: float = 0.02,
    seed: int = 0,
    first_leg_a: str = "left",
    t0: float = 10.0,
    scale: Similarity | None = None,
) -> Walk:
    """A walk of one step per ``(speed, slope)`` in ``conditions`` (m/s, rad).

    ``grf_noise`` is the GRF noise std as a fraction of body weight, ``velocity_noise`` in m/s.
    ``scale`` carries the library's gaits over to another (dynamically similar) walker; the truth
    speeds are then the walker's.
    """
    template = template or library_templates(lib)
    ch = {c: i for i, c in enumerate(lib.template_channels)}
    sim = scale or Similarity(1.0, 1.0, 1.0, 1.0)
    weight = lib.mass * lib.gravity * sim.force
    factor = np.ones(len(lib.template_channels))
    for name in ("t",):
        factor[ch[name]] = sim.time
    for name in ("x", "y", "free_length_a", "free_length_b", "length_a", "length_b"):
        factor[ch[name]] = sim.length
    for name in ("xdot", "ydot"):
        factor[ch[name]] = sim.speed
    for name in ("force_a_x", "force_a_y", "force_b_x", "force_b_y"):
        factor[ch[name]] = sim.force
    foot = np.zeros(2)
    start = t0
    legs_a = []
    steps = []
    for k, (speed, slope) in enumerate(conditions):
        tm = np.asarray(template(speed, slope), dtype=float) * factor[:, None]
        t = tm[ch["t"]]
        c, s = math.cos(slope), math.sin(slope)
        rot = np.array([[c, -s], [s, c]])
        pos = foot[:, None] + rot @ tm[[ch["x"], ch["y"]]]
        vel = rot @ tm[[ch["xdot"], ch["ydot"]]]
        fa = rot @ tm[[ch["force_a_x"], ch["force_a_y"]]]
        fb = rot @ tm[[ch["force_b_x"], ch["force_b_y"]]]
        d = tm[ch["x"], -1] - tm[ch["x"], 0]
        steps.append((start, t, pos, vel, fa, fb, tm[ch["free_length_a"]], tm[ch["free_length_b"]]))
        side_a = first_leg_a if k % 2 == 0 else _other(first_leg_a)
        legs_a.append(side_a)
        foot = foot + rot @ np.array([d, 0.0])
        start += float(t[-1])
    ends = np.array([s[0] + s[1][-1] for s in steps])
    times = np.arange(t0, ends[-1], 1.0 / rate)
    idx = np.clip(np.searchsorted(ends, times, side="right"), 0, len(steps) - 1)
    com_p = np.zeros((times.size, 3))
    com_v = np.zeros((times.size, 3))
    left = np.zeros((times.size, 3))
    right = np.zeros((times.size, 3))
    free = {"left": np.full(times.size, np.nan), "right": np.full(times.size, np.nan)}
    for k, (st, t, pos, vel, fa, fb, la, lb) in enumerate(steps):
        sel = idx == k
        tau = times[sel] - st
        # Free lengths: leg A in stance until LO (la finite), leg B from TD (lb finite).
        for side, lengths in ((legs_a[k], la), (_other(legs_a[k]), lb)):
            ok = np.isfinite(lengths)
            if ok.any():
                inside = (tau >= t[ok][0]) & (tau <= t[ok][-1])
                vals = np.where(inside, np.interp(tau, t[ok], lengths[ok]), np.nan)
                free[side][sel] = np.where(np.isfinite(vals), vals, free[side][sel])
        for dim, row in ((0, 0), (2, 1)):
            com_p[sel, dim] = np.interp(tau, t, pos[row])
            com_v[sel, dim] = np.interp(tau, t, vel[row])
            a_val = np.interp(tau, t, fa[row])
            b_val = np.interp(tau, t, fb[row])
            if legs_a[k] == "left":
                left[sel, dim], right[sel, dim] = a_val, b_val
            else:
                right[sel, dim], left[sel, dim] = a_val, b_val
    rng = np.random.default_rng(seed)
    noise_f = grf_noise * weight
    left[:, [0, 2]] += rng.normal(0.0, noise_f, (times.size, 2))
    right[:, [0, 2]] += rng.normal(0.0, noise_f, (times.size, 2))
    com_v[:, [0, 2]] += rng.normal(0.0, velocity_noise, (times.size, 2))
    cond = np.asarray(conditions, dtype=float)
    return Walk(
        times,
        com_p,
        com_v,
        times.copy(),
        left,
        right,
        ends,
        cond[:, 0] * sim.speed,
        cond[:, 1],
        free["left"],
        free["right"],
    )


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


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


def optimiser_templates(lib: GaitLibrary) -> TemplateFn:
    """Templates of gaits the fast optimiser solves at the exact condition, seeded by the library's gait.

    These land on the library's own member of the gait family between its grid points (parameters
    within about 5e-5 of the interpolation), so walks made of them test consistency, not estimation.
    A condition without a gait raises GaitNotFound: nothing falls back to the interpolated template.
    """
    model = DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)
    cache: dict[tuple[float, float], np.ndarray] = {}

    def solve(speed: float, slope: float) -> np.ndarray:
        key = (round(speed, 9), round(slope, 9))
        if key not in cache:
            seed = GaitParameters.from_array(lib.interpolate_params(speed, slope))
            sol = solve_gait(model, speed, slope, seed)
            tr = trajectory(
                model, sol.params, slope, sol.step, tuple(int(n) for n in lib.template_phase_samples)
            )
            rows = {
                "t": tr.t,
                "x": tr.position[:, 0],
                "y": tr.position[:, 1],
                "xdot": tr.velocity[:, 0],
                "ydot": tr.velocity[:, 1],
                "force_a_x": tr.force_a[:, 0],
                "force_a_y": tr.force_a[:, 1],
                "force_b_x": tr.force_b[:, 0],
                "force_b_y": tr.force_b[:, 1],
                "free_length_a": tr.free_length_a,
                "free_length_b": tr.free_length_b,
                "length_a": tr.length_a,
                "length_b": tr.length_b,
            }
            cache[key] = np.vstack([rows[c] for c in lib.template_channels])
        return cache[key]

    return solve
