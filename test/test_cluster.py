"""build_library on a Dask cluster: the same library as the local pool, also when a worker is killed."""

from __future__ import annotations

import itertools
import os
import signal
import sys
import threading
from pathlib import Path

import distributed  # a declared test dependency: without it this module fails, it does not skip
import numpy as np
import pytest

from dualslip_ros.library.build import BuildSpec, Progress, build_library
from dualslip_ros.library.cluster import dask_runner
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.tools.build_cli import main as build_main

# 3 speeds x 9 slopes x 3 family members: 81 gaits in 27 family tasks and 6+ continuation chunks.
GRID = BuildSpec(
    speeds=(1.2, 1.25, 1.3),
    slopes_deg=tuple(np.round(np.arange(-1.0, 1.01, 0.25), 10)),
    relative_step_time=(-0.06, 0.0, 0.06),
)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        worker_dashboard_address=None,
    ) as c:
        yield c


@pytest.fixture(scope="module")
def pool_library(tmp_path_factory: pytest.TempPathFactory) -> GaitLibrary:
    out = tmp_path_factory.mktemp("pool") / "lib.npz"
    build_library(GRID, out, jobs=2, log=lambda _: None)
    return load_library(out)


def _assert_same(a: GaitLibrary, b: GaitLibrary) -> None:
    # Exact: the workers are processes on this machine. Workers on other CPUs would round otherwise
    # (test_build.REBUILD_ATOL).
    for name in ("params", "feasible", "events", "templates", "residual_eq", "slope_limits"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.family is not None and b.family is not None
    for name in ("params", "feasible", "step_time", "events", "templates"):
        np.testing.assert_array_equal(
            getattr(a.family, name), getattr(b.family, name), err_msg=f"family {name}"
        )


@pytest.mark.slow
def test_cluster_build_is_identical_to_the_local_pool(
    cluster, pool_library: GaitLibrary, tmp_path: Path
) -> None:
    seen: list[Progress] = []
    with distributed.Client(cluster) as client, distributed.get_task_stream(client) as stream:
        out = tmp_path / "cluster.npz"
        build_library(
            GRID,
            out,
            log=lambda _: None,
            runner=dask_runner(cluster.scheduler_address, progress=seen.append, log=lambda _: None),
        )
    ran = [str(t["key"]).split("-")[0] for t in stream.data]
    workers = {t["worker"] for t in stream.data}
    _assert_same(pool_library, load_library(out))
    # The scheduler ran the build's tasks (both kinds), and the progress followed them to the end.
    assert ran.count("family_chunk") == 27 and ran.count("sweep_chunk") >= 6  # one family task per cell
    assert len(workers) == 2
    assert seen and seen[-1].done + seen[-1].failed == seen[-1].total == 81
    assert max(p.workers for p in seen) == 2
    assert all(b.done + b.failed >= a.done + a.failed for a, b in itertools.pairwise(seen))


@pytest.mark.slow
def test_worker_killed_mid_build_still_gives_the_same_library(
    cluster, pool_library: GaitLibrary, tmp_path: Path
) -> None:
    with distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        victim = min(pids.values())
        killed = threading.Event()

        def kill_once(p: Progress) -> None:
            # A third of the way: the worker dies with tasks running and results held.
            if not killed.is_set() and p.done + p.failed >= p.total // 3:
                os.kill(victim, signal.SIGKILL)
                killed.set()

        out = tmp_path / "killed.npz"
        build_library(
            GRID,
            out,
            log=lambda _: None,
            runner=dask_runner(cluster.scheduler_address, progress=kill_once, log=lambda _: None),
        )
        assert killed.is_set()
        client.wait_for_workers(2, timeout=60)  # the nanny restarts it
        assert victim not in client.run(os.getpid).values()
    _assert_same(pool_library, load_library(out))


def test_scheduler_without_dask_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "x.npz"
    code = build_main(
        ["--speeds", "1.3", "--slopes", "0", "--scheduler", "tcp://127.0.0.1:1", "--output", str(out)]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "pip install 'dualslip_ros[cluster]'" in err and "distributed" in err
    assert not out.exists()


@pytest.mark.slow
def test_unreachable_scheduler_is_one_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.npz"
    code = build_main(
        [
            "--speeds",
            "1.3",
            "--slopes",
            "0",
            "--family-steps",
            "1",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--output",
            str(out),
            "--quiet",
        ]
    )
    assert code == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not out.exists()
