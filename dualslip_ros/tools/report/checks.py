"""The report's verdicts: each trend of the paper's Results judged from a library's numbers.

For every trend (:data:`TREND_SPECS`) the per-speed or per-slope lines of :func:`.regressions.fit_line` are
counted by sign and set against what the paper reports for the model and what is known of humans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.tools.report.regressions import MIN_POINTS, fit_line
from dualslip_ros.tools.report.trends import GaitTrends


def _md(value: float, digits: int = 3) -> str:
    """A number for Markdown: ``digits`` significant digits, a dash for NaN."""
    return "–" if not math.isfinite(value) else format(value, f".{digits}g")


@dataclass(frozen=True)
class TrendCheck:
    """Sign of one quantity's trend along slope (per speed) or along speed (per slope), against expectations.

    ``paper_sign`` / ``human_sign``: +1 increases, -1 decreases, 0 no consistent trend. ``rising`` and
    ``falling`` count the groups (speeds or slopes with >= MIN_POINTS gaits) whose fitted slope is > 0 / < 0
    beyond the flat tolerance of its :class:`TrendSpec`.
    """

    name: str
    field: str
    along: str  # "slope" or "speed"
    slope_range: str  # "all", "declines" (theta <= 0) or "inclines" (theta >= 0)
    paper: str
    human: str
    paper_sign: int
    human_sign: int
    rising: int
    falling: int
    groups: int
    median_rate: float  # median fitted d(quantity)/d(theta in deg) or /d(speed in m/s)
    paper_band: float = 0.0  # see TrendSpec
    band_max_deviation: float = float("nan")  # max |value - 1| over the slope range, if paper_band > 0
    monotone_rising: int = 0  # rising lines that rise between every pair of neighbouring gaits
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


def group_monotone(
    trends: GaitTrends, field: str, along: str, slope_range: str, rates: np.ndarray, round_off: float = 0.0
) -> tuple[int, int]:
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
    TrendSpec(
        "stance duration vs slope",
        "stance_duration",
        "slope",
        "all",
        "increased with slope at all speeds",
        "increases with slope",
        1,
        1,
    ),
    TrendSpec(
        "stance duration vs speed",
        "stance_duration",
        "speed",
        "all",
        "decreased with speed at all slopes",
        "decreases with speed",
        -1,
        -1,
    ),
    TrendSpec(
        "step frequency on declines",
        "step_frequency",
        "slope",
        "declines",
        "higher on declines (rises as the decline steepens)",
        "higher on declines",
        -1,
        -1,
    ),
    TrendSpec(
        "step length vs slope",
        "step_length",
        "slope",
        "all",
        "increased with slope at all speeds",
        "increases with slope",
        1,
        1,
    ),
    TrendSpec(
        "step length vs speed",
        "step_length",
        "speed",
        "all",
        "increased with speed at all slopes",
        "increases with speed",
        1,
        1,
    ),
    TrendSpec(
        "double support vs slope",
        "double_support_pct",
        "slope",
        "all",
        "decreased with slope at all speeds",
        "increases with slope (opposite of the model)",
        -1,
        1,
    ),
    TrendSpec(
        "double support vs speed",
        "double_support_pct",
        "speed",
        "all",
        "no consistent trend with speed",
        "(not stated)",
        0,
        0,
    ),
    TrendSpec(
        "CoM normal excursion vs speed",
        "com_normal_excursion",
        "speed",
        "all",
        "decreased with speed at all slopes",
        "increases with speed (opposite of the model)",
        -1,
        1,
    ),
    TrendSpec(
        "normal-GRF peak timing on declines",
        "grf_peak_pct",
        "slope",
        "declines",
        "earlier on declines at most speeds, later at some",
        "earlier in stance on declines",
        1,
        1,
        flat_change=2.0,
    ),
    TrendSpec(
        "normal-GRF peak timing on inclines",
        "grf_peak_pct",
        "slope",
        "inclines",
        "no shift: the two peaks roughly equal",
        "later in stance on inclines",
        0,
        1,
        flat_change=2.0,
    ),
    # The two peaks can be nearly equal, so the time of the larger one jumps; their ratio moves smoothly.
    TrendSpec(
        "1st/2nd normal-GRF peak ratio on declines",
        "grf_peak_ratio",
        "slope",
        "declines",
        "earlier on declines at most speeds, later at some",
        "earlier in stance on declines",
        -1,
        -1,
        flat_change=0.02,
    ),
    TrendSpec(
        "1st/2nd normal-GRF peak ratio on inclines",
        "grf_peak_ratio",
        "slope",
        "inclines",
        "the two peaks roughly equal",
        "later in stance on inclines",
        0,
        -1,
        flat_change=0.02,
        paper_band=0.10,
    ),
)
"""The paper's findings about its model and what humans do (as the paper cites them). The GRF tolerances:
a peak that moves less than 2 % of stance, or a peak ratio that changes less than 0.02, over the slope range
has not shifted; peaks within 10 % of each other are 'roughly equal'."""

FLAT_TOLERANCE = 1e-9
"""A fitted rate whose change over the whole axis is below this fraction of the typical value is flat
(neither rising nor falling): round-off must not decide a trend."""


def _slope_keep(slopes_deg: np.ndarray, slope_range: str) -> np.ndarray:
    return {
        "all": np.ones_like(slopes_deg, dtype=bool),
        "declines": slopes_deg <= 1e-9,
        "inclines": slopes_deg >= -1e-9,
    }[slope_range]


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
        deviation = (
            float(np.nanmax(np.abs(values - 1.0))) if finite and spec.paper_band > 0.0 else float("nan")
        )
        checks.append(
            TrendCheck(
                spec.name,
                spec.field,
                spec.along,
                spec.slope_range,
                spec.paper,
                spec.human,
                spec.paper_sign,
                spec.human_sign,
                int(np.sum(rates > flat)),
                int(np.sum(rates < -flat)),
                int(rates.size),
                float(np.median(rates)) if rates.size else float("nan"),
                spec.paper_band,
                deviation,
                *group_monotone(
                    trends, spec.field, spec.along, spec.slope_range, all_rates, FLAT_TOLERANCE * scale
                ),
            )
        )
    return tuple(checks)


def paper_verdict(check: TrendCheck) -> str:
    """:func:`verdict` against the paper's model; a claim about size ('roughly equal') is checked by size."""
    if check.paper_band <= 0.0:
        return verdict(check, check.paper_sign)
    if not math.isfinite(check.band_max_deviation):
        return "not enough data (no feasible gait in that slope range)"
    within = check.band_max_deviation <= check.paper_band
    return (
        f"{'yes' if within else 'no'}: the ratio stays within {_md(check.band_max_deviation)} of 1 "
        f"(roughly equal = within {check.paper_band:g})"
    )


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
        return (
            f"yes: no consistent trend (fits rise at {check.rising}, fall at {check.falling}, flat at "
            f"{flat}; monotonic at {up + down} of {n} {unit})"
        )
    agreeing = check.rising if expected_sign > 0 else check.falling
    monotone = check.monotone_rising if expected_sign > 0 else check.monotone_falling
    # Say so when the fits agree but the lines bend (U shapes, humps): the sign is then only an average.
    bent = f"; monotonic at {monotone}" if monotone < agreeing else ""
    if agreeing == n:
        return f"yes ({n} of {n} {unit}{bent})"
    if 2 * agreeing > n:
        return f"mostly ({agreeing} of {n} {unit}{bent})"
    return f"no ({agreeing} of {n} {unit}{bent})"
