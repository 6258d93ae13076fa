"""Every bad lab input gets its own clear error from ``import_walk``: exit status 2, one stderr line that
names the file and the channel, column, marker or row, no traceback, and no bag (nor a temporary file)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import ezc3d
import lab_files
import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import SensorModel, SynthesisedWalk, scenario, synthesise
from dualslip_ros.lab.formats import load_walk
from dualslip_ros.lab.recording import ImportOptions
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.tools.trials.import_cli import main as import_main

REPO = Path(__file__).resolve().parents[1]
INCLINE = REPO / "bags" / "incline_6deg_1.10mps.mcap"
PER_FOOT = ["--plate", "left=1,right=2", "--com-point", "CentreOfMass"]


@pytest.fixture(scope="module")
def walk() -> SynthesisedWalk:
    return lab_files.walk_of_bag(INCLINE)


@pytest.fixture(scope="module")
def level() -> SynthesisedWalk:
    return synthesise(load_library(None), scenario("constant", 1.3, 0.0, 6), SensorModel())


def refused(path: Path, extra: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Import ``path``; assert the refusal (module docstring) and return its line."""
    out = path.with_suffix(".mcap")
    code = import_main([str(path), "--output", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"import_walk: {path}: "), err
    assert "Traceback" not in err
    assert not out.exists() and not list(path.parent.glob(".*.part")), list(path.parent.iterdir())
    return lines[0]


def csv_lines(walk: SynthesisedWalk, tmp_path: Path) -> list[str]:
    return lab_files.write_csv(walk, tmp_path / "source.csv").read_text().splitlines()


def write(tmp_path: Path, lines: list[str], name: str = "walk.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def edit_c3d(path: Path, change: Callable[[ezc3d.c3d], None]) -> Path:
    c = ezc3d.c3d(str(path))
    change(c)
    c.write(str(path))
    return path


def column(lines: list[str], name: str) -> int:
    return [c.split("[")[0] for c in lines[1].split(",")].index(name)


def set_cells(lines: list[str], name: str, rows: range, value: str) -> list[str]:
    k = column(lines, name)
    out = list(lines)
    for r in rows:
        cells = out[2 + r].split(",")
        cells[k] = value
        out[2 + r] = ",".join(cells)
    return out


def test_millimetres_taken_for_metres_c3d(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = lab_files.write_c3d(walk, tmp_path / "walk.c3d", foot_markers=False)
    edit_c3d(path, lambda c: c["parameters"]["POINT"]["UNITS"].update(value=["m"]))
    line = refused(path, PER_FOOT, capsys)
    assert (
        "CoM: the CoM rises and falls by" in line and "look like millimetres, but the file says 'm'" in line
    )


def test_millimetres_taken_for_metres_csv(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    lines[1] = (
        lines[1]
        .replace("com_x[mm]", "com_x[m]")
        .replace("com_y[mm]", "com_y[m]")
        .replace("com_z[mm]", "com_z[m]")
    )
    line = refused(write(tmp_path, lines), [], capsys)
    assert "look like millimetres, but the file says 'm'" in line


def test_forces_in_body_weights_labelled_newtons(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    head = lines[1].split(",")
    forces = [k for k, c in enumerate(head) if c.startswith("grf_")]
    for r in range(2, len(lines)):
        cells = lines[r].split(",")
        for k in forces:
            cells[k] = repr(float(cells[k]) / (80.0 * 9.81))
        lines[r] = ",".join(cells)
    line = refused(write(tmp_path, lines), [], capsys)
    assert "GRF: the mean vertical GRF 1 is 0.102 kg x g" in line and "forces must be in N" in line


def test_forces_in_body_weights_need_the_body_mass(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    lines[1] = lines[1].replace("grf_left_z[N]", "grf_left_z[BW]")
    line = refused(write(tmp_path, lines), [], capsys)
    assert "column grf_left_z: forces in body weights (BW) are converted only with --body-mass" in line


def test_told_body_mass_must_agree_with_the_forces(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = write(tmp_path, csv_lines(walk, tmp_path))
    line = refused(path, ["--body-mass", "60"], capsys)
    assert "GRF: the mean vertical GRF is 1.334 x the weight of --body-mass 60 kg" in line


def test_a_missing_column_is_named(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    k = column(lines, "grf_right_z")
    lines = [
        ",".join(c for i, c in enumerate(line.split(",")) if i != k) if n else line
        for n, line in enumerate(lines)
    ]
    line = refused(write(tmp_path, lines), [], capsys)
    assert ": column grf_right_z: missing (the header has time, com_x" in line


def test_a_missing_marker_is_named(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = lab_files.write_c3d(walk, tmp_path / "walk.c3d", com="markers", foot_markers=False)
    line = refused(path, ["--plate", "left=1,right=2", "--com-markers", "LASI,RASI,LPSI,SACR"], capsys)
    assert ": POINT SACR: CoM markers missing (the file has LASI, RASI, LPSI, RPSI" in line


def test_a_missing_force_channel_is_named(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = lab_files.write_c3d(walk, tmp_path / "walk.c3d", foot_markers=False)

    def channel_13(c: ezc3d.c3d) -> None:
        channels = np.asarray(c["parameters"]["FORCE_PLATFORM"]["CHANNEL"]["value"]).copy()
        channels[5, 1] = 13  # there are 12 channels
        lab_files.set_int_parameter(c, "FORCE_PLATFORM", "CHANNEL", channels)

    edit_c3d(path, channel_13)
    line = refused(path, PER_FOOT, capsys)
    assert (
        ": FORCE_PLATFORM 2: CHANNEL: channels [7, 8, 9, 10, 11, 13] outside the 12 analog channels" in line
    )


def test_a_plate_the_file_does_not_have(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = lab_files.write_c3d(walk, tmp_path / "walk.c3d", foot_markers=False)
    line = refused(path, ["--plate", "left=1,right=3", "--com-point", "CentreOfMass"], capsys)
    assert ": FORCE_PLATFORM 3: --plate names it, but the file has 2 force platform(s)" in line


def test_time_not_increasing_names_the_row(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    lines[2 + 100], lines[2 + 101] = lines[2 + 101], lines[2 + 100]
    line = refused(write(tmp_path, lines), [], capsys)
    # rows are file lines: the comment is line 1, the header line 2, sample k on line k + 3
    assert (
        ": column time, row 104: time 1.500000 s does not increase (previous row 1.505000 s; 1 such)" in line
    )


def test_a_gap_names_where(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = csv_lines(walk, tmp_path)
    lines = lines[: 2 + 300] + lines[2 + 360 :]  # 0.3 s of samples gone
    line = refused(write(tmp_path, lines), [], capsys)
    assert (
        ": column time, rows 302-303: a gap of 0.305 s from 2.495 s (longer than the limit 0.1 s; 1 such)"
        in line
    )


def test_nan_in_a_force_names_the_column_and_the_count(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = set_cells(csv_lines(walk, tmp_path), "grf_left_z", range(500, 503), "nan")
    line = refused(write(tmp_path, lines), [], capsys)
    assert ": column grf_left_z: 3 NaN or infinite values in 3 samples, the first at sample 500" in line


def test_a_long_nan_run_in_the_com_names_the_column(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    lines = set_cells(csv_lines(walk, tmp_path), "com_y", range(500, 520), "")
    line = refused(write(tmp_path, lines), [], capsys)
    assert (
        ": column com_y: 20 NaN; a run of 20 samples (0.105 s) from 3.500 s is longer than the 0.05 s" in line
    )


def test_a_short_nan_run_in_the_com_is_interpolated(walk: SynthesisedWalk, tmp_path: Path) -> None:
    lines = set_cells(csv_lines(walk, tmp_path), "com_y", range(500, 505), "nan")
    got = load_walk(write(tmp_path, lines), ImportOptions(body_mass=80.0))
    assert "5 NaN values in the CoM interpolated (runs up to 0.05 s)" in got.provenance["steps"]
    assert np.isfinite(got.com_position).all()
    np.testing.assert_allclose(got.com_position[500:505, 0], walk.com_position[500:505, 0], atol=1e-4)


def test_both_feet_on_one_plate_without_foot_markers(level: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    path = lab_files.write_c3d(level, tmp_path / "walk.c3d", plates="shared", foot_markers=False)
    line = refused(path, ["--com-point", "CentreOfMass"], capsys)
    assert ": POINT LHEE, LTOE: left foot markers missing: a force platform that may carry both feet" in line


def test_a_vertical_axis_the_forces_contradict(walk: SynthesisedWalk, tmp_path: Path, capsys) -> None:
    line = refused(write(tmp_path, csv_lines(walk, tmp_path)), ["--up", "+y"], capsys)
    assert ": GRF: the mean GRF points 90.0 deg from the stated vertical +y" in line


def test_not_a_lab_file(tmp_path: Path, capsys) -> None:
    line = refused(write(tmp_path, ["hello"], "walk.txt"), [], capsys)
    assert ": format: suffix '.txt': lab walks are .c3d, .csv files" in line
