"""The actuated planar dual-SLIP model of slope walking (paper, Eqs 1-13).

A point mass ``m`` rides on two massless linear spring legs of stiffness ``k`` whose free lengths
change linearly in time. All quantities are in the paper's ground frame: ``x`` along the slope in
the walking direction, ``y`` normal to it, origin at the foot of the trailing leg A; the slope
``theta`` is positive uphill, so gravity is ``-g (sin theta, cos theta)``.

One step runs from mid-stance of leg A (``t = 0``, ``ydot = 0``) to mid-stance of leg B:

* single support A (Eqs 1-4): ``m xddot = P x - m g sin theta``, ``m yddot = P y - m g cos theta``,
  ``P = k (l_A / |r_A| - 1)``, ``l_A = free_length_ms + beta_a t``;
* touchdown of B when ``y = length_td sin(touchdown_angle)`` (Eq 5), foot B at
  ``d = x_TD + length_td cos(touchdown_angle)`` (Eq 10);
* double support (Eqs 6-9): both legs, ``Q = k (l_B / |r_B| - 1)``,
  ``l_B = free_length_td + beta_b (t - t_TD)``;
* lift-off of A when ``|r_A| = length_lo`` (Eq 11);
* single support B (Eqs 12-13) until ``ydot`` crosses zero downwards: the end of the step.

A leg's force on the body is ``P (x, y)`` (leg A) and ``Q (x - d, y)`` (leg B); its component
normal to the ground is ``P y`` or ``Q y``, negative exactly when the leg is longer than its free
length (in tension).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields

import numpy as np

from dualslip_ros.errors import ParameterError, StepFailure
from dualslip_ros.model import _kernels as K

PARAM_NAMES: tuple[str, ...] = (
    "x_i",
    "y_i",
    "xdot_i",
    "free_length_ms",
    "free_length_td",
    "length_td",
    "free_length_lo",
    "length_lo",
    "beta_a",
    "beta_b",
    "touchdown_angle",
)
"""The unknowns of the optimisation: Table 1 of the paper plus ``x_i`` (kept free in its Results)."""

PARAM_UNITS: tuple[str, ...] = ("m", "m", "m/s", "m", "m", "m", "m", "m", "m/s", "m/s", "rad")


class StepStatus(enum.IntEnum):
    """How a simulated step ended. Only ``OK`` means TD < LO < END all happened in order."""

    OK = K.OK
    NO_TOUCHDOWN = K.NO_TOUCHDOWN
    NO_LIFTOFF = K.NO_LIFTOFF
    NO_MIDSTANCE = K.NO_MIDSTANCE
    TOUCHDOWN_AT_START = K.TOUCHDOWN_AT_START
    FLIGHT = K.FLIGHT
    FELL = K.FELL
    INVALID_INPUT = K.INVALID_INPUT

    @property
    def reason(self) -> str:
        return _REASONS[self]


_REASONS = {
    StepStatus.OK: "the step completed (touchdown, lift-off, mid-stance in order)",
    StepStatus.NO_TOUCHDOWN: "leg B never touched down within the time limit",
    StepStatus.NO_LIFTOFF: "leg A never lifted off within the time limit",
    StepStatus.NO_MIDSTANCE: "the step never reached mid-stance of leg B within the time limit",
    StepStatus.TOUCHDOWN_AT_START: "the CoM starts at or below the touchdown height (y_i <= L_TD sin alpha)",
    StepStatus.FLIGHT: "leg A reached its lift-off length before leg B touched down (a flight phase)",
    StepStatus.FELL: "the point mass reached the ground or the state diverged",
    StepStatus.INVALID_INPUT: "a gait parameter is not a finite number",
}


@dataclass(frozen=True)
class DualSlipModel:
    """Physical constants of the model and the integrator settings.

    Defaults are the paper's: m = 80 kg, k = 20 kN/m, g = 9.81 m/s^2, nominal free length 1 m.
    ``step_size`` is the fixed RK4 step (s) and ``t_max`` the longest step simulated (s).
    """

    mass: float = 80.0
    stiffness: float = 20000.0
    gravity: float = 9.81
    nominal_length: float = 1.0
    step_size: float = 2.5e-4
    t_max: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(
                    f"DualSlipModel.{f.name} must be a positive finite number, got {value!r}"
                )

    def consts(self, slope: float) -> np.ndarray:
        """The kernel's constant vector for ground slope ``slope`` (rad)."""
        return np.array([self.mass, self.stiffness, self.gravity, float(slope)])

    @property
    def dimensionless_stiffness(self) -> float:
        """``k L0 / (m g)``: the one number that makes two walkers dynamically similar."""
        return self.stiffness * self.nominal_length / (self.mass * self.gravity)


@dataclass(frozen=True)
class GaitParameters:
    """The eleven gait parameters (SI units, ``touchdown_angle`` in rad, clockwise from the ground)."""

    x_i: float
    y_i: float
    xdot_i: float
    free_length_ms: float
    free_length_td: float
    length_td: float
    free_length_lo: float
    length_lo: float
    beta_a: float
    beta_b: float
    touchdown_angle: float

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @classmethod
    def from_array(cls, values: np.ndarray | list[float]) -> GaitParameters:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != len(PARAM_NAMES):
            raise ParameterError(f"expected {len(PARAM_NAMES)} gait parameters, got {arr.size}")
        return cls(*(float(v) for v in arr))

    @classmethod
    def passive(
        cls, y_i: float, xdot_i: float, touchdown_angle: float, length: float = 1.0
    ) -> GaitParameters:
        """The traditional (passive) dual-SLIP: every length equal to ``length``, no actuation."""
        return cls(0.0, y_i, xdot_i, length, length, length, length, length, 0.0, 0.0, touchdown_angle)


@dataclass(frozen=True)
class StepResult:
    """Events and event states of one simulated step (ground frame, foot A at the origin)."""

    status: StepStatus
    t_td: float
    t_lo: float
    t_end: float
    state_td: np.ndarray
    state_lo: np.ndarray
    state_end: np.ndarray
    step_length: float
    min_margin_a: float
    min_margin_b: float

    @property
    def ok(self) -> bool:
        return self.status is StepStatus.OK

    @property
    def min_normal_grf_margin(self) -> float:
        """Smallest free-minus-actual leg length over both stances (m): < 0 means a pulling leg."""
        return min(self.min_margin_a, self.min_margin_b)

    def raise_for_status(self) -> None:
        if not self.ok:
            raise StepFailure(self.status.reason)


def simulate_step(model: DualSlipModel, gait: GaitParameters | np.ndarray, slope: float) -> StepResult:
    """Simulate one step (Eqs 1-13) of ``gait`` on ground of slope ``slope`` (rad).

    Never raises for a failed step: the result's ``status`` says what happened.
    """
    arr = gait.as_array() if isinstance(gait, GaitParameters) else np.asarray(gait, dtype=float)
    r = K.simulate_events(arr, model.consts(slope), model.step_size, model.t_max)
    return StepResult(
        status=StepStatus(int(r[0])),
        t_td=float(r[1]),
        t_lo=float(r[2]),
        t_end=float(r[3]),
        state_td=r[4:8].copy(),
        state_lo=r[8:12].copy(),
        state_end=r[12:16].copy(),
        step_length=float(r[16]),
        min_margin_a=float(r[17]),
        min_margin_b=float(r[18]),
    )


@dataclass(frozen=True)
class StepTrajectory:
    """Dense samples of one step, uniform in time within each phase (see :func:`trajectory`).

    Arrays have one entry per sample; ``phase`` is 0 (SS_A), 1 (DS) or 2 (SS_B). Forces are the
    legs' forces on the body in the ground frame (N); a leg out of contact has zero force and
    NaN actual length. Free lengths are the actuation schedule (Eqs 4, 9) while in stance.
    """

    t: np.ndarray
    phase: np.ndarray
    position: np.ndarray  # (n, 2): x, y
    velocity: np.ndarray  # (n, 2): xdot, ydot
    force_a: np.ndarray  # (n, 2)
    force_b: np.ndarray  # (n, 2)
    free_length_a: np.ndarray
    free_length_b: np.ndarray
    length_a: np.ndarray
    length_b: np.ndarray


def trajectory(
    model: DualSlipModel,
    gait: GaitParameters | np.ndarray,
    slope: float,
    step: StepResult,
    samples_per_phase: tuple[int, int, int] = (40, 30, 40),
) -> StepTrajectory:
    """Resample a completed ``step`` on a per-phase uniform time grid with forces and lengths."""
    step.raise_for_status()
    arr = gait.as_array() if isinstance(gait, GaitParameters) else np.asarray(gait, dtype=float)
    n = np.asarray(samples_per_phase, dtype=np.int64)
    if np.any(n < 2):
        raise ParameterError("samples_per_phase needs at least 2 samples in every phase")
    s = K.dense_states(
        arr, model.consts(slope), step.t_td, step.t_lo, step.t_end, step.step_length, n, model.step_size
    )
    phase = np.repeat(np.arange(3), n)
    t, x, y = s[:, 0], s[:, 1], s[:, 2]
    k = model.stiffness
    in_a = phase != 2
    in_b = phase != 0
    len_a = np.where(in_a, np.hypot(x, y), np.nan)
    len_b = np.where(in_b, np.hypot(step.step_length - x, y), np.nan)
    free_a = np.where(in_a, arr[3] + arr[8] * t, np.nan)
    free_b = np.where(in_b, arr[4] + arr[9] * (t - step.t_td), np.nan)
    with np.errstate(invalid="ignore"):
        p = np.where(in_a, k * (free_a / len_a - 1.0), 0.0)
        q = np.where(in_b, k * (free_b / len_b - 1.0), 0.0)
    force_a = np.stack([p * x, p * y], axis=1)
    force_b = np.stack([q * (x - step.step_length), q * y], axis=1)
    return StepTrajectory(
        t=t,
        phase=phase,
        position=s[:, 1:3].copy(),
        velocity=s[:, 3:5].copy(),
        force_a=force_a,
        force_b=force_b,
        free_length_a=free_a,
        free_length_b=free_b,
        length_a=len_a,
        length_b=len_b,
    )


def mechanical_energy(model: DualSlipModel, traj: StepTrajectory, slope: float) -> np.ndarray:
    """Kinetic + gravitational + elastic energy (J) along ``traj``; constant for a passive gait."""
    v2 = np.sum(traj.velocity**2, axis=1)
    # Height above the foot of leg A in the world frame: the ground-frame point rotated by the slope.
    height = traj.position[:, 0] * math.sin(slope) + traj.position[:, 1] * math.cos(slope)
    ea = np.where(np.isnan(traj.length_a), 0.0, (traj.free_length_a - traj.length_a) ** 2)
    eb = np.where(np.isnan(traj.length_b), 0.0, (traj.free_length_b - traj.length_b) ** 2)
    return 0.5 * model.mass * v2 + model.mass * model.gravity * height + 0.5 * model.stiffness * (ea + eb)
