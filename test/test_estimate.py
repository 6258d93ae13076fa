"""``estimate``: the estimator over bags, C3D and CSV walks in process, to tables, plots and a study table.

* its tables hold the estimator's own estimates, its plot and study table are written, a walk that cannot
  be read is refused (one walk) or reported in its row (a study);
* (slow) a model walk written as C3D (plates per foot; the CoM as a point and as pelvis markers; one shared
  treadmill plate) and as CSV, imported with ``import_walk``, gives the original bag's estimates to 1e-6;
* (slow) the node, run in process with the real estimator on a shipped bag fed in the same order, publishes
  ``estimate``'s estimates to 1e-9;
* (slow) a folder of 20 trials runs with ``--jobs 2`` and on a local Dask cluster to one table, row for row
  the same.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import lab_files
import numpy as np
import pytest

from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.tools.synth_cli import write_walk
from dualslip_ros.tools.trials.estimate_cli import main as estimate_main
from dualslip_ros.tools.trials.import_cli import main as import_main
from dualslip_ros.tools.trials.trial import (
    SUMMARY_COLUMNS,
    TrialOptions,
    estimate_streams,
    fresh_estimator,
    load_trial,
    settings_for,
)

from conftest import spin_until, test_domain

ROS_DOMAIN_ID = test_domain(33)
REPO = Path(__file__).resolve().parents[1]
INCLINE = REPO / "bags" / "incline_6deg_1.10mps.mcap"
# the estimate in its own units, as the node publishes it: m/s, rad and the covariance over (speed, slope)
COMPARED = {"stamp_s": 1.0, "speed_mps": 1.0, "slope_deg": math.pi / 180.0}
COMPARED |= dict.fromkeys(("cov_speed_speed", "cov_speed_slope", "cov_slope_slope"), 1.0)


def table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def run_estimate(args: list[str]) -> int:
    return estimate_main([str(a) for a in args])


def test_estimate_on_a_bag_writes_its_estimates_tables_and_plot(tmp_path: Path) -> None:
    assert run_estimate([INCLINE, "--output", tmp_path, "--per-sample"]) == 0
    options = TrialOptions()
    trial = load_trial(INCLINE, options)
    run = estimate_streams(fresh_estimator(settings_for(trial, options)), trial.streams)
    rows = table(tmp_path / "incline_6deg_1.10mps_steps.csv")
    assert len(rows) == len(run.estimates) >= 20
    for row, e in zip(rows, run.estimates):
        assert float(row["stamp_s"]) == pytest.approx(e.stamp, abs=1e-9)
        assert float(row["speed_mps"]) == pytest.approx(e.speed, rel=1e-11)
        assert float(row["slope_deg"]) == pytest.approx(math.degrees(e.slope), rel=1e-11)
        assert row["provisional"] == str(int(e.provisional)) and row["flags"] == " ".join(e.flags)
        assert float(row["true_slope_deg"]) == pytest.approx(6.0)  # the bag's truth
    samples = table(tmp_path / "incline_6deg_1.10mps_samples.csv")
    assert len(samples) == len(trial.streams.com_time)
    served = [s for s in samples if s["actuation"] == "1"]
    assert served and all(0.5 < float(s["left_free_length_m"]) < 1.5 for s in served)
    assert (tmp_path / "incline_6deg_1.10mps.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (study,) = table(tmp_path / "study.csv")
    assert study["status"] == "ok" and int(study["steps"]) == sum(not e.provisional for e in run.estimates)
    assert float(study["rmse_slope_deg"]) < 0.3 and float(study["slope_mean_deg"]) == pytest.approx(
        6.0, abs=0.3
    )
    assert "| incline_6deg_1.10mps.mcap | mcap | ok |" in (tmp_path / "study.md").read_text()


def test_estimate_on_a_csv_walk_takes_its_body_mass(tmp_path: Path) -> None:
    source = lab_files.write_csv(lab_files.walk_of_bag(INCLINE), tmp_path / "walk.csv")
    out = tmp_path / "out"
    assert run_estimate([source, "--output", out, "--no-plot"]) == 0
    (study,) = table(out / "study.csv")
    assert study["format"] == "csv" and float(study["body_mass_kg"]) == pytest.approx(80.03, abs=0.01)
    assert float(study["slope_mean_deg"]) == pytest.approx(6.0, abs=0.3)
    assert not (out / "walk.png").exists()


def test_one_walk_that_cannot_be_read_is_refused_and_nothing_is_written(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "walk.csv"
    bad.write_text("time[s],com_x[m]\n0,1\n")
    out = tmp_path / "out"
    assert run_estimate([bad, "--output", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "column com_y, com_z, grf_left_x" in err[0]
    assert not out.exists() or not list(out.iterdir())


def test_a_trial_that_fails_has_its_error_in_the_table(tmp_path: Path) -> None:
    study = tmp_path / "study"
    study.mkdir()
    (study / "a_walk.mcap").write_bytes(INCLINE.read_bytes())
    (study / "b_broken.csv").write_text("time[s],com_x[m]\n0,1\n")
    out = tmp_path / "out"
    assert run_estimate([study, "--output", out, "--no-plot"]) == 1
    rows = table(out / "study.csv")
    assert [r["trial"] for r in rows] == ["a_walk.mcap", "b_broken.csv"]
    assert rows[0]["status"] == "ok" and rows[1]["status"] == "error"
    assert "column com_y" in rows[1]["error"]
    assert (out / "a_walk_steps.csv").exists() and not (out / "b_broken_steps.csv").exists()


# ------------------------------------------------------------------------------- imported = original
def max_difference(a: Path, b: Path) -> float:
    rows_a, rows_b = table(a), table(b)
    assert len(rows_a) == len(rows_b) >= 10
    worst = 0.0
    for ra, rb in zip(rows_a, rows_b):
        assert ra["provisional"] == rb["provisional"] and ra["flags"] == rb["flags"]
        for name, unit in COMPARED.items():
            worst = max(worst, unit * abs(float(ra[name]) - float(rb[name])))
    return worst


@pytest.fixture(scope="module")
def treadmill_walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """16 level steps at 1.3 m/s, GRF without noise (a shared plate sums the feet), CoM velocity noise."""
    walk = synthesise(
        load_library(None), scenario("constant", 1.3, 0.0, 16), SensorModel(com_velocity_noise=0.02, seed=5)
    )
    path = tmp_path_factory.mktemp("treadmill") / "level_1.30mps.mcap"
    write_walk(walk, path, "odom", SensorModel(), {"generator": "test_estimate"})
    return path


VARIANTS = {
    "c3d_per_foot": (
        "c3d",
        {"foot_markers": False},
        ["--plate", "left=1,right=2", "--com-point", "CentreOfMass"],
    ),
    "c3d_pelvis_markers": ("c3d", {"foot_markers": False, "com": "markers"}, ["--plate", "left=1,right=2"]),
    "c3d_shared_treadmill": ("c3d", {"plates": "shared", "belt": 1.3}, ["--com-point", "CentreOfMass"]),
    "csv": ("csv", {}, []),
}


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_an_imported_walk_gives_the_original_estimates(
    variant: str, treadmill_walk: Path, tmp_path: Path
) -> None:
    kind, write_opts, import_args = VARIANTS[variant]
    shared = variant == "c3d_shared_treadmill"
    original = treadmill_walk if shared else INCLINE
    walk = lab_files.walk_of_bag(original)
    if kind == "c3d":
        source = lab_files.write_c3d(walk, tmp_path / f"{variant}.c3d", **write_opts)
        import_args = [*import_args, "--com-velocity-point", "CentreOfMassVelocity"]
    else:
        source = lab_files.write_csv(walk, tmp_path / f"{variant}.csv")
    if shared:
        import_args = [*import_args, "--belt-speed", "1.3", "--forward", "+y"]
    imported = tmp_path / f"{variant}.mcap"
    assert import_main([str(source), "--output", str(imported), "--body-mass", "80", *import_args]) == 0
    out = tmp_path / "out"
    assert run_estimate([original, imported, "--output", out, "--no-plot"]) == 0
    worst = max_difference(out / f"{original.stem}_steps.csv", out / f"{variant}_steps.csv")
    print(f"\n{variant}: estimates of the imported walk within {worst:.2e} of the original's")
    assert worst <= 1e-6


# ------------------------------------------------------------------------------- the node's estimates
@pytest.mark.slow
def test_estimate_gives_the_node_estimates(ros_context: object, executor: object, tmp_path: Path) -> None:
    """The node in process (real library and estimator, its step process) fed the bag's samples in the
    order ``estimate`` feeds them, each once the node has taken the previous one."""
    from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

    from dualslip_ros.estimator.feed import COM, LEFT
    from dualslip_ros.node.conversions import intent_covariance
    from dualslip_ros.node.intent_node import IntentNode

    node = IntentNode(context=ros_context)
    feeder = Node("feeder", context=ros_context)
    pubs = {
        COM: feeder.create_publisher(Odometry, "com", 100),
        LEFT: feeder.create_publisher(WrenchStamped, "grf/left", 100),
        LEFT + 1: feeder.create_publisher(WrenchStamped, "grf/right", 100),
    }
    heard: list[TwistWithCovarianceStamped] = []
    feeder.create_subscription(TwistWithCovarianceStamped, "intent", heard.append, QoSProfile(depth=1000))
    executor.add_node(node)  # type: ignore[attr-defined]
    executor.add_node(feeder)  # type: ignore[attr-defined]
    assert spin_until(
        executor,
        lambda: (
            all(p.get_subscription_count() >= 1 for p in pubs.values())
            and node.count_subscribers("intent") >= 1
        ),
        timeout=10.0,
    )
    trial = load_trial(INCLINE, TrialOptions())
    s = trial.streams
    kinds, indices = s.order()
    received = [0, 0, 0]  # com, left, right as node.samples_received counts them
    slot = {COM: 0, LEFT: 1, LEFT + 1: 2}
    start = time.monotonic()
    for kind, i in zip(kinds.tolist(), indices.tolist()):
        t = {COM: s.com_time, LEFT: s.left_time, LEFT + 1: s.right_time}[kind][i]
        sec, nanosec = divmod(round(float(t) * 1e9), 1_000_000_000)
        if kind == COM:
            msg = Odometry()
            msg.child_frame_id = "odom"
            p, v = msg.pose.pose.position, msg.twist.twist.linear
            p.x, p.y, p.z = (float(c) for c in s.com_position[i])
            v.x, v.y, v.z = (float(c) for c in s.com_velocity[i])
        else:
            msg = WrenchStamped()
            f = msg.wrench.force
            f.x, f.y, f.z = (float(c) for c in (s.left_force if kind == LEFT else s.right_force)[i])
        msg.header.frame_id = "odom"
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        pubs[kind].publish(msg)
        received[slot[kind]] += 1
        assert spin_until(executor, lambda: list(node.samples_received) == received, timeout=5.0), received
        if kind == COM:
            assert node.flush(5.0)
    run = estimate_streams(fresh_estimator(settings_for(trial, TrialOptions())), s)
    assert spin_until(executor, lambda: len(heard) >= len(run.estimates), timeout=10.0)
    print(f"\nfed {len(kinds)} samples to the node in {time.monotonic() - start:.1f} s")
    assert len(heard) == len(run.estimates) >= 20
    worst = 0.0
    for msg, e in zip(heard, run.estimates):
        assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 == pytest.approx(e.stamp, abs=1e-9)
        lin = msg.twist.twist.linear
        got = np.array([lin.x, lin.z, *np.asarray(msg.twist.covariance)[[0, 2, 14]]])
        cov = np.ravel(intent_covariance(e.speed, e.slope, np.asarray(e.covariance)))[[0, 2, 14]]
        want = np.array([e.speed * math.cos(e.slope), e.speed * math.sin(e.slope), *cov])
        worst = max(worst, float(np.abs(got - want).max()))
        assert math.hypot(lin.x, lin.z) == pytest.approx(e.speed, abs=1e-9)
        assert math.atan2(lin.z, lin.x) == pytest.approx(e.slope, abs=1e-9)
    print(f"node vs estimate: {len(heard)} estimates, largest difference {worst:.2e}")
    assert worst <= 1e-9


# ------------------------------------------------------------------------------- a study of 20 trials
@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 trials of 6 steps at 200 Hz: bags, CSV and C3D files at four intents, each with its own noise."""
    folder = tmp_path_factory.mktemp("study") / "trials"
    folder.mkdir()
    lib = load_library(None)
    conditions = [(1.2, 0.0), (1.3, 3.0), (1.4, -3.0), (1.25, 5.0)]
    for k in range(20):
        speed, slope = conditions[k % 4]
        noisy = SensorModel(com_velocity_noise=0.01, grf_noise=0.01 if k % 3 else 0.0, seed=k)
        walk = synthesise(lib, scenario("constant", speed, slope, 6), noisy)
        name = f"trial{k:02d}"
        if k % 3 == 0:
            lab_files.write_c3d(walk, folder / f"{name}.c3d", foot_markers=False)
        elif k % 3 == 1:
            lab_files.write_csv(walk, folder / f"{name}.csv")
        else:
            write_walk(walk, folder / f"{name}.mcap", "odom", noisy, {"generator": "test_estimate"})
    return folder


@pytest.mark.slow
def test_a_study_of_20_trials_runs_locally_and_on_dask_to_one_table(study: Path, tmp_path: Path) -> None:
    import distributed

    common = [
        study,
        "--no-plot",
        "--body-mass",
        "80",
        "--plate",
        "left=1,right=2",
        "--com-point",
        "CentreOfMass",
    ]
    start = time.monotonic()
    assert run_estimate([*common, "--output", tmp_path / "pool", "--jobs", "2"]) == 0
    pool_s = time.monotonic() - start
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        worker_dashboard_address=None,
    ) as cluster:
        start = time.monotonic()
        assert (
            run_estimate([*common, "--output", tmp_path / "dask", "--scheduler", cluster.scheduler_address])
            == 0
        )
        dask_s = time.monotonic() - start
    print(f"\n20 trials: --jobs 2 {pool_s:.1f} s, local Dask cluster (2 workers) {dask_s:.1f} s")
    pool, dask = table(tmp_path / "pool" / "study.csv"), table(tmp_path / "dask" / "study.csv")
    assert len(pool) == 20 and [r["trial"] for r in pool] == sorted(r["trial"] for r in pool)
    assert all(r["status"] == "ok" for r in pool), [r["error"] for r in pool]
    assert pool == dask and list(pool[0]) == list(SUMMARY_COLUMNS)
    for r in pool:
        k = int(r["trial"][5:7])
        speed, slope = [(1.2, 0.0), (1.3, 3.0), (1.4, -3.0), (1.25, 5.0)][k % 4]
        assert float(r["speed_mean_mps"]) == pytest.approx(speed, abs=0.03), r
        assert float(r["slope_mean_deg"]) == pytest.approx(slope, abs=1.0), r
    for name in ("trial00_steps.csv", "trial07_steps.csv", "trial11_steps.csv"):
        assert (tmp_path / "pool" / name).read_text() == (tmp_path / "dask" / name).read_text()


def test_help_lists_the_node_parameters_with_their_ranges(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        estimate_main(["--help"])
    out = capsys.readouterr().out
    assert done.value.code == 0
    assert "--leg-stiffness" in out and "(20 % sd)" in out and "[0.4, 1.5] m (default 1.0)" in out
    assert "--com-source" in out and "--plate SPEC" in out and "--jobs" in out and "--scheduler" in out
