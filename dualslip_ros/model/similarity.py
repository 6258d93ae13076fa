"""Dimensionless scaling between the wearer and the gait library (dynamic similarity of the SLIP).

With lengths measured in leg lengths ``L``, time in ``sqrt(L / g)`` and forces in ``m g``, the
dual-SLIP equations (Eqs 1-13) depend on one number only, the dimensionless stiffness
``k~ = k L / (m g)``. Two walkers with the same ``k~`` walk the same dimensionless gaits, so a
library built for (80 kg, 1 m, 20 kN/m) serves any wearer with ``k~`` = 20000 / (80 * 9.81) = 25.5:
speeds scale with ``sqrt(g L)``, times with ``sqrt(L / g)``, lengths with ``L`` and slopes not at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from dualslip_ros.errors import ParameterError


@dataclass(frozen=True)
class WearerScaling:
    """The wearer: body mass (kg), leg length (m), leg stiffness (N/m), gravity (m/s^2)."""

    body_mass: float = 80.0
    leg_length: float = 1.0
    leg_stiffness: float = 20000.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"WearerScaling.{f.name} must be a positive finite number, got {v!r}")

    @property
    def weight(self) -> float:
        """Body weight ``m g`` (N): the force unit."""
        return self.body_mass * self.gravity

    @property
    def speed_unit(self) -> float:
        """``sqrt(g L)`` (m/s): the velocity unit (Froude scaling)."""
        return math.sqrt(self.gravity * self.leg_length)

    @property
    def time_unit(self) -> float:
        """``sqrt(L / g)`` (s): the time unit."""
        return math.sqrt(self.leg_length / self.gravity)

    @property
    def dimensionless_stiffness(self) -> float:
        """``k L / (m g)``."""
        return self.leg_stiffness * self.leg_length / self.weight


@dataclass(frozen=True)
class Similarity:
    """Factors that carry a library quantity over to the wearer (multiply library values by them)."""

    length: float
    time: float
    speed: float
    force: float

    @classmethod
    def between(cls, wearer: WearerScaling, mass: float, length: float, gravity: float) -> Similarity:
        """Factors from a library built with ``mass``, ``length`` and ``gravity`` to ``wearer``."""
        lib_time = math.sqrt(length / gravity)
        lib_speed = math.sqrt(gravity * length)
        return cls(
            length=wearer.leg_length / length,
            time=wearer.time_unit / lib_time,
            speed=wearer.speed_unit / lib_speed,
            force=wearer.weight / (mass * gravity),
        )

    @property
    def rate(self) -> float:
        """Factor for a length rate (m/s), e.g. the paper's beta."""
        return self.length / self.time
