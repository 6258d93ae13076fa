"""The wearer's leg stiffness ``k~ = k L / (m g)``: a slowly varying state measured once per step.

Each step is matched against every slice of the :class:`~dualslip_ros.library.stiffness_set.StiffnessSet`;
the slice that fits it best (least ``chi2``) is continued along the stiffness axis
(:func:`..matching.stiffness_secant.stiffness_offset`), which measures ``u_i = log k~`` with variance
``v_i``. The state is their weighted mean with forgetting, ``lambda = 1 - 1 / memory``:

    W = sum lambda^(n-i) / v_i,   u = sum lambda^(n-i) u_i / v_i / W,
    var(u) = max(1, B) / W,   B = sum lambda^(n-i) (u_i - u)^2 / v_i / max(n_eff - 1, 1),

``B`` the Birge ratio: when the steps scatter more than their variances say (the templates' own error
differs from step to step), the mean's variance grows with it. A told stiffness enters as one measurement
``(log k~_0, sd_0^2)`` that is not forgotten. The estimate is kept within half a slice spacing of the set's
ends and flagged ``outside`` when it lies beyond them; the slice nearest it is the one matched and actuated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.config import EstimatorConfig

DEFAULT_MEMORY = EstimatorConfig.stiffness_memory  # steps: the configuration's default


@dataclass(frozen=True)
class StiffnessEstimate:
    """The wearer's ``k~`` and its standard deviation (NaN: not fitted, a set of one slice, or no step
    yet), the steps it rests on, whether it lies beyond the set's range, and the nearest slice."""

    value: float
    sd: float
    steps: int
    outside: bool
    slice: int


class StiffnessState:
    """The weighted mean of the steps' ``log k~`` (see the module docstring)."""

    def __init__(
        self,
        stiffness: np.ndarray,
        primary: int,
        memory: float = DEFAULT_MEMORY,
        prior: tuple[float, float] | None = None,
    ) -> None:
        """``stiffness``: the slices' ``k~`` (ascending); ``primary``: the slice before any step; ``prior``: a
        told ``(k~, relative sd)`` or None."""
        self.log_k = np.log(np.asarray(stiffness, dtype=float))
        self.primary = int(primary)
        self.forget = 1.0 - 1.0 / max(float(memory), 1.0)
        self.prior = prior
        half = 0.5 * float(np.min(np.diff(self.log_k))) if self.log_k.size > 1 else 0.0
        self.bounds = (float(self.log_k[0]) - half, float(self.log_k[-1]) + half)
        self.clear()

    def clear(self) -> None:
        self._w = self._wu = self._wuu = self._n = 0.0
        self.steps = 0

    def add(self, log_k: float, var: float) -> None:
        """One step's measurement ``log k~`` with its variance."""
        if not (math.isfinite(log_k) and math.isfinite(var) and var > 0.0):
            return
        lam, w = self.forget, 1.0 / var
        self._w = lam * self._w + w
        self._wu = lam * self._wu + w * log_k
        self._wuu = lam * self._wuu + w * log_k * log_k
        self._n = lam * self._n + 1.0
        self.steps += 1

    def estimate(self) -> StiffnessEstimate:
        """The current estimate: the primary slice's ``k~`` (sd NaN) before any step without a prior, and
        for a set of one slice."""
        if self.log_k.size == 1 or (self.steps == 0 and self.prior is None):
            return StiffnessEstimate(
                value=float(np.exp(self.log_k[self.primary])),
                sd=math.nan,
                steps=self.steps,
                outside=False,
                slice=self.primary,
            )
        w, wu, wuu = self._w, self._wu, self._wuu
        if self.prior is not None:
            k0, sd0 = self.prior
            w0 = 1.0 / max(sd0, 1e-6) ** 2
            u0 = math.log(k0)
            w, wu, wuu = w + w0, wu + w0 * u0, wuu + w0 * u0 * u0
        mean = wu / w
        scatter = max(wuu - wu * wu / w, 0.0)
        birge = scatter / max(self._n - 1.0, 1.0) if self._n > 1.5 else 1.0
        sd = math.sqrt(max(1.0, birge) / w)
        outside = not (self.log_k[0] <= mean <= self.log_k[-1])
        value = min(max(mean, self.bounds[0]), self.bounds[1])
        nearest = int(np.argmin(np.abs(self.log_k - value)))
        k = math.exp(value)
        return StiffnessEstimate(value=k, sd=k * sd, steps=self.steps, outside=bool(outside), slice=nearest)
