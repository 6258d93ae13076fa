"""Synthetic walks: sampled CoM and ground-reaction-force streams from periodic dual-SLIP gaits.

A walk is a sequence of steps, each with an intended (speed, slope). Every distinct condition is
solved exactly with the paper's optimiser (:func:`dualslip_ros.model.optimiser.solve_gait`), seeded by the
library's gaits interpolated to that condition, so a walk between grid points is the model's own
periodic gait there, not an interpolation of templates. Steps are stitched at mid-stance (the end
of one step is the start of the next, legs swapping roles: leading leg B becomes trailing leg A).
Where the condition changes, the new stance foot is placed so that the CoM position is continuous;
the CoM velocity then jumps by the (small) difference of the two gaits' mid-stance velocities.

Ground frame -> world frame (x forward horizontal, z up) for slope ``theta``:
``x_w = x cos(theta) - y sin(theta)``, ``z_w = x sin(theta) + y cos(theta)``.

A wearer of other mass ``m'`` and leg length ``L'`` walks the dynamically similar gait (same
dimensionless stiffness ``k L / (m g)``): lengths scale by ``L'/L``, times and speeds by
``sqrt(L'/L)``, forces by ``m'/m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, trajectory
from dualslip_ros.model.optimiser import GaitSolution, solve_gait

SCENARIOS = ("constant", "slope-step", "speed-ramp", "level-incline-level", "decline")


@dataclass(frozen=True)
class StepCondition:
    """The intent of one step: speed along the ground (m/s) and slope (rad, positive uphill)."""

    speed: float
    slope: float


@dataclass(frozen=True)
class SensorModel:
    """How the walk is measured. Noise values are white standard deviations."""

    rate_hz: float = 200.0
    grf_noise: float = 0.0  # fraction of body weight, per force component
    com_velocity_noise: float = 0.0  # m/s, per component
    com_position_noise: float = 0.0  # m, per component
    com_drift: tuple[float, float] = (0.0, 0.0)  # m/s: slow drift of the CoM position estimate in (x, z)
    drop_fraction: float = 0.0  # each sample of each stream is lost with this probability
    seed: int = 0

    def __post_init__(self) -> None:
        if not 10.0 <= self.rate_hz <= 10000.0:
            raise ParameterError(f"sample rate {self.rate_hz} Hz is outside 10-10000 Hz")
        for name in ("grf_noise", "com_velocity_noise", "com_position_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"{name} must be a non-negative number, got {value}")
        if not 0.0 <= self.drop_fraction < 1.0:
            raise ParameterError(f"drop_fraction must be in [0, 1), got {self.drop_fraction}")


@dataclass(frozen=True)
class Wearer:
    """The walker: body mass (kg) and leg length (m); stiffness follows from dynamic similarity."""

    body_mass: float = 80.0
    leg_length: float = 1.0

    def __post_init__(self) -> None:
        if not (20.0 <= self.body_mass <= 250.0):
            raise ParameterError(f"body mass {self.body_mass} kg is outside 20-250 kg")
        if not (0.5 <= self.leg_length <= 1.5):
            raise ParameterError(f"leg length {self.leg_length} m is outside 0.5-1.5 m")


@dataclass(frozen=True)
class SynthesisedWalk:
    """Sampled streams in the world frame; ``*_valid`` are False where a sample was dropped."""

    t: np.ndarray  # (n,) s
    com_position: np.ndarray  # (n, 3)
    com_velocity: np.ndarray  # (n, 3)
    grf_left: np.ndarray  # (n, 3) force on the body through the left foot, N
    grf_right: np.ndarray  # (n, 3)
    com_valid: np.ndarray
    left_valid: np.ndarray
    right_valid: np.ndarray
    truth_speed: np.ndarray  # (n,) m/s, the intent of the step each sample belongs to
    truth_slope: np.ndarray  # (n,) rad
    step_start: np.ndarray  # (k,) s
    conditions: tuple[StepCondition, ...]
    wearer: Wearer
    stiffness: float  # N/m, the wearer's leg stiffness


def scenario(name: str, speed: float, slope_deg: float, steps: int) -> list[StepCondition]:
    """The per-step intents of a named scenario (slope in degrees here, as on the command line)."""
    if steps < 2:
        raise ParameterError(f"a walk needs at least 2 steps, got {steps}")
    th = math.radians(slope_deg)
    if name == "constant":
        return [StepCondition(speed, th)] * steps
    if name == "slope-step":
        half = steps // 2
        return [StepCondition(speed, 0.0)] * half + [StepCondition(speed, th)] * (steps - half)
    if name == "speed-ramp":
        # Steady at the start speed, a linear ramp to ``speed`` over 10 steps, steady again.
        lead = max(1, (steps - 10) // 2)
        ramp = np.linspace(1.1, speed, 12)[1:-1]
        tail = max(1, steps - lead - len(ramp))
        return ([StepCondition(1.1, th)] * lead + [StepCondition(float(v), th) for v in ramp]
                + [StepCondition(speed, th)] * tail)
    if name == "level-incline-level":
        a = steps // 3
        return [StepCondition(speed, 0.0)] * a + [StepCondition(speed, th)] * (steps - 2 * a) + [
            StepCondition(speed, 0.0)] * a
    if name == "decline":
        return [StepCondition(speed, -abs(th))] * steps
    raise ParameterError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")


def interpolated_seed(library: GaitLibrary, speed: float, slope: float) -> GaitParameters:
    """Bilinear interpolation of the library's parameters over the feasible neighbours (seed only)."""
    si = np.clip(np.searchsorted(library.speeds, speed) - 1, 0, len(library.speeds) - 2)
    sj = np.clip(np.searchsorted(library.slopes, slope) - 1, 0, len(library.slopes) - 2)
    total = np.zeros(11)
    weight = 0.0
    fs = np.clip((speed - library.speeds[si]) / (library.speeds[si + 1] - library.speeds[si]), 0, 1)
    ft = np.clip((slope - library.slopes[sj]) / (library.slopes[sj + 1] - library.slopes[sj]), 0, 1)
    for di, wi in ((0, 1 - fs), (1, fs)):
        for dj, wj in ((0, 1 - ft), (1, ft)):
            if library.feasible[si + di, sj + dj] and wi * wj > 0:
                total += wi * wj * library.params[si + di, sj + dj]
                weight += wi * wj
    if weight == 0.0:
        ok = np.argwhere(library.feasible)
        if not len(ok):
            raise GaitNotFound("the library has no feasible gait to seed from")
        dist = (library.speeds[ok[:, 0]] - speed) ** 2 + (library.slopes[ok[:, 1]] - slope) ** 2
        i, j = ok[int(np.argmin(dist))]
        return GaitParameters.from_array(library.params[i, j])
    return GaitParameters.from_array(total / weight)


def solve_condition(model: DualSlipModel, library: GaitLibrary, cond: StepCondition) -> GaitSolution:
    """The exact periodic gait at ``cond`` in the library's model; raises GaitNotFound."""
    seed = interpolated_seed(library, cond.speed, cond.slope)
    return solve_gait(model, cond.speed, cond.slope, seed)


def synthesise(
    library: GaitLibrary,
    conditions: list[StepCondition],
    sensor: SensorModel = SensorModel(),
    wearer: Wearer = Wearer(),
    start_time: float = 1.0,
) -> SynthesisedWalk:
    """Sample a walk of ``conditions`` (wearer speeds) as the sensors of ``sensor`` would see it."""
    model = DualSlipModel(library.mass, library.stiffness, library.gravity, library.nominal_length)
    length_scale = wearer.leg_length / model.nominal_length
    time_scale = math.sqrt(length_scale)
    force_scale = wearer.body_mass / model.mass
    solved: dict[StepCondition, GaitSolution] = {}
    for cond in conditions:
        lib_cond = StepCondition(cond.speed / time_scale, cond.slope)  # v' = v sqrt(L'/L)
        if lib_cond not in solved:
            try:
                solved[lib_cond] = solve_condition(model, library, lib_cond)
            except GaitNotFound as exc:
                raise GaitNotFound(
                    f"no periodic gait for {cond.speed:.3f} m/s at {math.degrees(cond.slope):+.2f} deg: {exc}"
                ) from None
    dt = 1.0 / sensor.rate_hz
    rows_t, rows_p, rows_v, rows_l, rows_r, rows_ts, rows_th, starts = [], [], [], [], [], [], [], []
    foot = np.zeros(2)  # world (x, z) of the trailing foot
    t0 = start_time
    next_sample = t0
    com_end: np.ndarray | None = None
    for k, cond in enumerate(conditions):
        sol = solved[StepCondition(cond.speed / time_scale, cond.slope)]
        th = cond.slope
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        start_local = np.array([sol.params.x_i, sol.params.y_i]) * length_scale
        if com_end is not None:
            foot = com_end - rot @ start_local  # CoM continuous across the stitch
        step = sol.step
        n_phase = tuple(max(20, int(d / 4e-4)) for d in (step.t_td, step.t_lo - step.t_td, step.t_end - step.t_lo))
        tr = trajectory(model, sol.params, th, step, n_phase)
        duration = step.t_end * time_scale
        ts = np.arange(next_sample, t0 + duration - 1e-12, dt)
        local = (ts - t0) / time_scale
        pos, vel, fa, fb = _sample(tr, local, step)
        pos_w = foot + (rot @ (pos * length_scale).T).T
        vel_w = (rot @ (vel * time_scale).T).T
        fa_w = (rot @ (fa * force_scale).T).T
        fb_w = (rot @ (fb * force_scale).T).T
        left, right = (fa_w, fb_w) if k % 2 == 0 else (fb_w, fa_w)  # leg A is left on even steps
        rows_t.append(ts)
        rows_p.append(pos_w)
        rows_v.append(vel_w)
        rows_l.append(left)
        rows_r.append(right)
        rows_ts.append(np.full(len(ts), cond.speed))
        rows_th.append(np.full(len(ts), th))
        starts.append(t0)
        end_local = np.array([step.state_end[0] - step.step_length, step.state_end[1]]) * length_scale
        com_end = foot + rot @ np.array([step.step_length * length_scale, 0.0]) + rot @ end_local
        t0 += duration
        next_sample = ts[-1] + dt if len(ts) else next_sample
    t = np.concatenate(rows_t)
    n = len(t)
    rng = np.random.default_rng(sensor.seed)
    weight = wearer.body_mass * model.gravity
    pos3 = _xz_to_3d(np.concatenate(rows_p))
    vel3 = _xz_to_3d(np.concatenate(rows_v))
    pos3 += rng.normal(0.0, sensor.com_position_noise, (n, 3)) if sensor.com_position_noise else 0.0
    pos3[:, 0] += sensor.com_drift[0] * (t - start_time)
    pos3[:, 2] += sensor.com_drift[1] * (t - start_time)
    vel3 += rng.normal(0.0, sensor.com_velocity_noise, (n, 3)) if sensor.com_velocity_noise else 0.0
    left3 = _xz_to_3d(np.concatenate(rows_l))
    right3 = _xz_to_3d(np.concatenate(rows_r))
    if sensor.grf_noise:
        left3 += rng.normal(0.0, sensor.grf_noise * weight, (n, 3))
        right3 += rng.normal(0.0, sensor.grf_noise * weight, (n, 3))
    keep = rng.random((3, n)) >= sensor.drop_fraction
    return SynthesisedWalk(
        t=t, com_position=pos3, com_velocity=vel3, grf_left=left3, grf_right=right3,
        com_valid=keep[0], left_valid=keep[1], right_valid=keep[2],
        truth_speed=np.concatenate(rows_ts), truth_slope=np.concatenate(rows_th),
        step_start=np.array(starts), conditions=tuple(conditions), wearer=wearer,
        stiffness=model.stiffness * force_scale / length_scale,
    )


def _xz_to_3d(xz: np.ndarray) -> np.ndarray:
    out = np.zeros((len(xz), 3))
    out[:, 0] = xz[:, 0]
    out[:, 2] = xz[:, 1]
    return out


def _sample(tr, local: np.ndarray, step) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate a step's dense trajectory at local times, phase by phase (forces jump at events)."""
    bounds = (0.0, step.t_td, step.t_lo, step.t_end)
    pos = np.empty((len(local), 2))
    vel = np.empty((len(local), 2))
    fa = np.zeros((len(local), 2))
    fb = np.zeros((len(local), 2))
    for phase in range(3):
        sel = (local >= bounds[phase]) & ((local < bounds[phase + 1]) if phase < 2 else np.ones_like(local, bool))
        if not sel.any():
            continue
        rows = tr.phase == phase
        tp = tr.t[rows]
        for out, src in ((pos, tr.position), (vel, tr.velocity), (fa, tr.force_a), (fb, tr.force_b)):
            for c in range(2):
                out[sel, c] = np.interp(local[sel], tp, src[rows, c])
    return pos, vel, fa, fb
