"""The estimator's configuration: :class:`EstimatorConfig`, every tunable with its unit and why its value.

One frozen dataclass, validated on construction (every number finite and positive, the few that may be zero
listed in :data:`MAY_BE_ZERO`), in SI units and the wearer's frame; ``*_deg`` in degrees. The parts do not
read it field by field where units matter: :mod:`.part_settings` makes each part's settings from it in
library units, in one place.

Each field's comment says what it is and why its value: a measured figure (with what measured it), a
distribution's quantile, a sensor's specification, or the design bound it stands for. The figures from the
evaluation set are ``accuracy``'s (doc/accuracy.md); the templates' model error is measured by
``python -m dualslip_ros.tools.accuracy.calibration``.

For the node and the tools, which import them from here, the CoM-source presets (:mod:`.com_sources`) and
the stiffness check (:mod:`.stiffness_check`) are importable from this module too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.com_sources import (
    COM_SOURCES,
    DEFAULT_COM_SOURCE,
    com_source_priors,
    with_com_source,
)
from dualslip_ros.estimator.stiffness_check import STIFFNESS_TOLERANCE, stiffness_message, stiffness_mismatch

__all__ = [
    "COM_SOURCES",
    "DEFAULT_COM_SOURCE",
    "MAY_BE_ZERO",
    "STIFFNESS_TOLERANCE",
    "EstimatorConfig",
    "com_source_priors",
    "stiffness_message",
    "stiffness_mismatch",
    "with_com_source",
]

# The fields that may be zero: a drift-free CoM source (motion capture, a treadmill's belt speed) has no
# offset or scale to allow for, and its bias states then stay at zero; tangent_sd 0 matches without the
# family's unsampled directions; stiffness_prior_sd 0: no told stiffness.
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
    """Tuning of the estimator (SI units; ``*_deg`` in degrees). See the module docstring."""

    # ---- gait events (segmentation) ----
    # N, on the GRF component normal to the ground estimate: 3.8 sigma of the GRF noise the estimator assumes
    # (grf_noise 2 % BW, 15.7 N at 80 kg), so a swing's noise crosses it with probability 7e-5 per sample,
    # and three samples in a row (debounce_samples) practically never; a stance carries about one body weight
    contact_threshold: float = 60.0
    # s without samples on a stream -> actuation withheld: at most about half a step on a stopped stream (the
    # evaluation set's steps last 0.40-0.61 s, touchdown to touchdown), and 12 lost samples at the slowest
    # rate handled (50 Hz), which 20 % random dropouts leave with probability 0.2^12 = 4e-9
    stale_timeout: float = 0.25
    # contact ends below this fraction of contact_threshold (30 N: 1.9 sigma of the assumed noise above the
    # swing's zero): a force hovering at the threshold does not chatter
    contact_hysteresis: float = 0.5
    # consecutive samples beyond a threshold that confirm a contact change: one noise sample at 3.8 sigma
    # (7e-5) cannot; the event is stamped at the run's first crossing, so only the detection waits for it
    debounce_samples: int = 3
    # s; a stamp jump further back resets the estimator (a looped bag, a restarted source): far beyond any
    # reordering in transport (milliseconds) and shorter than a step, so no step mixes two runs
    backwards_reset: float = 0.5
    # s of silence on a stream after which step segmentation restarts: about two steps (0.40-0.61 s each),
    # so the events on either side of it are not one walk's
    gap_reset: float = 1.0
    # s without a completed step -> a flagged "no_steps" estimate: three of the library's longest steps
    # (0.645 s, its slowest gait's step time)
    step_timeout: float = 2.0
    # s; longer event windows are not a step: a step's window (leg B's lift-off before it to leg A's next
    # touchdown) spans at most 1.21 s of the library's gaits (its slowest member), so 2.5 s is twice that
    max_step_time: float = 2.5
    # s; a lift-off followed this soon by the same leg's touchdown is a dip of the force in mid-stance: under
    # half the shortest swing of the library's default gaits (0.233 s; the family's -36 % member swings for
    # 0.093 s at its fastest cell)
    min_swing_time: float = 0.1
    # ---- provisional estimates (doc/estimator.md, section 5) ----
    # a provisional estimate at leg B's mid-stance within each step: the whole step's match, before the step
    # has ended
    provisional: bool = True
    # single supports: how long after leg A's lift-off the mid-stance's provisional estimate is due, as a
    # fraction of single support A's duration. Chosen on the training split: 0.6 takes a change 1.04-1.14
    # steps after it, 0.7 1.12-1.22; at 0.5 leg B's mid-stance had not always passed
    midstance_wait: float = 0.6
    # and one at leg B's touchdown too, the step so far against the templates' prefix, published only where
    # it says a change of intent (beyond change_gate of the prediction, the prefix's error measured online on
    # the walker's steps): off, as it said a false change on one of the 47 steady walks (a prefix cut by
    # dropouts) for one transition taken sooner
    provisional_touchdown: bool = False
    # ---- the templates (matching) ----
    # bins per gait phase in the step features: the shipped family tangents are computed for 10 bins (the
    # family fit needs the library's tangents of the same bins)
    bins_per_phase: int = 10
    # GRF noise std assumed, fraction of body weight: the noise the shipped bags are synthesised with (2 % BW,
    # Makefile `bags`), twice the evaluation set's (1 % BW)
    grf_noise: float = 0.02
    # CoM velocity noise std assumed, m/s: the shipped bags' 0.02 m/s, twice the evaluation set's 0.01
    velocity_noise: float = 0.02
    # gait-event time jitter assumed, s: one sample interval of a 250 Hz GRF stream, a bound on the
    # interpolated threshold crossing's error (not measured)
    event_time_noise: float = 0.004
    # scales the library's interpolation-error estimate (second differences over the grid, template_grid):
    # 1, the estimate as it is; the templates' error beyond it is model_error_* below, measured
    model_error_scale: float = 1.0
    # sigmas: a feature's residual beyond counts linearly (Huber), not squared. At 3 sigma a Gaussian
    # feature is beyond with probability 0.27 %, so clean steps are plain least squares; the heel-strike
    # walks (+0.5 BW for 25 ms at every touchdown, +-4 deg) went from 1.12 / 0.56 deg of slope RMSE without
    # it to 0.20 / 0.18 deg, speed 0.020 to 0.003 m/s
    outlier_threshold: float = 3.0
    # ---- the filter (fusion) ----
    # the intent's random walk at the start, m/s and deg per step: wide on purpose (about a hundred times the
    # drift the evaluation set's steady walks show), so the first steps follow the walker; its own drift,
    # measured online (fusion/intent_drift), needs four steps of one leg's history and replaces it a few
    # steps later
    process_speed: float = 0.03
    process_slope_deg: float = 0.5
    # squared Mahalanobis distance of the template innovation that is a change of intent: on a 2-dof chi2
    # P(chi2_2 > 16) = exp(-8) = 3.4e-4, the false-alarm rate per step of a steady walk whose innovations
    # are as the filter says (one in about 3000 steps)
    change_gate: float = 16.0
    # m/s and deg: added to the match's covariance when the intent restarts from the step that holds a
    # change (that step is half of each gait, matched as neither): small against the changes it follows, a
    # third or less of the smallest of the evaluation set's transitions (3.1 deg, 0.27 m/s)
    jump_speed_sd: float = 0.05
    jump_slope_deg: float = 1.0
    # m/s, floor on the per-step template measurement's std: just below the match's own scatter per step on
    # the model's walks, 0.005 m/s (test_intent_filter's SD_T), so no step claims to be surer than that
    speed_floor: float = 0.004
    # m/s: the templates' per-walk error at chi2/dof near 1, rms over the 24 training walks with an unbiased
    # CoM that they fit (19 family walks spread over the range, 2 mismatch, 3 sensor walks), measured by
    # `python -m dualslip_ros.tools.accuracy.calibration` (the family's directions and the stiffness slices
    # fitted, as the estimator runs); its deg twin below
    model_error_speed: float = 0.0118
    model_error_slope_deg: float = 0.100  # deg: the same for the slope
    # steps: the templates' error's correlation time, and the memory of every online measure of the step
    # path (template error, kinematic scatter, intent drift, legs' asymmetry): about the steps a walk holds
    # one condition for (8-14 on the evaluation set's walks that change), as a new gait is a new error
    model_error_memory: float = 10.0
    # kappa of the misfit term kappa J^-1 (chi2 - dof): chosen on the training split, where 1, 4, 10, 30 and
    # 100 gave a mean slope RMSE of 0.174, 0.151, 0.145, 0.143 and 0.143 deg (human_incline 0.35 deg at 1,
    # 0.045 at 30); with every member searched 10, 30 and 100 give 0.096, 0.095 and 0.094 deg over its 9
    # walks with an unbiased CoM
    model_error_misfit: float = 30.0
    # member spacings: least sd of the family coordinate in the single-member match and the member offset's
    # prior sd in the family fit, chosen on the training split: 0.3, 0.6 and 1 give a mean slope RMSE over
    # its 22 walks with an unbiased CoM of 0.056, 0.055 and 0.055 deg with the family's directions fitted
    member_sd: float = 1.0
    # scaled parameter units: prior sd of the gait family's two directions the library does not sample,
    # fitted in every step's match where the library has their tangents (matching/family_fit.py; 0: not
    # fitted); 0.3, 1 and 3 give 0.069, 0.055 and 0.072 deg over the same 22 training walks
    tangent_sd: float = 1.0
    # deg, floor on the per-step template measurement's std: below the match's own scatter per step, 0.1 deg
    # on the model's walks (test_intent_filter's SD_T), 0.04-0.15 deg on the library's own gaits with 2 % BW
    # GRF and 0.02 m/s of noise (doc/estimator.md, section 4)
    slope_floor_deg: float = 0.08
    # reduced chi2 above 1 + this flags the walk as unlike the library: 5 is above the 99.9 % quantile of the
    # evaluation set's steps (5.09 over its 55 walks; the steps beyond are on the 5 % BW GRF-noise walks)
    fit_tolerance: float = 4.0
    # reduced chi2 above this: no gait explains the step, no actuation follows it. Far beyond every walk
    # measured: the evaluation set's largest is 8.4 (10.8 for the offset-free templates), the shipped bags'
    # 14.2 (the noisy dropouts walk); a fit that bad is no walk of the model
    reject_fit: float = 400.0
    # m/s: error of a step's mean CoM velocity beyond the sensor noise, 0.1 deg of slope at 1.2 m/s: a start
    # of the kinematics' noise model, which the walker's own step-to-step scatter replaces
    # (fusion/template_error.KinematicScatter, the model worth 0.1 of a step)
    kinematic_noise: float = 0.002
    # squared Mahalanobis distance beyond which a step's mean velocity is no measurement of the intent (a
    # stumble, a turn) unless it is a change the templates missed: P(chi2_2 > 25) = exp(-12.5) = 3.7e-6 per
    # step of a steady walk, so the model-free kinematics are refused only where they are wrong
    kinematic_gate: float = 25.0
    # ---- the CoM velocity's biases (the com_source presets set the two sds) ----
    # m/s: first sd of the vertical CoM velocity offset: the imu preset's (com_sources), an IMU-integrated
    # CoM's height drift of 0.02 m/s
    bias_vertical_sd: float = 0.02
    # first sd of the relative horizontal CoM velocity scale error: 0.02 against 0.05 and 0.01 on the
    # evaluation set's training split (mean speed RMSE 0.0051 against 0.0086 and 0.0044 m/s, max 0.015
    # against 0.035 and 0.024; slope and coverage alike)
    bias_scale_sd: float = 0.02
    # m/s per step: random walk of the vertical offset: 1.5 % of its prior sd per step, so the walk adds the
    # prior's variance only over (0.02 / 0.0003)^2 = 4400 steps: a slow drift, not a change
    bias_vertical_walk: float = 0.0003
    # the horizontal scale is identified (and corrected) when its evidence over steps exceeds this many
    # standard errors (fusion/com_scale.py): two-sided 6e-5 of a normal; on the evaluation set's walks
    # without a scale error the test statistic reached at most 0.69 of its critical value
    scale_z: float = 4.0
    # steps of evidence before the scale can be identified: fewer leave the per-step variance mostly the
    # prior's (com_scale.PRIOR_STEPS, 4 steps' worth); the +4 % odometry walks are identified at this 4th
    # step (3.8 % and 3.6 %)
    scale_min_steps: int = 4
    # per step: random walk of the scale error, as the vertical offset's (1.5 % of its prior sd)
    bias_scale_walk: float = 0.0003
    # ---- when the actuation follows (assessment) ----
    # steps before the actuation may follow the estimate: the filter has then fused the mean velocity and
    # the templates of three steps, a stride and a half, both legs' steps among them
    lock_steps: int = 3
    # m/s: the actuation follows only an estimate this sure of the speed: from the third step on the
    # estimator's published speed sd is at most 0.030 m/s on the evaluation set (median 0.021), so a sd above
    # 0.08 m/s (13 % of the library's 1.0-1.6 m/s) is an estimate that has not settled
    settle_speed_sd: float = 0.08
    # m/s: ... and of the slope, as the speed times its sd (``v sd_theta``: the uncertain part of the rate
    # ``v sin theta`` at which the matched gait lifts the body, see assessment): 1.25 times the CoM offset's
    # prior sd, 1.43 deg at 1 m/s, 0.9 deg at 1.6 m/s. On the evaluation set the estimator's largest is
    # 0.021 m/s; the templates alone (accuracy's grf_only) 0.026-0.30 m/s where they are 3-15 deg off.
    settle_vertical_sd: float = 0.025
    # ---- the wearer's stiffness ----
    # relative difference of k L/(m g) to a single library's that is flagged (stiffness_check)
    stiffness_tolerance: float = STIFFNESS_TOLERANCE
    # relative sd of the told leg stiffness as a prior of the wearer's k L/(m g) (fusion/stiffness_fit.py); 0:
    # not told (the node's leg_stiffness unset), the steps alone find it
    stiffness_prior_sd: float = 0.0
    # steps of evidence the stiffness estimate keeps: twice the memory of the step path's other measures, as
    # a leg's stiffness does not change with the ground or the gait
    stiffness_memory: float = 20.0
    # ---- plausibility of the samples (input gate) ----
    # GRF components above this many body weights are rejected: the library's gaits load a leg with at most
    # 1.6 BW; 10 BW is no force a walker's leg carries
    max_force_bw: float = 10.0
    # GRF normal components below minus this many body weights are rejected: the ground only pushes, and
    # 0.5 BW is 25 sigma of the assumed GRF noise (grf_noise) below zero
    max_pull_bw: float = 0.5
    # m/s; faster CoM samples are rejected: beyond any human's top speed (about 12 m/s) and ten times the
    # library's fastest gait (1.6 m/s)
    max_velocity: float = 15.0
    # m; CoM positions further out (100 km) are rejected: no odometry frame of a walk reaches this far
    max_position: float = 1.0e5
    # m; a CoM position this far from where the previous one and the two velocities put it is rejected (a
    # glitch, unless the next sample agrees with it: a restarted source). A walker's CoM lies millimetres
    # from that prediction; 0.5 m is more than a whole sample's move at max_velocity and 50 Hz (0.3 m)
    max_position_jump: float = 0.5
    # samples kept per stream: 16 s at 1 kHz (82 s at 200 Hz), beyond step_timeout and any step's window
    buffer_samples: int = 16384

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
