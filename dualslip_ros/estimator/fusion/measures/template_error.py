"""How far this walker's templates are off, measured online from their disagreement with the kinematics.

Per step the template match ``m`` and the intent the step's mean CoM velocity gives, ``k`` (speed
``hypot(v_x, v_z)``, slope ``atan2(v_z, |v_x|)``, :func:`~dualslip_ros.model.ground_frame.speed_and_slope`;
the velocity corrected by the filter's biases), are two
measurements of one intent: ``d = m - k = e + n_T - n_K`` with ``e`` the templates' error (another member of
the gait family, another leg, a human) and ``n_T``, ``n_K`` the two measurements' noise of known variance.
Covariance matching (innovation-based adaptive estimation): the templates' error variance is the running
mean of ``d^2`` less that noise,

    E_k = max(E_0, (w_0 E_0 + sum_i lambda^(k-i) max(d_i^2 - var n_T,i - var n_K,i, 0))
                   / (w_0 + sum_i lambda^(k-i))),

per component, ``E_0`` the calibrated model error (its prior, worth ``w_0`` steps),
``lambda = 1 - 1 / memory`` (a new walker, a new gait forgets the old). A walker whose templates are 0.5 deg
off is weighted as such after a few steps; one whose templates fit is weighted by the calibration.

``d`` also holds what the CoM's own error does to the kinematics (a vertical offset ``b_z`` moves ``k`` by
``b_z / v`` and the match by ``c b_z / v``): a biased CoM makes the templates count less, never more.
"""

from __future__ import annotations

import math

import numpy as np

from dualslip_ros.estimator.fusion.filter.linalg2 import inv2
from dualslip_ros.estimator.fusion.measures.running_mean import RunningMean
from dualslip_ros.model.ground_frame import speed_and_slope


class TemplateError:
    """``E`` (2,) of ``(speed, slope)`` in library units, from its prior and the steps' disagreements."""

    def __init__(self, prior: np.ndarray, *, prior_steps: float, memory: float) -> None:
        """``prior`` (2,): ``E_0``, worth ``prior_steps`` steps for good; ``memory``: steps."""
        self.prior = np.asarray(prior, dtype=float)
        self._mean = RunningMean(prior_steps, memory, forget_prior=False)

    def clear(self) -> None:
        self._mean.clear()

    @property
    def value(self) -> np.ndarray:
        """``E`` per component (variances), at least the prior."""
        return np.maximum(self.prior, self._mean.mean(self.prior))

    def add(self, disagreement: np.ndarray, noise_var: np.ndarray) -> None:
        """One step's ``d = m - k`` (2,) and the variance of ``n_T - n_K`` (2,)."""
        d = np.asarray(disagreement, dtype=float)
        if not np.all(np.isfinite(d)):
            return
        self._mean.add(np.maximum(d * d - np.asarray(noise_var, dtype=float), 0.0))

    def add_step(
        self, match: tuple[float, float], r_t: np.ndarray, velocity: tuple[float, float], r_k: np.ndarray
    ) -> None:
        """One step's template match ``m = (v, theta)`` (covariance ``r_t``) against the intent ``k`` its mean
        CoM velocity gives, ``velocity`` = ``(v_x, v_z)`` with the CoM's biases taken off (covariance ``r_k``;
        library units): :meth:`add` of ``d = m - k``."""
        vx, vz = velocity
        v2 = max(vx * vx + vz * vz, 1e-12)  # floored: the slope's noise divides by it
        # the speed as sqrt(v2), not by the conversion's hypot (which moves grf_only's estimates by 2e-11)
        kin = np.array([math.sqrt(v2), speed_and_slope(vx, vz)[1]])
        noise = np.diag(r_t) + np.array([r_k[0, 0], r_k[1, 1] / v2])
        self.add(np.asarray(match) - kin, noise)


class PrefixError:
    """How far this walker's step prefixes are off the whole step's match, measured online (the touchdown's
    provisional estimate). A prefix matched at leg B's touchdown (key: that touchdown's stamp)
    is kept until the whole step it began is matched; ``d = m_prefix - m_step`` is then one sample of the
    prefix's own error beyond the whole step's (both made of the same step's samples), and its variance is
    estimated as :class:`TemplateError` does, ``E_p = max(E_0, running mean of max(d^2 - var, 0))``, with the
    calibrated model error as ``E_0``. The prefix's update adds ``E_p`` to the templates' error, so that a
    walker whose prefixes wander moves its provisional estimates as little as they deserve."""

    def __init__(self, prior: np.ndarray, *, prior_steps: float, memory: float) -> None:
        """``prior`` (2,): ``E_0``, worth ``prior_steps`` steps for good; ``memory``: steps."""
        self._error = TemplateError(prior, prior_steps=prior_steps, memory=memory)
        self._pending: tuple[float, np.ndarray, np.ndarray] | None = None  # the latest: key, match, var

    def clear(self) -> None:
        self._error.clear()
        self._pending = None

    @property
    def value(self) -> np.ndarray:
        """``E_p`` per component (variances, library units)."""
        return self._error.value

    def expect(self, key: float, match: np.ndarray, var: np.ndarray) -> None:
        """A prefix's match ``(v, theta)`` and its variance (2,), made at leg B's touchdown ``key`` (s)."""
        self._pending = (float(key), np.asarray(match, dtype=float), np.asarray(var, dtype=float))

    def settle(self, key: float, match: np.ndarray, var: np.ndarray) -> None:
        """The whole step begun at leg B's touchdown ``key`` (s), matched at ``match`` with variance ``var``:
        the prefix made at that touchdown, if any, is scored against it and forgotten."""
        got, self._pending = self._pending, None  # a prefix whose step was never matched is stale
        if got is not None and got[0] == key:
            self._error.add(got[1] - np.asarray(match, dtype=float), got[2] + np.asarray(var, dtype=float))


class KinematicScatter:
    """The noise of the mean CoM velocity the filter is given (2,) (library units), measured online on the
    walker's steps: two steps apart (one leg's) the legs' asymmetry cancels, so ``d_k = y_k - y_{k-2}`` has
    twice a step mean's variance ``R`` while the intent holds. ``R = (w_0 lambda^n R_0 + sum_i lambda^(n-i)
    d_i^2 / 2) / (w_0 lambda^n + sum_i lambda^(n-i))``: the running mean of ``d^2 / 2`` (``lambda = 1 - 1 /
    memory``) with the noise model's ``R_0`` (the sensor noise over the samples plus ``kinematic_noise``)
    worth ``w_0`` steps at the start and forgotten as the steps are, each ``d`` beyond ``GATE`` of the present
    estimate's sd (or the noise model's, whichever is larger) left out (a change of intent, a stumble, a step
    cut short by dropouts: not noise). The prior is a start, not a floor: the noise model is a guess the
    walker's own steps replace."""

    # sds beyond which a difference is no noise: a normal one lies beyond with probability 6e-7, a change of
    # intent or a step cut short far beyond
    GATE = 5.0

    def __init__(self, *, prior_steps: float, memory: float) -> None:
        """The noise model worth ``prior_steps`` steps at the start; ``memory``: steps."""
        self._mean = RunningMean(prior_steps, memory, forget_prior=True)
        self.clear()

    def clear(self) -> None:
        self._mean.clear()
        self._history: list[np.ndarray] = []

    def value(self, prior: np.ndarray) -> np.ndarray:
        """``R`` per component (variances) for a mean velocity whose noise model says ``prior`` (2,)."""
        return self._mean.mean(prior)

    def add(self, mean_velocity: np.ndarray, prior: np.ndarray, restart: bool = False) -> None:
        """One step's mean velocity (2,); ``restart``: it does not follow the previous step (a gap), and the
        steps before it are not of this walk."""
        y = np.asarray(mean_velocity, dtype=float)
        if restart:
            self._history.clear()
            return
        if len(self._history) == 2 and np.all(np.isfinite(y)):
            d = y - self._history[0]
            half = 0.5 * d * d
            # the gate never below the noise model's: an estimate from a few steps could lock out the walker's
            # real noise
            if np.all(half <= self.GATE**2 * np.maximum(self.value(prior), prior)):
                self._mean.add(half)
        self._history = [*self._history[-1:], y]


class LegAsymmetry:
    """The legs' asymmetry of a step's mean CoM velocity (m/s), learnt over the walk: half the difference
    of consecutive steps' means, signed by the leg that touches down in the step (+ left),
    ``delta = (y_L - y_R) / 2``, its running mean over ``memory`` steps. A step's mean less
    ``sign delta`` is the stride's, without the stride's lag: in a ramp the signed differences alternate and
    cancel, where a stride mean lags by half a step's change. A step that the filter took as a change of
    intent is left out (its difference is the change, not the legs)."""

    GATE = (
        5.0  # sds of a step mean's noise beyond which a half difference is no asymmetry (as KinematicScatter)
    )

    def __init__(self, *, memory: float, gap: float) -> None:
        """``memory``: steps; ``gap`` (s): a step that starts further from the previous one's end does not
        follow it."""
        self._mean = RunningMean(0.0, memory, forget_prior=False)
        self._gap = float(gap)
        self.clear()

    def clear(self) -> None:
        self._mean.clear()
        self._prev: tuple[np.ndarray, float, float] | None = None

    @staticmethod
    def _sign(side: str) -> float:
        return 1.0 if side == "left" else -1.0

    def correction(self, side: str) -> np.ndarray:
        """What to take off the mean of a step in which ``side`` touches down (m/s, (2,))."""
        if not self._mean.has_samples:
            return np.zeros(2)
        return self._sign(side) * self._mean.mean(np.zeros(2))

    def add(
        self,
        mean_velocity: np.ndarray,
        side: str,
        start: float,
        end: float,
        changed: bool,
        noise_sd: np.ndarray,
    ) -> None:
        """One step's mean (m/s) over ``[start, end]``, in which ``side`` touches down; ``changed``: the
        filter took the step as a change of intent; ``noise_sd`` (2,): a step mean's noise (m/s), beyond
        ``GATE`` times which a half difference is a change (a ramp, a step cut short), not the legs."""
        y = np.asarray(mean_velocity, dtype=float)
        sign = self._sign(side)
        prev, self._prev = self._prev, (y, sign, end)
        if prev is None or changed or prev[1] == sign or abs(prev[2] - start) > self._gap:
            return
        half = 0.5 * sign * (y - prev[0])
        if not np.all(np.isfinite(half)) or np.any(np.abs(half) > self.GATE * np.asarray(noise_sd)):
            return
        self._mean.add(half)


def misfit_variance(information: np.ndarray, excess: float, kappa: float) -> np.ndarray:
    """``kappa diag(J^-1) max(0, chi2 - dof)`` (2,): how far a misfit of that excess chi2 can move a match of
    Fisher information ``J`` (zeros where ``J`` is singular)."""
    inv = inv2(0.5 * (information + information.T) + 1e-12 * np.eye(2))
    if not np.all(np.isfinite(inv)):
        return np.zeros(2)
    return kappa * np.abs(np.diag(inv)) * max(float(excess), 0.0)
