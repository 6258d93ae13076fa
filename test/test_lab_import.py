"""Lab walks in: C3D and CSV files written from model walks in lab axes and units (``lab_files``), read back
by ``dualslip_ros.lab`` and ``import_walk`` into the world frame, and every bad input's own error.

The streams' equality here is the fast check; the estimates' equality (1e-6) is in test_estimate.py.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import ezc3d
import lab_files
import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import SensorModel, SynthesisedWalk, scenario, synthesise
from dualslip_ros.errors import RecordingError
from dualslip_ros.lab.c3d_walk import read_c3d
from dualslip_ros.lab.formats import load_walk
from dualslip_ros.lab.recording import ImportOptions, LabWalk
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.tools.trials.import_cli import main as import_main

REPO = Path(__file__).resolve().parents[1]
INCLINE = REPO / "bags" / "incline_6deg_1.10mps.mcap"  # 2 % BW GRF noise, 0.02 m/s CoM noise
PER_FOOT = ImportOptions(
    body_mass=80.0,
    plates=((1, "left"), (2, "right")),
    com_point="CentreOfMass",
    com_velocity_point="CentreOfMassVelocity",
)


@pytest.fixture(scope="module")
def incline() -> SynthesisedWalk:
    return lab_files.walk_of_bag(INCLINE)


@pytest.fixture(scope="module")
def level() -> SynthesisedWalk:
    """8 steps at 1.3 m/s, level, GRF without noise (a shared plate sums the feet), CoM velocity noise."""
    walk = synthesise(
        load_library(None), scenario("constant", 1.3, 0.0, 8), SensorModel(com_velocity_noise=0.02, seed=3)
    )
    return walk


def assert_streams(walk: SynthesisedWalk, got: LabWalk, force_atol: float, velocity_atol: float) -> None:
    """The imported walk's stamps (to the ns), CoM velocity and sagittal GRF are the walk's."""
    assert np.array_equal(np.round(got.com_time * 1e9), np.round(walk.t * 1e9))
    assert np.array_equal(np.round(got.grf_time * 1e9), np.round(walk.t * 1e9))
    np.testing.assert_allclose(got.com_velocity, walk.com_velocity, rtol=0, atol=velocity_atol)
    np.testing.assert_allclose(got.grf_left[:, [0, 2]], walk.grf_left[:, [0, 2]], rtol=0, atol=force_atol)
    np.testing.assert_allclose(got.grf_right[:, [0, 2]], walk.grf_right[:, [0, 2]], rtol=0, atol=force_atol)


def test_c3d_with_a_plate_per_foot_gives_the_walk_back(incline: SynthesisedWalk, tmp_path: Path) -> None:
    path = lab_files.write_c3d(incline, tmp_path / "walk.c3d", foot_markers=False)
    walk = load_walk(path, PER_FOOT)
    # float32 in mm, mm/s, N: 1.2e-7 relative of 1.1 m/s and of 1300 N (the raw force is F / SCALE 0.5)
    assert_streams(incline, walk, force_atol=2e-4, velocity_atol=3e-7)
    np.testing.assert_allclose(walk.com_position[:, [0, 2]], incline.com_position[:, [0, 2]], atol=3e-6)
    assert walk.rotation.tolist() == [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    p = walk.provenance
    assert p["synthetic"] == "false" and p["source_format"] == "c3d" and p["forward_axis"] == "+y"
    assert p["source_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    steps = json.loads(p["steps"])
    assert any("negated" in s for s in steps) and any("mm to m" in s for s in steps)
    assert any("FORCE_PLATFORM 1 (type 2): left foot" in s for s in steps)


def test_the_pelvis_markers_centroid_is_the_com(incline: SynthesisedWalk, tmp_path: Path) -> None:
    path = lab_files.write_c3d(incline, tmp_path / "walk.c3d", com="markers", foot_markers=False)
    walk = load_walk(
        path, ImportOptions(body_mass=80.0, plates=PER_FOOT.plates, com_velocity_point="CentreOfMassVelocity")
    )
    np.testing.assert_allclose(walk.com_position[:, [0, 2]], incline.com_position[:, [0, 2]], atol=5e-6)
    assert "CoM: centroid of LASI, RASI, LPSI, RPSI" in json.loads(walk.provenance["steps"])


def test_plates_agree_with_ezc3d_force_platforms(level: SynthesisedWalk, tmp_path: Path) -> None:
    """Force and centre of pressure of our plate maths against ezc3d's own (its C++ ForcePlatforms)."""
    path = lab_files.write_c3d(level, tmp_path / "walk.c3d", plates="shared", belt=1.3)
    ours = read_c3d(path, ImportOptions(com_point="CentreOfMass", belt_speed=1.3, forward="+y"))
    theirs = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"][0]
    total = ours.grf_left + ours.grf_right
    np.testing.assert_allclose(total, theirs["force"].T, rtol=0, atol=1e-9)
    from dualslip_ros.lab import c3d_walk

    f = c3d_walk._File(path)
    plate = c3d_walk._plates(f, 1e-3, 6)[0]
    analogs = np.asarray(f.c3d["data"]["analogs"])[0].T * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])
    force, cop = plate.wrench(analogs)
    loaded = np.abs(theirs["force"][2]) > 50.0
    np.testing.assert_allclose(cop[loaded], theirs["center_of_pressure"].T[loaded] * 1e-3, rtol=0, atol=1e-9)


def test_a_shared_treadmill_plate_is_split_between_the_feet(level: SynthesisedWalk, tmp_path: Path) -> None:
    path = lab_files.write_c3d(level, tmp_path / "walk.c3d", plates="shared", belt=1.3)
    options = replace(PER_FOOT, plates=(), belt_speed=1.3, forward="+y")
    walk = load_walk(path, options)
    # split by the centre of pressure (vertical) and the legs' directions (horizontal): float32 precision
    assert_streams(level, walk, force_atol=0.01, velocity_atol=3e-7)
    shared = [s for s in json.loads(walk.provenance["steps"]) if "both feet" in s]
    assert shared and "treadmill belt" in walk.provenance["steps"]
    # the CoM walks over the ground again: its forward position advances by the belt speed on average
    np.testing.assert_allclose(walk.com_position[:, 0], level.com_position[:, 0], atol=1e-5)


def test_csv_gives_the_walk_back_exactly(incline: SynthesisedWalk, tmp_path: Path) -> None:
    walk = load_walk(lab_files.write_csv(incline, tmp_path / "walk.csv"), ImportOptions(body_mass=80.0))
    assert_streams(incline, walk, force_atol=1e-12, velocity_atol=1e-15)


def test_csv_treadmill_belt_speed_is_added_back(level: SynthesisedWalk, tmp_path: Path) -> None:
    path = lab_files.write_csv(level, tmp_path / "walk.csv", belt=1.3)
    walk = load_walk(path, ImportOptions(body_mass=80.0, forward="+y"))
    assert_streams(level, walk, force_atol=1e-12, velocity_atol=1e-12)
    np.testing.assert_allclose(walk.com_position[:, 0], level.com_position[:, 0], atol=1e-9)


def test_derived_com_velocity_is_smooth_and_near_the_true_one(level: SynthesisedWalk, tmp_path: Path) -> None:
    path = lab_files.write_c3d(level, tmp_path / "walk.c3d", velocity=False)
    walk = load_walk(path, ImportOptions(body_mass=80.0, plates=PER_FOOT.plates, com_point="CentreOfMass"))
    inner = slice(40, -40)  # the filter's ends
    clean = np.gradient(level.com_position, level.t, axis=0)  # the walk's velocity without its noise
    err = walk.com_velocity[inner][:, [0, 2]] - clean[inner][:, [0, 2]]
    assert np.sqrt(np.mean(err**2)) < 0.01, np.sqrt(np.mean(err**2))
    assert "Butterworth" in walk.provenance["steps"]


def test_the_analog_rate_may_be_a_multiple_of_the_point_rate(tmp_path: Path) -> None:
    walk = synthesise(load_library(None), scenario("constant", 1.3, 0.0, 6), SensorModel(rate_hz=1000.0))
    walk = lab_files.whole_frames(walk, 5)
    path = lab_files.write_c3d(walk, tmp_path / "walk.c3d", analog_ratio=5, foot_markers=False)
    got = load_walk(path, PER_FOOT)
    assert np.array_equal(np.round(got.grf_time * 1e9), np.round(walk.t * 1e9))
    assert np.array_equal(np.round(got.com_time * 1e9), np.round(walk.t[::5] * 1e9))
    np.testing.assert_allclose(got.grf_left[:, 2], walk.grf_left[:, 2], atol=2e-4)
    assert got.provenance["source_point_rate_hz"] == "200"


def test_import_walk_writes_a_bag_that_rosbags_reads(incline: SynthesisedWalk, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    source = lab_files.write_csv(incline, tmp_path / "walk.csv")
    out = tmp_path / "walk.mcap"
    assert import_main([str(source), "--output", str(out), "--body-mass", "80"]) == 0
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        com = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/com"]
    n = len(incline.t)
    assert counts == {"/com": n, "/grf/left": n, "/grf/right": n}
    assert (
        types["/com"] == "nav_msgs/msg/Odometry" and types["/grf/left"] == "geometry_msgs/msg/WrenchStamped"
    )
    assert com[10].header.frame_id == "odom" and com[10].child_frame_id == "odom"
    assert abs(com[10].twist.twist.linear.x - incline.com_velocity[10, 0]) < 1e-15  # mm/s in the CSV
    from dualslip_ros.bags.rosbag_io import bag_info

    meta = bag_info(out).metadata["dualslip_ros"]
    assert meta["synthetic"] == "false" and meta["generator"] == "dualslip_ros import_walk"
    assert (
        meta["source"] == "walk.csv"
        and meta["source_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
    )
    assert json.loads(meta["rotation_world_from_lab"]) == [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    assert meta["body_mass_kg"] == "80.0" and "units converted to SI from mm, mm/s" in meta["steps"]


def test_a_recording_error_names_the_file_and_where(tmp_path: Path) -> None:
    exc = RecordingError(tmp_path / "a.csv", "column com_x", "unit 'furlong'")
    assert str(exc) == f"{tmp_path / 'a.csv'}: column com_x: unit 'furlong'"
    assert exc.where == "column com_x"


def test_a_diagonal_walk_in_a_y_up_lab_is_found_from_the_forces_and_the_com(
    incline: SynthesisedWalk, tmp_path: Path
) -> None:
    """Lab axes with y up (the header says so) and the walk 30 deg off the lab's x: gravity from the forces
    against the stated axis, the direction from the CoM's mean velocity (not snapped: far from any axis)."""
    angle = np.radians(30.0)
    forward = np.array([np.cos(angle), 0.0, np.sin(angle)])
    up = np.array([0.0, 1.0, 0.0])
    q = np.column_stack([forward, np.cross(up, forward), up])  # world basis vectors in lab axes
    columns = {"time[s]": incline.t}
    for name, values in (("com_", incline.com_position), ("com_v", incline.com_velocity)):
        for k, a in enumerate("xyz"):
            columns[f"{name}{a}[{'m/s' if name == 'com_v' else 'm'}]"] = (values @ q.T)[:, k]
    for side, force in (("left", incline.grf_left), ("right", incline.grf_right)):
        for k, a in enumerate("xyz"):
            columns[f"grf_{side}_{a}[N]"] = (force @ q.T)[:, k]
    lines = ["# up=+y", ",".join(columns)]
    lines += [",".join(repr(float(v)) for v in row) for row in np.column_stack(list(columns.values()))]
    path = tmp_path / "diagonal.csv"
    path.write_text("\n".join(lines) + "\n")
    walk = load_walk(path, ImportOptions(body_mass=80.0))
    heading = np.degrees(np.arctan2(walk.rotation[0, 2], walk.rotation[0, 0]))
    assert heading == pytest.approx(30.0, abs=0.05) and walk.provenance["up_axis"] == "+y"
    # the lateral noise of the CoM's mean velocity turns the heading by 3e-4 rad at most: the forward
    # velocity takes that much of the lateral one (up to 0.08 m/s of noise), the lateral that much of the
    # forward one (the estimator ignores it)
    np.testing.assert_allclose(walk.com_velocity[:, [0, 2]], incline.com_velocity[:, [0, 2]], atol=3e-5)
    np.testing.assert_allclose(walk.com_velocity[:, 1], incline.com_velocity[:, 1], atol=5e-4)
    np.testing.assert_allclose(walk.grf_left[:, [0, 2]], incline.grf_left[:, [0, 2]], atol=0.05)
    np.testing.assert_allclose(walk.grf_right[:, [0, 2]], incline.grf_right[:, [0, 2]], atol=0.05)
