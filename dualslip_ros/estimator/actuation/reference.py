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

import math
from bisect import bisect_right
from dataclasses import dataclass
from math import isnan

import numpy as np

from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.gait_members import GaitMembers
from dualslip_ros.model.similarity import Similarity, WearerScaling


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
        cls,
        lib: GaitLibrary,
        threshold_events: np.ndarray,
        speed: float,
        slope: float,
        sim: Similarity,
        stiffness: float,
        member: float | None = None,
        members: GaitMembers | None = None,
        bounds: tuple[float, float] | None = None,
    ) -> MatchedGait:
        """Interpolate the library at ``(speed, slope)`` (library units) and the family's member coordinate
        (index units, None: the default gait) and scale to the wearer. ``threshold_events`` (ns, nt, nm, 2);
        ``members`` and ``bounds`` (:func:`free_length_bounds`) when the caller has them already."""
        members = GaitMembers.of(lib) if members is None else members
        m = float(members.default if member is None else member)
        ci, cj, ck, w = members.corners(speed, slope, m)
        p = np.tensordot(w, members.params[ci, cj, ck], axes=1)
        ev = np.tensordot(w, members.events[ci, cj, ck], axes=1)
        thr = np.tensordot(w, threshold_events[ci, cj, ck], axes=1)
        tm = np.tensordot(w, members.templates[ci, cj, ck].astype(float), axes=1)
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
        low, high = free_length_bounds(lib, members) if bounds is None else bounds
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
            length_bounds=(low * sim.length, high * sim.length),
            stance_time=st * sim.time,
            stance_length=sl * sim.length,
        )

    def schedule(self) -> FreeLengthSchedule | None:
        """The free-length schedule of one step of this gait (:func:`free_length_schedule`)."""
        return free_length_schedule(
            l_ms=self.free_length_ms,
            l_td=self.free_length_td,
            l_lo=self.free_length_lo,
            beta_a=self.beta_a,
            beta_b=self.beta_b,
            t_td=self.t_td,
            t_lo=self.t_lo,
            t_end=self.t_end,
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
        force = max(self.stiffness * (free - actual), 0.0)
        return LegActuation(free_length=free, free_length_rate=rate, axial_force=force, in_stance=True)

    def swing_leg(self, since_liftoff: float) -> LegActuation:
        """Reference of a leg ``since_liftoff`` seconds after its (threshold) lift-off."""
        s = max(since_liftoff - self.lo_offset, 0.0)
        rate = (self.free_length_td - self.free_length_lo) / self.swing_duration
        if s >= self.swing_duration:
            free = self._clamp(self.free_length_td)
            return LegActuation(free_length=free, free_length_rate=0.0, axial_force=0.0, in_stance=False)
        free = self._clamp(self.free_length_lo + rate * s)
        return LegActuation(free_length=free, free_length_rate=rate, axial_force=0.0, in_stance=False)

    def phase(self, since_touchdown: float) -> float:
        """Phase (0..1) in the paper's step (mid-stance to mid-stance) from the latest touchdown."""
        tau = since_touchdown + self.td_offset + self.t_td
        if tau >= self.t_end:  # past mid-stance of the leg that touched down: the next step
            tau -= self.t_end
        return min(max(tau / self.t_end, 0.0), 1.0 - 1e-9)


@dataclass(frozen=True)
class FreeLengthSchedule:
    """The free-length schedule of one step (piecewise linear, Eqs 4, 9, 14, 15), wearer units.

    ``times`` from the start of the step (mid-stance of the stance leg A) to its end (mid-stance of leg B):
    ``0, t_TD, t_LO, t_END``. Rows of ``lengths``/``rates`` follow ``times`` (the rate of the segment
    that starts
    there), columns are (leg A, leg B). In swing a leg's free length moves linearly from ``free_length_lo`` to
    ``free_length_td`` over the swing ``t_END + t_TD - t_LO``, as in the actuation.
    """

    times: tuple[float, ...]
    lengths: tuple[tuple[float, float], ...]
    rates: tuple[tuple[float, float], ...]


def free_length_schedule(
    l_ms: float,
    l_td: float,
    l_lo: float,
    beta_a: float,
    beta_b: float,
    t_td: float,
    t_lo: float,
    t_end: float,
) -> FreeLengthSchedule | None:
    """The schedule of a step: leg A ``l_MS + beta_A t`` (Eq 4) to ``l_LO`` at ``t_LO`` (Eq 14), then
    swing; leg B
    swing, ``l_TD`` at ``t_TD``, ``l_TD + beta_B (t - t_TD)`` (Eq 9) to ``l_MS`` at ``t_END`` (Eq 15).
    None when
    the swing has no duration or a value is not finite."""
    swing = t_end + t_td - t_lo
    if not swing > 0.0:
        return None
    r_sw = (l_td - l_lo) / swing
    l_swing_start = l_lo + r_sw * (t_end - t_lo)  # leg B at mid-stance of A = leg A at the end of the step
    times = (0.0, t_td, t_lo, t_end)
    lengths = (
        (l_ms, l_swing_start),
        (l_ms + beta_a * t_td, l_td),
        (l_lo, l_td + beta_b * (t_lo - t_td)),
        (l_swing_start, l_ms),
    )
    rates = ((beta_a, r_sw), (beta_a, beta_b), (r_sw, beta_b), (r_sw, beta_a))
    if not all(math.isfinite(v) for v in (*times, *np.ravel(lengths), *np.ravel(rates))):
        return None
    return FreeLengthSchedule(times=times, lengths=lengths, rates=rates)


def step_schedule(
    lib: GaitLibrary, wearer: WearerScaling, speed: float, slope: float, member: float | None = None
) -> FreeLengthSchedule | None:
    """The schedule of the library's gait at ``speed`` (wearer m/s), ``slope`` (rad) and the family's member
    coordinate (None: the default gait), carried over to the wearer by dynamic similarity; None if the library
    has no feasible gait or the schedule is not finite."""
    members = GaitMembers.of(lib)
    if not members.feasible.any():
        return None
    sim = Similarity.between(wearer, mass=lib.mass, length=lib.nominal_length, gravity=lib.gravity)
    m = float(members.default if member is None else member)
    at = {"speed": speed / sim.speed, "slope": slope, "member": m}
    p = members.interpolate(members.params, **at)
    t_td, t_lo, t_end = (float(v) * sim.time for v in members.interpolate(members.events, **at))
    names = list(lib.param_names)
    l_ms, l_td, l_lo = (
        float(p[names.index(n)]) * sim.length for n in ("free_length_ms", "free_length_td", "free_length_lo")
    )
    beta_a, beta_b = (float(p[names.index(n)]) * sim.rate for n in ("beta_a", "beta_b"))
    return free_length_schedule(
        l_ms=l_ms, l_td=l_td, l_lo=l_lo, beta_a=beta_a, beta_b=beta_b, t_td=t_td, t_lo=t_lo, t_end=t_end
    )


def free_length_bounds(lib: GaitLibrary, members: GaitMembers | None = None) -> tuple[float, float]:
    """Lowest and highest free length (library m) of any feasible gait: its parameters (``free_length_ms``,
    ``_td``, ``_lo``) and its templates' free lengths, over every member of the family. (inf, -inf) if
    none."""
    members = GaitMembers.of(lib) if members is None else members
    ok = members.feasible
    if not ok.any():
        return math.inf, -math.inf
    names = list(lib.param_names)
    cols = [names.index(n) for n in ("free_length_ms", "free_length_td", "free_length_lo")]
    values = [members.params[ok][:, cols].ravel()]
    for name in ("free_length_a", "free_length_b"):
        if name in lib.template_channels:
            values.append(
                np.asarray(members.templates[ok][:, lib.channel(name), :], dtype=np.float64).ravel()
            )
    v = np.concatenate(values)
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else (math.inf, -math.inf)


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
