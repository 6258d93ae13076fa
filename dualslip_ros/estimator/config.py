"""The estimator's settings, its results, the input streams it expects and the wearer/library stiffness check.

One home for what the node imports alongside
:class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator`:
``STREAMS`` (the three inputs, in the order the node counts them), :func:`with_com_source` (the CoM
velocity source's bias priors) and :func:`stiffness_mismatch` /
:func:`stiffness_message`, the check that the wearer's dimensionless stiffness ``k L / (m g)`` is close enough
to the library's for its gaits to be the wearer's (dynamic similarity, :mod:`dualslip_ros.estimator.scaling`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from dualslip_ros.errors import ParameterError

STREAMS: tuple[str, str, str] = ("com", "grf/left", "grf/right")
STIFFNESS_TOLERANCE = 0.25  # relative difference of k L/(m g) that is flagged (EstimatorConfig's default)


# The CoM-velocity bias priors may be zero: a drift-free CoM source (motion capture, a treadmill's belt speed)
# has no offset to estimate, and the states then stay at zero. tangent_sd 0 matches without the family's
# unsampled directions.
MAY_BE_ZERO = frozenset(
    {
        "bias_vertical_sd",
        "bias_scale_sd",
        "bias_vertical_walk",
        "bias_scale_walk",
        "tangent_sd",
        "stiffness_prior_sd",
    }
)


@dataclass(frozen=True)
class EstimatorConfig:
    """Tuning of the estimator (SI units; ``*_deg`` in degrees)."""

    contact_threshold: float = 60.0  # N, on the GRF component normal to the ground estimate
    stale_timeout: float = 0.25  # s without samples on a stream -> actuation withheld
    contact_hysteresis: float = 0.5  # contact ends below this fraction of contact_threshold
    debounce_samples: int = 3  # consecutive samples beyond a threshold that confirm a contact change
    backwards_reset: float = 0.5  # s; a stamp jump further back resets the estimator (looped bag)
    gap_reset: float = 1.0  # s of silence on a stream after which step segmentation restarts
    step_timeout: float = 2.0  # s without a completed step -> a flagged "no_steps" estimate
    max_step_time: float = 2.5  # s; longer event windows are not a step
    min_swing_time: float = 0.1  # s; a lift-off followed this soon by the same leg's touchdown is a GRF dip
    # a provisional estimate at leg B's mid-stance within each step: the whole step's match, before the step
    # has ended (doc/estimator.md, section 5)
    provisional: bool = True
    midstance_wait: float = 0.6  # single supports: how long after leg A's lift-off it is due (0.5: too soon)
    # and one at leg B's touchdown too, the step so far against the templates' prefix, published only where
    # it says a change of intent (beyond change_gate of the prediction, the prefix's error measured online on
    # the walker's steps): a large change is followed sooner, but a prefix cut by dropouts can say one
    # falsely (doc/estimator.md, section 5)
    provisional_touchdown: bool = False
    bins_per_phase: int = 10  # bins per gait phase in the step features
    grf_noise: float = 0.02  # GRF noise std assumed, fraction of body weight
    velocity_noise: float = 0.02  # CoM velocity noise std assumed, m/s
    event_time_noise: float = 0.004  # gait-event time jitter assumed, s
    model_error_scale: float = 1.0  # scales the library's interpolation-error estimate
    outlier_threshold: float = 3.0  # sigmas: a feature's residual beyond counts linearly (Huber), not squared
    # the intent's random walk at the start: the walker's own is measured online (fusion/intent_drift)
    process_speed: float = 0.03  # m/s per step: random-walk std of the intended speed
    process_slope_deg: float = 0.5  # deg per step: random-walk std of the slope
    change_gate: float = 16.0  # squared Mahalanobis distance that is a change of intent
    jump_speed_sd: float = (
        0.05  # m/s: uncertainty added to the match of the step that holds a change of intent
    )
    jump_slope_deg: float = 1.0  # deg: the same for the slope
    speed_floor: float = 0.004  # m/s, floor on the per-step measurement std
    # m/s: the templates' per-walk error at chi2/dof near 1 (rms over the 24 training walks with an unbiased
    # CoM that they fit, 19 of them family walks spread over the range; measured by
    # python -m dualslip_ros.tools.accuracy.calibration with the family's directions fitted; single
    # members gave 0.030 m/s and 0.64 deg, and the 8 training walks of earlier versions 0.020 and 0.22;
    # 0.011 m/s before the family fit extrapolated beyond the last feasible member, which moves the
    # stiffness +25 % walk's speed from 0.049 to 0.082 m/s; 0.0174 m/s and 0.080 deg before the stiffness
    # slices, whose fit takes the templates' stiffness error off the mismatch and wearer walks and puts a
    # stiffness biased by a lagged GRF on the sensor walks: 0.0619 m/s on sensor_grf_lag_a; 0.0153 m/s and
    # 0.104 deg before the family's short side, -36 % of the step time: 0.0038 on sensor_grf_lag_a, and
    # human_incline is fitted at reduced chi2 1.9 now, so counted: 0.062 m/s, 0.39 deg)
    model_error_speed: float = 0.0118
    model_error_slope_deg: float = 0.100  # deg: the same for the slope
    model_error_memory: float = 10.0  # steps: correlation time of the templates' error
    # kappa of the misfit term kappa J^-1 (chi2 - dof): 30 against 1, 4, 10 and 100 on the training split
    # (mean slope RMSE 0.143 against 0.174, 0.151, 0.145 and 0.143 deg; human_incline 0.045 against 0.35);
    # since the search holds every member, 10, 30 and 100 give 0.096, 0.095 and 0.094 deg over its 9 walks
    # with an unbiased CoM
    model_error_misfit: float = 30.0
    # member spacings: least sd of the family coordinate in the marginal match and the member offset's prior
    # sd in the family fit, chosen on the training split: 0.3, 0.6 and 1 give a mean slope RMSE over its 22
    # walks with an unbiased CoM of 0.056, 0.055 and 0.055 deg with the family's directions fitted (0.183,
    # 0.188 and 0.176 deg with single members)
    member_sd: float = 1.0
    # scaled parameter units: prior sd of the gait family's two directions the library does not sample, fitted
    # in every step's match where the library has their tangents (matching/family_fit.py; 0: not
    # fitted);
    # 0.3, 1 and 3 give 0.069, 0.055 and 0.072 deg over the same 22 training walks
    tangent_sd: float = 1.0
    slope_floor_deg: float = 0.08  # deg, floor on the per-step measurement std
    fit_tolerance: float = 4.0  # reduced chi2 above 1 + this: the walk is unlike the library (a flag)
    reject_fit: float = 400.0  # reduced chi2 above this: no gait explains the step, no actuation follows it
    kinematic_noise: float = 0.002  # m/s: error of a step's mean CoM velocity beyond the sensor noise
    kinematic_gate: float = 25.0  # squared Mahalanobis distance beyond which a step's mean velocity is unused
    bias_vertical_sd: float = 0.02  # m/s: first sd of the vertical CoM velocity offset
    # first sd of the relative horizontal CoM velocity scale error: 0.02 against 0.05 and 0.01 on the
    # evaluation set's training split (mean speed RMSE 0.0051 against 0.0086 and 0.0044 m/s, max 0.015
    # against 0.035 and 0.024; slope and coverage alike).
    bias_scale_sd: float = 0.02
    bias_vertical_walk: float = 0.0003  # m/s per step: random walk of the vertical offset
    # the horizontal scale is identified (and corrected) when its evidence over steps exceeds this many
    # standard errors (fusion/com_scale.py): at most 2.3 on the evaluation set's walks without a scale error
    scale_z: float = 4.0
    scale_min_steps: int = 4  # steps of evidence before the scale can be identified
    bias_scale_walk: float = 0.0003  # per step: random walk of the scale error
    lock_steps: int = 3  # steps before the actuation may follow the estimate
    settle_speed_sd: float = 0.08  # m/s: the actuation follows only an estimate this sure of the speed
    # m/s: ... and of the slope, as the speed times its sd (``v sd_theta``: the uncertain part of the rate
    # ``v sin theta`` at which the matched gait lifts the body, see assessment): 1.25 times the CoM offset's
    # prior sd, 1.43 deg at 1 m/s, 0.9 deg at 1.6 m/s. On the evaluation set the estimator's largest is
    # 0.021 m/s; the templates alone (accuracy's grf_only) 0.026-0.30 m/s where they are 3-15 deg off.
    settle_vertical_sd: float = 0.025
    stiffness_tolerance: float = (
        STIFFNESS_TOLERANCE  # relative difference of k L/(m g) to the library's, flagged
    )
    # relative sd of the told leg stiffness as a prior of the wearer's k L/(m g) (fusion/stiffness_fit.py); 0:
    # not told (the node's leg_stiffness unset), the steps alone find it
    stiffness_prior_sd: float = 0.0
    stiffness_memory: float = 20.0  # steps of evidence the stiffness estimate keeps (it varies slowly)
    max_force_bw: float = 10.0  # GRF components above this many body weights are rejected
    max_pull_bw: float = 0.5  # GRF normal components below minus this many body weights are rejected
    max_velocity: float = 15.0  # m/s; faster CoM samples are rejected
    max_position: float = 1.0e5  # m; CoM positions further out are rejected
    max_position_jump: float = 0.5  # m; a CoM position this far from the previous one moved on is rejected
    buffer_samples: int = 16384  # samples kept per stream

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("bool", bool):  # a switch
                if not isinstance(v, bool):
                    raise ParameterError(f"EstimatorConfig.{f.name} must be True or False, got {v!r}")
                continue
            zero_ok = f.name in MAY_BE_ZERO
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v < 0
                or (v == 0 and not zero_ok)
            ):
                what = "non-negative" if zero_ok else "positive"
                raise ParameterError(f"EstimatorConfig.{f.name} must be a {what} finite number, got {v!r}")
        if self.contact_hysteresis >= 1.0:
            raise ParameterError("EstimatorConfig.contact_hysteresis must be below 1")
        if self.buffer_samples < 256:
            raise ParameterError("EstimatorConfig.buffer_samples must be at least 256")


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


COM_SOURCES: dict[str, tuple[float, float]] = {
    "motion_capture": (0.0, 0.0),
    "imu": (0.02, 0.02),
    "odometry": (0.0, 0.02),
}
"""What each kind of CoM velocity source may be off by: ``(vertical offset sd m/s, horizontal scale sd)``.
Motion capture (or a treadmill's belt speed with a marker height) is drift-free; an IMU-integrated
estimate drifts in height (offset) and takes its horizontal speed from a stride model or a calibrated
filter (scale); leg or wheel odometry is scaled horizontally and follows the ground in height."""
DEFAULT_COM_SOURCE = "imu"  # the widest: costs a drift-free source nothing in the estimate (see the README)


def com_source_priors(
    source: str, offset_sd: float | None = None, scale_sd: float | None = None
) -> tuple[float, float]:
    """``(offset_sd, scale_sd)`` of the preset ``source`` (:data:`COM_SOURCES`), either overridden where
    given; raises ParameterError naming the presets for an unknown one."""
    if source not in COM_SOURCES:
        raise ParameterError(f"com_source {source!r} is not one of {', '.join(COM_SOURCES)}")
    preset = COM_SOURCES[source]
    return (
        preset[0] if offset_sd is None else float(offset_sd),
        preset[1] if scale_sd is None else float(scale_sd),
    )


def with_com_source(config: EstimatorConfig, offset_sd: float, scale_sd: float) -> EstimatorConfig:
    """``config`` for a CoM velocity source whose vertical offset (m/s) and horizontal scale error have the
    first standard deviations ``offset_sd`` and ``scale_sd`` (the node's ``com_offset_sd``, ``com_scale_sd``).
    A zero holds that bias state at zero: no prior and no random walk (a drift-free source does not drift
    either)."""
    return replace(
        config,
        bias_vertical_sd=offset_sd,
        bias_scale_sd=scale_sd,
        bias_vertical_walk=config.bias_vertical_walk if offset_sd > 0.0 else 0.0,
        bias_scale_walk=config.bias_scale_walk if scale_sd > 0.0 else 0.0,
    )


def stiffness_mismatch(
    wearer_stiffness: float, library_stiffness: float, tolerance: float = STIFFNESS_TOLERANCE
) -> bool:
    """Whether the wearer's dimensionless stiffness differs from the library's by more than ``tolerance``
    (relative); False when the library's is not a positive number (nothing to compare with)."""
    if not library_stiffness > 0.0:
        return False
    return abs(wearer_stiffness / library_stiffness - 1.0) > tolerance


def stiffness_message(wearer_stiffness: float, library_stiffness: float) -> str:
    """The warning for :func:`stiffness_mismatch`."""
    return (
        f"wearer's dimensionless stiffness k L/(m g) = {wearer_stiffness:.3g} is far from the library's "
        f"{library_stiffness:.3g}: the library's gaits may not be the wearer's"
    )
