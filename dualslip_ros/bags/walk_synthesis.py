"""Synthetic walks: sampled CoM and ground-reaction-force streams from periodic dual-SLIP gaits.

A walk is a sequence of steps, each with an intended (speed, slope). :func:`synthesise` solves every
distinct condition with the fast optimiser (:func:`dualslip_ros.model.optimiser.solve_gait`), seeded by
the library's gaits interpolated to that condition: the library's own member of the gait family
there, so such walks test consistency, not estimation. :func:`stitch` takes steps from any source
(:class:`StepGait`), e.g. the independent gaits of the accuracy evaluation. Steps are stitched at
mid-stance (the end of one step is the start of the next, legs swapping roles: leading leg B becomes
trailing leg A).
Where the condition changes, the new stance foot is placed so that the CoM position is continuous;
the CoM velocity then jumps by the (small) difference of the two gaits' mid-stance velocities.

Ground frame -> world frame (x forward horizontal, z up) for slope ``theta``:
``x_w = x cos(theta) - y sin(theta)``, ``z_w = x sin(theta) + y cos(theta)``.

A wearer of other mass ``m'`` and leg length ``L'`` walks the dynamically similar gait (same
dimensionless stiffness ``k L / (m g)``), carried over by :class:`~dualslip_ros.model.similarity.Similarity`:
lengths scale by ``L'/L``, times and speeds by ``sqrt(L'/L)``, forces by ``m'/m``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.dual_slip import (
    DualSlipModel,
    GaitParameters,
    StepResult,
    StepTrajectory,
    trajectory,
)
from dualslip_ros.model.optimiser import GaitSolution, solve_gait
from dualslip_ros.model.similarity import Similarity, WearerScaling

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
    wearer: WearerScaling
    stiffness: float  # N/m, the walker's true leg stiffness (may differ from wearer.leg_stiffness)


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
        return (
            [StepCondition(1.1, th)] * lead
            + [StepCondition(float(v), th) for v in ramp]
            + [StepCondition(speed, th)] * tail
        )
    if name == "level-incline-level":
        a = steps // 3
        return (
            [StepCondition(speed, 0.0)] * a
            + [StepCondition(speed, th)] * (steps - 2 * a)
            + [StepCondition(speed, 0.0)] * a
        )
    if name == "decline":
        return [StepCondition(speed, -abs(th))] * steps
    raise ParameterError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")


@dataclass(frozen=True)
class StepGait:
    """One periodic step in the ground frame of its slope, in the walker's own units (m, s, N).

    ``start`` is the CoM at mid-stance A relative to foot A, ``end`` the CoM at mid-stance B relative
    to foot A, ``duration`` the step time and ``sample(local)`` returns at local times (s, 0 =
    mid-stance A) the CoM position (relative to foot A) and velocity and the forces of legs A and B
    on the body, each (n, 2).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    step_length: float
    duration: float
    sample: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def similar_wearer(library: GaitLibrary, body_mass: float = 80.0, leg_length: float = 1.0) -> WearerScaling:
    """The walker of ``body_mass`` and ``leg_length`` dynamically similar to the library's model."""
    stiffness = library.dimensionless_stiffness * body_mass * library.gravity / leg_length
    return WearerScaling(
        body_mass=body_mass, leg_length=leg_length, leg_stiffness=stiffness, gravity=library.gravity
    )


def solve_condition(model: DualSlipModel, library: GaitLibrary, cond: StepCondition) -> GaitSolution:
    """The periodic gait at ``cond`` in the library's model, seeded by the library's interpolated gait.

    This lands on the library's own member of the gait family (a consistency walk, not an
    independent one: see :mod:`dualslip_ros.tools.accuracy` for those). Raises GaitNotFound.
    """
    seed = GaitParameters.from_array(library.interpolate_params(cond.speed, cond.slope))
    return solve_gait(model, cond.speed, cond.slope, seed)


def library_step(model: DualSlipModel, sol: GaitSolution, sim: Similarity) -> StepGait:
    """The fast path's step of ``sol``, carried over to a dynamically similar walker by ``sim``."""
    step = sol.step
    n_phase = tuple(
        max(20, int(d / 4e-4)) for d in (step.t_td, step.t_lo - step.t_td, step.t_end - step.t_lo)
    )
    tr = trajectory(model, sol.params, sol.slope, step, n_phase)  # type: ignore[arg-type]

    def sample(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        pos, vel, fa, fb = _sample(tr, np.asarray(local) / sim.time, step)
        return pos * sim.length, vel * sim.speed, fa * sim.force, fb * sim.force

    end = (step.state_end[0] * sim.length, step.state_end[1] * sim.length)
    return StepGait(
        start=(sol.params.x_i * sim.length, sol.params.y_i * sim.length),
        end=end,
        step_length=step.step_length * sim.length,
        duration=step.t_end * sim.time,
        sample=sample,
    )


def synthesise(
    library: GaitLibrary,
    conditions: list[StepCondition],
    sensor: SensorModel = SensorModel(),
    wearer: WearerScaling | None = None,
    start_time: float = 1.0,
) -> SynthesisedWalk:
    """Sample a walk of the library model's gaits at ``conditions`` (wearer speeds) as ``sensor`` sees it.

    The wearer must be dynamically similar to the library's model (:func:`similar_wearer`, the
    default: the library's own walker).
    """
    wearer = wearer or similar_wearer(library, library.mass, library.nominal_length)
    if abs(wearer.dimensionless_stiffness / library.dimensionless_stiffness - 1.0) > 1e-6:
        raise ParameterError(
            f"the wearer's k L/(m g) = {wearer.dimensionless_stiffness:.3f} is not the library's "
            f"{library.dimensionless_stiffness:.3f}: synthesise walks a dynamically similar walker"
        )
    model = DualSlipModel(library.mass, library.stiffness, library.gravity, library.nominal_length)
    sim = Similarity.between(wearer, library.mass, library.nominal_length, library.gravity)
    solved: dict[StepCondition, StepGait] = {}
    for cond in conditions:
        if cond in solved:
            continue
        lib_cond = StepCondition(cond.speed / sim.speed, cond.slope)  # v' = v sqrt(g' L' / (g L))
        try:
            solved[cond] = library_step(model, solve_condition(model, library, lib_cond), sim)
        except GaitNotFound as exc:
            raise GaitNotFound(
                f"no periodic gait for {cond.speed:.3f} m/s at {math.degrees(cond.slope):+.2f} deg: {exc}"
            ) from None
    return stitch([solved[c] for c in conditions], conditions, sensor, wearer, start_time)


def stitch(
    steps: Sequence[StepGait],
    conditions: Sequence[StepCondition],
    sensor: SensorModel,
    wearer: WearerScaling,
    start_time: float = 1.0,
) -> SynthesisedWalk:
    """Sample consecutive steps (legs swapping roles at every mid-stance) into world-frame streams.

    Ground frame -> world: ``x_w = x cos(theta) - y sin(theta)``, ``z_w = x sin(theta) + y cos(theta)``;
    where the condition changes the new stance foot is placed so that the CoM position is continuous.
    """
    if len(steps) != len(conditions) or not steps:
        raise ParameterError("stitch needs one step per condition, and at least one")
    dt = 1.0 / sensor.rate_hz
    rows_t, rows_p, rows_v, rows_l, rows_r, rows_ts, rows_th, starts = [], [], [], [], [], [], [], []
    foot = np.zeros(2)  # world (x, z) of the trailing foot
    t0 = start_time
    next_sample = t0
    com_end: np.ndarray | None = None
    for k, (step, cond) in enumerate(zip(steps, conditions)):
        th = cond.slope
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        if com_end is not None:
            foot = com_end - rot @ np.asarray(step.start)  # CoM continuous across the stitch
        ts = np.arange(next_sample, t0 + step.duration - 1e-12, dt)
        pos, vel, fa, fb = step.sample(ts - t0)
        pos_w = foot + (rot @ pos.T).T
        left, right = (fa, fb) if k % 2 == 0 else (fb, fa)  # leg A is left on even steps
        rows_t.append(ts)
        rows_p.append(pos_w)
        rows_v.append((rot @ vel.T).T)
        rows_l.append((rot @ left.T).T)
        rows_r.append((rot @ right.T).T)
        rows_ts.append(np.full(len(ts), cond.speed))
        rows_th.append(np.full(len(ts), th))
        starts.append(t0)
        com_end = foot + rot @ np.asarray(step.end)
        t0 += step.duration
        next_sample = ts[-1] + dt if len(ts) else next_sample
    t = np.concatenate(rows_t)
    n = len(t)
    rng = np.random.default_rng(sensor.seed)
    pos3 = _xz_to_3d(np.concatenate(rows_p))
    vel3 = _xz_to_3d(np.concatenate(rows_v))
    pos3 += rng.normal(0.0, sensor.com_position_noise, (n, 3)) if sensor.com_position_noise else 0.0
    pos3[:, 0] += sensor.com_drift[0] * (t - start_time)
    pos3[:, 2] += sensor.com_drift[1] * (t - start_time)
    vel3 += rng.normal(0.0, sensor.com_velocity_noise, (n, 3)) if sensor.com_velocity_noise else 0.0
    left3 = _xz_to_3d(np.concatenate(rows_l))
    right3 = _xz_to_3d(np.concatenate(rows_r))
    if sensor.grf_noise:
        left3 += rng.normal(0.0, sensor.grf_noise * wearer.weight, (n, 3))
        right3 += rng.normal(0.0, sensor.grf_noise * wearer.weight, (n, 3))
    keep = rng.random((3, n)) >= sensor.drop_fraction
    return SynthesisedWalk(
        t=t,
        com_position=pos3,
        com_velocity=vel3,
        grf_left=left3,
        grf_right=right3,
        com_valid=keep[0],
        left_valid=keep[1],
        right_valid=keep[2],
        truth_speed=np.concatenate(rows_ts),
        truth_slope=np.concatenate(rows_th),
        step_start=np.array(starts),
        conditions=tuple(conditions),
        wearer=wearer,
        stiffness=wearer.leg_stiffness,
    )


def _xz_to_3d(xz: np.ndarray) -> np.ndarray:
    out = np.zeros((len(xz), 3))
    out[:, 0] = xz[:, 0]
    out[:, 2] = xz[:, 1]
    return out


def _sample(
    tr: StepTrajectory, local: np.ndarray, step: StepResult
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interpolate a step's dense trajectory at local times, phase by phase (forces jump at events)."""
    bounds = (0.0, step.t_td, step.t_lo, step.t_end)
    pos = np.empty((len(local), 2))
    vel = np.empty((len(local), 2))
    fa = np.zeros((len(local), 2))
    fb = np.zeros((len(local), 2))
    for phase in range(3):
        sel = (local >= bounds[phase]) & (
            (local < bounds[phase + 1]) if phase < 2 else np.ones_like(local, bool)
        )
        if not sel.any():
            continue
        rows = tr.phase == phase
        tp = tr.t[rows]
        for out, src in ((pos, tr.position), (vel, tr.velocity), (fa, tr.force_a), (fb, tr.force_b)):
            for c in range(2):
                out[sel, c] = np.interp(local[sel], tp, src[rows, c])
    return pos, vel, fa, fb
