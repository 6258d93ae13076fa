"""What the estimator publishes beside a step's verdict: the estimate's diagnostic fields.

Contract: :func:`estimate_fields` gives the keyword fields of :class:`~..results.IntentEstimate` beyond the
verdict's (cadence, step time, reduced chi2, the family member, the CoM biases, the templates' error, the
scale evidence, the template match alone and the wearer's stiffness), in the wearer's units, from the step's
match and what the step path holds after fusing it.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.fusion.assessment import Verdict
from dualslip_ros.estimator.fusion.measures.com_scale import ScaleVerdict
from dualslip_ros.estimator.fusion.measures.stiffness_fit import StiffnessEstimate
from dualslip_ros.estimator.matching.observation import Measurement
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.model.similarity import Similarity


def estimate_fields(
    *,
    verdict: Verdict,
    meas: Measurement,
    red: float,
    edge: bool,
    step_time: float,
    error_var: np.ndarray,
    bias: tuple[float, float],
    scale: ScaleVerdict,
    members: GaitMembers,
    sim: Similarity,
    stiffness: StiffnessEstimate,
) -> dict[str, object]:
    """The estimate's diagnostic fields: ``verdict`` on the match ``meas`` of reduced chi2 ``red`` (``edge``:
    on the library's edge, no template match published), the step's measured duration ``step_time`` (s; NaN
    for the step so far), the templates' error variance ``error_var`` (2,) it was fused with, the filter's
    CoM ``bias`` ``(b_z, s)`` (library units), the ``scale`` evidence, the library's ``members``, ``sim``
    from the library to the wearer and the wearer's ``stiffness`` estimate."""
    b_z, s = bias
    member = meas.member if members.count > 1 else None
    events = members.interpolate(members.events, speed=verdict.speed, slope=verdict.slope, member=meas.member)
    t_end = events[2] * sim.time
    return {
        "cadence": 60.0 / t_end if t_end > 0.0 else math.nan,
        "step_time": float(step_time),
        "reduced_chi2": float(red),
        "family_member": math.nan if member is None else float(member),
        "velocity_bias": (b_z * sim.speed, s),
        "template_error": (
            float(math.sqrt(error_var[0]) * sim.speed),
            float(math.sqrt(error_var[1])),
        ),
        "scale_evidence": (scale.scale, scale.z, scale.identified)
        if scale.steps
        else (math.nan, math.nan, False),
        "template_speed": math.nan if edge else float(meas.speed * sim.speed),
        "template_slope": math.nan if edge else float(meas.slope),
        "stiffness": stiffness.value,
        "stiffness_sd": stiffness.sd,
    }
