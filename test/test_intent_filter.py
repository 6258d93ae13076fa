"""The intent filter on synthetic step measurements: biases published not guessed, outliers refused, changes
followed.

Measurements are drawn here from a known truth (speed, slope, CoM bias), not from the filter's own model
code: ``y = ((1 + s) v cos theta, v sin theta + b_z)`` written out again below.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from dualslip_ros.estimator.fusion.filter.intent_filter import IntentFilter
from dualslip_ros.estimator.fusion.filter.linalg2 import inv2
from dualslip_ros.estimator.fusion.filter.measurement_model import step_information
from dualslip_ros.estimator.fusion.measures.intent_drift import IntentDrift
from dualslip_ros.estimator.part_settings import FilterSettings

DEG = math.pi / 180.0
SD_T = np.array([0.005, 0.1 * DEG])  # template match sd (speed m/s, slope rad), as measured on model walks
SD_K = 0.005  # m/s, a step's mean CoM velocity


def _filter() -> IntentFilter:
    return IntentFilter(
        FilterSettings(
            process=np.diag([0.03, 0.5 * DEG]) ** 2,
            floor=np.diag([0.004, 0.08 * DEG]) ** 2,
            change_gate=16.0,
            bias_prior=np.diag([0.03, 0.05]) ** 2,
            bias_process=np.diag([0.001, 0.001]) ** 2,
            kinematic_gate=25.0,
            jump=np.diag([0.05, 1.0 * DEG]) ** 2,
            model_error=np.zeros((2, 2)),
            memory=10.0,
        )
    )


def _walk(
    flt: IntentFilter,
    rng: np.random.Generator,
    steps: int,
    v: float,
    th: float,
    b_z: float,
    s: float,
    template_bias: tuple[float, float] = (0.0, 0.0),
) -> list[np.ndarray]:
    out = []
    for _ in range(steps):
        m = (v + template_bias[0] + rng.normal(0, SD_T[0]), th + template_bias[1] + rng.normal(0, SD_T[1]))
        y = np.array([(1 + s) * v * math.cos(th), v * math.sin(th) + b_z]) + rng.normal(0, SD_K, 2)
        flt.update(m, np.diag(SD_T**2), y, np.eye(2) * SD_K**2)
        out.append(flt.x.copy())
    return out


@pytest.mark.parametrize("slope_deg", [-6.0, 0.0, 4.0])
def test_a_vertical_offset_is_not_taken_for_the_intent_but_published(slope_deg: float) -> None:
    """The gains hold the offset as known (the templates cannot tell an offset from a slope: module
    docstring), so the offset state never moves and the slope is the gains' weighted mean of the match
    (unbiased here) and the kinematics (off by about ``b_z / v``); the published slope sd holds what the
    offset's prior leaves unknown."""
    rng = np.random.default_rng(int(slope_deg) + 10)
    flt = _filter()
    v, b_z = 1.25, 0.025
    states = np.array(_walk(flt, rng, 30, v, slope_deg * DEG, b_z, 0.0))
    th = slope_deg * DEG
    kinematic = math.atan2(v * math.sin(th) + b_z, v * math.cos(th))
    late = states[10:]
    # the kinematics' weight: (sd_T^2 / (sd_T^2 + (SD_K / v)^2)) = 0.16 here, the template's noise alone
    share = float(np.mean((late[:, 1] - th) / (kinematic - th)))
    assert 0.05 < share < 0.4, share
    assert np.all(late[:, 2] == 0.0) and flt.bias[0] == 0.0  # the offset state is never updated
    # P_err: the error the offset makes through the kinematics' share (0.16 x 1.37 deg of prior), beside
    # P's, which holds the offset as known
    sd, gain_sd = math.sqrt(flt.error_cov[1, 1]), math.sqrt(flt.cov[1, 1])
    err = np.abs(late[:, 1] - th)
    assert float(np.mean(err <= 2.0 * sd)) >= 0.9, (sd / DEG, err.max() / DEG)
    assert gain_sd < 0.7 * sd, (gain_sd / DEG, sd / DEG)
    assert flt.kinematics_used


def test_a_measured_scale_corrects_the_kinematics_and_an_unmeasured_one_is_published() -> None:
    """The horizontal scale is an input (:meth:`IntentFilter.set_scale`, measured against the GRF impulse):
    told it, the speed is right; not told it, the speed is the kinematics' (4 % off) and its sd says so."""
    v, s = 1.25, 0.04
    told, untold = _filter(), _filter()
    rng = np.random.default_rng(21)
    for _ in range(20):
        told.set_scale(s, 0.002**2)
        untold.set_scale(0.0, 0.05**2)  # the prior of _filter()
        m = (v + rng.normal(0, SD_T[0]), rng.normal(0, SD_T[1]))
        y = np.array([(1 + s) * v, 0.0]) + rng.normal(0, SD_K, 2)
        for flt in (told, untold):
            flt.update(m, np.diag(SD_T**2), y, np.eye(2) * SD_K**2)
    assert abs(told.x[0] - v) < 0.01 and told.bias[1] == s
    assert abs(untold.x[0] - v) > 0.02  # a 4 % scale is 0.05 m/s; the templates pull a little
    speed_sd = math.sqrt(untold.error_cov[0, 0])
    assert abs(untold.x[0] - v) < 2.0 * speed_sd and speed_sd > 0.02, speed_sd
    assert math.sqrt(told.error_cov[0, 0]) < 0.01


def test_with_an_unbiased_com_the_fused_estimate_beats_the_template_alone() -> None:
    rng = np.random.default_rng(3)
    flt = _filter()
    states = np.array(_walk(flt, rng, 40, 1.3, 2.0 * DEG, 0.0, 0.0))
    fused = np.sqrt(np.mean((states[10:, :2] - [1.3, 2.0 * DEG]) ** 2, axis=0))
    assert fused[0] < SD_T[0] and fused[1] < SD_T[1]


def test_a_mean_velocity_the_model_cannot_hold_is_refused() -> None:
    rng = np.random.default_rng(4)
    flt = _filter()
    _walk(flt, rng, 8, 1.2, 0.0, 0.0, 0.0)
    without = copy.deepcopy(flt)
    flt.update((1.2, 0.0), np.diag(SD_T**2), np.array([0.0, 0.0]), np.eye(2) * SD_K**2)  # mean taken out
    without.update((1.2, 0.0), np.diag(SD_T**2), None, None)
    assert not flt.kinematics_used
    np.testing.assert_array_equal(flt.x, without.x)
    np.testing.assert_array_equal(flt.p, without.p)


def test_a_slope_step_is_a_change_of_intent_that_keeps_the_learnt_bias() -> None:
    rng = np.random.default_rng(5)
    flt = _filter()
    _walk(flt, rng, 15, 1.3, 0.0, 0.02, 0.0)
    b_z = flt.bias[0]
    states = _walk(flt, rng, 3, 1.3, 6.0 * DEG, 0.02, 0.0)
    assert flt.bias[0] == pytest.approx(b_z, abs=0.004)
    assert abs(states[1][1] - 6.0 * DEG) < 0.3 * DEG


def test_without_templates_the_bias_cannot_be_told_from_the_intent() -> None:
    x = np.array([1.25, 4.0 * DEG, 0.0, 0.0])
    r_k = np.eye(2) * SD_K**2
    alone = step_information(None, x, r_k)
    assert np.linalg.matrix_rank(alone, tol=1e-6 * np.abs(alone).max()) == 2
    both = step_information(np.diag(SD_T**2), x, r_k)
    cov = np.linalg.inv(both)
    # With the templates every state has a finite bound; the slope's is the template's, barely widened.
    assert math.sqrt(cov[1, 1]) < 1.1 * SD_T[1]
    assert math.sqrt(cov[2, 2]) < 2 * math.hypot(SD_K, 1.25 * SD_T[1])


def test_a_template_that_moves_with_the_bias_as_the_kinematics_do_cannot_tell_it_from_the_slope() -> None:
    v, th = 1.27, 0.0
    x = np.array([v, th, 0.0, 0.0])
    r_k = np.eye(2) * SD_K**2
    r_t = np.diag(SD_T**2)
    rank = {}
    cases = (("none", None), ("partial", np.array([0.0, 0.65 / v])), ("full", np.array([0.0, 1.0 / v])))
    for name, c in cases:
        info = step_information(r_t, x, r_k, c)
        rank[name] = int(np.linalg.matrix_rank(info, tol=1e-9 * np.abs(info).max()))
        if name == "partial":
            sd_bz = math.sqrt(np.linalg.inv(info)[2, 2])
            # what the template's own noise leaves once 65 % of its slope moves with the bias: 1/0.35 times
            # the bound without the coupling
            assert sd_bz == pytest.approx(math.hypot(SD_K, v * SD_T[1]) / 0.35, rel=0.15)
    assert rank == {"none": 4, "partial": 4, "full": 3}


@pytest.mark.parametrize("modelled", [True, False])
def test_the_published_covariance_is_the_error_covariance_where_the_bias_cannot_be_resolved(
    modelled: bool,
) -> None:
    """The estimator's mode: matches on the CoM velocity as measured (``bias_used=0``) that move with the
    vertical offset by 0.9 of the kinematics (as measured with the family fitted), offsets drawn from the
    filter's own prior over 60 walks. The gains' ``P`` holds the offset as known; ``P_err`` carries its
    prior through the updates and, with the match's coupling modelled, its slope sd is the spread of the
    errors, 2 sigma covering them, where ``P``'s is a fraction of it. Without the coupling ``P_err`` takes
    the match as free of the offset and says 0.6 of the spread or less."""
    v, th, c = 1.27, 3.0 * DEG, 0.9
    prior_sd = 0.03  # _filter()'s vertical-offset prior
    errs, sds, gain_sds = [], [], []
    for seed in range(60):
        rng = np.random.default_rng(100 + seed)
        b_z = rng.normal(0.0, prior_sd)
        flt = _filter()
        for _ in range(20):
            m = (v + rng.normal(0, SD_T[0]), th + c * b_z / v + rng.normal(0, SD_T[1]))
            y = np.array([v * math.cos(th), v * math.sin(th) + b_z]) + rng.normal(0, SD_K, 2)
            coupling = np.array([0.0, c / v]) if modelled else None
            flt.update(m, np.diag(SD_T**2), y, np.eye(2) * SD_K**2, coupling=coupling, bias_used=0.0)
        errs.append(flt.x[1] - th)
        sds.append(math.sqrt(flt.error_cov[1, 1]))
        gain_sds.append(math.sqrt(flt.cov[1, 1]))
    rms, sd = math.sqrt(float(np.mean(np.square(errs)))), float(np.mean(sds))
    coverage = float(np.mean(np.abs(errs) <= 2.0 * np.array(sds)))
    assert rms > 0.5 * DEG  # a 0.03 m/s offset is 1.35 deg, which neither measurement can tell from a slope
    if modelled:
        assert sd == pytest.approx(rms, rel=0.25) and coverage >= 0.85, (sd / DEG, rms / DEG, coverage)
    else:
        assert sd < 0.6 * rms and coverage < 0.8, (sd / DEG, rms / DEG, coverage)
    assert float(np.mean(gain_sds)) < 0.5 * rms
    # the offset is not learnt: its sd is the prior's, grown by its random walk
    assert prior_sd <= flt.bias[2] < 1.1 * prior_sd


def test_without_a_bias_prior_the_error_covariance_is_the_gains_covariance() -> None:
    """A drift-free CoM (bias prior and walk zero): nothing is left out of ``P``, and ``P_err`` equals it."""
    flt = IntentFilter(
        FilterSettings(
            process=np.diag([0.03, 0.5 * DEG]) ** 2,
            floor=np.diag([0.004, 0.08 * DEG]) ** 2,
            change_gate=16.0,
            bias_prior=np.zeros((2, 2)),
            bias_process=np.zeros((2, 2)),
            kinematic_gate=25.0,
            jump=np.diag([0.05, 1.0 * DEG]) ** 2,
            model_error=np.zeros((2, 2)),
            memory=10.0,
        )
    )
    rng = np.random.default_rng(7)
    _walk(flt, rng, 10, 1.25, 2.0 * DEG, 0.0, 0.0)
    np.testing.assert_allclose(flt.error_cov, flt.cov, rtol=1e-9, atol=1e-15)


def test_the_2x2_inverse_is_numpys_and_not_finite_where_singular() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.normal(size=(2, 2))
        np.testing.assert_allclose(inv2(a), np.linalg.inv(a), rtol=1e-9, atol=1e-12)
    assert not np.all(np.isfinite(inv2(np.array([[1.0, 2.0], [2.0, 4.0]]))))


def test_a_change_the_templates_error_took_is_followed_from_the_kinematics() -> None:
    """-6.6 to +6.9 deg (the evaluation set's test transition, its measurements in outline): the step that
    holds the change is matched 3.4 deg off with a large misfit, which the template-error state takes; the
    first step on the new slope is matched 5.4 deg short of it, no nearer the old. Its mean velocity refutes
    the old intent by 13 deg and is tried as the change: the templates' error, which the filter holds at
    several degrees after those misfits, must count in the template's agreement with the intent restarted
    from the mean velocity (an intent from the kinematics does not hold it), so the change is taken and the
    estimate is the new slope's, not the refuted old one."""
    rng = np.random.default_rng(8)
    flt = _filter()
    v, old, new = 1.46, -6.6 * DEG, 6.9 * DEG
    _walk(flt, rng, 10, v, old, 0.0, 0.0)
    r_t, r_k = np.diag(SD_T**2), np.eye(2) * SD_K**2

    def mean_velocity(th: float) -> np.ndarray:
        return np.array([v * math.cos(th), v * math.sin(th)])

    # the step holding the change: misfit kappa J^-1 (chi2 - dof) of (9 deg)^2, its mean velocity still old
    flt.update((v, -3.2 * DEG), r_t, mean_velocity(-6.3 * DEG), r_k, misfit=np.array([0.0, (9 * DEG) ** 2]))
    assert not flt.jumped and flt.x[5] > 2.0 * DEG  # the templates' error state took the match's move
    # the first step on the new slope: the match short of it, the misfit (23 deg)^2
    before = (float(flt.x[0]), float(flt.x[1]))
    flt.update((v - 0.15, 1.5 * DEG), r_t, mean_velocity(new), r_k, misfit=np.array([0.0, (23 * DEG) ** 2]))
    assert flt.jumped and flt.kinematics_used
    assert abs(flt.x[1] - new) < 0.5 * DEG, flt.x[1] / DEG
    # the step's measurements: the old intent refuted by the mean velocity, the new one within both gates
    old_fit, new_fit = flt.step_fit(before), flt.step_fit()
    assert old_fit is not None and old_fit.kinematics > 25.0, old_fit
    assert new_fit is not None and new_fit.within(16.0, 25.0), new_fit


def test_a_filter_told_the_walks_measured_drift_averages_the_steps() -> None:
    """The filter's error on a held intent with the intent's walk measured online (:mod:`.intent_drift`),
    against the configured one (0.5 deg per step, which takes each step's mean velocity nearly whole)."""
    rng = np.random.default_rng(7)
    sd_k = 0.0005
    errors = {}
    for name in ("configured", "measured"):
        flt = _filter()
        drift = IntentDrift(np.array([0.03, 0.5 * DEG]) ** 2, prior_steps=0.01, memory=10.0)  # _filter()'s Q
        err = []
        for _ in range(40):
            v, th = 1.2, 4.0 * DEG
            y = np.array([v * math.cos(th), v * math.sin(th)]) + rng.normal(0.0, sd_k, 2)
            if name == "measured":
                flt.set_process(drift.value)
            # templates far worse than the kinematics: the kinematics carry the estimate
            flt.update((v, th), np.diag([0.05, 2.0 * DEG]) ** 2, y, np.eye(2) * sd_k**2)
            drift.add(y, changed=flt.jumped)
            err.append(flt.x[1] - th)
        errors[name] = math.sqrt(np.mean(np.square(err[10:])))
    assert errors["measured"] < 0.7 * errors["configured"], errors
