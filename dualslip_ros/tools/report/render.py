"""The report's text files: the regression and trend CSVs, the comparison with the paper and report.md."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from dualslip_ros.tools.report.checks import TrendCheck, _md, group_rates, paper_verdict, verdict
from dualslip_ros.tools.report.regressions import (
    MIN_POINTS,
    REGRESSED_PARAMETERS,
    REGRESSION_COLUMNS,
    ParameterComparison,
    Regression,
    paired_rows,
)
from dualslip_ros.tools.report.trends import TREND_QUANTITIES, FamilyBand, GaitTrends, SpeedFeasibility


def _fmt(value: float, digits: int = 10) -> str:
    return "nan" if not math.isfinite(value) else format(value, f".{digits}g")


def regression_csv(rows: tuple[Regression, ...]) -> str:
    """``regression_tables.csv``: the columns of :data:`REGRESSION_COLUMNS`, ``nan`` where no fit."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(REGRESSION_COLUMNS)
    for r in rows:
        writer.writerow(
            [
                r.parameter,
                r.table,
                _fmt(round(r.speed_mps, 9)),
                _fmt(r.slope_per_deg),
                _fmt(r.intercept),
                _fmt(r.r_squared),
            ]
        )
    return out.getvalue()


def trends_csv(trends: GaitTrends) -> str:
    """``trends.csv``: one row per grid cell (infeasible ones with their reason and ``nan`` values)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["speed_mps", "slope_deg", "feasible", "reason"] + [q.column for q in TREND_QUANTITIES])
    for i, speed in enumerate(trends.speeds):
        for j, slope in enumerate(trends.slopes_deg):
            writer.writerow(
                [
                    _fmt(round(float(speed), 9)),
                    _fmt(round(float(slope), 9)),
                    int(trends.feasible[i, j]),
                    str(trends.reason[i, j]),
                ]
                + [_fmt(float(trends.values(q.field)[i, j]), 8) for q in TREND_QUANTITIES]
            )
    return out.getvalue()


# -------------------------------------------------------------------------------------------------- markdown
def comparison_markdown(
    ours: tuple[Regression, ...],
    paper: tuple[Regression, ...],
    comparisons: tuple[ParameterComparison, ...],
    reference: str,
) -> str:
    """``regression_comparison.md``: the library's Tables 2-5 beside the paper's."""
    units = {name: unit for name, _l, _t, unit in REGRESSED_PARAMETERS}
    lines = [
        "# Tables 2-5: library against paper",
        "",
        (
            f"Linear regression of each parameter against ground slope in degrees, per speed, over the "
            f"feasible gaits (at least {MIN_POINTS}). Paper's numbers from `{reference}`."
        ),
        "",
        (
            "| parameter | sign of slope matches at every speed | speeds compared | "
            "ratio of magnitudes library/paper: median (min - max) |"
        ),
        "|---|---|---|---|",
    ]
    for c in comparisons:
        sign = {None: "no speed to compare", True: "yes"}.get(
            c.sign_matches, "no (differs at " + ", ".join(f"{s:g}" for s in c.mismatched_speeds) + " m/s)"
        )
        lines.append(
            f"| {c.parameter} (Table {c.table}) | {sign} | {c.speeds_compared} | "
            f"{_md(c.magnitude_ratio_median)} ({_md(c.magnitude_ratio_min)} - "
            f"{_md(c.magnitude_ratio_max)}) |"
        )
    for name, _l, table, unit in REGRESSED_PARAMETERS:
        lines += [
            "",
            f"## Table {table}: {name} ({units[name]}) vs slope (deg)",
            "",
            (
                f"| speed (m/s) | gaits | slope ({unit}/deg): library | paper | ratio | sign | "
                f"intercept ({unit}): library | paper | R²: library | paper |"
            ),
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r, p in paired_rows(ours, paper):
            if r.parameter != name:
                continue
            ps, pi, pr = (p.slope_per_deg, p.intercept, p.r_squared) if p else (float("nan"),) * 3
            both = math.isfinite(r.slope_per_deg) and math.isfinite(ps)
            ratio = abs(r.slope_per_deg) / abs(ps) if both and ps != 0.0 else float("nan")
            sign = ("ok" if np.sign(r.slope_per_deg) == np.sign(ps) else "**differs**") if both else "–"
            lines.append(
                f"| {r.speed_mps:.3g} | {r.n_gaits} | {_md(r.slope_per_deg)} | {_md(ps)} | "
                f"{_md(ratio)} | {sign} | {_md(r.intercept)} | {_md(pi)} | {_md(r.r_squared)} | "
                f"{_md(pr)} |"
            )
    return "\n".join(lines) + "\n"


def _range(values: np.ndarray, digits: int = 3) -> str:
    v = values[np.isfinite(values)]
    return "–" if v.size == 0 else f"{_md(float(v.min()), digits)} to {_md(float(v.max()), digits)}"


def report_markdown(
    source: str,
    description: str,
    trends: GaitTrends,
    checks: tuple[TrendCheck, ...],
    comparisons: tuple[ParameterComparison, ...],
    per_speed: tuple[SpeedFeasibility, ...],
    reasons: dict[str, int],
    files: tuple[str, ...],
    band: FamilyBand | None = None,
) -> str:
    """``report.md``: which of the paper's findings the library reproduces, in words from the numbers."""
    total = trends.feasible.size
    n_ok = int(trends.feasible.sum())
    lines = [
        "# Gait library against the paper's slope-walking results",
        "",
        f"Library: `{source}`",
        "",
        description,
        "",
        "## Feasible gaits",
        "",
        f"{n_ok} of {total} grid cells are feasible gaits, {total - n_ok} are not.",
    ]
    if reasons:
        lines += ["", "| reason a cell is infeasible | cells |", "|---|---|"]
        lines += [f"| {reason.replace('|', '/')} | {count} |" for reason, count in reasons.items()]
    lines += [
        "",
        "| speed (m/s) | feasible / cells | feasible slopes (deg) | continuation limits (deg) |",
        "|---|---|---|---|",
    ]
    for s in per_speed:
        span = f"{s.lowest_deg:.2f} to {s.highest_deg:.2f}" if s.feasible else "none"
        lines.append(
            f"| {s.speed_mps:.3g} | {s.feasible} / {s.cells} | {span} | "
            f"{_md(s.limit_low_deg, 4)} to {_md(s.limit_high_deg, 4)} |"
        )
    thin = [f"{s.speed_mps:g}" for s in per_speed if s.feasible < MIN_POINTS]
    if thin:
        lines += [
            "",
            f"Speeds with fewer than {MIN_POINTS} feasible gaits (no line against slope at them): "
            + ", ".join(thin)
            + " m/s.",
        ]

    lines += ["", "## Regressions (Tables 2-5)", ""]
    for c in comparisons:
        if c.sign_matches is None:
            lines.append(
                f"- {c.parameter} (Table {c.table}): no speed has both a library fit and a paper row."
            )
            continue
        sign = (
            "has the paper's sign at every one of"
            if c.sign_matches
            else f"has the opposite sign at {len(c.mismatched_speeds)} of"
        )
        lines.append(
            f"- {c.parameter} (Table {c.table}): the slope against ground slope {sign} the "
            f"{c.speeds_compared} speeds compared; its magnitude is {_md(c.magnitude_ratio_median)} times "
            f"the paper's (median; {_md(c.magnitude_ratio_min)} to {_md(c.magnitude_ratio_max)})."
        )
    lines += ["", "Side by side: `regression_comparison.md`; numbers: `regression_tables.csv`."]

    lines += [
        "",
        "## Trends of the Results section",
        "",
        (
            "Fitted per speed against slope (deg) or per slope against speed (m/s), over the feasible gaits "
            f"(at least {MIN_POINTS} per line); 'rises/falls' counts those lines by the sign of the fit, "
            "'monotonic' those that move that way between every pair of neighbouring gaits."
        ),
        "",
        (
            "| trend | paper (model) | humans | library: rises / falls / lines (monotonic), median rate | "
            "library reproduces the paper's model | library agrees with humans |"
        ),
        "|---|---|---|---|---|---|",
    ]
    for check in checks:
        per = "/deg" if check.along == "slope" else "/(m/s)"
        lines.append(
            f"| {check.name} | {check.paper} | {check.human} | "
            f"{check.rising} / {check.falling} / {check.groups} ({check.monotone}), "
            f"{_md(check.median_rate)}{per} | {paper_verdict(check)} | "
            f"{verdict(check, check.human_sign)} |"
        )

    lines += ["", "In words:", ""]
    for check in checks:
        if check.paper_sign == 0 and check.paper == "(not stated)":
            continue
        v = paper_verdict(check)
        word = (
            "reproduces"
            if v.startswith("yes")
            else "mostly does not reproduce"
            if v.startswith("mostly not")
            else "mostly reproduces"
            if v.startswith("mostly")
            else "cannot test"
            if v.startswith("not enough")
            else "does not reproduce"
        )
        lines.append(f"- The library {word} the paper's finding that {_paper_phrase(check)}: {v}.")
    declines = np.median(_finite(group_rates(trends, "step_frequency", "slope", "declines")))
    inclines = np.median(_finite(group_rates(trends, "step_frequency", "slope", "inclines")))
    if math.isfinite(declines) and math.isfinite(inclines):
        lines.append(
            f"- Step frequency changes by {_md(float(inclines))} steps/s per deg on inclines against "
            f"{_md(float(declines))} on declines (median over speeds); humans modulate it little on "
            "inclines."
        )
    i14 = _nearest(trends.speeds, 1.4)
    if i14 is not None:
        level = _nearest(trends.slopes_deg, 0.0, 1e-6)
        at_level = trends.double_support_pct[i14, level] if level is not None else float("nan")
        lines.append(
            f"- Double support at {trends.speeds[i14]:.3g} m/s spans "
            f"{_range(trends.double_support_pct[i14])} % of the step ({_md(float(at_level))} % on level "
            "ground); the paper: about 20 % of the cycle over a range of slopes, as in humans."
        )
    incline = trends.slopes_deg > 1e-9
    ratios = trends.grf_peak_ratio[:, incline]
    ratios = ratios[np.isfinite(ratios)]
    if ratios.size:
        lines.append(
            "- On inclines the first/second normal-GRF peak ratio has median "
            f"{_md(float(np.median(ratios)))} (range {_range(ratios)}); "
            "the paper found the peaks roughly equal."
        )

    lines += [
        "",
        "## Definitions",
        "",
        "Events `t_td < t_lo < t_end` are measured from mid-stance of leg A; one step is half a gait cycle.",
        (
            "- stance duration of a leg = `t_lo + (t_end - t_td)` (from its touchdown in the previous step "
            "to its lift-off);"
        ),
        "- step time = `t_end`; step frequency = `1/t_end` (steps per second);",
        "- step length = `d` (Eq 10);",
        (
            "- double support % = `(t_lo - t_td) / t_end * 100` of the step; a gait cycle has two steps and "
            "two double supports, so it is the same % of the cycle;"
        ),
        "- CoM excursion normal to the ground = max minus min of the template's `y` over the step;",
        (
            "- normal-GRF peak timing: the leg's normal force (`force_b_y` after its touchdown, then "
            "`force_a_y` up to its lift-off) in % of its stance; 1st peak before its mid-stance, 2nd after;"
        ),
        "- a trend 'rises' on a line when the least-squares slope through its feasible gaits is > 0.",
        "",
    ]
    lines += family_markdown(trends, band)
    lines += ["## Files", ""]
    lines += [f"- `{f}`" for f in files]
    return "\n".join(lines) + "\n"


BAND_LABELS = {
    "stance_duration": ("stance duration", "s"),
    "step_length": ("step length", "m"),
    "double_support_pct": ("double support", "% of step"),
    "com_normal_excursion": ("CoM excursion normal to the ground", "m"),
}


def family_markdown(trends: GaitTrends, band: FamilyBand | None) -> list[str]:
    """The gait-family section of report.md: members per cell and the spread of four trends."""
    lines = ["## Gait family", ""]
    if band is None:
        return lines + [
            "The library has no gait family (a format 1 file, or built with `--family-steps 1`).",
            "",
        ]
    r = band.relative_step_time
    ok = trends.feasible
    members = band.members[ok]
    lines += [
        (
            f"Each cell holds up to {r.size} periodic gaits of step duration {100 * r[0]:+.0f} % to "
            f"{100 * r[-1]:+.0f} % of its default gait's (doc/gait_family.md). Feasible members per feasible "
            f"cell: median {np.median(members):.0f}, {np.mean(members == r.size) * 100:.0f} % of the cells "
            f"hold all {r.size}. `family_bands.png` draws the spread below as a band around the default "
            "gait's line."
        ),
        "",
        "| quantity | default gait (range over the grid) | family spread per cell: median (max) |",
        "|---|---|---|",
    ]
    for name, (label, unit) in BAND_LABELS.items():
        spread = (band.upper[name] - band.lower[name])[ok]
        spread = spread[np.isfinite(spread)]
        default = trends.values(name)[ok]
        med = float(np.median(spread)) if spread.size else math.nan
        top = float(spread.max()) if spread.size else math.nan
        lines.append(f"| {label} ({unit}) | {_range(default)} | {_md(med)} ({_md(top)}) |")
    return lines + [""]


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
