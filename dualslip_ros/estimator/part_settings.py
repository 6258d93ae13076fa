"""What each part of the estimator is told, made from :class:`~.config.EstimatorConfig` in one place.

The configuration is in the wearer's units (m/s, degrees, N); the parts work in the library's (the
library's m/s, rad, body weights). This module holds the parts' settings as small frozen dataclasses and
the functions that make them from the configuration (and, where units need it, the wearer):

* :class:`NoiseModel` (:func:`noise_model`) - the sensor noise a step's features are weighed by;
* :class:`FamilyFitSettings` (:func:`family_fit_settings`) - the priors of the fit over the gait family
  (:mod:`.matching.family_fit`);
* :class:`BankSettings` (:func:`bank_settings`) - a template bank's thresholds, bins and robust weights
  (:mod:`.matching.template_bank`);
* :class:`FilterSettings` (:func:`filter_settings`) - the intent filter's random walks, floors, gates and
  priors (:mod:`.fusion.filter.intent_filter`).

Every part takes its settings object; none reads the configuration for a value this module converts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.model.similarity import Similarity, WearerScaling

# member spacings: least prior sd of the member offset in the family fit, so that a small member_sd (the
# single-member match's floor) does not pin the fit to one member: half a spacing, the offset a member
# picked by the grid search leaves at most
FAMILY_MEMBER_SD_FLOOR = 0.5


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise the likelihood assumes (white, per sample).

    Attributes
    ----------
    grf_noise : float
        Standard deviation of each GRF component, fraction of body weight.
    velocity_noise : float
        Standard deviation of each CoM velocity component, m/s.
    event_time_noise : float
        Standard deviation of a detected gait-event time, s.
    """

    grf_noise: float
    velocity_noise: float
    event_time_noise: float


@dataclass(frozen=True)
class FamilyFitSettings:
    """The priors of the fit over the gait family's nuisance directions (:mod:`.matching.family_fit`).

    Attributes
    ----------
    tangent_sd : float
        Prior sd of each of the family's two unsampled directions, scaled parameter units (> 0).
    member_sd : float
        Prior sd of the member offset, member spacings (at least :data:`FAMILY_MEMBER_SD_FLOOR`).
    huber : float
        Huber's threshold in sigmas for the features' residuals (``inf``: plain least squares).
    """

    tangent_sd: float
    member_sd: float
    huber: float


@dataclass(frozen=True)
class BankSettings:
    """A template bank's settings (:class:`~.matching.template_bank.TemplateBank`).

    Attributes
    ----------
    threshold_on_bw : float
        Normal GRF at which the detector sees a touchdown, body weights: the templates are cut where their
        leg force crosses it, as the observed step is.
    threshold_off_bw : float
        Normal GRF below which the detector sees a lift-off, body weights.
    bins : int
        Bins per gait phase of the step features.
    model_error_scale : float
        Factor on the library's own interpolation-error estimate (dimensionless).
    huber : float
        Huber's threshold in sigmas for a feature's residual (``inf``: plain least squares).
    member_sd : float
        Least sd of the member coordinate in the single-member refinement, member spacings (0: none).
    family : FamilyFitSettings or None
        The family fit's priors; None: the match does not fit the family's unsampled directions.
    offset_free : bool
        Mid-stance on the CoM velocity's fluctuation about the step's mean, so that no feature holds a
        constant CoM velocity offset.
    """

    threshold_on_bw: float
    threshold_off_bw: float
    bins: int
    model_error_scale: float = 1.0
    huber: float = math.inf
    member_sd: float = 0.0
    family: FamilyFitSettings | None = None
    offset_free: bool = False


@dataclass(frozen=True, eq=False)
class FilterSettings:
    """The intent filter's settings (:class:`~.fusion.filter.intent_filter.IntentFilter`), library units:
    speed in the library's m/s, slope in rad. The (2, 2) arrays are diagonal covariances over ``(speed,
    slope)`` or, for the biases, over ``(b_z, s)`` (vertical offset in the library's m/s, relative scale).

    Attributes
    ----------
    process : ndarray, shape (2, 2)
        ``Q`` of the intent per step until the walker's own drift is set (``set_process``).
    floor : ndarray, shape (2, 2)
        Added to every template match's covariance.
    change_gate : float
        Squared Mahalanobis distance of the template innovation that is a change of intent.
    bias_prior : ndarray, shape (2, 2)
        The biases' first covariance ``B``.
    bias_process : ndarray, shape (2, 2)
        ``Q`` of the biases per step.
    kinematic_gate : float
        Squared Mahalanobis distance beyond which a step's mean velocity is no measurement of the intent.
    jump : ndarray, shape (2, 2)
        Added to the measurement's covariance when the intent restarts from it (a change of intent).
    model_error : ndarray, shape (2, 2)
        ``E``, the templates' error's stationary covariance before the misfit term (zero: none).
    memory : float
        Steps (at least 1): the templates' error's correlation time.
    estimate_biases : bool
        The gains' ``P`` holds the biases' prior too, so that the updates estimate them (templates that hold
        no CoM offset, whose information about the biases is their own).
    """

    process: np.ndarray
    floor: np.ndarray
    change_gate: float
    bias_prior: np.ndarray
    bias_process: np.ndarray
    kinematic_gate: float
    jump: np.ndarray
    model_error: np.ndarray
    memory: float
    estimate_biases: bool = False


def noise_model(config: EstimatorConfig) -> NoiseModel:
    """The sensor noise of ``config`` (its units are the model's)."""
    return NoiseModel(
        grf_noise=config.grf_noise,
        velocity_noise=config.velocity_noise,
        event_time_noise=config.event_time_noise,
    )


def family_fit_settings(config: EstimatorConfig) -> FamilyFitSettings | None:
    """The family fit's priors, None where ``tangent_sd`` is 0 (the family's directions not fitted)."""
    if not config.tangent_sd > 0.0:
        return None
    return FamilyFitSettings(
        tangent_sd=config.tangent_sd,
        member_sd=max(config.member_sd, FAMILY_MEMBER_SD_FLOOR),
        huber=config.outlier_threshold,
    )


def bank_settings(config: EstimatorConfig, wearer: WearerScaling, offset_free: bool) -> BankSettings:
    """The template banks' settings for ``wearer``: the contact thresholds in the wearer's body weights."""
    on = config.contact_threshold / wearer.weight
    return BankSettings(
        threshold_on_bw=on,
        threshold_off_bw=on * config.contact_hysteresis,
        bins=config.bins_per_phase,
        model_error_scale=config.model_error_scale,
        huber=config.outlier_threshold,
        member_sd=config.member_sd,
        family=family_fit_settings(config),
        offset_free=offset_free,
    )


def filter_settings(config: EstimatorConfig, sim: Similarity, estimate_biases: bool) -> FilterSettings:
    """The intent filter's settings in the units of the library ``sim`` carries to the wearer (speeds
    divided by ``sim.speed``, degrees in rad)."""
    cfg = config
    return FilterSettings(
        process=np.diag([cfg.process_speed / sim.speed, math.radians(cfg.process_slope_deg)]) ** 2,
        floor=np.diag([cfg.speed_floor / sim.speed, math.radians(cfg.slope_floor_deg)]) ** 2,
        change_gate=cfg.change_gate,
        bias_prior=np.diag([cfg.bias_vertical_sd / sim.speed, cfg.bias_scale_sd]) ** 2,
        bias_process=np.diag([cfg.bias_vertical_walk / sim.speed, cfg.bias_scale_walk]) ** 2,
        kinematic_gate=cfg.kinematic_gate,
        jump=np.diag([cfg.jump_speed_sd / sim.speed, math.radians(cfg.jump_slope_deg)]) ** 2,
        model_error=np.diag([cfg.model_error_speed / sim.speed, math.radians(cfg.model_error_slope_deg)])
        ** 2,
        memory=cfg.model_error_memory,
        estimate_biases=estimate_biases,
    )
