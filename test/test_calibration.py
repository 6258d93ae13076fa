"""The model error ``E`` from the training walks: which walks count, and the measure on a real walk."""

from __future__ import annotations

import math

import pytest

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.library.stiffness_set import load_stiffness_set
from dualslip_ros.tools.accuracy.calibration import TemplateError, main, model_error, template_error
from dualslip_ros.tools.accuracy.evaluation_set import evaluation_set


def test_model_error_is_the_rms_over_fitted_walks_with_an_unbiased_com() -> None:
    errors = [
        TemplateError("family_a", 0.03, 0.3, 0.5, 16),
        TemplateError("family_b", -0.04, -0.4, 2.0, 16),
        TemplateError("human_incline", -0.2, -5.0, 12.0, 20),  # fitted worse: the misfit term's
        TemplateError("sensor_vz_bias_a", 0.0, 2.0, 0.3, 16, 0.025),  # CoM offset: the coupling's
        TemplateError("empty", math.nan, math.nan, math.nan, 0),
    ]
    e_v, e_t = model_error(errors, fit_tolerance=4.0)
    assert e_v == pytest.approx(math.sqrt((0.03**2 + 0.04**2) / 2))
    assert e_t == pytest.approx(math.sqrt((0.3**2 + 0.4**2) / 2))
    assert all(math.isnan(x) for x in model_error(errors[2:], fit_tolerance=4.0))


@pytest.mark.slow
def test_template_error_of_a_training_walk_and_the_command(capsys: pytest.CaptureFixture[str]) -> None:
    walk = next(w for w in evaluation_set("train") if w.name == "family_offgrid_1.27_3.6deg")
    err = template_error(walk, load_stiffness_set(None), EstimatorConfig())
    assert err.steps >= 10 and err.reduced_chi2 < 1.0 + EstimatorConfig().fit_tolerance
    assert abs(err.slope_deg) < 0.3 and abs(err.speed) < 0.03  # the search of earlier versions: 1.0 deg
    assert main(["--split", "train"]) == 0
    out = capsys.readouterr().out
    assert "E on the train split:" in out and "wearer_k16.6" in out  # every training walk listed
    # The defaults are this measurement: a change of the set or the templates that moves E by more than
    # 10 % asks for the config to be measured again.
    line = next(x for x in out.splitlines() if x.startswith("E on the train split:"))
    e_v, e_t = (float(x.split()[0]) for x in line.split(":")[1].split(","))
    cfg = EstimatorConfig()
    assert e_v == pytest.approx(cfg.model_error_speed, rel=0.1)
    assert e_t == pytest.approx(cfg.model_error_slope_deg, rel=0.1)
