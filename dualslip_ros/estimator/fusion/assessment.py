"""The assessment of an estimate: its flags, the confidence, and what is published when no gait explains it.

Flags: ``outside_speed_range`` / ``outside_slope_range`` (the estimate, or the model-free kinematics of an
interval that is not a step or of a step whose mean velocity the filter refused, beyond the library by more
than half a grid cell), ``unlike_library`` (reduced chi2 above ``1 + fit_tolerance``: a flag, the
estimate is still the fused one), ``kinematics_disagree`` (the step's mean CoM velocity failed the filter's
gate and was not used), ``clamped`` (the estimate outside the feasible region by more than half a cell),
``stiffness_mismatch``. ``in_library`` is False outside the range and when the fit is worse than
``reject_fit`` (far worse than any walk of the evaluation set).

The actuation may follow (``settled``) an in-library estimate after ``lock_steps`` steps, and only when it is
sure enough: its speed sd below ``settle_speed_sd`` and ``v sd_theta`` below ``settle_vertical_sd`` (m/s).
Which gait it follows after a step, above all on a change of intent, is :mod:`..actuation.transition`'s.
The slope's bound is on ``v sd_theta`` because the matched gait lifts the body at ``v sin theta``: a slope
error costs ``m g v d_theta`` of mechanical power, and a CoM velocity offset ``b_z`` (which no number of steps
removes, see the filter) is ``b_z / v`` of slope, so a bound in degrees would hold a slow or small walker to a
CoM source better than a fast one's.
Model-free kinematics: over a whole periodic step the CoM returns to its height above the ground, so its
mean velocity ``(vx, vz)`` lies along the ground: speed and slope by
:func:`~dualslip_ros.model.ground_frame.speed_and_slope`, the speed negative when ``vx`` is.

Confidence ``= fit * steps * precision`` with ``fit = 1 / (1 + max(0, chi2/dof - 1) / fit_tolerance)``,
``steps = min(1, n / lock_steps)``, ``precision = exp(-((sd_v / 0.05)^2 + (sd_theta / 1 deg)^2) / 2)``,
at most 0.2 when the estimate is not in the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.grid import spacing
from dualslip_ros.model.ground_frame import speed_and_slope
from dualslip_ros.model.similarity import Similarity

# library m/s: below this mean speed an interval is standing, its velocity's direction noise (the assumed
# 0.02 m/s of velocity noise is 11 deg at 0.1 m/s), and the slope is called level: a tenth of the library's
# slowest gait
STANDING_SPEED = 0.1
# The confidence's precision term falls to exp(-1/2) at these sds (m/s, deg), the size of the widening a
# change of intent gets (EstimatorConfig.jump_speed_sd, jump_slope_deg); an estimate outside the library is
# worth at most OUTSIDE_CONFIDENCE (it is clamped, the actuation withheld)
CONFIDENCE_SPEED_SD = 0.05
CONFIDENCE_SLOPE_SD_DEG = 1.0
OUTSIDE_CONFIDENCE = 0.2


@dataclass(frozen=True)
class Verdict:
    """What is published for a step (library units) and whether the actuation may follow it."""

    speed: float
    slope: float
    covariance: np.ndarray
    confidence: float
    in_library: bool
    flags: tuple[str, ...]
    settled: bool  # locked: the actuation may follow this estimate


class Assessment:
    """Flags and confidence of estimates against one library (see the module docstring)."""

    def __init__(
        self, lib: GaitLibrary, sim: Similarity, config: EstimatorConfig, *, stiffness_far: bool
    ) -> None:
        self._lib = lib
        self._sim = sim
        self._cfg = config
        # the wearer's stiffness flag: told far from a single library's, or estimated outside the slices'
        self.stiffness_flag = "stiffness_mismatch" if stiffness_far else ""
        self.half_cell = (0.5 * spacing(lib.speeds), 0.5 * spacing(lib.slopes))

    def kinematics(self, mean_velocity: np.ndarray) -> tuple[float, float]:
        """Model-free speed (library units, negative when walking backwards) and slope (rad)."""
        vx = float(mean_velocity[0])
        v, slope = speed_and_slope(vx, float(mean_velocity[1]))
        if v < STANDING_SPEED * self._sim.speed:  # hardly moving: the direction is noise, call it level
            return v / self._sim.speed, 0.0
        signed = v if vx > 0 else -v  # walking backwards: a negative speed, outside the library's range
        return signed / self._sim.speed, slope

    def range_flags(self, kin_speed: float, kin_slope: float, flags: list[str]) -> None:
        lo, hi = self._lib.speed_range
        if not (lo - self.half_cell[0] <= kin_speed <= hi + self.half_cell[0]):
            flags.append("outside_speed_range")
        s_lo, s_hi = self._lib.slope_range(kin_speed)
        if not (s_lo - self.half_cell[1] <= kin_slope <= s_hi + self.half_cell[1]):
            flags.append("outside_slope_range")

    def step(
        self,
        mean: np.ndarray,
        cov: np.ndarray,
        red: float,
        steps: int,
        mean_velocity: np.ndarray,
        kinematics_used: bool,
    ) -> Verdict:
        """The verdict on the filtered intent ``mean`` (cov) after a step of reduced chi2 ``red``, whose mean
        CoM velocity (world, m/s) entered the update or not."""
        cfg = self._cfg
        flags: list[str] = []
        self.range_flags(float(mean[0]), float(mean[1]), flags)
        if not kinematics_used:  # a mean velocity the filter could not use: is the walk itself out of range?
            self.range_flags(*self.kinematics(mean_velocity), flags)
            flags = list(dict.fromkeys(flags))
        if red > 1.0 + cfg.fit_tolerance:
            flags.append("unlike_library")
        if not kinematics_used:
            flags.append("kinematics_disagree")
        speed, slope, clamped = self._lib.clamp(float(mean[0]), float(mean[1]))
        half = self.half_cell
        if clamped and (abs(speed - mean[0]) > half[0] or abs(slope - mean[1]) > half[1]):
            flags.append("clamped")
        cov = cov.copy()
        if clamped:  # the clamped estimate's covariance covers the unclamped one
            cov = cov + np.diag([(speed - mean[0]) ** 2, (slope - mean[1]) ** 2])
        in_library = (
            not any(f.startswith("outside_") or f == "clamped" for f in flags) and red <= cfg.reject_fit
        )
        if self.stiffness_flag:
            flags.append(self.stiffness_flag)
        conf = self.confidence(red=red, cov=cov, in_library=in_library, steps=steps)
        sd_speed = math.sqrt(max(cov[0, 0], 0.0)) * self._sim.speed
        sd_vertical = math.sqrt(max(cov[1, 1], 0.0)) * abs(speed) * self._sim.speed
        settled = (
            in_library
            and steps >= cfg.lock_steps
            and sd_speed < cfg.settle_speed_sd
            and sd_vertical < cfg.settle_vertical_sd
        )
        return Verdict(
            speed=speed,
            slope=slope,
            covariance=cov,
            confidence=conf,
            in_library=in_library,
            flags=tuple(flags),
            settled=settled,
        )

    def non_walk(self, flag: str, mean_velocity: np.ndarray) -> Verdict:
        """A flagged, clamped, zero-confidence verdict for an interval that is not a walking step."""
        kin_speed, kin_slope = self.kinematics(mean_velocity)
        flags = [flag]
        self.range_flags(kin_speed, kin_slope, flags)
        speed, slope, _ = self._lib.clamp(kin_speed, kin_slope)
        lo, hi = self._lib.speed_range
        cov = np.diag(
            [
                (kin_speed - speed) ** 2 + (0.5 * (hi - lo)) ** 2,
                (kin_slope - slope) ** 2 + math.radians(5) ** 2,
            ]
        )
        if self.stiffness_flag:
            flags.append(self.stiffness_flag)
        return Verdict(
            speed=speed,
            slope=slope,
            covariance=cov,
            confidence=0.0,
            in_library=False,
            flags=tuple(flags),
            settled=False,
        )

    def confidence(self, red: float, cov: np.ndarray, in_library: bool, steps: int) -> float:
        cfg = self._cfg
        fit = 1.0 / (1.0 + max(0.0, red - 1.0) / cfg.fit_tolerance)
        count = min(1.0, steps / cfg.lock_steps)
        sd_speed = math.sqrt(max(cov[0, 0], 0.0)) * self._sim.speed
        sd_slope = math.sqrt(max(cov[1, 1], 0.0))
        precision = math.exp(
            -0.5
            * (
                (sd_speed / CONFIDENCE_SPEED_SD) ** 2
                + (sd_slope / math.radians(CONFIDENCE_SLOPE_SD_DEG)) ** 2
            )
        )
        conf = fit * count * precision
        if not in_library:
            conf = min(conf, OUTSIDE_CONFIDENCE)
        return float(min(max(conf, 0.0), 1.0)) if math.isfinite(conf) else 0.0

    def publish(self, stamp: float, verdict: Verdict, steps: int, **extra: object) -> IntentEstimate:
        """The verdict as an estimate in the wearer's units (``extra``: the estimate's diagnostic fields)."""
        g = np.diag([self._sim.speed, 1.0])
        c = g @ verdict.covariance @ g
        if not np.all(np.isfinite(c)):
            c = np.diag([1.0, 1.0])
        return IntentEstimate(
            stamp=float(stamp),
            speed=float(verdict.speed * self._sim.speed),
            slope=float(verdict.slope),
            covariance=0.5 * (c + c.T),
            confidence=verdict.confidence,
            steps=steps,
            in_library=verdict.in_library,
            flags=verdict.flags,
            **extra,  # type: ignore[arg-type]
        )
