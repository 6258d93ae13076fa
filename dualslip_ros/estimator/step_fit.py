"""How well an intent explains a step: the verdict the filter's gates give and the actuation's choice reads.

Below both the fusion (:meth:`~.fusion.filter.intent_filter.IntentFilter.step_fit` makes it) and the actuation
(:func:`~.actuation.transition.choose_gait` compares two), so that each imports it downwards.
"""

from __future__ import annotations

from typing import NamedTuple


class StepFit(NamedTuple):
    """The squared Mahalanobis distances of a step's template match and of its mean velocity from what an
    intent predicts (NaN: no such measurement), by the covariances the gates use
    (:mod:`.fusion.filter.gates`)."""

    template: float
    kinematics: float

    def within(self, template_gate: float, kinematic_gate: float) -> bool:
        """Neither measurement beyond its gate (a missing one refutes nothing)."""
        return not (self.template > template_gate or self.kinematics > kinematic_gate)
