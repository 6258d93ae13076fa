"""The running mean that each online measure of :mod:`.template_error` and :mod:`.intent_drift` is.

Per component, after samples ``x_1 .. x_n`` (one per step) and with ``lambda = 1 - 1 / memory``,

    m_n = (w_n p + sum_i lambda^(n-i) x_i) / (w_n + sum_i lambda^(n-i)),

``p`` the prior, worth ``w_n = w_0`` steps for good (``forget_prior`` False: a calibrated value that stays
a part of the estimate) or ``w_n = w_0 lambda^n`` (``forget_prior`` True: a start that the walker's own
steps replace).
"""

from __future__ import annotations

import numpy as np


class RunningMean:
    """``m_n`` (2,) of the module docstring."""

    def __init__(self, prior_steps: float, memory: float, forget_prior: bool) -> None:
        self._w0 = float(prior_steps)
        self._lam = 1.0 - 1.0 / max(float(memory), 1.0)
        self._forget = bool(forget_prior)
        self.clear()

    def clear(self) -> None:
        self._sum = np.zeros(2)
        self._weight = 0.0
        self._prior_weight = self._w0

    @property
    def has_samples(self) -> bool:
        """Whether any sample has been added since the last :meth:`clear`."""
        return self._weight > 0.0

    def mean(self, prior: np.ndarray) -> np.ndarray:
        """``m_n`` with the prior ``p`` (2,)."""
        w0 = self._prior_weight
        return (w0 * np.asarray(prior, dtype=float) + self._sum) / (w0 + self._weight)

    def add(self, sample: np.ndarray) -> None:
        """One step's sample ``x`` (2,)."""
        self._sum = self._lam * self._sum + sample
        self._weight = self._lam * self._weight + 1.0
        if self._forget:
            self._prior_weight *= self._lam
