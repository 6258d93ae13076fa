"""The step's match on the estimator's worker thread (estimator/step_worker.py, IntentEstimator.start_worker).

The estimates must not depend on when the worker finishes: on every shipped bag, fed as fast as the
estimator takes it (the worker always behind, the held samples and the back-pressure at their busiest),
they equal the synchronous estimator's field for field (both in this process: exact). While a match is in
flight the actuation keeps following the current gait, and a failing consumer does not stop the worker.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.bags.bag_reader import read_bag
from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
from dualslip_ros.estimator.intent_estimator import IntentEstimate, IntentEstimator
from dualslip_ros.estimator.step_process import RemoteFusion
from dualslip_ros.estimator.step_worker import MAX_HELD, Job, StepWorker
from dualslip_ros.library.gait_library import GaitLibrary, load_library

BAGS = sorted((Path(__file__).resolve().parents[1] / "bags").glob("*.mcap"))
HELD_INSTANTS = 15  # instants fed while a match is held back: 45 entries, within StepWorker's MAX_HELD
Sample = tuple[str, float, tuple[float, float, float], tuple[float, float, float] | None]


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


def bag_samples(bag: Path) -> list[Sample]:
    out: list[Sample] = []
    for item in read_bag(bag, ["/com", "/grf/left", "/grf/right"]):
        m = item.msg
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        if item.topic == "/com":
            p, v = m.pose.pose.position, m.twist.twist.linear
            out.append(("com", stamp, (p.x, p.y, p.z), (v.x, v.y, v.z)))
        else:
            f = m.wrench.force
            out.append((item.topic.rsplit("/", 1)[1], stamp, (f.x, f.y, f.z), None))
    return out


def run(
    lib: GaitLibrary, samples: list[Sample], worker: bool, process: bool = False
) -> list[tuple[float, IntentEstimate]]:
    """(completing stamp, estimate) of every step, in order."""
    est = IntentEstimator(lib)
    got: list[tuple[float, IntentEstimate]] = []
    if worker:
        est.start_worker(lambda e, tag: got.append((float(tag), e)), process)  # type: ignore[arg-type]
    for stream, stamp, vec, vel in samples:
        if vel is None:
            est.add_grf(stamp, stream, vec)
        else:
            e = est.add_com(stamp, vec, vel, tag=stamp)
            if e is not None:
                got.append((stamp, e))
    assert est.wait_idle(30.0)
    est.close()
    return got


def fields(e: IntentEstimate) -> list[object]:
    """Every field, arrays flattened, NaN made comparable."""
    out: list[object] = []
    for value in dataclasses.asdict(e).values():
        for v in np.ravel(np.asarray(value, dtype=object)).tolist():
            out.append("nan" if isinstance(v, float) and math.isnan(v) else v)
    return out


@pytest.mark.parametrize("bag", BAGS, ids=[b.stem for b in BAGS])
def test_worker_estimates_equal_the_synchronous_ones_on_every_shipped_bag(
    lib: GaitLibrary, bag: Path
) -> None:
    samples = bag_samples(bag)
    sync = run(lib, samples, worker=False)
    threaded = run(lib, samples, worker=True)
    assert len(sync) >= 8
    assert [s for s, _ in threaded] == [s for s, _ in sync]  # stamped with the same completing samples
    assert all(e.stamp == s for s, e in threaded)
    for (_, a), (_, b) in zip(sync, threaded):
        assert fields(b) == fields(a)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["slope_step_0to6deg_1.30mps", "noisy_dropouts_-3deg_1.20mps"])
def test_the_step_process_gives_the_synchronous_estimates(lib: GaitLibrary, name: str) -> None:
    """``start_worker(process=True)``, the node's mode: the step path's state in a child process."""
    samples = bag_samples(next(b for b in BAGS if b.stem == name))
    sync = run(lib, samples, worker=False)
    remote = run(lib, samples, worker=True, process=True)
    assert len(sync) >= 8 and [s for s, _ in remote] == [s for s, _ in sync]
    for (_, a), (_, b) in zip(sync, remote):
        assert fields(b) == fields(a)


@pytest.mark.slow
def test_the_step_process_ends_with_the_estimator(lib: GaitLibrary) -> None:
    est = IntentEstimator(lib)
    est.start_worker(lambda e, tag: None, process=True)
    remote = est._fusion
    assert isinstance(remote, RemoteFusion) and remote.pid is not None
    est.close()
    assert not remote._proc.is_alive()


@pytest.mark.slow
def test_a_killed_step_process_is_replaced_and_the_estimates_go_on(lib: GaitLibrary) -> None:
    """The step process killed mid-walk: the estimator says so, restarts in this process and estimates on."""
    import os
    import signal

    walk = synthesise(lib, scenario("constant", 1.3, 2.0, 24), SensorModel(rate_hz=500.0))
    est = IntentEstimator(lib)
    got: list[float] = []
    est.start_worker(lambda e, tag: got.append(float(tag)), process=True)  # type: ignore[arg-type]
    remote = est._fusion
    assert isinstance(remote, RemoteFusion) and remote.pid is not None
    half = walk.t.size // 2
    for i in range(walk.t.size):
        if i == half:
            assert est.wait_idle(10.0) and got, "no estimate before the kill"
            before = len(got)
            os.kill(remote.pid, signal.SIGKILL)
            remote._proc.join(5.0)
        t = float(walk.t[i])
        est.add_grf(t, "left", walk.grf_left[i])
        est.add_grf(t, "right", walk.grf_right[i])
        est.add_com(t, walk.com_position[i], walk.com_velocity[i], tag=t)
    assert est.wait_idle(10.0)
    est.close()
    assert not isinstance(est._fusion, RemoteFusion)
    assert est.status.resets == 1  # the reset that said so (its text is in the log, since overwritten)
    assert len(got) >= before + 5, (before, len(got))  # the walk's second half estimated again


def test_actuation_follows_the_current_gait_while_a_match_is_in_flight(lib: GaitLibrary) -> None:
    assert 3 * HELD_INSTANTS < MAX_HELD  # all held: none waits for the worker (the back-pressure)
    walk = synthesise(lib, scenario("constant", 1.3, 2.0, 14), SensorModel(rate_hz=500.0))
    est = IntentEstimator(lib)
    got: list[tuple[object, IntentEstimate]] = []
    est.start_worker(lambda e, tag: got.append((tag, e)))
    release, blocking = threading.Event(), threading.Event()
    measure = est._fusion.measure

    def held_back(*args: object) -> object:
        if blocking.is_set():
            release.wait(10.0)
        return measure(*args)  # type: ignore[arg-type]

    est._fusion.measure = held_back  # type: ignore[method-assign]
    worker = est._worker
    assert worker is not None
    in_flight_refs: list[bool] = []
    completing = None
    for i in range(walk.t.size):
        t = float(walk.t[i])
        est.add_grf(t, "left", walk.grf_left[i])
        est.add_grf(t, "right", walk.grf_right[i])
        before = worker.submitted
        est.add_com(t, walk.com_position[i], walk.com_velocity[i], tag=i)
        if completing is None and worker.submitted > before and est.status.state == "locked":
            if blocking.is_set():
                completing = i  # this sample's step is held back: feed on while it is "matched"
            else:
                est.wait_idle(10.0)
                blocking.set()  # the next step's match will wait for release
        elif completing is not None:
            in_flight_refs.append(est.actuation(t) is not None)
            if len(in_flight_refs) == HELD_INSTANTS:
                break
        else:
            est.wait_idle(10.0)
    assert completing is not None, "the walk never locked"
    assert worker.busy and len(in_flight_refs) == HELD_INSTANTS
    assert all(in_flight_refs), "the actuation stopped while the step was matched"
    n = len(got)
    release.set()
    assert est.wait_idle(10.0)
    assert len(got) == n + 1 and got[-1][0] == completing  # the held-back step's estimate, its tag
    est.close()


def test_a_failing_consumer_does_not_stop_the_worker() -> None:
    seen: list[int] = []

    def consumer(result: int, tag: object) -> None:
        seen.append(result)
        if result == 1:
            raise ValueError("consumer failed")

    worker: StepWorker[int] = StepWorker(lambda job: int(job.t), lambda entry: None, consumer)
    for k in (1, 2, 3):
        with worker.lock:
            worker.submit(Job(float(k), ()))
    with worker.lock:
        assert worker.wait_idle(5.0)
    worker.close()
    assert seen == [1, 2, 3]
    assert worker.last_error == "ValueError: consumer failed"


def test_held_entries_are_replayed_after_the_job_in_order() -> None:
    order: list[str] = []
    go = threading.Event()

    def run_job(job: Job) -> None:
        go.wait(5.0)
        order.append(f"job {job.t:g}")

    def replay(entry: tuple[object, ...]) -> None:
        order.append(f"held {entry[0]}")
        if entry[0] == "b":  # a held entry that completes another step: what follows waits for it
            worker.submit(Job(2.0, ()))

    worker: StepWorker[None] = StepWorker(run_job, replay, lambda r, tag: None)
    with worker.lock:
        worker.submit(Job(1.0, ()))
        for name in "abc":
            worker.hold((name,))
    go.set()
    with worker.lock:
        assert worker.wait_idle(5.0)
    worker.close()
    assert order == ["job 1", "held a", "held b", "job 2", "held c"]
