"""The reference leg actuation of the matched gait (Eqs 4, 9, 14, 15), aligned to the observed events.

The matched gait is the library interpolated at the estimated ``(speed, slope)``. Each leg runs
through the stride of the periodic gait, driven by its own last observed contact event:

* stance, for ``s`` seconds since its touchdown: first as leading leg B (Eq 9)
  ``l = free_length_td + beta_b s`` until its mid-stance at ``s = t_end - t_td``, where by Eq 15
  ``l = free_length_ms``; then as trailing leg A (Eq 4) ``l = free_length_ms + beta_a s'`` with
  ``s' = s - (t_end - t_td)`` up to lift-off at ``s' = t_lo``, where by Eq 14 ``l = free_length_lo``.
  The axial force is ``k (l - L)`` with the template's actual leg length ``L`` at that instant;
* swing, from its lift-off to the next touchdown (``t_end + t_td - t_lo`` of the stride): the free
  length moves linearly from ``free_length_lo`` to ``free_length_td`` and the axial force is 0.

Observed events are threshold crossings; the template's offsets between the model's exact TD/LO and
its threshold crossings are removed first. All values are carried over to the wearer by dynamic
similarity (lengths x L_w/L_0, times x sqrt(L_w g_0 / (L_0 g_w))), stiffness is the wearer's.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from math import isnan

import numpy as np

from dualslip_ros.estimator.scaling import Similarity
from dualslip_ros.library.gait_library import GaitLibrary


@dataclass(frozen=True)
class LegActuation:
    """Reference of one leg: free length (m), its rate (m/s), axial force (N), stance or swing."""

    free_length: float
    free_length_rate: float
    axial_force: float
    in_stance: bool


@dataclass(frozen=True)
class ActuationReference:
    """Both legs' reference at ``stamp``, the phase (0..1) in the current step and the next touchdown."""

    stamp: float
    left: LegActuation
    right: LegActuation
    phase: float
    next_touchdown_angle: float
    next_free_length_td: float
    next_free_length_lo: float


@dataclass(frozen=True)
class MatchedGait:
    """The gait interpolated at the estimate, in the wearer's units (m, s, m/s, rad, N/m)."""

    free_length_ms: float
    free_length_td: float
    free_length_lo: float
    beta_a: float
    beta_b: float
    touchdown_angle: float
    t_td: float
    t_lo: float
    t_end: float
    td_offset: float  # threshold TD crossing minus model TD (s)
    lo_offset: float  # model LO minus threshold LO crossing (s)
    stiffness: float
    length_bounds: tuple[float, float]
    # Template actual leg lengths over the stance of one leg (as B from TD, then as A), wearer units.
    stance_time: np.ndarray
    stance_length: np.ndarray

    def __post_init__(self) -> None:
        # stance_leg() runs for every com sample: a scalar np.interp costs more than the rest of it, so
        # the table is kept as Python lists too, for _interp (np.interp's arithmetic, bit for bit).
        xp = np.asarray(self.stance_time, dtype=np.float64)
        fp = np.asarray(self.stance_length, dtype=np.float64)
        table = None
        if xp.ndim == 1 and xp.shape == fp.shape and xp.size >= 1 and bool(np.all(np.diff(xp) >= 0.0)):
            table = (xp.tolist(), fp.tolist())
        object.__setattr__(self, "_table", table)

    def _actual_length(self, s: float) -> float:
        table = self._table  # type: ignore[attr-defined]
        if table is None:
            return float(np.interp(s, self.stance_time, self.stance_length))
        return _interp(s, table[0], table[1])

    @classmethod
    def at(
        cls, lib: GaitLibrary, threshold_events: np.ndarray, speed: float, slope: float, sim: Similarity, stiffness: float
    ) -> MatchedGait:
        """Interpolate the library at ``(speed, slope)`` (library units) and scale to the wearer."""
        ci, cj, w = lib.neighbours(speed, slope)
        p = np.tensordot(w, lib.params[ci, cj], axes=1)
        ev = np.tensordot(w, lib.events[ci, cj], axes=1)
        thr = np.tensordot(w, threshold_events[ci, cj], axes=1)
        tm = np.tensordot(w, lib.templates[ci, cj].astype(float), axes=1)
        n1, n2, _ = (int(v) for v in lib.template_phase_samples)
        t = tm[lib.channel("t")]
        la, lb = tm[lib.channel("length_a")], tm[lib.channel("length_b")]
        t_td, t_lo, t_end = (float(v) for v in ev)
        # One leg's stance: as leg B from TD (samples n1..end), then as leg A from mid-stance (0..n1+n2).
        st = np.concatenate([t[n1:] - t_td, t[: n1 + n2] + (t_end - t_td)])
        sl = np.concatenate([lb[n1:], la[: n1 + n2]])
        ok = np.isfinite(sl)
        # The two halves meet at t_end - t_td, where interpolated knots can cross by rounding (1e-8 s):
        # np.interp and _interp need the knots non-decreasing.
        st, sl = np.maximum.accumulate(st[ok]), sl[ok]
        free = lib.params[..., [3, 4, 6]][lib.feasible]
        bounds = (float(np.min(free)) * sim.length, float(np.max(free)) * sim.length)
        return cls(
            free_length_ms=float(p[3]) * sim.length,
            free_length_td=float(p[4]) * sim.length,
            free_length_lo=float(p[6]) * sim.length,
            beta_a=float(p[8]) * sim.rate,
            beta_b=float(p[9]) * sim.rate,
            touchdown_angle=float(p[10]),
            t_td=t_td * sim.time,
            t_lo=t_lo * sim.time,
            t_end=t_end * sim.time,
            td_offset=max(float(thr[0]) - t_td, 0.0) * sim.time,
            lo_offset=max(t_lo - float(thr[1]), 0.0) * sim.time,
            stiffness=stiffness,
            length_bounds=bounds,
            stance_time=st * sim.time,
            stance_length=sl * sim.length,
        )

    @property
    def stance_duration(self) -> float:
        return self.t_end - self.t_td + self.t_lo

    @property
    def swing_duration(self) -> float:
        return max(self.t_end + self.t_td - self.t_lo, 1e-3)

    def _clamp(self, length: float) -> float:
        return min(max(length, self.length_bounds[0]), self.length_bounds[1])

    def stance_leg(self, since_touchdown: float) -> LegActuation:
        """Reference of a leg ``since_touchdown`` seconds after its (threshold) touchdown."""
        s = max(since_touchdown + self.td_offset, 0.0)
        t_b = self.t_end - self.t_td
        if s <= t_b:
            free, rate = self.free_length_td + self.beta_b * s, self.beta_b
        elif s <= t_b + self.t_lo:
            free, rate = self.free_length_ms + self.beta_a * (s - t_b), self.beta_a
        else:  # later than the gait's lift-off: hold the lift-off length
            free, rate = self.free_length_lo, 0.0
        actual = self._actual_length(s)
        free = self._clamp(free)
        return LegActuation(free, rate, max(self.stiffness * (free - actual), 0.0), True)

    def swing_leg(self, since_liftoff: float) -> LegActuation:
        """Reference of a leg ``since_liftoff`` seconds after its (threshold) lift-off."""
        s = max(since_liftoff - self.lo_offset, 0.0)
        rate = (self.free_length_td - self.free_length_lo) / self.swing_duration
        if s >= self.swing_duration:
            return LegActuation(self._clamp(self.free_length_td), 0.0, 0.0, False)
        return LegActuation(self._clamp(self.free_length_lo + rate * s), rate, 0.0, False)

    def phase(self, since_touchdown: float) -> float:
        """Phase (0..1) in the paper's step (mid-stance to mid-stance) from the latest touchdown."""
        tau = since_touchdown + self.td_offset + self.t_td
        if tau >= self.t_end:  # past mid-stance of the leg that touched down: the next step
            tau -= self.t_end
        return min(max(tau / self.t_end, 0.0), 1.0 - 1e-9)


def _interp(x: float, xp: list[float], fp: list[float]) -> float:
    """``float(np.interp(x, xp, fp))`` for a scalar ``x`` and non-decreasing ``xp``, without numpy.

    The same steps as numpy's C implementation for one point (whose slope is computed in place): clamp
    outside ``xp``, exact ``fp`` at a knot, ``slope * (x - xp[j]) + fp[j]`` inside, and its fall-backs
    when that gives NaN; so the result is identical.
    """
    n = len(xp)
    if n == 1:
        return fp[0]
    if isnan(x):
        return x
    if x > xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    j = bisect_right(xp, x) - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out
