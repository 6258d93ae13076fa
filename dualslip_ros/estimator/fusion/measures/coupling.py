"""How the step's template match moves with a vertical CoM velocity offset: the filter's coupling ``c``.

The match is made on the CoM velocity as measured in the vertical, so a vertical offset ``b_z`` moves it:
mid-stance, where the ground-normal velocity crosses zero, moves with the offset; no other feature does
(the velocity bins are centred on the step's mean). The filter models the match as ``... + c b_z`` with
``c = d (speed, slope) / d b_z`` (:mod:`..filter.intent_filter`), and this part measures ``c`` on the step
itself: the step observed again with its CoM velocity offset by ``COUPLING_STEP`` vertically and refined near
the same node and member (:meth:`~..matching.template_bank.TemplateBank.refit`), the difference over the
offset.

Contract: :meth:`Coupling.due` says whether a step should measure it (it changes with the gait only: every
``COUPLING_EVERY`` steps and after a change of intent); :meth:`Coupling.measure` measures and keeps it, None
where the shifted step cannot be observed; :attr:`Coupling.latest` is the last one measured (None before the
first). Measured on the evaluation set with the family fitted, ``c`` moves the match's slope by 0.86-0.96 of
what the offset does to the mean velocity's direction.
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.matching.observation import Measurement
from dualslip_ros.estimator.matching.template_bank import TemplateBank
from dualslip_ros.estimator.part_settings import NoiseModel
from dualslip_ros.estimator.segmentation.gait_events import StepWindow
from dualslip_ros.estimator.segmentation.sample_buffer import Window
from dualslip_ros.model.similarity import WearerScaling

# m/s: the vertical offset by which the match's dependence on the CoM bias is measured: half the imu source's
# offset sd (0.02 m/s), so the refit stays near its node (the match moves by about 0.5 deg at 1.2 m/s) and
# the difference is far above the fit's rounding
COUPLING_STEP = 0.01
# steps between two measurements of it: the coupling changes with the gait only, and a measurement costs a
# second observation and refit of the step (0.3-0.5 ms); a change of intent measures it at once
COUPLING_EVERY = 4


class Coupling:
    """``d (speed, slope) / d b_z`` of the step's match (library units), measured every few steps."""

    def __init__(self, wearer: WearerScaling, noise: NoiseModel, speed_unit: float) -> None:
        """``wearer`` and ``noise``: what the step is observed with; ``speed_unit``: the wearer's m/s per
        library m/s (``Similarity.speed``)."""
        self._wearer, self._noise, self._speed_unit = wearer, noise, speed_unit
        self.clear()

    def clear(self) -> None:
        self._at: tuple[int, np.ndarray] | None = None  # (step, d match / d b_z) last measured

    @property
    def latest(self) -> np.ndarray | None:
        """The coupling last measured, None before the first."""
        return None if self._at is None else self._at[1]

    def due(self, step: int, changed: bool) -> bool:
        """Whether step number ``step`` measures it: the first, every ``COUPLING_EVERY``-th, and after a
        change of intent (``changed``: the filter's latest update was one)."""
        return self._at is None or changed or step - self._at[0] >= COUPLING_EVERY

    def measure(
        self,
        bank: TemplateBank,
        *,
        win: StepWindow,
        com: Window,
        grf: tuple[Window, Window],
        meas: Measurement,
        step: int,
    ) -> np.ndarray | None:
        """The coupling of the step ``win`` (its CoM ``com`` as the match saw it, the legs' GRF ``grf``) whose
        match against ``bank`` was ``meas``; kept as step number ``step``'s. None where the shifted step
        cannot be observed (the last one measured is kept)."""
        ct, vel = com
        shifted = vel.copy()
        shifted[:, 1] += COUPLING_STEP
        obs = bank.observe(
            win=win, com=(ct, shifted), grf_a=grf[0], grf_b=grf[1], wearer=self._wearer, noise=self._noise
        )
        if obs is None:
            return None
        speed, slope = bank.refit(obs, meas)
        value = np.array([speed - meas.speed, slope - meas.slope]) * (self._speed_unit / COUPLING_STEP)
        self._at = (step, value)
        return value
