"""Shared rclpy fixtures: one rclpy.Context per test, an executor on it, and spin-until helpers.

A test module picks its DDS domain with a module-level ``ROS_DOMAIN_ID = test_domain(<30..60>)`` so that
its modules do not hear each other. ``DUALSLIP_TEST_DOMAIN_OFFSET`` (default 0) shifts the whole band, so
that several checkouts can run their suites on one machine at once.

With ``DUALSLIP_FAIL_ON_SKIP=1`` (``make test`` sets it; CI has every test dependency) a skipped test fails
the session, so a missing dependency cannot turn half the suite into green skips. Expected failures
(``xfail``) are not skips.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:  # rclpy is imported lazily so that ROS-free tests run without a ROS install
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

BAND = (30, 60)


def domain_offset() -> int:
    """The shift of the test band, from ``DUALSLIP_TEST_DOMAIN_OFFSET`` (0 to 160)."""
    offset = int(os.environ.get("DUALSLIP_TEST_DOMAIN_OFFSET", "0"))
    assert 0 <= offset <= 160, f"DUALSLIP_TEST_DOMAIN_OFFSET {offset} outside 0-160 (DDS domains end at 232)"
    return offset


def test_domain(base: int) -> int:
    """The DDS domain of a test module whose own number in the 30-60 band is ``base``."""
    assert BAND[0] <= base <= BAND[1], f"ROS_DOMAIN_ID {base} outside the {BAND[0]}-{BAND[1]} test band"
    return base + domain_offset()


test_domain.__test__ = False  # type: ignore[attr-defined]  # a helper, not a test for pytest to collect
DEFAULT_DOMAIN_ID = test_domain(42)


FAIL_ON_SKIP_ENV = "DUALSLIP_FAIL_ON_SKIP"
_skipped: list[str] = []


def _rclpy() -> Any:
    import rclpy  # here, not at the top: the ROS-free test modules load this conftest too

    return rclpy


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        _skipped.append(f"{report.nodeid}: {_skip_reason(report)}")


def pytest_collectreport(report: pytest.CollectReport) -> None:
    if report.skipped:
        _skipped.append(f"{report.nodeid}: {_skip_reason(report)}")


def _skip_reason(report: pytest.TestReport | pytest.CollectReport) -> str:
    longrepr = report.longrepr
    return str(longrepr[2]) if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if _skipped and os.environ.get(FAIL_ON_SKIP_ENV) == "1" and exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if _skipped and os.environ.get(FAIL_ON_SKIP_ENV) == "1":
        terminalreporter.section(f"{len(_skipped)} skipped test(s): a failure with {FAIL_ON_SKIP_ENV}=1")
        for line in _skipped:
            terminalreporter.line(line)


def domain_id_of(request: pytest.FixtureRequest) -> int:
    """The module's ROS_DOMAIN_ID (made by :func:`test_domain`), or the default."""
    return int(getattr(request.module, "ROS_DOMAIN_ID", DEFAULT_DOMAIN_ID))


@pytest.fixture
def ros_context(request: pytest.FixtureRequest) -> Iterator[Context]:
    """A fresh, initialised rclpy context on the module's domain; shut down after the test."""
    rclpy = _rclpy()
    context = rclpy.context.Context()
    # A non-default context gets no signal handlers: Ctrl-C still stops pytest.
    rclpy.init(context=context, domain_id=domain_id_of(request))
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def executor(ros_context: Context) -> Iterator[SingleThreadedExecutor]:
    """A SingleThreadedExecutor on the test's context (add the nodes under test and the feeders)."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=1.0)


def spin_until(
    executor: SingleThreadedExecutor, condition: Callable[[], bool], timeout: float = 5.0, step: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s of wall time pass; returns it."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return condition()
        executor.spin_once(timeout_sec=step)
    return True


def spin_for(executor: SingleThreadedExecutor, seconds: float) -> None:
    """Spin ``executor`` for ``seconds`` of wall time (to let timers fire or to drain queues)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0.0)))


@pytest.fixture
def spin() -> Callable[..., bool]:
    """The :func:`spin_until` helper as a fixture (tests that prefer fixtures over imports)."""
    return spin_until
