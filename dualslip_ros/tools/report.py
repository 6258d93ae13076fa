"""What a gait library says about slope walking, in numbers: the paper's regressions and gait trends.

Pure numpy, no I/O besides reading the paper's reference CSV; the ``report`` CLI
(:mod:`dualslip_ros.tools.report_cli`) writes the files and :mod:`dualslip_ros.tools.report_plots` draws the figures.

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
import io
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


def _fmt(value: float, digits: int = 10) -> str:
    return "nan" if not math.isfinite(value) else format(value, f".{digits}g")


def regression_csv(rows: tuple[Regression, ...]) -> str:
    """``regression_tables.csv``: the columns of :data:`REGRESSION_COLUMNS`, ``nan`` where no fit."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(REGRESSION_COLUMNS)
    for r in rows:
        writer.writerow([r.parameter, r.table, _fmt(round(r.speed_mps, 9)), _fmt(r.slope_per_deg),
                         _fmt(r.intercept), _fmt(r.r_squared)])
    return out.getvalue()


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


def trends_csv(trends: GaitTrends) -> str:
    """``trends.csv``: one row per grid cell (infeasible ones with their reason and ``nan`` values)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["speed_mps", "slope_deg", "feasible", "reason"] + [q.column for q in TREND_QUANTITIES])
    for i, speed in enumerate(trends.speeds):
        for j, slope in enumerate(trends.slopes_deg):
            writer.writerow([_fmt(round(float(speed), 9)), _fmt(round(float(slope), 9)),
                             int(trends.feasible[i, j]), str(trends.reason[i, j])]
                            + [_fmt(float(trends.values(q.field)[i, j]), 8) for q in TREND_QUANTITIES])
    return out.getvalue()


@dataclass(frozen=True)
class TrendCheck:
    """Sign of one quantity's trend along slope (per speed) or along speed (per slope), against expectations.

    ``paper_sign`` / ``human_sign``: +1 increases, -1 decreases, 0 no consistent trend. ``rising`` and
    ``falling`` count the groups (speeds or slopes with >= MIN_POINTS gaits) whose fitted slope is > 0 / < 0
    beyond the flat tolerance of its :class:`TrendSpec`.
    """

    name: str
    field: str
    along: str               # "slope" or "speed"
    slope_range: str         # "all", "declines" (theta <= 0) or "inclines" (theta >= 0)
    paper: str
    human: str
    paper_sign: int
    human_sign: int
    rising: int
    falling: int
    groups: int
    median_rate: float       # median fitted d(quantity)/d(theta in deg) or /d(speed in m/s)
    paper_band: float = 0.0  # see TrendSpec
    band_max_deviation: float = float("nan")  # max |value - 1| over the slope range, if paper_band > 0
    monotone_rising: int = 0   # rising lines that rise between every pair of neighbouring gaits
    monotone_falling: int = 0  # falling lines that fall between every pair of neighbouring gaits

    @property
    def monotone(self) -> int:
        return self.monotone_rising + self.monotone_falling


def group_rates(trends: GaitTrends, field: str, along: str, slope_range: str = "all") -> np.ndarray:
    """Fitted slope of ``field`` against slope (deg, one per speed) or speed (m/s, one per slope)."""
    values = np.where(_slope_keep(trends.slopes_deg, slope_range)[None, :], trends.values(field), np.nan)
    if along == "slope":
        return np.array([fit_line(trends.slopes_deg, values[i]).slope for i in range(values.shape[0])])
    return np.array([fit_line(trends.speeds, values[:, j]).slope for j in range(values.shape[1])])


def group_monotone(trends: GaitTrends, field: str, along: str, slope_range: str,
                   rates: np.ndarray, round_off: float = 0.0) -> tuple[int, int]:
    """How many lines rise / fall (by their fitted ``rates``) between every pair of neighbouring gaits.

    A linear fit gives a U-shaped line a sign; this count tells the reader how many lines really are
    monotonic. ``rates`` is :func:`group_rates` (NaN lines are skipped); a step smaller than ``round_off``
    goes neither way.
    """
    values = np.where(_slope_keep(trends.slopes_deg, slope_range)[None, :], trends.values(field), np.nan)
    lines = values if along == "slope" else values.T
    rising = falling = 0
    for line, rate in zip(lines, rates):
        steps = np.diff(line[np.isfinite(line)])
        steps = np.where(np.abs(steps) <= round_off, 0.0, steps)
        if math.isfinite(rate) and rate != 0.0 and steps.size and np.all(np.sign(steps) == np.sign(rate)):
            rising, falling = (rising + 1, falling) if rate > 0.0 else (rising, falling + 1)
    return rising, falling


@dataclass(frozen=True)
class TrendSpec:
    """One Results-section finding to check: a quantity's trend along slope or speed.

    ``flat_change``: a line whose fitted change over its whole axis is smaller than this (in the quantity's
    unit) counts as flat; 0 means only round-off (:data:`FLAT_TOLERANCE` of the typical value) is flat.
    ``paper_band``: if > 0 the paper's claim is about size, not sign: every value within ``1 +- band``.
    """

    name: str
    field: str
    along: str
    slope_range: str
    paper: str
    human: str
    paper_sign: int
    human_sign: int
    flat_change: float = 0.0
    paper_band: float = 0.0


GRF_TIMING_FLAT = 2.0
"""% of stance: a peak that moves less than this over the slope range has not shifted."""

GRF_RATIO_FLAT = 0.02
"""A first/second peak ratio that changes less than this over the slope range has not shifted."""

ROUGHLY_EQUAL = 0.10
"""Two peaks within 10 % of each other are 'roughly equal' (the paper's words for inclines)."""

TREND_SPECS: tuple[TrendSpec, ...] = (
    TrendSpec("stance duration vs slope", "stance_duration", "slope", "all",
              "increased with slope at all speeds", "increases with slope", 1, 1),
    TrendSpec("stance duration vs speed", "stance_duration", "speed", "all",
              "decreased with speed at all slopes", "decreases with speed", -1, -1),
    TrendSpec("step frequency on declines", "step_frequency", "slope", "declines",
              "higher on declines (rises as the decline steepens)", "higher on declines", -1, -1),
    TrendSpec("step length vs slope", "step_length", "slope", "all",
              "increased with slope at all speeds", "increases with slope", 1, 1),
    TrendSpec("step length vs speed", "step_length", "speed", "all",
              "increased with speed at all slopes", "increases with speed", 1, 1),
    TrendSpec("double support vs slope", "double_support_pct", "slope", "all",
              "decreased with slope at all speeds", "increases with slope (opposite of the model)", -1, 1),
    TrendSpec("double support vs speed", "double_support_pct", "speed", "all",
              "no consistent trend with speed", "(not stated)", 0, 0),
    TrendSpec("CoM normal excursion vs speed", "com_normal_excursion", "speed", "all",
              "decreased with speed at all slopes", "increases with speed (opposite of the model)", -1, 1),
    TrendSpec("normal-GRF peak timing on declines", "grf_peak_pct", "slope", "declines",
              "earlier on declines at most speeds, later at some", "earlier in stance on declines", 1, 1,
              flat_change=2.0),
    TrendSpec("normal-GRF peak timing on inclines", "grf_peak_pct", "slope", "inclines",
              "no shift: the two peaks roughly equal", "later in stance on inclines", 0, 1,
              flat_change=2.0),
    # The two peaks can be nearly equal, so the time of the larger one jumps; their ratio moves smoothly.
    TrendSpec("1st/2nd normal-GRF peak ratio on declines", "grf_peak_ratio", "slope", "declines",
              "earlier on declines at most speeds, later at some", "earlier in stance on declines", -1, -1,
              flat_change=0.02),
    TrendSpec("1st/2nd normal-GRF peak ratio on inclines", "grf_peak_ratio", "slope", "inclines",
              "the two peaks roughly equal", "later in stance on inclines", 0, -1,
              flat_change=0.02, paper_band=0.10),
)
"""The paper's findings about its model and what humans do (as the paper cites them). The GRF tolerances:
a peak that moves less than 2 % of stance, or a peak ratio that changes less than 0.02, over the slope range
has not shifted; peaks within 10 % of each other are 'roughly equal'."""

FLAT_TOLERANCE = 1e-9
"""A fitted rate whose change over the whole axis is below this fraction of the typical value is flat
(neither rising nor falling): round-off must not decide a trend."""


def _slope_keep(slopes_deg: np.ndarray, slope_range: str) -> np.ndarray:
    return {"all": np.ones_like(slopes_deg, dtype=bool), "declines": slopes_deg <= 1e-9,
            "inclines": slopes_deg >= -1e-9}[slope_range]


def check_trends(trends: GaitTrends) -> tuple[TrendCheck, ...]:
    """Count, per group, whether each Results-section trend rises, falls or stays flat in the library."""
    checks = []
    for spec in TREND_SPECS:
        all_rates = group_rates(trends, spec.field, spec.along, spec.slope_range)
        rates = all_rates[np.isfinite(all_rates)]
        keep = _slope_keep(trends.slopes_deg, spec.slope_range)
        axis = trends.slopes_deg[keep] if spec.along == "slope" else trends.speeds
        span = float(np.ptp(axis)) if axis.size else 0.0
        values = trends.values(spec.field)[:, keep]
        finite = np.isfinite(values).any()
        scale = float(np.nanmedian(np.abs(values))) if finite else 0.0
        change = spec.flat_change if spec.flat_change > 0.0 else FLAT_TOLERANCE * scale
        flat = change / span if span > 0.0 else 0.0
        deviation = float(np.nanmax(np.abs(values - 1.0))) if finite and spec.paper_band > 0.0 else float("nan")
        checks.append(TrendCheck(spec.name, spec.field, spec.along, spec.slope_range, spec.paper, spec.human,
                                 spec.paper_sign, spec.human_sign,
                                 int(np.sum(rates > flat)), int(np.sum(rates < -flat)), int(rates.size),
                                 float(np.median(rates)) if rates.size else float("nan"),
                                 spec.paper_band, deviation,
                                 *group_monotone(trends, spec.field, spec.along, spec.slope_range, all_rates,
                                                 FLAT_TOLERANCE * scale)))
    return tuple(checks)


def paper_verdict(check: TrendCheck) -> str:
    """:func:`verdict` against the paper's model; a claim about size ('roughly equal') is checked by size."""
    if check.paper_band <= 0.0:
        return verdict(check, check.paper_sign)
    if not math.isfinite(check.band_max_deviation):
        return "not enough data (no feasible gait in that slope range)"
    within = check.band_max_deviation <= check.paper_band
    return (f"{'yes' if within else 'no'}: the ratio stays within {_md(check.band_max_deviation)} of 1 "
            f"(roughly equal = within {check.paper_band:g})")


MOSTLY = 0.75
"""'No consistent trend' fails 'mostly' when one direction holds at more than this share of the lines."""


def verdict(check: TrendCheck, expected_sign: int) -> str:
    """Does the library's trend have the expected sign in every group, most, or not? (words)"""
    n = check.groups
    unit = "speeds" if check.along == "slope" else "slopes"
    if n == 0:
        return f"not enough data (no {unit[:-1]} has {MIN_POINTS} feasible gaits)"
    if expected_sign == 0:
        # A consistent trend moves one way between every pair of neighbouring gaits, not just on average.
        up, down = check.monotone_rising, check.monotone_falling
        direction, most = ("rises", up) if up >= down else ("falls", down)
        if most == n:
            return f"no: it consistently {direction} ({n} of {n} {unit}, monotonic)"
        if most > MOSTLY * n:
            return f"mostly not: it {direction} monotonically at {most} of {n} {unit}"
        if check.rising + check.falling == 0:
            return f"yes: flat at all {n} {unit}"
        flat = n - check.rising - check.falling
        return (f"yes: no consistent trend (fits rise at {check.rising}, fall at {check.falling}, flat at "
                f"{flat}; monotonic at {up + down} of {n} {unit})")
    agreeing = check.rising if expected_sign > 0 else check.falling
    monotone = check.monotone_rising if expected_sign > 0 else check.monotone_falling
    # Say so when the fits agree but the lines bend (U shapes, humps): the sign is then only an average.
    bent = f"; monotonic at {monotone}" if monotone < agreeing else ""
    if agreeing == n:
        return f"yes ({n} of {n} {unit}{bent})"
    if 2 * agreeing > n:
        return f"mostly ({agreeing} of {n} {unit}{bent})"
    return f"no ({agreeing} of {n} {unit}{bent})"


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


# -------------------------------------------------------------------------------------------------- markdown
def _md(value: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(value) else format(value, f".{digits}g")


def comparison_markdown(ours: tuple[Regression, ...], paper: tuple[Regression, ...],
                        comparisons: tuple[ParameterComparison, ...], reference: str) -> str:
    """``regression_comparison.md``: the library's Tables 2-5 beside the paper's."""
    units = {name: unit for name, _l, _t, unit in REGRESSED_PARAMETERS}
    lines = ["# Tables 2-5: library against paper", "",
             (f"Linear regression of each parameter against ground slope in degrees, per speed, over the "
             f"feasible gaits (at least {MIN_POINTS}). Paper's numbers from `{reference}`."), "",
             ("| parameter | sign of slope matches at every speed | speeds compared | "
             "ratio of magnitudes library/paper: median (min - max) |"), "|---|---|---|---|"]
    for c in comparisons:
        sign = {None: "no speed to compare", True: "yes"}.get(
            c.sign_matches, "no (differs at " + ", ".join(f"{s:g}" for s in c.mismatched_speeds) + " m/s)")
        lines.append(f"| {c.parameter} (Table {c.table}) | {sign} | {c.speeds_compared} | "
                     f"{_md(c.magnitude_ratio_median)} ({_md(c.magnitude_ratio_min)} - "
                     f"{_md(c.magnitude_ratio_max)}) |")
    for name, _l, table, unit in REGRESSED_PARAMETERS:
        lines += ["", f"## Table {table}: {name} ({units[name]}) vs slope (deg)", "",
                  (f"| speed (m/s) | gaits | slope ({unit}/deg): library | paper | ratio | sign | "
                  f"intercept ({unit}): library | paper | R²: library | paper |"),
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r, p in paired_rows(ours, paper):
            if r.parameter != name:
                continue
            ps, pi, pr = (p.slope_per_deg, p.intercept, p.r_squared) if p else (float("nan"),) * 3
            both = math.isfinite(r.slope_per_deg) and math.isfinite(ps)
            ratio = abs(r.slope_per_deg) / abs(ps) if both and ps != 0.0 else float("nan")
            sign = ("ok" if np.sign(r.slope_per_deg) == np.sign(ps) else "**differs**") if both else "–"
            lines.append(f"| {r.speed_mps:.3g} | {r.n_gaits} | {_md(r.slope_per_deg)} | {_md(ps)} | "
                         f"{_md(ratio)} | {sign} | {_md(r.intercept)} | {_md(pi)} | {_md(r.r_squared)} | "
                         f"{_md(pr)} |")
    return "\n".join(lines) + "\n"


def _range(values: np.ndarray, digits: int = 3) -> str:
    v = values[np.isfinite(values)]
    return "–" if v.size == 0 else f"{_md(float(v.min()), digits)} to {_md(float(v.max()), digits)}"


def report_markdown(source: str, description: str, trends: GaitTrends, checks: tuple[TrendCheck, ...],
                    comparisons: tuple[ParameterComparison, ...], per_speed: tuple[SpeedFeasibility, ...],
                    reasons: dict[str, int], files: tuple[str, ...]) -> str:
    """``report.md``: which of the paper's findings the library reproduces, in words from the numbers."""
    total = trends.feasible.size
    n_ok = int(trends.feasible.sum())
    lines = ["# Gait library against the paper's slope-walking results", "",
             f"Library: `{source}`", "", description, "",
             "## Feasible gaits", "",
             f"{n_ok} of {total} grid cells are feasible gaits, {total - n_ok} are not."]
    if reasons:
        lines += ["", "| reason a cell is infeasible | cells |", "|---|---|"]
        lines += [f"| {reason.replace('|', '/')} | {count} |" for reason, count in reasons.items()]
    lines += ["", "| speed (m/s) | feasible / cells | feasible slopes (deg) | continuation limits (deg) |",
              "|---|---|---|---|"]
    for s in per_speed:
        span = f"{s.lowest_deg:.2f} to {s.highest_deg:.2f}" if s.feasible else "none"
        lines.append(f"| {s.speed_mps:.3g} | {s.feasible} / {s.cells} | {span} | "
                     f"{_md(s.limit_low_deg, 4)} to {_md(s.limit_high_deg, 4)} |")
    thin = [f"{s.speed_mps:g}" for s in per_speed if s.feasible < MIN_POINTS]
    if thin:
        lines += ["", f"Speeds with fewer than {MIN_POINTS} feasible gaits (no line against slope at them): "
                  + ", ".join(thin) + " m/s."]

    lines += ["", "## Regressions (Tables 2-5)", ""]
    for c in comparisons:
        if c.sign_matches is None:
            lines.append(f"- {c.parameter} (Table {c.table}): no speed has both a library fit and a paper row.")
            continue
        sign = ("has the paper's sign at every one of" if c.sign_matches else
                f"has the opposite sign at {len(c.mismatched_speeds)} of")
        lines.append(f"- {c.parameter} (Table {c.table}): the slope against ground slope {sign} the "
                     f"{c.speeds_compared} speeds compared; its magnitude is {_md(c.magnitude_ratio_median)} times "
                     f"the paper's (median; {_md(c.magnitude_ratio_min)} to {_md(c.magnitude_ratio_max)}).")
    lines += ["", "Side by side: `regression_comparison.md`; numbers: `regression_tables.csv`."]

    lines += ["", "## Trends of the Results section", "",
              ("Fitted per speed against slope (deg) or per slope against speed (m/s), over the feasible gaits "
              f"(at least {MIN_POINTS} per line); 'rises/falls' counts those lines by the sign of the fit, "
               "'monotonic' those that move that way between every pair of neighbouring gaits."), "",
              ("| trend | paper (model) | humans | library: rises / falls / lines (monotonic), median rate | "
              "library reproduces the paper's model | library agrees with humans |"),
              "|---|---|---|---|---|---|"]
    for c in checks:
        per = "/deg" if c.along == "slope" else "/(m/s)"
        lines.append(f"| {c.name} | {c.paper} | {c.human} | {c.rising} / {c.falling} / {c.groups} ({c.monotone}), "
                     f"{_md(c.median_rate)}{per} | {paper_verdict(c)} | {verdict(c, c.human_sign)} |")

    lines += ["", "In words:", ""]
    for c in checks:
        if c.paper_sign == 0 and c.paper == "(not stated)":
            continue
        v = paper_verdict(c)
        word = ("reproduces" if v.startswith("yes") else "mostly does not reproduce" if v.startswith("mostly not")
                else "mostly reproduces" if v.startswith("mostly")
                else "cannot test" if v.startswith("not enough") else "does not reproduce")
        lines.append(f"- The library {word} the paper's finding that {_paper_phrase(c)}: {v}.")
    declines = np.median(_finite(group_rates(trends, "step_frequency", "slope", "declines")))
    inclines = np.median(_finite(group_rates(trends, "step_frequency", "slope", "inclines")))
    if math.isfinite(declines) and math.isfinite(inclines):
        lines.append(f"- Step frequency changes by {_md(float(inclines))} steps/s per deg on inclines against "
                     f"{_md(float(declines))} on declines (median over speeds); humans modulate it little on "
                     "inclines.")
    i14 = _nearest(trends.speeds, 1.4)
    if i14 is not None:
        level = _nearest(trends.slopes_deg, 0.0, 1e-6)
        at_level = trends.double_support_pct[i14, level] if level is not None else float("nan")
        lines.append(f"- Double support at {trends.speeds[i14]:.3g} m/s spans "
                     f"{_range(trends.double_support_pct[i14])} % of the step ({_md(float(at_level))} % on level "
                     "ground); the paper: about 20 % of the cycle over a range of slopes, as in humans.")
    incline = trends.slopes_deg > 1e-9
    ratios = trends.grf_peak_ratio[:, incline]
    ratios = ratios[np.isfinite(ratios)]
    if ratios.size:
        lines.append(f"- On inclines the first/second normal-GRF peak ratio has median {_md(float(np.median(ratios)))} "
                     f"(range {_range(ratios)}); the paper found the peaks roughly equal.")

    lines += ["", "## Definitions", "",
              "Events `t_td < t_lo < t_end` are measured from mid-stance of leg A; one step is half a gait cycle.",
              ("- stance duration of a leg = `t_lo + (t_end - t_td)` (from its touchdown in the previous step to "
              "its lift-off);"),
              "- step time = `t_end`; step frequency = `1/t_end` (steps per second);",
              "- step length = `d` (Eq 10);",
              ("- double support % = `(t_lo - t_td) / t_end * 100` of the step; a gait cycle has two steps and "
              "two double supports, so it is the same % of the cycle;"),
              "- CoM excursion normal to the ground = max minus min of the template's `y` over the step;",
              ("- normal-GRF peak timing: the leg's normal force (`force_b_y` after its touchdown, then "
              "`force_a_y` up to its lift-off) in % of its stance; 1st peak before its mid-stance, 2nd after;"),
              "- a trend 'rises' on a line when the least-squares slope through its feasible gaits is > 0.",
              "", "## Files", ""]
    lines += [f"- `{f}`" for f in files]
    return "\n".join(lines) + "\n"


def _paper_phrase(check: TrendCheck) -> str:
    """The paper's finding about the model, as a clause."""
    return {
        "stance duration vs slope": "stance duration increases with slope",
        "stance duration vs speed": "stance duration decreases with speed",
        "step frequency on declines": "step frequency is higher on (steeper) declines",
        "step length vs slope": "step length increases with slope",
        "step length vs speed": "step length increases with speed",
        "double support vs slope": "the double-support share decreases with slope (opposite of humans)",
        "double support vs speed": "the double-support share shows no consistent trend with speed",
        "CoM normal excursion vs speed": "the CoM excursion normal to the ground decreases with speed "
                                         "(opposite of humans)",
        "normal-GRF peak timing on declines": "the normal-GRF peak moves earlier in stance on declines",
        "normal-GRF peak timing on inclines": "the normal-GRF peak does not shift on inclines",
        "1st/2nd normal-GRF peak ratio on declines": "the normal-GRF weight moves to the first peak "
                                                     "(the ratio rises) as the decline steepens",
        "1st/2nd normal-GRF peak ratio on inclines": "the two normal-GRF peaks are roughly equal on inclines",
    }.get(check.name, f"{check.name}: {check.paper}")


def _finite(values: np.ndarray) -> np.ndarray:
    values = values[np.isfinite(values)]
    return values if values.size else np.array([np.nan])


def _nearest(values: np.ndarray, target: float, tolerance: float = 0.026) -> int | None:
    if values.size == 0:
        return None
    i = int(np.argmin(np.abs(values - target)))
    return i if abs(values[i] - target) <= tolerance else None
