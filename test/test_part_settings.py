"""Every part's settings made from the configuration (estimator/part_settings.py): the configuration's values
in the library's units, the wearer's where the units need it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.part_settings import (
    FAMILY_MEMBER_SD_FLOOR,
    bank_settings,
    family_fit_settings,
    filter_settings,
    noise_model,
)
from dualslip_ros.model.similarity import Similarity, WearerScaling


@pytest.mark.parametrize("leg_length", [1.0, 0.9])
def test_the_filters_settings_are_the_configs_in_library_units(leg_length: float) -> None:
    cfg = EstimatorConfig()
    wearer = WearerScaling(body_mass=70.0, leg_length=leg_length)
    sim = Similarity.between(wearer, mass=80.0, length=1.0, gravity=9.81)
    assert sim.speed == pytest.approx(math.sqrt(leg_length))  # speeds scale with sqrt(g L)
    s = filter_settings(cfg, sim, estimate_biases=False)
    deg = math.radians(1.0)
    np.testing.assert_allclose(np.diag(s.process), [(0.03 / sim.speed) ** 2, (0.5 * deg) ** 2])
    np.testing.assert_allclose(np.diag(s.floor), [(0.004 / sim.speed) ** 2, (0.08 * deg) ** 2])
    np.testing.assert_allclose(np.diag(s.bias_prior), [(0.02 / sim.speed) ** 2, 0.02**2])
    np.testing.assert_allclose(np.diag(s.bias_process), [(0.0003 / sim.speed) ** 2, 0.0003**2])
    np.testing.assert_allclose(np.diag(s.jump), [(0.05 / sim.speed) ** 2, deg**2])
    np.testing.assert_allclose(np.diag(s.model_error), [(0.0118 / sim.speed) ** 2, (0.1 * deg) ** 2])
    for m in (s.process, s.floor, s.bias_prior, s.bias_process, s.jump, s.model_error):
        assert m.shape == (2, 2) and m[0, 1] == m[1, 0] == 0.0  # diagonal covariances
    assert (s.change_gate, s.kinematic_gate, s.memory, s.estimate_biases) == (16.0, 25.0, 10.0, False)
    assert filter_settings(cfg, sim, estimate_biases=True).estimate_biases


def test_the_banks_thresholds_are_the_contact_thresholds_in_the_wearers_body_weights() -> None:
    cfg = EstimatorConfig()
    wearer = WearerScaling(body_mass=70.0, leg_length=0.9)
    s = bank_settings(cfg, wearer, offset_free=True)
    assert s.threshold_on_bw == pytest.approx(60.0 / (70.0 * 9.81))
    assert s.threshold_off_bw == pytest.approx(0.5 * 60.0 / (70.0 * 9.81))
    assert (s.bins, s.model_error_scale, s.huber, s.member_sd, s.offset_free) == (10, 1.0, 3.0, 1.0, True)
    assert s.family == family_fit_settings(cfg)


def test_the_family_fits_priors_and_when_there_is_none() -> None:
    fit = family_fit_settings(EstimatorConfig())
    assert fit is not None and (fit.tangent_sd, fit.member_sd, fit.huber) == (1.0, 1.0, 3.0)
    small = family_fit_settings(EstimatorConfig(member_sd=0.1))
    assert small is not None and small.member_sd == FAMILY_MEMBER_SD_FLOOR  # a floor on the member's prior
    assert family_fit_settings(EstimatorConfig(tangent_sd=0.0)) is None  # the directions not fitted


def test_the_noise_model_is_the_configs() -> None:
    cfg = replace(EstimatorConfig(), grf_noise=0.03, velocity_noise=0.01, event_time_noise=0.002)
    n = noise_model(cfg)
    assert (n.grf_noise, n.velocity_noise, n.event_time_noise) == (0.03, 0.01, 0.002)
