"""Tests of the ``report`` CLI and its computations on small synthetic libraries with known laws."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

from dualslip_ros.errors import LibraryError, ParameterError
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.library.library_format import REQUIRED_CHANNELS
from dualslip_ros.model.dual_slip import PARAM_NAMES
from dualslip_ros.tools.report import checks as report_checks
from dualslip_ros.tools.report import cli as report_cli
from dualslip_ros.tools.report import regressions
from dualslip_ros.tools.report import render as report_render
from dualslip_ros.tools.report.regressions import (
    REGRESSED_PARAMETERS,
    Regression,
    compare_regressions,
    fit_line,
    read_reference,
    regression_tables,
)
from dualslip_ros.tools.report.trends import FAMILY_BAND_QUANTITIES, family_band, gait_trends

CHANNELS = REQUIRED_CHANNELS
PHASES = (40, 30, 40)
# The shared reference beside the checkout (CI lays shared/ there), else the repository's copy of it.
_SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "reference" / "paper_regression_tables.csv"
_COPY = pathlib.Path(__file__).parent / "data" / "paper_regression_tables.csv"
REFERENCE = _SHARED if _SHARED.is_file() else _COPY
PACKAGED = pathlib.Path(regressions.__file__).parents[2] / "data" / "paper_tables.csv"

# Known laws in slope (deg), per speed v: value = rate(v) * deg + offset(v).
LAWS = {
    "x_i": (lambda v: 0.015 - 0.003 * (v - 1.0), lambda v: 0.0),
    "xdot_i": (lambda v: -0.007, lambda v: v - 0.12),
    "beta_a": (lambda v: 0.02 + 0.02 * (v - 1.0), lambda v: 0.3 * (v - 1.0)),
    "beta_b": (lambda v: 0.013, lambda v: -0.35 * (v - 1.0)),
}


def _stance_force(tau_pct: np.ndarray, first: float, second: float) -> np.ndarray:
    """Two-humped normal force over stance (% of stance): peaks at 25 % and 80 % of heights first/second."""
    return first * np.exp(-(((tau_pct - 25.0) / 8.0) ** 2)) + second * np.exp(
        -(((tau_pct - 80.0) / 8.0) ** 2)
    )


def make_library(
    path: pathlib.Path,
    *,
    flip: str = "",
    noise: float = 1e-4,
    seed: int = 3,
    speeds=(1.0, 1.2, 1.4, 1.6),
    slopes_deg=tuple(range(-4, 5)),
) -> dict:
    """A format-1 library whose parameters and events follow the laws above; written to ``path``.

    Speed 1.4 is infeasible above +2 deg, speed 1.6 feasible at only two slopes (too few to fit).
    ``flip`` names a parameter whose slope law is negated.
    """
    rng = np.random.default_rng(seed)
    speeds = np.array(speeds, dtype=float)
    slopes_deg = np.array(slopes_deg, dtype=float)
    ns, nt, n = speeds.size, slopes_deg.size, sum(PHASES)
    feasible = np.ones((ns, nt), dtype=bool)
    reason = np.full((ns, nt), "", dtype="<U40")
    for i, v in enumerate(speeds):
        for j, deg in enumerate(slopes_deg):
            if math.isclose(v, 1.4) and deg > 2:
                feasible[i, j] = False
                reason[i, j] = "beyond continuation limit"
            if math.isclose(v, 1.6) and j >= 2:
                feasible[i, j] = False
                reason[i, j] = "no feasible gait found"
    params = np.full((ns, nt, len(PARAM_NAMES)), np.nan)
    events = np.full((ns, nt, 3), np.nan)
    step_length = np.full((ns, nt), np.nan)
    templates = np.full((ns, nt, len(CHANNELS), n), np.nan, dtype=np.float32)
    for i, v in enumerate(speeds):
        for j, deg in enumerate(slopes_deg):
            if not feasible[i, j]:
                continue
            p = dict(zip(PARAM_NAMES, (0.0, 0.97, 1.0, 1.0, 1.0, 0.99, 1.0, 0.99, 0.0, 0.0, 1.2)))
            for name, (rate, offset) in LAWS.items():
                sign = -1.0 if name == flip else 1.0
                p[name] = sign * rate(v) * deg + offset(v) + noise * rng.standard_normal()
            params[i, j] = [p[k] for k in PARAM_NAMES]
            d = 0.6 + 0.01 * deg + 0.2 * (v - 1.0)  # step length rises with slope and speed
            t_end = d / v
            ds = 0.25 - 0.01 * deg  # double support falls with slope
            t_td = 0.3 * t_end
            t_lo = t_td + ds * t_end
            events[i, j] = (t_td, t_lo, t_end)
            step_length[i, j] = d
            t = np.concatenate(
                [
                    np.linspace(0, t_td, PHASES[0]),
                    np.linspace(t_td, t_lo, PHASES[1]),
                    np.linspace(t_lo, t_end, PHASES[2]),
                ]
            )
            amp = 0.05 - 0.02 * (v - 1.0)  # CoM excursion falls with speed
            y = 0.97 - amp * np.sin(np.pi * t / t_end) ** 2
            stance = t_lo + t_end - t_td
            first, second = (1000.0, 900.0) if deg < 0 else (900.0, 1000.0)
            in_b = np.arange(n) >= PHASES[0]
            in_a = np.arange(n) < PHASES[0] + PHASES[1]
            f_b = np.where(in_b, _stance_force((t - t_td) / stance * 100.0, first, second), 0.0)
            f_a = np.where(in_a, _stance_force((t + t_end - t_td) / stance * 100.0, first, second), 0.0)
            x = p["x_i"] + d * t / t_end
            tpl = templates[i, j]
            tpl[CHANNELS.index("t")] = t
            tpl[CHANNELS.index("x")] = x
            tpl[CHANNELS.index("y")] = y
            tpl[CHANNELS.index("xdot")] = v
            tpl[CHANNELS.index("ydot")] = -amp * np.pi / t_end * np.sin(2 * np.pi * t / t_end)
            tpl[CHANNELS.index("force_a_y")] = f_a
            tpl[CHANNELS.index("force_a_x")] = f_a * x / y
            tpl[CHANNELS.index("force_b_y")] = f_b
            tpl[CHANNELS.index("force_b_x")] = f_b * (x - d) / y
            tpl[CHANNELS.index("length_a")] = np.where(in_a, np.hypot(x, y), np.nan)
            tpl[CHANNELS.index("length_b")] = np.where(in_b, np.hypot(x - d, y), np.nan)
            tpl[CHANNELS.index("free_length_a")] = np.where(in_a, 1.0, np.nan)
            tpl[CHANNELS.index("free_length_b")] = np.where(in_b, 1.0, np.nan)
    slopes = np.radians(slopes_deg)
    limits = np.array([[slopes[f].min(), slopes[f].max()] if f.any() else [np.nan, np.nan] for f in feasible])
    nanfill = np.where(feasible, 0.0, np.nan)
    arrays = dict(  # noqa: C408 - keyword form reads like the format table
        format_version=np.int64(1),
        package_version=np.str_("0.1.0"),
        build_settings=np.str_(json.dumps({"synthetic": True})),
        mass=np.float64(80.0),
        stiffness=np.float64(20000.0),
        gravity=np.float64(9.81),
        nominal_length=np.float64(1.0),
        speeds=speeds,
        slopes=slopes,
        param_names=np.array(PARAM_NAMES),
        params=params,
        feasible=feasible,
        reason=reason,
        events=events,
        step_length=step_length,
        cost=nanfill.copy(),
        tie_break_value=nanfill.copy(),
        residual_eq=np.repeat(nanfill[..., None], 6, axis=-1),
        residual_ineq=np.repeat(nanfill[..., None], 3, -1),
        min_grf_margin=nanfill + 0.01,
        slope_limits=limits,
        template_phase_samples=np.array(PHASES, dtype=np.int64),
        template_channels=np.array(CHANNELS),
        templates=templates,
    )
    np.savez_compressed(path, **arrays)
    return arrays


@pytest.fixture()
def library_file(tmp_path: pathlib.Path) -> pathlib.Path:
    path = tmp_path / "lib.npz"
    make_library(path)
    return path


def _load(path: pathlib.Path):
    return load_library(path)


def _rows(rows, parameter):
    return [r for r in rows if r.parameter == parameter]


def _paper_rows(scale: float = 1.0, speeds=(1.0, 1.2, 1.4)) -> tuple[Regression, ...]:
    """A 'paper' with the synthetic laws' slopes times ``scale``."""
    out = []
    for paper_name, library_name, table, _unit in REGRESSED_PARAMETERS:
        rate, offset = LAWS[library_name]
        out += [Regression(paper_name, table, v, scale * rate(v), offset(v), 0.9) for v in speeds]
    return tuple(out)


def test_regressions_recover_the_known_laws(library_file: pathlib.Path) -> None:
    rows = regression_tables(_load(library_file))
    assert len(rows) == 4 * 4
    for paper_name, library_name, table, _unit in REGRESSED_PARAMETERS:
        rate, offset = LAWS[library_name]
        for r in _rows(rows, paper_name):
            assert r.table == table
            if math.isclose(r.speed_mps, 1.6):  # only two feasible gaits: no fit
                assert r.n_gaits == 2 and math.isnan(r.slope_per_deg) and math.isnan(r.r_squared)
                continue
            assert r.n_gaits == (7 if math.isclose(r.speed_mps, 1.4) else 9)
            assert r.slope_per_deg == pytest.approx(rate(r.speed_mps), abs=1e-4)
            assert r.intercept == pytest.approx(offset(r.speed_mps), abs=3e-4)
            assert 0.95 < r.r_squared <= 1.0


def test_fit_line_known_values_and_degenerate_cases() -> None:
    x = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([1.0, 3.0, 2.0, 4.0])  # slope 0.8, intercept 1.3, R^2 = 0.64
    fit = fit_line(x, y)
    assert (fit.slope, fit.intercept, fit.r_squared, fit.n) == pytest.approx((0.8, 1.3, 0.64, 4))
    assert math.isnan(fit_line(x[:2], y[:2]).slope)  # too few points
    assert math.isnan(fit_line(x, np.full(4, 2.0)).r_squared)  # nothing to explain
    assert fit_line(np.array([0.0, 1.0, np.nan, 2.0]), np.array([0.0, 2.0, 5.0, 4.0])).slope == 2.0


def test_csv_columns_match_the_reference_exactly(library_file: pathlib.Path) -> None:
    reference = REFERENCE if REFERENCE.is_file() else PACKAGED
    header = next(line for line in reference.read_text().splitlines() if not line.startswith("#"))
    text = report_render.regression_csv(regression_tables(_load(library_file)))
    assert text.splitlines()[0] == header
    parsed = list(csv.DictReader(text.splitlines()))
    assert len(parsed) == 16 and parsed[0]["parameter"] == "x_i" and float(parsed[0]["speed_mps"]) == 1.0
    assert parsed[3]["slope_per_deg"] == "nan"  # the 1.6 m/s row, no fit


def test_packaged_copy_has_the_reference_numbers() -> None:
    packaged = read_reference(PACKAGED)
    assert len(packaged) == 52 and {r.table for r in packaged} == {2, 3, 4, 5}
    assert packaged == read_reference(REFERENCE)


def test_sign_agreement_and_magnitude_ratio(tmp_path: pathlib.Path) -> None:
    make_library(tmp_path / "ok.npz")
    make_library(tmp_path / "flipped.npz", flip="x_i")
    paper = _paper_rows(scale=2.0)
    same = {c.parameter: c for c in compare_regressions(regression_tables(_load(tmp_path / "ok.npz")), paper)}
    flipped = {
        c.parameter: c for c in compare_regressions(regression_tables(_load(tmp_path / "flipped.npz")), paper)
    }
    for name in ("x_i", "xdot_i", "beta_A", "beta_B"):
        assert same[name].sign_matches is True and same[name].speeds_compared == 3
        assert same[name].magnitude_ratio_median == pytest.approx(0.5, rel=0.02)
    assert flipped["x_i"].sign_matches is False
    assert flipped["x_i"].mismatched_speeds == pytest.approx((1.0, 1.2, 1.4))
    assert flipped["xdot_i"].sign_matches is True
    markdown = report_render.comparison_markdown(
        regression_tables(_load(tmp_path / "flipped.npz")), paper, tuple(flipped.values()), "paper.csv"
    )
    assert "**differs**" in markdown and "no (differs at 1, 1.2, 1.4 m/s)" in markdown


def test_no_common_speed_is_not_a_match(library_file: pathlib.Path) -> None:
    comparisons = compare_regressions(regression_tables(_load(library_file)), _paper_rows(speeds=(2.0,)))
    assert all(c.sign_matches is None and c.speeds_compared == 0 for c in comparisons)


def test_trend_quantities_follow_their_definitions(library_file: pathlib.Path) -> None:
    lib = _load(library_file)
    trends = gait_trends(lib)
    t_td, t_lo, t_end = (lib.events[..., k] for k in range(3))
    ok = trends.feasible
    assert np.allclose(trends.stance_duration[ok], (t_lo + t_end - t_td)[ok])
    assert np.allclose(trends.step_frequency[ok], 1.0 / t_end[ok])
    assert np.allclose(trends.double_support_pct[ok], ((t_lo - t_td) / t_end * 100.0)[ok])
    assert np.all(np.isnan(trends.stance_duration[~ok]))
    amp = 0.05 - 0.02 * (trends.speeds - 1.0)
    assert np.allclose(
        trends.com_normal_excursion[ok], np.broadcast_to(amp[:, None], ok.shape)[ok], atol=2e-4
    )
    assert np.allclose(trends.grf_peak1_pct[ok], 25.0, atol=2.0)
    assert np.allclose(trends.grf_peak2_pct[ok], 80.0, atol=2.0)
    declines = trends.slopes_deg < 0
    assert np.allclose(trends.grf_peak_pct[:, declines][ok[:, declines]], 25.0, atol=2.0)
    assert np.allclose(trends.grf_peak_pct[:, ~declines][ok[:, ~declines]], 80.0, atol=2.0)


def test_trend_checks_and_verdicts(library_file: pathlib.Path) -> None:
    checks = {c.name: c for c in report_checks.check_trends(gait_trends(_load(library_file)))}
    assert report_checks.verdict(checks["step length vs slope"], +1) == "yes (3 of 3 speeds)"
    assert report_checks.verdict(checks["double support vs slope"], -1) == "yes (3 of 3 speeds)"
    assert report_checks.verdict(checks["double support vs slope"], +1) == "no (0 of 3 speeds)"
    assert report_checks.verdict(checks["CoM normal excursion vs speed"], -1).startswith("yes")
    assert checks["step length vs speed"].rising == checks["step length vs speed"].groups > 0
    # stance = (1 + ds - 0.3) d / v rises with slope at every speed but falls with speed.
    assert report_checks.verdict(checks["stance duration vs slope"], +1).startswith("yes")
    assert report_checks.verdict(checks["stance duration vs speed"], -1).startswith("yes")
    # the synthetic first/second peak ratio drops from 1.11 (declines) to 0.9 (from 0 deg up)
    # a step at 0 deg, flat elsewhere: the fit falls but the line is not monotonic
    assert (
        report_checks.verdict(checks["1st/2nd normal-GRF peak ratio on declines"], -1)
        == "yes (3 of 3 speeds; monotonic at 0)"
    )
    assert (
        report_checks.verdict(checks["normal-GRF peak timing on declines"], +1)
        == "yes (3 of 3 speeds; monotonic at 0)"
    )
    ratio = checks["1st/2nd normal-GRF peak ratio on inclines"]  # 0.9 at every incline gait
    assert ratio.band_max_deviation == pytest.approx(0.1, abs=0.01)  # the humps overlap a little
    assert report_checks.paper_verdict(dataclasses.replace(ratio, band_max_deviation=0.3)).startswith("no:")
    assert report_checks.paper_verdict(dataclasses.replace(ratio, band_max_deviation=0.05)).startswith("yes:")
    assert checks["step length vs slope"].monotone == 3
    # A U-shaped line has a fitted sign but is not monotonic.
    trends = gait_trends(_load(library_file))
    u_shape = np.where(
        trends.feasible, (trends.slopes_deg[None, :] + 0.5) ** 2 + 0.0 * trends.speeds[:, None], np.nan
    )
    bent = {c.name: c for c in report_checks.check_trends(dataclasses.replace(trends, step_length=u_shape))}
    assert (bent["step length vs slope"].rising, bent["step length vs slope"].monotone) == (2, 0)
    # ds depends on slope only: round-off in the fit against speed must not count as a trend.
    flat = checks["double support vs speed"]
    assert (flat.rising, flat.falling, flat.groups, flat.monotone) == (
        0,
        0,
        7,
        0,
    )  # +3, +4 deg: two speeds only
    assert report_checks.verdict(flat, 0) == "yes: flat at all 7 slopes"
    empty = report_checks.TrendCheck("x", "step_length", "slope", "all", "", "", 1, 1, 0, 0, 0, float("nan"))
    assert report_checks.verdict(empty, 1).startswith("not enough data")
    mixed = report_checks.TrendCheck(
        "x",
        "step_length",
        "speed",
        "all",
        "",
        "",
        0,
        0,
        18,
        3,
        21,
        1.0,
        monotone_rising=17,
        monotone_falling=1,
    )
    assert report_checks.verdict(mixed, 0) == "mostly not: it rises monotonically at 17 of 21 slopes"
    wavy = dataclasses.replace(mixed, rising=21, falling=0, monotone_rising=3, monotone_falling=0)
    assert report_checks.verdict(wavy, 0).startswith("yes: no consistent trend (fits rise at 21")
    assert report_checks.verdict(mixed, 1) == "mostly (18 of 21 slopes; monotonic at 17)"
    assert report_checks.verdict(mixed, -1) == "no (3 of 21 slopes; monotonic at 1)"
    even = report_checks.TrendCheck("x", "step_length", "speed", "all", "", "", 0, 0, 10, 11, 21, 1.0)
    assert report_checks.verdict(even, 0).startswith("yes: no consistent trend")


def test_cli_writes_every_file(library_file: pathlib.Path, tmp_path: pathlib.Path, capsys) -> None:
    out = tmp_path / "out"
    assert (
        report_cli.main(["--library", str(library_file), "--output", str(out), "--reference", str(PACKAGED)])
        == 0
    )
    pngs = sorted(out.glob("*.png"))
    names = {p.name for p in pngs}
    assert {
        "fig4a_x_i.png",
        "fig4b_xdot_i.png",
        "fig5a_beta_a.png",
        "fig5b_beta_b.png",
        "trend_stance_duration.png",
        "trend_double_support.png",
        "trends_vs_speed.png",
    } <= names
    for p in pngs:
        data = p.read_bytes()
        assert len(data) > 5000 and data[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("regression_tables.csv", "regression_comparison.md", "trends.csv", "report.md"):
        assert (out / name).stat().st_size > 100
    trends = list(csv.DictReader((out / "trends.csv").read_text().splitlines()))
    assert len(trends) == 4 * 9 and sum(int(r["feasible"]) for r in trends) == 9 + 9 + 7 + 2
    text = (out / "report.md").read_text()
    assert "27 of 36 grid cells are feasible" in text and "beyond continuation limit | 2 |" in text
    assert "reproduces the paper's finding that step length increases with slope: yes" in text
    assert "Speeds with fewer than 3 feasible gaits" in text and "1.6" in text
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("content", [None, b"not a zip archive", b"PK\x03\x04truncated"])
def test_bad_library_gives_exit_code_2_and_one_line(tmp_path: pathlib.Path, capsys, content) -> None:
    path = tmp_path / "bad.npz"
    if content is not None:
        path.write_bytes(content)
    out = tmp_path / "out"
    assert report_cli.main(["--library", str(path), "--output", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and err.startswith("report: ")
    assert err.endswith(LibraryError.advice)  # what went wrong, then what to do next
    assert not out.exists()  # nothing written for bad input


def test_bad_reference_gives_exit_code_2(library_file: pathlib.Path, tmp_path: pathlib.Path, capsys) -> None:
    bad = tmp_path / "ref.csv"
    bad.write_text("parameter,table,speed\nx_i,2,1.0\n")
    with pytest.raises(ParameterError, match="expected columns"):
        read_reference(bad)
    assert (
        report_cli.main(
            ["--library", str(library_file), "--output", str(tmp_path / "o"), "--reference", str(bad)]
        )
        == 2
    )
    assert "expected columns" in capsys.readouterr().err


def test_missing_output_argument_is_a_usage_error(library_file: pathlib.Path) -> None:
    with pytest.raises(SystemExit) as exc:
        report_cli.main(["--library", str(library_file)])
    assert exc.value.code == 2


def test_library_too_small_to_fit_still_reports(tmp_path: pathlib.Path) -> None:
    make_library(tmp_path / "two.npz", speeds=(1.0, 1.2), slopes_deg=(-1, 1))
    out = tmp_path / "out"
    assert (
        report_cli.main(
            ["--library", str(tmp_path / "two.npz"), "--output", str(out), "--reference", str(PACKAGED)]
        )
        == 0
    )
    rows = list(csv.DictReader((out / "regression_tables.csv").read_text().splitlines()))
    assert len(rows) == 8 and all(r["slope_per_deg"] == "nan" for r in rows)
    text = (out / "report.md").read_text()
    assert "no speed has both a library fit and a paper row" in text
    assert "cannot test the paper's finding that stance duration increases with slope" in text


def test_default_reference_falls_back_to_the_packaged_copy(monkeypatch, tmp_path: pathlib.Path) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(report_cli, "REFERENCE_NAME", pathlib.Path("nowhere", "missing.csv"))
    assert report_cli.default_reference().resolve() == PACKAGED.resolve()


def test_family_band_surrounds_the_default_gait(tmp_path: pathlib.Path) -> None:
    from dualslip_ros.tools.report.plots import plot_family_bands

    library = load_library(None)
    trends = gait_trends(library)
    band = family_band(library)
    assert band is not None
    ok = trends.feasible
    for name in FAMILY_BAND_QUANTITIES:
        default = trends.values(name)[ok]
        low, high = band.lower[name][ok], band.upper[name][ok]
        assert np.all(low <= default + 1e-9) and np.all(default <= high + 1e-9), name
        # Other step durations are other gaits: the band has a width wherever the cell has other members.
        wide = band.members[ok] > 1
        assert np.all(high[wide] - low[wide] > 0), name
    # Longer steps at one speed are longer strides: the step-length band spans v * (T_max - T_min).
    i, j = 6, int(np.argmin(np.abs(library.slopes)))
    fam = library.family
    t = fam.step_time[i, j][fam.feasible[i, j]]
    assert band.upper["step_length"][i, j] - band.lower["step_length"][i, j] == pytest.approx(
        library.speeds[i] * (t.max() - t.min()), abs=1e-8
    )
    png = plot_family_bands(tmp_path / "family_bands.png", trends, band)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = "\n".join(report_render.family_markdown(trends, band))
    assert "## Gait family" in text and "| step length (m) |" in text


def test_library_without_family_says_so(library_file: pathlib.Path, tmp_path: pathlib.Path) -> None:
    library = _load(library_file)  # a format 1 file
    assert library.family is None and family_band(library) is None
    out = tmp_path / "out"
    assert (
        report_cli.main(["--library", str(library_file), "--output", str(out), "--reference", str(PACKAGED)])
        == 0
    )
    assert "has no gait family" in (out / "report.md").read_text()
    assert not (out / "family_bands.png").exists()
