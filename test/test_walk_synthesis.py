"""The package's walk generator (bags/walk_synthesis.py, bags/step_gaits.py): the walker's true actuation
carried with the walk, both gait sources, either first leg, and ``/truth/actuation`` in a synth_walk bag."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import SensorModel, StepCondition, scenario, similar_wearer, synthesise
from dualslip_ros.library.gait_library import GaitLibrary, load_library

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.mark.parametrize("solve", [True, False])
def test_the_true_actuation_is_the_walkers_own(lib: GaitLibrary, solve: bool) -> None:
    """Free lengths in the library's range scaled to the walker, NaN exactly where a leg bears no force,
    the axial force the leg's GRF magnitude, the rate the gait's beta (free length's slope within stance)."""
    wearer = similar_wearer(lib, 64.0, 0.9)
    conditions = scenario("constant", 1.2, 3.0, 6)
    walk = synthesise(lib, conditions, SensorModel(rate_hz=500.0), wearer, solve=solve)
    act = walk.actuation
    assert act is not None and act.free_length.shape == (walk.t.size, 2)
    assert walk.end_time == pytest.approx(walk.t[-1], abs=2.0 / 500.0)
    for c, grf in enumerate((walk.grf_left, walk.grf_right)):
        stance = np.isfinite(act.free_length[:, c])
        assert 0.3 < stance.mean() < 0.8  # a leg is in stance for more than half of a step, less than a step
        assert np.array_equal(stance, np.isfinite(act.axial_force[:, c]))
        assert np.array_equal(stance, np.isfinite(act.free_length_rate[:, c]))
        magnitude = np.hypot(grf[:, 0], grf[:, 2])
        np.testing.assert_allclose(act.axial_force[stance, c], magnitude[stance], rtol=0, atol=1e-9)
        assert np.all(magnitude[~stance] == 0.0)
        free = act.free_length[stance, c] / wearer.leg_length  # in leg lengths, as the library's
        assert np.all(free > 0.85) and np.all(free < 1.15)
        ok = stance[1:] & stance[:-1]
        slope = np.diff(act.free_length[:, c])[ok] / np.diff(walk.t)[ok]
        tolerance = 1e-6 if solve else 0.05  # the templates are stored to 3 significant digits
        assert np.median(np.abs(slope - act.free_length_rate[1:, c][ok])) < tolerance


def test_the_walk_may_start_on_either_leg(lib: GaitLibrary) -> None:
    conditions = [StepCondition(1.3, 0.0)] * 4
    left = synthesise(lib, conditions, solve=False)
    right = synthesise(lib, conditions, solve=False, first_leg_a="right")
    np.testing.assert_array_equal(left.grf_left, right.grf_right)
    np.testing.assert_array_equal(left.com_position, right.com_position)
    assert left.actuation is not None and right.actuation is not None
    np.testing.assert_array_equal(left.actuation.free_length, right.actuation.free_length[:, ::-1])


def test_the_library_templates_and_the_solved_gaits_agree(lib: GaitLibrary) -> None:
    """At a grid point the library's own template is the solved gait (to the template's resolution)."""
    conditions = [StepCondition(float(lib.speeds[6]), float(lib.slopes[40]))] * 4
    solved = synthesise(lib, conditions, SensorModel(rate_hz=1000.0))
    template = synthesise(lib, conditions, SensorModel(rate_hz=1000.0), solve=False)
    n = min(solved.t.size, template.t.size)
    assert np.max(np.abs(solved.com_velocity[:n] - template.com_velocity[:n])) < 0.01
    assert np.max(np.abs(solved.grf_left[:n] - template.grf_left[:n])) < 0.05 * solved.wearer.weight


def test_synth_walk_writes_the_true_actuation(tmp_path: Path) -> None:
    from dualslip_ros.bags.rosbag_io import bag_info, read_bag
    from dualslip_ros.tools.synth_cli import main

    out = tmp_path / "walk.mcap"
    options = {
        "--speed": "1.2",
        "--slope": "3",
        "--steps": "4",
        "--rate": "200",
        "--drop": "0.2",
        "--seed": "5",
    }
    argv = [*(item for pair in options.items() for item in pair), "--output", str(out)]
    assert main(argv) == 0
    info = bag_info(out)
    joints = info.topics["/truth/actuation"]
    assert joints.type_name == "sensor_msgs/msg/JointState"
    assert joints.message_count > info.topics["/com"].message_count  # every sample, dropped or not
    swing = 0
    for item in read_bag(out, ["/truth/actuation"]):
        msg = item.msg
        assert list(msg.name) == ["left_leg", "right_leg"] and msg.header.frame_id == "odom"
        for position, velocity, effort in zip(msg.position, msg.velocity, msg.effort):
            assert math.isnan(position) == math.isnan(velocity) == math.isnan(effort)
            swing += math.isnan(position)
            assert math.isnan(position) or (0.8 < position < 1.2 and effort > 0.0)
    assert 0 < swing < joints.message_count
