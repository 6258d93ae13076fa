"""What determines a library's numbers: the grid, the wearer's model, the optimiser and the family grid.

Its hash (:attr:`BuildSpec.digest`) names the checkpoints, so a build resumes only from its own.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.library.family import relative_step_time_grid
from dualslip_ros.model.dual_slip import DualSlipModel
from dualslip_ros.model.optimiser import OptimiserSettings

DEFAULT_RELATIVE_STEP_TIME: tuple[float, ...] = tuple(float(v) for v in np.round(relative_step_time_grid(), 12))


@dataclass(frozen=True)
class BuildSpec:
    """Everything that determines a library's numbers.

    ``relative_step_time`` is the family grid ``r_k`` (fractions of the default gait's step
    duration, odd length, 0 in the middle); ``family_min_increment`` the smallest step in ``r``
    the family continuation halves down to.
    """

    speeds: tuple[float, ...]
    slopes_deg: tuple[float, ...]
    model: DualSlipModel = field(default_factory=DualSlipModel)
    settings: OptimiserSettings = field(default_factory=OptimiserSettings)
    min_increment_deg: float = 0.25 / 16
    relative_step_time: tuple[float, ...] = DEFAULT_RELATIVE_STEP_TIME
    family_min_increment: float = 0.01

    def __post_init__(self) -> None:
        if not self.speeds or not self.slopes_deg:
            raise ParameterError("a build needs at least one speed and one slope")
        if list(self.speeds) != sorted(set(self.speeds)) or list(self.slopes_deg) != sorted(set(self.slopes_deg)):
            raise ParameterError("speeds and slopes must be strictly increasing")
        r = self.relative_step_time
        if len(r) % 2 == 0 or r[len(r) // 2] != 0.0 or list(r) != sorted(set(r)):
            raise ParameterError("relative_step_time must be increasing, of odd length, with 0 in the middle")
        if not all(math.isfinite(v) and -0.5 < v < 0.5 for v in r):
            raise ParameterError("relative_step_time must lie in (-0.5, 0.5)")
        if not 0.0 < self.family_min_increment:
            raise ParameterError("family_min_increment must be positive")

    def as_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.as_json().encode()).hexdigest()[:16]

    @property
    def sweep_slopes(self) -> np.ndarray:
        """Grid slopes plus 0, where every continuation starts (rad)."""
        return np.radians(np.array(sorted(set(self.slopes_deg) | {0.0})))

    @property
    def wanted(self) -> np.ndarray:
        """Index into :attr:`sweep_slopes` of every grid slope."""
        sweep = self.sweep_slopes
        return np.array([int(np.argmin(np.abs(sweep - math.radians(s)))) for s in self.slopes_deg])

    @property
    def family_size(self) -> int:
        return len(self.relative_step_time)
