"""What the estimator returns: an estimate per step (:class:`IntentEstimate`) and its state for diagnostics
(:class:`EstimatorStatus`).

Both are in the wearer's units (m/s, rad, s), the slope positive uphill, and frozen: a caller may keep them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class IntentEstimate:
    """Estimated intent after a step: speed along the ground (m/s), slope (rad, + uphill)."""

    stamp: float
    speed: float
    slope: float
    covariance: np.ndarray  # 2x2 over (speed, slope)
    confidence: float  # 0..1
    steps: int  # steps used since the last reset
    in_library: bool  # False: outside the library's range (clamped) or no library gait explains the step
    flags: tuple[str, ...]
    cadence: float = math.nan  # steps per minute of the matched gait (the family coordinate, a nuisance)
    family_member: float = (
        math.nan
    )  # the matched gait's member coordinate (index units; NaN without a family)
    step_time: float = math.nan  # s, step duration measured from the gait events (touchdown to touchdown)
    reduced_chi2: float = math.nan  # of the step's template match
    # the step's template match alone (m/s, rad; NaN: none, or on the library's edge): what the GRF, the gait
    # timing and the CoM velocity's fluctuation say before the filter fuses the mean CoM velocity
    template_speed: float = math.nan
    template_slope: float = math.nan
    velocity_bias: tuple[float, float] = (0.0, 0.0)  # estimated CoM velocity (vertical offset m/s, scale)
    # the templates' error sd measured online (speed m/s, slope rad): fusion/template_error.py
    template_error: tuple[float, float] = (math.nan, math.nan)
    # the CoM's horizontal scale against the GRF impulse: (mean, mean / se, identified), fusion/com_scale.py
    scale_evidence: tuple[float, float, bool] = (math.nan, math.nan, False)
    # the wearer's dimensionless leg stiffness k L/(m g) and its sd, found from the steps
    # (fusion/stiffness_fit.py; sd NaN where the library has one stiffness: the value is then that library's)
    stiffness: float = math.nan
    stiffness_sd: float = math.nan
    # an estimate about the step so far, made at a gait event within it (not followed by the actuation)
    provisional: bool = False
    # s: the latest instant the step's match describes (leg B's mid-stance ending the step; for a provisional
    # estimate at a touchdown, that touchdown); NaN where no step was matched. It lags the stamp by the time
    # the step's end took to be recognised
    observed_until: float = math.nan


@dataclass(frozen=True)
class EstimatorStatus:
    """State for diagnostics: ``waiting`` | ``tracking`` | ``locked`` | ``stale``."""

    state: str
    steps_seen: int
    rejected_samples: int
    resets: int
    last_problem: str
    dimensionless_stiffness: float
    library_dimensionless_stiffness: float
    cadence: float = math.nan  # steps per minute of the latest matched gait
    velocity_bias: tuple[float, float] = (0.0, 0.0)  # estimated CoM velocity (vertical offset m/s, scale)
    # with stiffness slices: dimensionless_stiffness is the estimate (sd beside it) and the slices' range
    stiffness_fitted: bool = False
    stiffness_sd: float = math.nan
    stiffness_range: tuple[float, float] = (math.nan, math.nan)
