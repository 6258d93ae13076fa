"""Which gait the actuation follows after a step, above all across a change of intent.

After every step the actuation follows one library gait, or none (withheld): the step's estimate, or the gait
it followed before the step. Each is judged by the step's own two measurements, as the filter's gates judge
them (:meth:`~..fusion.filter.intent_filter.IntentFilter.step_fit`'s :class:`~..step_fit.StepFit`: the squared
Mahalanobis distances of the step's template match and of its mean CoM velocity from what that intent
predicts):

* a gait the step's mean velocity puts beyond ``kinematic_gate`` is never followed: the kinematics are
  model-free and a step's mean velocity is good to 0.002 m/s (0.1 deg of slope), so a gait they refute is
  wrong whatever the templates say; the old gait is not kept on a step whose own kinematics refute it;
* the step's estimate is a candidate when the assessment has it settled (in the library's range, a fit within
  ``reject_fit``, sure enough, after ``lock_steps``); the gait followed so far is one only on a change of
  intent (the filter's ``jumped``: on any other step the estimate is that gait carried on by one more step),
  and only while the step is a walk the library holds (in range, its best match within ``reject_fit``: no
  other gait fits better, and a walk that has left the range is not actuated on the gait it left);
* of the candidates, the more likely: the smaller sum of the two distances (the step's measurements'
  ``-2 log`` likelihood under it, up to a constant; a missing measurement adds nothing). None: withheld.

The filter declares a change when the prediction fails a gate, so on a change the old gait carries that
distance and the new estimate wins unless its own mean velocity refutes it (a match that jumped to a gait the
kinematics do not hold: the old gait is then kept if they hold it, else nothing is followed).

How a leg passes from one gait to the next is :class:`~.lookup.ActuationLookup`'s (each leg at its own next
contact event).
"""

from __future__ import annotations

import math
from enum import Enum

from dualslip_ros.estimator.step_fit import StepFit


class Choice(Enum):
    """What the actuation follows after a step."""

    NEW = "new"  # the step's estimate
    OLD = "old"  # the gait it followed before the step
    NONE = "none"  # nothing: withheld


def choose_gait(
    new: StepFit | None, old: StepFit | None, new_settled: bool, in_library: bool, kinematic_gate: float
) -> Choice:
    """The gait to follow after a step (module docstring): ``new`` how the step's measurements fit its
    estimate, ``old`` how they fit the gait followed so far (None: no gait is followed, or the step is not a
    change of intent), ``new_settled`` and ``in_library`` the assessment's verdicts on the estimate."""
    candidates = []
    if new is not None and new_settled and not new.kinematics > kinematic_gate:
        candidates.append((_distance(new), Choice.NEW))
    if old is not None and in_library and not old.kinematics > kinematic_gate:
        candidates.append((_distance(old), Choice.OLD))
    if not candidates:
        return Choice.NONE
    return min(candidates, key=lambda c: c[0])[1]  # a tie keeps the new: listed first, min keeps the first


def _distance(fit: StepFit) -> float:
    return sum(d for d in (fit.template, fit.kinematics) if math.isfinite(d))
