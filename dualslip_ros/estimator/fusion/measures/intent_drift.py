"""How much this walker's intent drifts from step to step, measured online: the intent filter's ``Q``.

The filter models the intent as a random walk, ``x_k = x_{k-1} + w_k``, ``w ~ N(0, Q)``, and every step's
mean CoM velocity as ``u_k = x_k + n_k``, ``n ~ N(0, R)`` (here in intent coordinates: speed
``hypot(v_x, v_z)`` and slope ``atan2(v_z, |v_x|)``, :func:`~dualslip_ros.model.ground_frame.speed_and_slope`;
a constant CoM bias and the legs' asymmetry, which cancels two steps apart, drop out of the differences
below). Differences of one leg's steps then have

    Var(u_k - u_{k-2}) = 2 R + 2 Q,        Var(u_k - u_{k-4}) = 2 R + 4 Q,

so ``Q = (E[d_4^2] - E[d_2^2]) / 2`` whatever ``R`` is (the noise of the sensors, of the gait events, of
the mid-stance windows: no noise model enters). Per component, with ``lambda = 1 - 1 / memory``,

    Q_k = max(0, (w_0 lambda^n Q_0 + sum_i lambda^(k-i) (d_4,i^2 - d_2,i^2) / 2)
                 / (w_0 lambda^n + sum_i lambda^(k-i))),

``Q_0`` the configured random walk (``process_speed``, ``process_slope_deg``), its prior worth ``w_0``
steps and forgotten as the steps are: the configured value is a start, the walker's own steps replace it.
A walker on steady ground has ``Q`` near 0 and the filter averages its steps; one who speeds up steadily
has ``Q`` near ``6 a^2`` (``a`` the change per step) and the filter follows. Differences over a change of
intent that the filter took as one (a restart of the intent) are left out: the restart holds the change.
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.fusion.measures.running_mean import RunningMean
from dualslip_ros.model.ground_frame import speed_and_slope


class IntentDrift:
    """``Q`` (2,) of ``(speed, slope)`` in library units (variances per step), see the module docstring."""

    LAGS = 4  # steps of history: d_2 and d_4 are one leg's differences

    def __init__(self, prior: np.ndarray, *, prior_steps: float, memory: float) -> None:
        """``prior`` (2,): the configured random walk, ``Q_0``, worth ``prior_steps`` steps at the start;
        ``memory``: steps."""
        self.prior = np.asarray(prior, dtype=float)
        self._mean = RunningMean(prior_steps, memory, forget_prior=True)
        self.clear()

    def clear(self) -> None:
        self._mean.clear()
        self._history: list[np.ndarray] = []

    @property
    def value(self) -> np.ndarray:
        """``Q`` per component (variances per step, library units), never negative."""
        return np.maximum(self._mean.mean(self.prior), 0.0)

    def add(self, mean_velocity: np.ndarray, restart: bool = False, changed: bool = False) -> None:
        """One step's mean CoM velocity ``(v_x, v_z)`` (2,), taken as the intent (speed, slope) it gives
        (:func:`~dualslip_ros.model.ground_frame.speed_and_slope`). ``restart``: the step does not follow the
        previous one (a gap), the history starts again from it; ``changed``: the filter took the step as a
        change of intent, so no difference reaches back over it."""
        vx, vz = (float(c) for c in mean_velocity)
        u = np.array(speed_and_slope(vx, vz))
        if restart or changed or not np.all(np.isfinite(u)):
            # a step holding a change is of neither intent; after a gap the next step starts the history
            self._history = [u] if restart and np.all(np.isfinite(u)) else []
            return
        self._history = [*self._history[-self.LAGS :], u]
        if len(self._history) == self.LAGS + 1:
            d2 = u - self._history[-3]
            d4 = u - self._history[0]
            self._mean.add(0.5 * (d4 * d4 - d2 * d2))
