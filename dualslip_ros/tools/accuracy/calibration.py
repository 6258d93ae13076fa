"""The templates' model error ``E`` measured on the evaluation set's training walks.

``E`` (``EstimatorConfig.model_error_speed``, ``model_error_slope_deg``) is the standard deviation of what the
template match of a walk's steps is off by however many steps are averaged
(:mod:`dualslip_ros.estimator.fusion.filter.intent_filter`).
Per training walk, over its scored steps (as :mod:`.metrics` scores them), the mean of the step's template
match alone (``template_speed``, ``template_slope``) minus the truth, the estimator run with its CoM-bias
states held at zero (:func:`.methods.drift_free`: the counted walks' CoM is unbiased, and a bias estimate
fed back into the match would measure the filter, not the templates). ``E`` is the root mean square of
those means over the walks the templates fit (median reduced chi2 at most ``1 + fit_tolerance``) with an
unbiased CoM velocity: on the training split 19 family walks spread over the library's range, 2 of the
model-mismatch walks and 3 of the sensor-fault walks. Walks fitted worse (a human walk) are the misfit
term's (``model_error_misfit``); on a walk whose CoM velocity has a vertical offset the match moves with
the offset, which the filter models (its ``coupling``), and one with a horizontal scale error (odometry)
scales the velocity the templates see, which the scale state corrects: those errors are not the
templates'. All are listed, not counted.

Run: ``python -m dualslip_ros.tools.accuracy.calibration`` (about 25 s).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.stiffness_set import StiffnessSet, load_stiffness_set
from dualslip_ros.tools.accuracy import metrics
from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk, evaluation_set
from dualslip_ros.tools.accuracy.methods import drift_free, run_method


@dataclass(frozen=True)
class TemplateError:
    """One walk's mean template error over its scored steps (m/s, deg), median reduced chi2, and the vertical
    offset of its CoM velocity (m/s)."""

    walk: str
    speed: float
    slope_deg: float
    reduced_chi2: float
    steps: int
    com_vertical_offset: float = 0.0
    com_scale_error: float = 0.0


def template_error(
    walk: EvalWalk, library: GaitLibrary | StiffnessSet, config: EstimatorConfig
) -> TemplateError:
    """The mean error of the whole steps' template match alone on ``walk``'s scored steps (biases held at
    zero; the provisional estimates are not made)."""
    est = run_method(walk, "estimator", library, drift_free(replace(config, provisional=False))).estimates
    conds = walk.walk.conditions
    first = metrics.segments(walk)
    k = metrics.step_of(walk, np.array([e.stamp for e in est]))
    dv, dt, chi = [], [], []
    for e, i in zip(est, k, strict=True):
        if not 0 <= i < len(conds) or i - first[i] < metrics.SETTLE_STEPS:
            continue
        if math.isfinite(e.template_speed) and math.isfinite(e.template_slope):
            dv.append(e.template_speed - conds[i].speed)
            dt.append(math.degrees(e.template_slope - conds[i].slope))
            chi.append(e.reduced_chi2)
    if not dv:
        return TemplateError(
            walk.name, math.nan, math.nan, math.nan, 0, walk.com_vertical_offset, walk.com_scale_error
        )
    return TemplateError(
        walk.name,
        float(np.mean(dv)),
        float(np.mean(dt)),
        float(np.median(chi)),
        len(dv),
        walk.com_vertical_offset,
        walk.com_scale_error,
    )


def counted(error: TemplateError, fit_tolerance: float) -> bool:
    """Whether ``error``'s walk measures the model error: fitted, with an unbiased CoM velocity (no vertical
    offset, no scale error)."""
    fitted = bool(error.steps) and error.reduced_chi2 <= 1.0 + fit_tolerance
    return fitted and error.com_vertical_offset == 0.0 and error.com_scale_error == 0.0


def model_error(errors: Sequence[TemplateError], fit_tolerance: float) -> tuple[float, float]:
    """``(E_speed m/s, E_slope deg)``: the rms of the walks' mean errors over the walks that measure it."""
    fit = [e for e in errors if counted(e, fit_tolerance)]
    if not fit:
        return math.nan, math.nan
    return (
        math.sqrt(float(np.mean([e.speed**2 for e in fit]))),
        math.sqrt(float(np.mean([e.slope_deg**2 for e in fit]))),
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--split", choices=("train", "test"), default="train", help="walks to measure on")
    args = p.parse_args(argv)
    library = load_stiffness_set(None)  # the estimator's default: the wearer's stiffness fitted
    config = EstimatorConfig()
    errors = [template_error(w, library, config) for w in evaluation_set(args.split)]
    print(f"{'walk':32s} {'speed (m/s)':>12s} {'slope (deg)':>12s} {'chi2/dof':>9s} steps")
    for e in errors:
        why = ""
        if e.com_vertical_offset != 0.0:
            why = "  (CoM velocity offset: the coupling's)"
        elif e.com_scale_error != 0.0:
            why = "  (CoM velocity scale error: the scale state's)"
        elif not counted(e, config.fit_tolerance):
            why = "  (fitted worse: the misfit term's)"
        print(f"{e.walk:32s} {e.speed:+12.4f} {e.slope_deg:+12.3f} {e.reduced_chi2:9.1f} {e.steps:5d}{why}")
    e_v, e_t = model_error(errors, config.fit_tolerance)
    print(f"E on the {args.split} split: {e_v:.4f} m/s, {e_t:.3f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
