"""The report's figures: the paper's Figs 4-5 and the Results-section trends, drawn from a gait library.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, never through ``pyplot``, so
nothing needs a display and no global figure state is left behind. Infeasible gaits are NaN and show as
gaps; every feasible gait is also drawn as a dot so that isolated ones stay visible.
"""

from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dualslip_ros.tools.report.trends import TREND_QUANTITIES, FamilyBand, GaitTrends

PAPER_FIGURES: tuple[tuple[str, str, str, str], ...] = (
    ("x_i", "fig4a_x_i", "x at mid-stance, $x_i$ (m)", "Fig. 4(a): CoM x position at mid-stance"),
    (
        "xdot_i",
        "fig4b_xdot_i",
        r"x velocity at mid-stance, $\dot{x}_i$ (m/s)",
        "Fig. 4(b): CoM x velocity at mid-stance",
    ),
    ("beta_a", "fig5a_beta_a", r"$\beta_A$, rate of free length of leg A (m/s)", r"Fig. 5(a): $\beta_A$"),
    ("beta_b", "fig5b_beta_b", r"$\beta_B$, rate of free length of leg B (m/s)", r"Fig. 5(b): $\beta_B$"),
)
"""(library parameter, file stem, y label, title) of the paper's Figures 4 and 5."""

SPEED_FIGURE_SLOPES_DEG: tuple[float, ...] = (-10.0, -5.0, 0.0, 5.0, 10.0)
"""Slopes (deg) drawn in the trends-against-speed figure (the nearest grid slope to each)."""


def _new_figure(width: float = 7.5, height: float = 4.8) -> Figure:
    figure = Figure(figsize=(width, height), dpi=120, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: pathlib.Path) -> pathlib.Path:
    figure.savefig(path, format="png")
    return path


def _speed_colours(n: int) -> np.ndarray:
    from matplotlib import colormaps  # the registry, not pyplot

    return colormaps["viridis"](np.linspace(0.0, 0.92, max(n, 1)))


def plot_vs_slope(
    path: pathlib.Path,
    slopes_deg: np.ndarray,
    speeds: np.ndarray,
    values: np.ndarray,
    ylabel: str,
    title: str,
) -> pathlib.Path:
    """One line per speed of ``values`` (ns, nt) against ground slope in degrees."""
    figure = _new_figure()
    axes = figure.add_subplot()
    colours = _speed_colours(len(speeds))
    drawn = 0
    for i, speed in enumerate(speeds):
        row = np.asarray(values[i], dtype=float)
        if not np.isfinite(row).any():
            continue
        axes.plot(
            slopes_deg,
            row,
            "-",
            marker=".",
            markersize=3,
            linewidth=1.2,
            color=colours[i],
            label=f"{speed:.2f} m/s",
        )
        drawn += 1
    axes.set_xlabel("ground slope θ (deg, + uphill)")
    axes.set_ylabel(ylabel)
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    if drawn:
        # Fastest first, as the lines usually stack (the paper's Fig. 4(b) legend reads the same way).
        handles, labels = axes.get_legend_handles_labels()
        axes.legend(
            handles[::-1],
            labels[::-1],
            title="speed",
            fontsize=7,
            title_fontsize=8,
            loc="center left",
            bbox_to_anchor=(1.01, 0.5),
        )
    else:
        axes.text(0.5, 0.5, "no feasible gaits", transform=axes.transAxes, ha="center", va="center")
    return _save(figure, path)


def plot_vs_speed(path: pathlib.Path, trends: GaitTrends) -> pathlib.Path:
    """The trend quantities against speed at a few slopes (:data:`SPEED_FIGURE_SLOPES_DEG`), one panel
    each."""
    quantities = [
        q for q in TREND_QUANTITIES if q.field not in ("grf_peak1_pct", "grf_peak2_pct", "step_time")
    ]
    columns = 3
    rows = -(-len(quantities) // columns)
    figure = _new_figure(4.2 * columns, 3.2 * rows)
    picked = sorted(
        {int(np.argmin(np.abs(trends.slopes_deg - s))) for s in SPEED_FIGURE_SLOPES_DEG}
        if trends.slopes_deg.size
        else set()
    )
    colours = _speed_colours(len(picked))
    for k, quantity in enumerate(quantities):
        axes = figure.add_subplot(rows, columns, k + 1)
        values = trends.values(quantity.field)
        for colour, j in zip(colours, picked):
            axes.plot(
                trends.speeds,
                values[:, j],
                "-",
                marker=".",
                color=colour,
                label=f"{trends.slopes_deg[j]:+.1f} deg",
            )
        axes.set_xlabel("speed (m/s)")
        axes.set_ylabel(quantity.label, fontsize=8)
        axes.grid(True, alpha=0.3)
        if k == 0 and picked:
            axes.legend(title="slope", fontsize=7, title_fontsize=8)
    figure.suptitle("Gait trends against speed at selected slopes")
    return _save(figure, path)


FAMILY_FIGURE_SPEEDS: tuple[float, ...] = (1.0, 1.3, 1.6)
"""Speeds (m/s) drawn in the family-band figure (the nearest grid speed to each)."""

BAND_PANELS: tuple[tuple[str, str], ...] = (
    ("stance_duration", "stance duration (s)"),
    ("step_length", "step length d (m)"),
    ("double_support_pct", "double support (% of step)"),
    ("com_normal_excursion", "CoM excursion normal to ground (m)"),
)


def plot_family_bands(path: pathlib.Path, trends: GaitTrends, band: FamilyBand) -> pathlib.Path:
    """The default gait's line against slope with the family's spread as a band, at a few speeds."""
    figure = _new_figure(10.0, 7.0)
    picked = sorted(
        {int(np.argmin(np.abs(trends.speeds - s))) for s in FAMILY_FIGURE_SPEEDS}
        if trends.speeds.size
        else set()
    )
    colours = _speed_colours(len(picked))
    r = band.relative_step_time
    for k, (name, label) in enumerate(BAND_PANELS):
        axes = figure.add_subplot(2, 2, k + 1)
        for colour, i in zip(colours, picked):
            axes.fill_between(
                trends.slopes_deg,
                band.lower[name][i],
                band.upper[name][i],
                color=colour,
                alpha=0.2,
                linewidth=0,
            )
            axes.plot(
                trends.slopes_deg,
                trends.values(name)[i],
                "-",
                color=colour,
                linewidth=1.3,
                label=f"{trends.speeds[i]:.2f} m/s",
            )
        axes.set_xlabel("ground slope θ (deg, + uphill)")
        axes.set_ylabel(label, fontsize=8)
        axes.grid(True, alpha=0.3)
        if k == 0 and picked:
            axes.legend(title="speed (line: default gait)", fontsize=7, title_fontsize=8)
    figure.suptitle(
        f"Gait family: step durations {100 * r[0]:+.0f} % to {100 * r[-1]:+.0f} % of the default "
        "gait's (band)"
    )
    return _save(figure, path)


def write_figures(
    directory: pathlib.Path,
    library_params: np.ndarray,
    param_names: tuple[str, ...],
    feasible: np.ndarray,
    trends: GaitTrends,
    band: FamilyBand | None = None,
) -> tuple[pathlib.Path, ...]:
    """Figs 4(a,b), 5(a,b), one figure per trend quantity against slope, the against-speed panel and,
    with a gait family, its bands."""
    written = []
    names = tuple(str(n) for n in param_names)
    for name, stem, ylabel, title in PAPER_FIGURES:
        values = np.where(feasible, library_params[..., names.index(name)], np.nan)
        written.append(
            plot_vs_slope(directory / f"{stem}.png", trends.slopes_deg, trends.speeds, values, ylabel, title)
        )
    for quantity in TREND_QUANTITIES:
        written.append(
            plot_vs_slope(
                directory / f"{quantity.stem}.png",
                trends.slopes_deg,
                trends.speeds,
                trends.values(quantity.field),
                quantity.label,
                quantity.label[0].upper() + quantity.label[1:] + " against slope",
            )
        )
    written.append(plot_vs_speed(directory / "trends_vs_speed.png", trends))
    if band is not None:
        written.append(plot_family_bands(directory / "family_bands.png", trends, band))
    return tuple(written)
