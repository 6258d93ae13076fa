"""What a gait library says about slope walking, in numbers: the paper's regressions (Tables 2-5).

Per speed, over the feasible gaits, the least-squares line ``value = slope_per_deg * theta_deg + intercept``
for ``x_i``, ``xdot_i``, ``beta_A`` (Eq 4) and ``beta_B`` (Eq 9), with ``R^2 = 1 - SS_res / SS_tot``
(paper, Appendix Tables 2-5). A speed with fewer than :data:`MIN_POINTS` feasible gaits has no fit (NaN).
The paper's own rows are read from its reference CSV (:func:`read_reference`) and compared sign by sign
(:func:`compare_regressions`). Pure numpy, no I/O besides reading that CSV.
"""

from __future__ import annotations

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
    "parameter",
    "table",
    "speed_mps",
    "slope_per_deg",
    "intercept",
    "r_squared",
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
            rows.append(
                Regression(paper_name, table, float(speed), fit.slope, fit.intercept, fit.r_squared, fit.n)
            )
    return tuple(rows)


def read_reference(path: str | pathlib.Path) -> tuple[Regression, ...]:
    """The paper's Tables 2-5 from a CSV with :data:`REGRESSION_COLUMNS` (``#`` lines are comments)."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: cannot read the reference regression table ({exc})") from exc
    lines = [
        (n, line)
        for n, line in enumerate(text.splitlines(), 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise ParameterError(f"{path}: the reference regression table is empty")
    header = next(csv.reader([lines[0][1]]))
    if tuple(h.strip() for h in header) != REGRESSION_COLUMNS:
        raise ParameterError(
            f"{path}: expected columns {','.join(REGRESSION_COLUMNS)}, got {','.join(header)}"
        )
    rows = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(REGRESSION_COLUMNS):
            raise ParameterError(f"{path}:{n}: expected {len(REGRESSION_COLUMNS)} values, got {len(cells)}")
        try:
            rows.append(
                Regression(
                    cells[0].strip(),
                    int(cells[1]),
                    float(cells[2]),
                    float(cells[3]),
                    float(cells[4]),
                    float(cells[5]),
                )
            )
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


def paired_rows(
    ours: tuple[Regression, ...], paper: tuple[Regression, ...]
) -> tuple[tuple[Regression, Regression | None], ...]:
    """Each of our rows with the paper's row of the same parameter and speed (None if it has none)."""
    return tuple((r, _find(paper, r.parameter, r.speed_mps)) for r in ours)


def compare_regressions(
    ours: tuple[Regression, ...], paper: tuple[Regression, ...]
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
        stats = (
            (float(np.median(ratios)), float(np.min(ratios)), float(np.max(ratios))) if ratios else (nan,) * 3
        )
        result.append(
            ParameterComparison(
                name, table, compared, (not mismatched) if compared else None, tuple(mismatched), *stats
            )
        )
    return tuple(result)
