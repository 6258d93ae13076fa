"""What a gait library says about slope walking, in numbers: the paper's regressions and gait trends.

Pure numpy, no I/O besides reading the paper's reference CSV. :mod:`.report_checks` judges the trends
against the paper and human data, :mod:`.report_render` writes the CSV and Markdown, :mod:`.report_plots`
draws the figures and the ``report`` CLI (:mod:`dualslip_ros.tools.report_cli`) writes the files.

* Regressions (paper, Appendix Tables 2-5): per speed, over the feasible gaits, the least-squares line
  ``value = slope_per_deg * theta_deg + intercept`` for ``x_i``, ``xdot_i``, ``beta_A`` (Eq 4) and ``beta_B``
  (Eq 9), with ``R^2 = 1 - SS_res / SS_tot``. A speed with fewer than :data:`MIN_POINTS` feasible gaits has
  no fit (NaN).
* Trends (paper, Results), per gait, from the events ``t_td < t_lo < t_end`` measured from mid-stance of
  leg A (one step = half a gait cycle; by the left-right symmetry the next step is the mirror image):
  stance duration of a leg ``t_lo + (t_end - t_td)`` (touchdown in the previous step to lift-off),
  step time ``t_end``, step frequency ``1 / t_end``, step length ``d`` (Eq 10), double support
  ``(t_lo - t_td) / t_end * 100`` % of the step (a cycle holds two steps and two double supports, so the
  % of the cycle is the same), CoM excursion normal to the ground ``max(y) - min(y)`` over the step,
  and the timing of the normal ground reaction force of one leg over its stance (``Q y`` then ``P y``).
"""

from __future__ import annotations

import collections
import csv
import math
import pathlib
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.library.gait_library import GaitLibrary

MIN_POINTS = 3
"""Fewest feasible gaits a line is fitted through (two points always give R^2 = 1)."""

REGRESSION_COLUMNS: tuple[str, ...] = (
    "parameter", "table", "speed_mps", "slope_per_deg", "intercept", "r_squared",
)
"""Columns of ``regression_tables.csv``, exactly those of the paper's reference CSV."""

REGRESSED_PARAMETERS: tuple[tuple[str, str, int, str], ...] = (
    ("x_i", "x_i", 2, "m"),
    ("xdot_i", "xdot_i", 3, "m/s"),
    ("beta_A", "beta_a", 4, "m/s"),
    ("beta_B", "beta_b", 5, "m/s"),
)
"""(name in the paper's tables, name in the library, table number, unit of the value)."""

SPEED_TOLERANCE = 1e-6
"""Two speeds (m/s) closer than this are the same grid speed."""


# ----------------------------------------------------------------------------------------------- regressions
@dataclass(frozen=True)
class LineFit:
    """``y = slope * x + intercept`` by least squares; ``r_squared = 1 - SS_res / SS_tot``."""

    slope: float
    intercept: float
    r_squared: float
    n: int


def fit_line(x: np.ndarray, y: np.ndarray) -> LineFit:
    """Least-squares line through the finite pairs; NaN fit below :data:`MIN_POINTS` or with no spread."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = int(x.size)
    nan = float("nan")
    if n < MIN_POINTS:
        return LineFit(nan, nan, nan, n)
    dx = x - x.mean()
    sxx = float(dx @ dx)
    if sxx <= 0.0:
        return LineFit(nan, nan, nan, n)
    slope = float(dx @ (y - y.mean())) / sxx
    intercept = float(y.mean() - slope * x.mean())
    ss_res = float(np.sum((y - (slope * x + intercept)) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    # A constant value has no variance to explain: R^2 is undefined, not 1.
    r_squared = 1.0 - ss_res / ss_tot if ss_tot > 0.0 else nan
    return LineFit(slope, intercept, r_squared, n)


@dataclass(frozen=True)
class Regression:
    """One row of Tables 2-5: a parameter against slope in degrees at one speed."""

    parameter: str
    table: int
    speed_mps: float
    slope_per_deg: float
    intercept: float
    r_squared: float
    n_gaits: int | None = None  # None for the paper's rows (the paper does not say)


def feasible_mask(library: GaitLibrary) -> np.ndarray:
    """(ns, nt) cells that are feasible and whose parameters and events are all finite."""
    mask = np.asarray(library.feasible, dtype=bool)
    mask = mask & np.all(np.isfinite(library.params), axis=-1) & np.all(np.isfinite(library.events), axis=-1)
    return mask


def regression_tables(library: GaitLibrary) -> tuple[Regression, ...]:
    """Tables 2-5 recomputed from the library: one row per parameter and speed, NaN where no fit."""
    slopes_deg = np.degrees(np.asarray(library.slopes, dtype=float))
    mask = feasible_mask(library)
    names = tuple(str(n) for n in library.param_names)
    rows = []
    for paper_name, library_name, table, _unit in REGRESSED_PARAMETERS:
        if library_name not in names:
            raise ParameterError(f"{library.source}: the library has no parameter {library_name!r}")
        k = names.index(library_name)
        for i, speed in enumerate(np.asarray(library.speeds, dtype=float)):
            values = np.where(mask[i], library.params[i, :, k], np.nan)
            fit = fit_line(slopes_deg, values)
            rows.append(Regression(paper_name, table, float(speed), fit.slope, fit.intercept, fit.r_squared, fit.n))
    return tuple(rows)


def read_reference(path: str | pathlib.Path) -> tuple[Regression, ...]:
    """The paper's Tables 2-5 from a CSV with :data:`REGRESSION_COLUMNS` (``#`` lines are comments)."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read the reference regression table ({exc})") from exc
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(f"{path}: the reference regression table is empty")
    header = next(csv.reader([lines[0][1]]))
    if tuple(h.strip() for h in header) != REGRESSION_COLUMNS:
        raise ParameterError(f"{path}: expected columns {','.join(REGRESSION_COLUMNS)}, got {','.join(header)}")
    rows = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(REGRESSION_COLUMNS):
            raise ParameterError(f"{path}:{n}: expected {len(REGRESSION_COLUMNS)} values, got {len(cells)}")
        try:
            rows.append(Regression(cells[0].strip(), int(cells[1]), float(cells[2]), float(cells[3]),
                                   float(cells[4]), float(cells[5])))
        except ValueError as exc:
            raise ParameterError(f"{path}:{n}: {exc}") from exc
    return tuple(rows)


@dataclass(frozen=True)
class ParameterComparison:
    """Library against paper for one parameter over the speeds both have a fit at.

    ``sign_matches`` is None when no speed can be compared; ``magnitude_ratio_*`` summarise
    ``|slope_library| / |slope_paper|`` over those speeds.
    """

    parameter: str
    table: int
    speeds_compared: int
    sign_matches: bool | None
    mismatched_speeds: tuple[float, ...]
    magnitude_ratio_median: float
    magnitude_ratio_min: float
    magnitude_ratio_max: float


def _find(rows: tuple[Regression, ...], parameter: str, speed: float) -> Regression | None:
    for r in rows:
        if r.parameter == parameter and abs(r.speed_mps - speed) < SPEED_TOLERANCE:
            return r
    return None


def paired_rows(ours: tuple[Regression, ...], paper: tuple[Regression, ...]
                ) -> tuple[tuple[Regression, Regression | None], ...]:
    """Each of our rows with the paper's row of the same parameter and speed (None if it has none)."""
    return tuple((r, _find(paper, r.parameter, r.speed_mps)) for r in ours)


def compare_regressions(ours: tuple[Regression, ...], paper: tuple[Regression, ...]
                        ) -> tuple[ParameterComparison, ...]:
    """Does the sign of d(value)/d(theta) match the paper's at every common speed, and how big is it?"""
    result = []
    for name, _library_name, table, _unit in REGRESSED_PARAMETERS:
        mismatched = []
        ratios = []
        compared = 0
        for r, p in paired_rows(ours, paper):
            if r.parameter != name or p is None:
                continue
            if not (math.isfinite(r.slope_per_deg) and math.isfinite(p.slope_per_deg)):
                continue
            compared += 1
            if np.sign(r.slope_per_deg) != np.sign(p.slope_per_deg):
                mismatched.append(r.speed_mps)
            if p.slope_per_deg != 0.0:
                ratios.append(abs(r.slope_per_deg) / abs(p.slope_per_deg))
        nan = float("nan")
        stats = (float(np.median(ratios)), float(np.min(ratios)), float(np.max(ratios))) if ratios else (nan,) * 3
        result.append(ParameterComparison(name, table, compared, (not mismatched) if compared else None,
                                          tuple(mismatched), *stats))
    return tuple(result)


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
    TrendQuantity("double_support_pct", "double_support_pct", "double support (% of step = % of cycle)",
                  "trend_double_support"),
    TrendQuantity("com_normal_excursion", "com_normal_excursion_m", "CoM excursion normal to ground (m)",
                  "trend_com_normal_excursion"),
    TrendQuantity("grf_peak_pct", "grf_peak_pct_stance", "time of the normal-GRF maximum (% of stance)",
                  "trend_grf_peak_timing"),
    TrendQuantity("grf_peak1_pct", "grf_peak1_pct_stance", "time of 1st normal-GRF peak (% of stance)",
                  "trend_grf_peak1_timing"),
    TrendQuantity("grf_peak2_pct", "grf_peak2_pct_stance", "time of 2nd normal-GRF peak (% of stance)",
                  "trend_grf_peak2_timing"),
    TrendQuantity("grf_peak_ratio", "grf_peak_ratio", "1st / 2nd normal-GRF peak (-)", "trend_grf_peak_ratio"),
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


def _grf_peaks(template: np.ndarray, channels: dict[str, int | None], phases: tuple[int, int, int],
               t_td: float, t_lo: float, t_end: float) -> tuple[float, float, float, float]:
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
    leading = slice(n0, None)        # DS and SS_B: leg B in stance
    trailing = slice(0, n0 + n1)     # SS_A and DS: leg A in stance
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
        per_speed.append(SpeedFeasibility(float(speed), int(ok.size), int(mask.shape[1]), lo, hi,
                                          float(limits[i, 0]), float(limits[i, 1])))
    reasons = np.asarray(library.reason).astype(str)
    counter = collections.Counter(
        (str(r).strip() or "marked feasible but has non-finite values") for r in reasons[~mask]
    )
    return tuple(per_speed), dict(counter.most_common())


# ------------------------------------------------------------------------------------------------ gait family
FAMILY_BAND_QUANTITIES: tuple[str, ...] = (
    "stance_duration", "step_length", "double_support_pct", "com_normal_excursion",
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
                np.where(np.isfinite(y), y, np.inf), axis=-1)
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
