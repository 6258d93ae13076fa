"""What a gait library says about slope walking, in numbers: the gait trends of the paper's Results.

Per gait, from the events ``t_td < t_lo < t_end`` measured from mid-stance of leg A (one step = half a gait
cycle; by the left-right symmetry the next step is the mirror image): stance duration of a leg
``t_lo + (t_end - t_td)`` (touchdown in the previous step to lift-off), step time ``t_end``, step frequency
``1 / t_end``, step length ``d`` (Eq 10), double support ``(t_lo - t_td) / t_end * 100`` % of the step (a
cycle holds two steps and two double supports, so the % of the cycle is the same), CoM excursion normal to
the ground ``max(y) - min(y)`` over the step, and the timing of the normal ground reaction force of one leg
over its stance (``Q y`` then ``P y``). Beside them, the feasible slope range per speed and, for a library
with a gait family, the spread of the trends over each cell's family. Pure numpy, no I/O.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.tools.report.regressions import feasible_mask


# ---------------------------------------------------------------------------------------------------- trends
@dataclass(frozen=True)
class TrendQuantity:
    """A per-gait quantity of the Results section: its field, CSV column, axis label and file stem."""

    field: str
    column: str
    label: str
    stem: str


TREND_QUANTITIES: tuple[TrendQuantity, ...] = (
    TrendQuantity("stance_duration", "stance_duration_s", "stance duration (s)", "trend_stance_duration"),
    TrendQuantity("step_time", "step_time_s", "step time (s)", "trend_step_time"),
    TrendQuantity("step_frequency", "step_frequency_hz", "step frequency (steps/s)", "trend_step_frequency"),
    TrendQuantity("step_length", "step_length_m", "step length d (m)", "trend_step_length"),
    TrendQuantity(
        "double_support_pct",
        "double_support_pct",
        "double support (% of step = % of cycle)",
        "trend_double_support",
    ),
    TrendQuantity(
        "com_normal_excursion",
        "com_normal_excursion_m",
        "CoM excursion normal to ground (m)",
        "trend_com_normal_excursion",
    ),
    TrendQuantity(
        "grf_peak_pct",
        "grf_peak_pct_stance",
        "time of the normal-GRF maximum (% of stance)",
        "trend_grf_peak_timing",
    ),
    TrendQuantity(
        "grf_peak1_pct",
        "grf_peak1_pct_stance",
        "time of 1st normal-GRF peak (% of stance)",
        "trend_grf_peak1_timing",
    ),
    TrendQuantity(
        "grf_peak2_pct",
        "grf_peak2_pct_stance",
        "time of 2nd normal-GRF peak (% of stance)",
        "trend_grf_peak2_timing",
    ),
    TrendQuantity(
        "grf_peak_ratio", "grf_peak_ratio", "1st / 2nd normal-GRF peak (-)", "trend_grf_peak_ratio"
    ),
)


@dataclass(frozen=True)
class GaitTrends:
    """Per-gait quantities, each (ns, nt), NaN where the gait is infeasible (see the module docstring).

    The normal-GRF peaks are found over the stance of one leg: its first peak before that leg's own
    mid-stance (``t_end - t_td`` after its touchdown), its second after.
    """

    speeds: np.ndarray
    slopes_deg: np.ndarray
    feasible: np.ndarray
    reason: np.ndarray
    stance_duration: np.ndarray
    step_time: np.ndarray
    step_frequency: np.ndarray
    step_length: np.ndarray
    double_support_pct: np.ndarray
    com_normal_excursion: np.ndarray
    grf_peak_pct: np.ndarray
    grf_peak1_pct: np.ndarray
    grf_peak2_pct: np.ndarray
    grf_peak_ratio: np.ndarray

    def values(self, field: str) -> np.ndarray:
        return np.asarray(getattr(self, field))


def _channel(library: GaitLibrary, name: str) -> int | None:
    names = tuple(str(c) for c in library.template_channels)
    return names.index(name) if name in names else None


def _grf_peaks(
    template: np.ndarray,
    channels: dict[str, int | None],
    phases: tuple[int, int, int],
    t_td: float,
    t_lo: float,
    t_end: float,
) -> tuple[float, float, float, float]:
    """(global, 1st, 2nd) peak times in % of one leg's stance and the 1st/2nd peak ratio.

    The leg touches down as leg B (normal force ``force_b_y`` from ``t_td`` to ``t_end``) and, by the
    symmetry of the gait, finishes its stance as leg A of the next step (``force_a_y`` from 0 to ``t_lo``).
    """
    nan = (float("nan"),) * 4
    ia, ib, it = channels["force_a_y"], channels["force_b_y"], channels["t"]
    if ia is None or ib is None or it is None:
        return nan
    n0, n1, _n2 = phases
    t = template[it].astype(float)
    leading = slice(n0, None)  # DS and SS_B: leg B in stance
    trailing = slice(0, n0 + n1)  # SS_A and DS: leg A in stance
    tau = np.concatenate([t[leading] - t_td, t[trailing] + (t_end - t_td)])
    force = np.concatenate([template[ib][leading], template[ia][trailing]]).astype(float)
    stance = t_lo + t_end - t_td
    ok = np.isfinite(tau) & np.isfinite(force)
    if stance <= 0.0 or ok.sum() < 3:
        return nan
    pct, force = tau[ok] / stance * 100.0, force[ok]
    midstance_pct = (t_end - t_td) / stance * 100.0
    before, after = pct <= midstance_pct, pct >= midstance_pct
    if not before.any() or not after.any():
        return nan
    k1 = int(np.argmax(np.where(before, force, -np.inf)))
    k2 = int(np.argmax(np.where(after, force, -np.inf)))
    ratio = float(force[k1] / force[k2]) if force[k2] > 0.0 else float("nan")
    return float(pct[int(np.argmax(force))]), float(pct[k1]), float(pct[k2]), ratio


def gait_trends(library: GaitLibrary) -> GaitTrends:
    """The Results-section quantities of every feasible gait in the library."""
    mask = feasible_mask(library)
    events = np.asarray(library.events, dtype=float)
    t_td, t_lo, t_end = (np.where(mask, events[..., k], np.nan) for k in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        step_frequency = np.where(t_end > 0.0, 1.0 / t_end, np.nan)
        double_support = (t_lo - t_td) / t_end * 100.0
    shape = mask.shape
    excursion = np.full(shape, np.nan)
    peaks = np.full(shape + (4,), np.nan)
    channels = {name: _channel(library, name) for name in ("t", "y", "force_a_y", "force_b_y")}
    phases = tuple(int(n) for n in np.asarray(library.template_phase_samples).reshape(-1)[:3])
    templates = np.asarray(library.templates)
    for i, j in zip(*np.nonzero(mask)):
        template = templates[i, j]
        if channels["y"] is not None:
            y = template[channels["y"]].astype(float)
            if np.isfinite(y).any():
                excursion[i, j] = float(np.nanmax(y) - np.nanmin(y))
        if len(phases) == 3:
            peaks[i, j] = _grf_peaks(template, channels, phases, t_td[i, j], t_lo[i, j], t_end[i, j])
    return GaitTrends(
        speeds=np.asarray(library.speeds, dtype=float),
        slopes_deg=np.degrees(np.asarray(library.slopes, dtype=float)),
        feasible=mask,
        reason=np.asarray(library.reason).astype(str),
        stance_duration=t_lo + (t_end - t_td),
        step_time=t_end,
        step_frequency=step_frequency,
        step_length=np.where(mask, np.asarray(library.step_length, dtype=float), np.nan),
        double_support_pct=double_support,
        com_normal_excursion=excursion,
        grf_peak_pct=peaks[..., 0],
        grf_peak1_pct=peaks[..., 1],
        grf_peak2_pct=peaks[..., 2],
        grf_peak_ratio=peaks[..., 3],
    )


# ------------------------------------------------------------------------------------------------ feasibility
@dataclass(frozen=True)
class SpeedFeasibility:
    """Feasible gaits at one speed and the slopes (deg) they span."""

    speed_mps: float
    feasible: int
    cells: int
    lowest_deg: float
    highest_deg: float
    limit_low_deg: float
    limit_high_deg: float


def feasibility(library: GaitLibrary) -> tuple[tuple[SpeedFeasibility, ...], dict[str, int]]:
    """Per-speed feasible slope range and the count of infeasible cells per reason."""
    mask = feasible_mask(library)
    slopes_deg = np.degrees(np.asarray(library.slopes, dtype=float))
    limits = np.degrees(np.asarray(library.slope_limits, dtype=float))
    per_speed = []
    for i, speed in enumerate(np.asarray(library.speeds, dtype=float)):
        ok = slopes_deg[mask[i]]
        lo, hi = (float(ok.min()), float(ok.max())) if ok.size else (float("nan"), float("nan"))
        per_speed.append(
            SpeedFeasibility(
                float(speed),
                int(ok.size),
                int(mask.shape[1]),
                lo,
                hi,
                float(limits[i, 0]),
                float(limits[i, 1]),
            )
        )
    reasons = np.asarray(library.reason).astype(str)
    counter = collections.Counter(
        (str(r).strip() or "marked feasible but has non-finite values") for r in reasons[~mask]
    )
    return tuple(per_speed), dict(counter.most_common())


# ------------------------------------------------------------------------------------------------ gait family
FAMILY_BAND_QUANTITIES: tuple[str, ...] = (
    "stance_duration",
    "step_length",
    "double_support_pct",
    "com_normal_excursion",
)
"""Trend quantities drawn with the family's spread (fields of :class:`GaitTrends`)."""


@dataclass(frozen=True)
class FamilyBand:
    """Per cell, the lowest and highest value of each quantity over the feasible family members.

    ``lower`` and ``upper`` map a field of :data:`FAMILY_BAND_QUANTITIES` to (ns, nt) arrays, NaN where the
    cell is infeasible; ``members`` (ns, nt) counts the feasible members; ``relative_step_time`` is the
    family grid (fractions of the default gait's step duration).
    """

    relative_step_time: np.ndarray
    members: np.ndarray
    lower: dict[str, np.ndarray]
    upper: dict[str, np.ndarray]


def family_band(library: GaitLibrary) -> FamilyBand | None:
    """The spread of the trend quantities over each cell's gait family; ``None`` without a family."""
    fam = library.family
    if fam is None or fam.size <= 1:
        return None
    ok = np.asarray(fam.feasible, dtype=bool) & feasible_mask(library)[..., None]
    ev = np.where(ok[..., None], np.asarray(fam.events, dtype=float), np.nan)
    t_td, t_lo, t_end = ev[..., 0], ev[..., 1], ev[..., 2]
    values = {
        "stance_duration": t_lo + (t_end - t_td),
        "step_length": np.where(ok, np.asarray(fam.step_length, dtype=float), np.nan),
        "double_support_pct": (t_lo - t_td) / t_end * 100.0,
    }
    iy = _channel(library, "y")
    excursion = np.full(ok.shape, np.nan)
    if iy is not None:
        y = np.asarray(fam.templates)[..., iy, :].astype(float)
        with np.errstate(invalid="ignore"):
            span = np.nanmax(np.where(np.isfinite(y), y, -np.inf), axis=-1) - np.nanmin(
                np.where(np.isfinite(y), y, np.inf), axis=-1
            )
        excursion = np.where(ok & np.isfinite(span), span, np.nan)
    values["com_normal_excursion"] = excursion
    lower, upper = {}, {}
    any_ok = ok.any(axis=-1)
    for name, v in values.items():
        filled_low = np.where(np.isfinite(v), v, np.inf).min(axis=-1)
        filled_high = np.where(np.isfinite(v), v, -np.inf).max(axis=-1)
        lower[name] = np.where(any_ok, filled_low, np.nan)
        upper[name] = np.where(any_ok, filled_high, np.nan)
    return FamilyBand(np.asarray(fam.relative_step_time, dtype=float), ok.sum(axis=-1), lower, upper)
