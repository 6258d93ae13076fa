"""The intent filter: a random walk of (speed, slope) between steps, a Kalman update per step, a jump gate.

Intent is ``x_k = x_{k-1} + w``, ``w ~ N(0, Q)``; a step's measurement ``m`` with covariance ``R`` updates it
by ``P^- = P + Q``, ``S = P^- + R``, ``K = P^- S^-1``, ``x = x^- + K (m - x^-)``, ``P = (I - K) P^-``. A
measurement beyond the gate ``(m - x^-)^T S^-1 (m - x^-) > change_gate`` is a change of intent and replaces
the prior (an interacting-model filter with a uniform jump component reduces to this), so a slope step is
followed within one or two steps while steady walking averages. The 2 x 2 algebra is in floats (a symmetric
matrix as ``(a, b, d) = [[a, b], [b, d]]``): numpy's calls would cost more than the arithmetic.
"""

from __future__ import annotations

import numpy as np

Sym = tuple[float, float, float]  # the symmetric 2 x 2 [[a, b], [b, d]] as (a, b, d)
Prior = tuple[float, float, tuple[tuple[float, float], tuple[float, float]]]


class IntentFilter:
    """Mean and covariance of (speed, slope) in library units (see the module docstring)."""

    def __init__(self, process: np.ndarray, floor: np.ndarray, gate: float) -> None:
        self._q = process
        self._floor = _sym(floor)
        self._gate = float(gate)
        self.reset()

    def reset(self) -> None:
        self.mean: np.ndarray | None = None
        self.cov = np.eye(2)
        self.steps = 0
        self.jumped = False  # the latest update was a change of intent

    def prior(self) -> Prior | None:
        """The predicted intent and the inverse of its covariance ``P + Q`` (None before the first step)."""
        if self.mean is None:
            return None
        a, b, d = sym_inv(*_sym(self.cov + self._q))
        return float(self.mean[0]), float(self.mean[1]), ((a, b), (b, d))

    def measurement_covariance(self, information: np.ndarray, scale: float) -> Sym:
        """``R = J^-1 scale + floor`` of a measurement with Fisher information ``J``."""
        ja, jb, jd = _sym(information)
        ia, ib, id_ = sym_inv(ja + 1e-12, jb, jd + 1e-12)
        fa, _, fd = self._floor
        return ia * scale + fa, ib * scale, id_ * scale + fd

    def update(self, speed: float, slope: float, r: Sym) -> None:
        """Update by the measurement ``(speed, slope)`` with covariance ``r``; restart from it at a jump."""
        self.jumped = self.mean is None or not self._kalman(speed, slope, r)
        if self.jumped:
            self.mean = np.array([speed, slope])
            self.cov = np.array([[r[0], r[1]], [r[1], r[2]]])
        self.steps += 1

    def _kalman(self, speed: float, slope: float, r: Sym) -> bool:
        pa, pb, pd = _sym(self.cov + self._q)
        sa, sb, sd = sym_inv(pa + r[0], pb + r[1], pd + r[2])
        m0, m1 = float(self.mean[0]), float(self.mean[1])  # type: ignore[index]
        d0, d1 = speed - m0, slope - m1
        if d0 * (sa * d0 + sb * d1) + d1 * (sb * d0 + sd * d1) > self._gate:
            return False
        k00, k01 = pa * sa + pb * sb, pa * sb + pb * sd
        k10, k11 = pb * sa + pd * sb, pb * sb + pd * sd
        self.mean = np.array([m0 + k00 * d0 + k01 * d1, m1 + k10 * d0 + k11 * d1])
        c00 = (1.0 - k00) * pa - k01 * pb
        c01 = (1.0 - k00) * pb - k01 * pd
        c10 = -k10 * pa + (1.0 - k11) * pb
        c11 = -k10 * pb + (1.0 - k11) * pd
        off = 0.5 * (c01 + c10)
        self.cov = np.array([[c00, off], [off, c11]])
        return True


def _sym(m: np.ndarray) -> Sym:
    """``(a, b, d)`` of a symmetric 2 x 2 matrix ``[[a, b], [b, d]]`` (b: the mean of the off-diagonals)."""
    return float(m[0, 0]), 0.5 * (float(m[0, 1]) + float(m[1, 0])), float(m[1, 1])


def sym_inv(a: float, b: float, d: float) -> Sym:
    """Inverse of the symmetric 2 x 2 ``[[a, b], [b, d]]`` as ``(a, b, d)``; ZeroDivisionError if singular."""
    det = a * d - b * b
    return d / det, -b / det, a / det
