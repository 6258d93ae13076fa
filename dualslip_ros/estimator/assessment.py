"""The assessment of an estimate: its flags, the confidence, and what is published when no gait explains it.

Flags: ``outside_speed_range`` / ``outside_slope_range`` (the step's model-free kinematics beyond the library
by more than half a grid cell), ``unlike_library`` (reduced chi2 above ``1 + fit_tolerance``),
``kinematics_disagree`` (the estimate more than ``kinematic_*_tolerance`` from the step's mean CoM velocity),
``clamped`` (the estimate outside the feasible region by more than half a cell), ``stiffness_mismatch``.
Model-free kinematics: over a whole periodic step the CoM returns to its height above the ground, so its
mean velocity ``(vx, vz)`` lies along the ground: slope ``atan2(vz, |vx|)``, speed ``|v|``.

Confidence ``= fit * steps * precision`` with ``fit = 1 / (1 + max(0, chi2/dof - 1) / fit_tolerance)``,
``steps = min(1, n / lock_steps)``, ``precision = exp(-((sd_v / 0.05)^2 + (sd_theta / 1 deg)^2) / 2)``,
at most 0.2 when the estimate is not in the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig, IntentEstimate
from dualslip_ros.estimator.matching import spacing
from dualslip_ros.estimator.scaling import Similarity
from dualslip_ros.library.gait_library import GaitLibrary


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

    def __init__(self, lib: GaitLibrary, sim: Similarity, config: EstimatorConfig, stiffness_far: bool) -> None:
        self._lib = lib
        self._sim = sim
        self._cfg = config
        self._stiffness_far = stiffness_far
        self.half_cell = (0.5 * spacing(lib.speeds), 0.5 * spacing(lib.slopes))

    def kinematics(self, mean_velocity: np.ndarray) -> tuple[float, float]:
        """Model-free speed (library units, negative when walking backwards) and slope (rad)."""
        vx, vz = float(mean_velocity[0]), float(mean_velocity[1])
        v = math.hypot(vx, vz)
        if v < 0.1 * self._sim.speed:  # hardly moving: the direction is noise, call it level
            return v / self._sim.speed, 0.0
        return (v if vx > 0 else -v) / self._sim.speed, math.atan2(vz, abs(vx))

    def range_flags(self, kin_speed: float, kin_slope: float, flags: list[str]) -> None:
        lo, hi = self._lib.speed_range
        if not (lo - self.half_cell[0] <= kin_speed <= hi + self.half_cell[0]):
            flags.append("outside_speed_range")
        s_lo, s_hi = self._lib.slope_range(kin_speed)
        if not (s_lo - self.half_cell[1] <= kin_slope <= s_hi + self.half_cell[1]):
            flags.append("outside_slope_range")

    def step(self, mean: np.ndarray, cov: np.ndarray, red: float, steps: int, mean_velocity: np.ndarray) -> Verdict:
        """The verdict on the filtered intent ``mean`` (cov) after a step of reduced chi2 ``red``."""
        cfg = self._cfg
        flags: list[str] = []
        kin_speed, kin_slope = self.kinematics(mean_velocity)
        self.range_flags(kin_speed, kin_slope, flags)
        if red > 1.0 + cfg.fit_tolerance:
            flags.append("unlike_library")
        speed, slope, clamped = self._lib.clamp(float(mean[0]), float(mean[1]))
        if abs(kin_speed - speed) * self._sim.speed > cfg.kinematic_speed_tolerance or abs(
            kin_slope - slope
        ) > math.radians(cfg.kinematic_slope_tolerance_deg):
            flags.append("kinematics_disagree")
        half = self.half_cell
        if clamped and (abs(speed - mean[0]) > half[0] or abs(slope - mean[1]) > half[1]):
            flags.append("clamped")
        in_library = not flags
        cov = cov.copy()
        if not in_library:
            # No library gait explains the step: report the model-free kinematics clamped into the
            # library's region, with a covariance that covers both them and the best match.
            k_speed, k_slope, _ = self._lib.clamp(kin_speed, kin_slope)
            spread = np.array([
                max(abs(kin_speed - k_speed), abs(speed - k_speed)) ** 2 + half[0] ** 2,
                max(abs(kin_slope - k_slope), abs(slope - k_slope)) ** 2 + half[1] ** 2,
            ])
            cov = cov + np.diag(spread)
            speed, slope = k_speed, k_slope
        if self._stiffness_far:
            flags.append("stiffness_mismatch")
        conf = self.confidence(red, cov, in_library, steps)
        settled = in_library and conf >= cfg.lock_confidence and steps >= cfg.lock_steps
        return Verdict(speed, slope, cov, conf, in_library, tuple(flags), settled)

    def non_walk(self, flag: str, mean_velocity: np.ndarray) -> Verdict:
        """A flagged, clamped, zero-confidence verdict for an interval that is not a walking step."""
        kin_speed, kin_slope = self.kinematics(mean_velocity)
        flags = [flag]
        self.range_flags(kin_speed, kin_slope, flags)
        speed, slope, _ = self._lib.clamp(kin_speed, kin_slope)
        lo, hi = self._lib.speed_range
        cov = np.diag([(kin_speed - speed) ** 2 + (0.5 * (hi - lo)) ** 2, (kin_slope - slope) ** 2 + math.radians(5) ** 2])
        if self._stiffness_far:
            flags.append("stiffness_mismatch")
        return Verdict(speed, slope, cov, 0.0, False, tuple(flags), False)

    def confidence(self, red: float, cov: np.ndarray, in_library: bool, steps: int) -> float:
        cfg = self._cfg
        fit = 1.0 / (1.0 + max(0.0, red - 1.0) / cfg.fit_tolerance)
        count = min(1.0, steps / cfg.lock_steps)
        sd_speed = math.sqrt(max(cov[0, 0], 0.0)) * self._sim.speed
        sd_slope = math.sqrt(max(cov[1, 1], 0.0))
        precision = math.exp(-0.5 * ((sd_speed / 0.05) ** 2 + (sd_slope / math.radians(1.0)) ** 2))
        conf = fit * count * precision
        if not in_library:
            conf = min(conf, 0.2)
        return float(min(max(conf, 0.0), 1.0)) if math.isfinite(conf) else 0.0

    def publish(self, stamp: float, verdict: Verdict, steps: int) -> IntentEstimate:
        """The verdict as an estimate in the wearer's units."""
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
        )

