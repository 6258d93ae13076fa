"""The horizontal scale of the CoM velocity, measured against the GRF's impulse (Newton's second law).

Within a step the horizontal CoM velocity changes by the horizontal GRF impulse over the body mass, whatever
the gait and whatever the model: in the world frame gravity has no horizontal component, so
``v_x(t) = v_x(t_0) + u(t)``, ``u(t) = integral_{t_0}^{t} a_x dt``, ``a_x = (F_x,left + F_x,right) / m``.
A CoM source whose horizontal velocity is scaled by ``1 + s`` (leg odometry, a stride-length model) reports
``1 + s`` times that change. Per step, least squares of the measured ``v_x`` at the CoM stamps on

    v_x(t) = c_0 + c_1 (t - t_mean) + c_2 a_x(t) + (1 + s) u(t)

gives ``s`` and its standard error. ``c_1`` takes up a mean force the CoM velocity does not follow (a force
plate's zero offset, a CoM whose mean acceleration was removed) and ``c_2`` a lag between the two streams (a
first-order lag ``tau`` turns ``u(t)`` into ``u(t - tau) ~ u(t) - tau a_x(t)``), so neither reads as a scale.
The scale is relative to the body mass the estimator is told: a mass 3 % low reads as ``s = +3 %``.

:func:`grf_step_scale` is one step's ``(s, sd)`` from the step's CoM and both legs' GRF streams.
:class:`ScaleEvidence` keeps the last steps' estimates. Their mean over the steps within ``OUTLIER_MADS``
median absolute deviations of the median (a step that straddles a stumble or a change of gait is not the
CoM's scale) has the standard error ``se = sqrt(v / n)`` with ``v`` the per-step variance pooled from a prior
and the steps' scatter, ``v = (nu_0 v_0 + (n - 1) s^2) / (nu_0 + n - 1)`` (the conjugate prior of a normal
variance): ``v_0 = (PRIOR_RATIO sd_formal)^2``, the steps' median formal variance scaled by the scatter-to-
formal ratio of the evaluation set's training walks (1.5: the formal one leaves out that the residuals are
correlated in time, 5 with 5 % BW GRF noise, whose integral the formal one does not see), worth ``nu_0``
steps. The scale is **identified** once at least ``min_steps`` steps give ``|mean| / se`` beyond the
Student-t quantile (``nu_0 + n - 1`` degrees of freedom) of the two-sided probability a normal ``z`` leaves
(``z = 4``: 6e-5; 7.1 at 4 steps, 5.4 at 10): a sequential test, so that a
CoM without a scale error is taken as unscaled (the scale's prior then enters the published covariance
only), and one with a scale error is corrected by the measured scale.

Measured on the evaluation set (``accuracy``'s walks: 500 Hz, 1 % BW GRF and 0.01 m/s CoM noise), per
step as the estimator runs it: on the 38 walks whose CoM has no scale error (family, mismatch, the sensor
faults including a 10 ms GRF lag and 5 % BW GRF noise, the human walks) ``|mean| / se`` reached at most 0.69
of its critical value at any step; the two walks whose CoM is 4 % too fast were identified at their 4th step
(3.8 % and 3.6 %), 4.1 % and 3.7 % at their end (``|mean| / se`` 31 and 28).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm, t

# median absolute deviations (scaled to sd) beyond which a step's estimate is left out: a normal step lies
# beyond 4 sd with probability 6e-5, a step across a stumble or a change of gait far beyond
OUTLIER_MADS = 4.0
PRIOR_RATIO = 1.5  # the per-step scatter over the formal sd, median over the evaluation set's training walks
# nu_0: the steps the prior per-step variance is worth, as many as the scale needs before it can be identified
# (EstimatorConfig.scale_min_steps, 4): at the first identification the prior and the steps weigh alike
PRIOR_STEPS = 4.0
# least standard error of the mean: a run of identical steps is not infinitely sure (0.01 %, far below any
# CoM source's scale error)
MIN_SE = 1e-4
# steps the evidence keeps: a CoM source's scale drifts far slower than a gait changes, so four times the
# step path's other memories (EstimatorConfig.model_error_memory, 10 steps)
MEMORY_STEPS = 40


def step_scale(t: np.ndarray, vx: np.ndarray, ax: np.ndarray) -> tuple[float, float] | None:
    """``(s, sd)`` of one step from the CoM stamps ``t`` (s), the measured horizontal CoM velocity ``vx``
    (m/s) and the horizontal GRF acceleration ``ax = F_x / m`` (m/s^2) at those stamps; None where the step
    has too few samples or the impulse does not vary (nothing to compare)."""
    n = t.size
    if n < 12 or vx.size != n or ax.size != n:
        return None
    u = np.empty(n)
    u[0] = 0.0
    np.cumsum(0.5 * (ax[1:] + ax[:-1]) * np.diff(t), out=u[1:])
    design = np.column_stack((np.ones(n), t - t.mean(), ax, u))
    try:
        coef, _, rank, _ = np.linalg.lstsq(design, vx, rcond=None)
    except np.linalg.LinAlgError:
        return None
    if rank < 4:
        return None
    resid = vx - design @ coef
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = np.linalg.inv(design.T @ design) * float(resid @ resid) / (n - 4)
    sd = math.sqrt(cov[3, 3]) if cov[3, 3] > 0.0 else math.nan
    s = float(coef[3]) - 1.0
    return (s, sd) if math.isfinite(s) and math.isfinite(sd) and sd > 0.0 else None


@dataclass(frozen=True)
class ScaleVerdict:
    """The evidence so far: robust mean ``scale``, its standard error ``se``, the steps used, and whether
    the scale is identified (see :class:`ScaleEvidence`)."""

    scale: float
    se: float
    steps: int
    identified: bool

    @property
    def z(self) -> float:
        return self.scale / self.se if self.se > 0.0 else 0.0


NO_EVIDENCE = ScaleVerdict(scale=0.0, se=math.inf, steps=0, identified=False)  # before any step


class ScaleEvidence:
    """The horizontal CoM scale over the last ``memory`` steps (see the module docstring)."""

    def __init__(self, *, z: float, min_steps: int, memory: int = MEMORY_STEPS) -> None:
        """``z``: the normal quantile of the test's two-sided tail; ``min_steps``: the least steps before
        the scale is identified; ``memory``: steps kept."""
        self.z, self.min_steps = float(z), max(int(min_steps), 2)
        memory = max(int(memory), self.min_steps)
        self._steps: deque[tuple[float, float]] = deque(maxlen=memory)
        # the critical |mean| / se for n steps is _critical[n] (PRIOR_STEPS + n - 1 degrees of freedom)
        tail = float(norm.sf(self.z))
        self._critical = [float(t.isf(tail, PRIOR_STEPS + n - 1)) for n in range(memory + 1)]
        self.verdict = NO_EVIDENCE

    def clear(self) -> None:
        self._steps.clear()
        self.verdict = NO_EVIDENCE

    def add(self, step: tuple[float, float] | None) -> ScaleVerdict:
        """Take one step's ``(s, sd)`` (None: nothing measured) and return the evidence."""
        if step is not None:
            self._steps.append(step)
        if len(self._steps) < 2:
            return self.verdict
        est = np.array(self._steps)
        s, sd = est[:, 0], est[:, 1]
        med = float(np.median(s))
        mad = 1.4826 * float(np.median(np.abs(s - med)))
        keep = np.abs(s - med) <= OUTLIER_MADS * np.maximum(np.maximum(sd, mad), 1e-3)
        n = int(np.count_nonzero(keep))
        if n < 2:
            return self.verdict
        mean = float(np.mean(s[keep]))
        v0 = (PRIOR_RATIO * float(np.median(sd[keep]))) ** 2
        pooled = (PRIOR_STEPS * v0 + (n - 1) * float(np.var(s[keep], ddof=1))) / (PRIOR_STEPS + n - 1)
        se = max(math.sqrt(pooled / n), MIN_SE)
        identified = n >= self.min_steps and abs(mean) > self._critical[n] * se
        self.verdict = ScaleVerdict(scale=mean, se=se, steps=n, identified=identified)
        return self.verdict


def grf_step_scale(
    ct: np.ndarray, vx: np.ndarray, grf: tuple[tuple[np.ndarray, np.ndarray], ...], body_mass: float
) -> tuple[float, float] | None:
    """:func:`step_scale` of a step from its CoM stamps ``ct`` and horizontal velocity ``vx`` (world m/s)
    and both legs' GRF ``grf`` (each leg's stamps and world forces (n, 2), N) for a wearer of ``body_mass``
    (kg): the legs' horizontal force at the CoM stamps over the mass. None where a stream is too thin."""
    (ta, fa), (tb, fb) = grf
    if ct.size < 12 or ta.size < 2 or tb.size < 2:
        return None
    ax = (np.interp(ct, ta, fa[:, 0]) + np.interp(ct, tb, fb[:, 0])) / body_mass
    return step_scale(ct, vx, ax)
