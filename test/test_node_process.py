"""The intent node as a separate process: startup refusals, DDS round trip, Ctrl-C.

The CPU load at 3 x 1 kHz is measured by the benchmark (``make bench``), not here: it is not a timed test.

Runs ``python -m dualslip_ros.node.intent_node`` with PYTHONPATH pointing at the installed package and,
when it is on PATH, the installed ``intent_node`` console script. Talks to it over DDS on this module's
domain.
"""

from __future__ import annotations

import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dualslip_ros.tools.processes import child_env

from conftest import spin_until, test_domain

ROS_DOMAIN_ID = test_domain(38)
REPO = pathlib.Path(__file__).resolve().parents[1]
START_TIMEOUT = 60.0  # s: first start may compile numba kernels


def module_command() -> list[str]:
    return [sys.executable, "-m", "dualslip_ros.node.intent_node"]


def script_command() -> list[str] | None:
    path = shutil.which("intent_node")
    return [path] if path else None


def library_args() -> list[str]:
    """``-p library:=$DUALSLIP_TEST_LIBRARY`` when set, else nothing: the node loads the embedded default."""
    if os.environ.get("DUALSLIP_TEST_LIBRARY"):
        return ["-p", f"library:={os.environ['DUALSLIP_TEST_LIBRARY']}"]
    return []


def run_to_exit(cmd: list[str], timeout: float = START_TIMEOUT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        cmd, env=child_env(ROS_DOMAIN_ID), capture_output=True, text=True, timeout=timeout, check=False
    )


def assert_one_clear_line(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode not in (0, None), proc
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1, f"expected one line on stderr, got {lines}"
    for needle in needles:
        assert needle in lines[0], lines[0]


# ------------------------------------------------------------------------------------------------ refusals
@pytest.mark.parametrize(
    ("arg", "needles"),
    [
        ("body_mass:=-5.0", ("body_mass", "-5.0", "[20, 250] kg")),
        ("body_mass:=70", ("body_mass", "70.0")),
        ("leg_length:=9.0", ("leg_length", "[0.4, 1.5] m")),
        ("library:=/nonexistent/lib.npz", ("/nonexistent/lib.npz",)),
    ],
)
def test_bad_startup_value_exits_non_zero_with_one_line(arg: str, needles: tuple[str, ...]) -> None:
    proc = run_to_exit([*module_command(), "--ros-args", "-p", arg])
    assert proc.returncode == 2
    assert_one_clear_line(proc, *needles)


def test_installed_script_refuses_out_of_range_mass() -> None:
    cmd = script_command()
    if cmd is None:
        pytest.skip("intent_node is not on PATH (pip install the package to test the console script)")
    proc = run_to_exit([*cmd, "--ros-args", "-p", "body_mass:=-5.0"])
    assert_one_clear_line(proc, "body_mass", "[20, 250] kg")


# ----------------------------------------------------------------------------------------------- running node
class Probe(Node):
    """Publishes com/grf like a bag player and records the node's diagnostics."""

    def __init__(self, context: object) -> None:
        super().__init__("probe", context=context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_com = self.create_publisher(Odometry, "com", qos)
        self.pub_grf = [self.create_publisher(WrenchStamped, f"grf/{s}", qos) for s in ("left", "right")]
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(DiagnosticArray, "diagnostics", self.diagnostics.append, 100)
        self.com, self.grf = Odometry(), WrenchStamped()
        self.com.header.frame_id = self.com.child_frame_id = self.grf.header.frame_id = "odom"

    def publish_sample(self, t: float) -> None:
        """One synthetic sample on each stream at stamp ``t`` (a smooth walk-like signal)."""
        ns = round(t * 1e9)
        for msg in (self.com, self.grf):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        self.com.pose.pose.position.x = 1.2 * t
        self.com.pose.pose.position.z = 0.97 + 0.02 * math.cos(4 * math.pi * t)
        self.com.twist.twist.linear.x = 1.2 + 0.05 * math.sin(4 * math.pi * t)
        self.pub_com.publish(self.com)
        for k, pub in enumerate(self.pub_grf):
            self.grf.wrench.force.z = max(0.0, 800.0 * math.sin(2 * math.pi * t + k * math.pi))
            pub.publish(self.grf)

    def latest(self) -> dict[str, str]:
        status = self.diagnostics[-1].status[0]
        return {kv.key: kv.value for kv in status.values}


@pytest.fixture
def probe(ros_context: object, executor: object) -> Probe:
    node = Probe(ros_context)
    executor.add_node(node)
    return node


@pytest.fixture(params=["module", "script"])
def running_node(request: pytest.FixtureRequest) -> Iterator[subprocess.Popen[str]]:
    cmd = module_command() if request.param == "module" else script_command()
    if cmd is None:
        pytest.skip("intent_node is not on PATH (pip install the package to test the console script)")
    proc = subprocess.Popen(
        [*cmd, "--ros-args", *library_args(), "-p", "body_mass:=70.0"],
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)


def wait_for_diagnostics(executor: object, probe: Probe, proc: subprocess.Popen[str]) -> None:
    ok = spin_until(
        executor, lambda: bool(probe.diagnostics) or proc.poll() is not None, timeout=START_TIMEOUT
    )
    if proc.poll() is not None:
        _out, err = proc.communicate()
        pytest.fail(f"node exited with {proc.returncode} before publishing diagnostics:\n{err}")
    assert ok, "no diagnostics from the node within the start timeout"


def interrupt(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=15)
    return proc.returncode, out, err


@pytest.mark.slow
def test_node_talks_over_dds_and_exits_cleanly_on_sigint(
    running_node: subprocess.Popen[str], probe: Probe, executor: object
) -> None:
    wait_for_diagnostics(executor, probe, running_node)
    assert spin_until(executor, lambda: probe.pub_com.get_subscription_count() >= 1, timeout=10)
    for k in range(200):  # paced at about 1 kHz, like a bag player
        probe.publish_sample(50.0 + k / 200)
        executor.spin_once(timeout_sec=0.001)
    n = len(probe.diagnostics)
    assert spin_until(
        executor,
        lambda: (
            len(probe.diagnostics) > n
            and probe.latest()["samples received (com, grf/left, grf/right)"] == "200, 200, 200"
        ),
        timeout=5.0,
    ), probe.latest()
    code, out, err = interrupt(running_node)
    log = out + err
    assert code == 0, log
    assert "Traceback" not in log, log
    assert "gait library" in log and "body_mass 70 kg" in log  # the clean start logs library and wearer


@pytest.mark.slow
def test_node_exits_cleanly_on_sigterm(probe: Probe, executor: object) -> None:
    """SIGTERM (``timeout``, systemd, a supervisor) ends the node as Ctrl-C does: exit 0, no traceback."""
    proc = subprocess.Popen(
        [*module_command(), "--ros-args", *library_args()],
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for_diagnostics(executor, probe, proc)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 0, out + err
    assert "Traceback" not in out + err
