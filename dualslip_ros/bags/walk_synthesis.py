"""Synthetic walks: sampled CoM and ground-reaction-force streams from periodic dual-SLIP gaits.

A walk is a sequence of steps, each with an intended (speed, slope). :func:`synthesise` solves every
distinct condition with the fast optimiser (:func:`dualslip_ros.model.optimiser.solve_gait`), seeded by
the library's gaits interpolated to that condition: the library's own member of the gait family
there, so such walks test consistency, not estimation; with ``solve=False`` it takes the library's
templates interpolated to the condition instead, without solving (:func:`~.step_gaits.template_step`).
:func:`stitch` takes steps from any source (:class:`~.step_gaits.StepGait`), e.g. the independent gaits of
the accuracy evaluation. Steps are stitched at
mid-stance (the end of one step is the start of the next, legs swapping roles: leading leg B becomes
trailing leg A).
Where the condition changes, the new stance foot is placed so that the CoM position is continuous;
the CoM velocity then jumps by the (small) difference of the two gaits' mid-stance velocities.

The walk carries the walker's own leg actuation where its steps know it (:class:`WalkActuation`: free
length, its rate and the axial leg force of each leg at every sample, NaN in swing), the content of a
bag's ``/truth/actuation``. The sensor's noise, drift and dropouts are drawn from one generator seeded by
``SensorModel.seed``, in a fixed order (CoM position, CoM velocity, left GRF, right GRF, dropouts).

Ground frame -> world frame (x forward horizontal, z up) for slope ``theta``:
``x_w = x cos(theta) - y sin(theta)``, ``z_w = x sin(theta) + y cos(theta)``.

A wearer of other mass ``m'`` and leg length ``L'`` walks the dynamically similar gait (same
dimensionless stiffness ``k L / (m g)``), carried over by :class:`~dualslip_ros.model.similarity.Similarity`:
lengths scale by ``L'/L``, times and speeds by ``sqrt(L'/L)``, forces by ``m'/m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.step_gaits import StepGait, solved_step, template_step
from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters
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
class WalkActuation:
    """The walker's own leg actuation at every sample, each (n, 2) with columns (left, right), NaN for a leg
    in swing: the free length of its spring (m), its rate (m/s) and the axial leg force (N, positive in
    compression)."""

    free_length: np.ndarray
    free_length_rate: np.ndarray
    axial_force: np.ndarray


@dataclass(frozen=True)
class SynthesisedWalk:
    """Sampled streams in the world frame; ``*_valid`` are False where a sample was dropped. ``actuation``
    is the walker's true leg actuation where the steps knew it (None otherwise), ``end_time`` the end of
    the last step (NaN where unknown)."""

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
    actuation: WalkActuation | None = None
    end_time: float = math.nan  # s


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


def synthesise(
    library: GaitLibrary,
    conditions: list[StepCondition],
    sensor: SensorModel = SensorModel(),
    wearer: WearerScaling | None = None,
    start_time: float = 1.0,
    solve: bool = True,
    first_leg_a: str = "left",
) -> SynthesisedWalk:
    """Sample a walk of the library model's gaits at ``conditions`` (wearer speeds) as ``sensor`` sees it.

    The wearer must be dynamically similar to the library's model (:func:`similar_wearer`, the
    default: the library's own walker). ``solve``: each distinct condition's periodic gait solved by the
    optimiser (:func:`solve_condition`); False: the library's templates interpolated there, no solving.
    ``first_leg_a``: the trailing leg A of the first step (:func:`stitch`).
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
        if not solve:
            solved[cond] = template_step(library, lib_cond.speed, lib_cond.slope, sim)
            continue
        try:
            solved[cond] = solved_step(model, solve_condition(model, library, lib_cond), sim)
        except GaitNotFound as exc:
            raise GaitNotFound(
                f"no periodic gait for {cond.speed:.3f} m/s at {math.degrees(cond.slope):+.2f} deg: {exc}"
            ) from None
    return stitch([solved[c] for c in conditions], conditions, sensor, wearer, start_time, first_leg_a)


def stitch(
    steps: Sequence[StepGait],
    conditions: Sequence[StepCondition],
    sensor: SensorModel,
    wearer: WearerScaling,
    start_time: float = 1.0,
    first_leg_a: str = "left",
) -> SynthesisedWalk:
    """Sample consecutive steps (legs swapping roles at every mid-stance) into world-frame streams.

    Leg A of the first step is ``first_leg_a`` ("left" or "right"), then the legs alternate.
    Ground frame -> world: ``x_w = x cos(theta) - y sin(theta)``, ``z_w = x sin(theta) + y cos(theta)``;
    where the condition changes the new stance foot is placed so that the CoM position is continuous.
    The walk's :class:`WalkActuation` is the steps' ``legs`` where every step has them.
    """
    if len(steps) != len(conditions) or not steps:
        raise ParameterError("stitch needs one step per condition, and at least one")
    if first_leg_a not in ("left", "right"):
        raise ParameterError(f"first_leg_a must be 'left' or 'right', got {first_leg_a!r}")
    swapped = first_leg_a == "right"  # leg A is left on even steps unless the walk starts on the right
    dt = 1.0 / sensor.rate_hz
    rows_t, rows_p, rows_v, rows_l, rows_r, rows_ts, rows_th, starts = [], [], [], [], [], [], [], []
    legs: list[tuple[np.ndarray, ...]] | None = [] if all(step.legs is not None for step in steps) else None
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
        a_is_left = (k % 2 == 0) != swapped
        left, right = (fa, fb) if a_is_left else (fb, fa)
        if legs is not None and step.legs is not None:
            order = [0, 1] if a_is_left else [1, 0]  # columns (A, B) to (left, right)
            legs.append(tuple(a[:, order] for a in step.legs(ts - t0)))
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
    actuation = None
    if legs is not None:
        free, rate, axial = (np.concatenate([row[i] for row in legs]) for i in range(3))
        actuation = WalkActuation(free_length=free, free_length_rate=rate, axial_force=axial)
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
        actuation=actuation,
        end_time=t0,
    )


def _xz_to_3d(xz: np.ndarray) -> np.ndarray:
    out = np.zeros((len(xz), 3))
    out[:, 0] = xz[:, 0]
    out[:, 2] = xz[:, 1]
    return out
