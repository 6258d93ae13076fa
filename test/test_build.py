"""Building the gait library: reproducibility against the shipped file, resumption, CLI errors."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.library.build import BuildSpec, build_library
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.tools.build_cli import main as build_main

SUBGRID = BuildSpec(speeds=(1.25, 1.3), slopes_deg=tuple(np.round(np.arange(-1.0, 1.01, 0.25), 10)))


def _cli(out: Path) -> list[str]:
    # About 3.5 s of work here (0.7 s of it interpreter start and JIT-cache load).
    return [sys.executable, "-m", "dualslip_ros.tools.build_cli", "--speeds", "1.0:1.3:0.05", "--slopes",
            "-4:4:0.25", "--output", str(out), "--quiet"]


def test_subgrid_rebuilt_from_scratch_matches_shipped_library(tmp_path: Path) -> None:
    shipped = load_library(None)
    lib = build_library(SUBGRID, tmp_path / "sub.npz", log=lambda _: None)
    assert lib.feasible.all()
    for i, speed in enumerate(SUBGRID.speeds):
        si = int(np.argmin(np.abs(shipped.speeds - speed)))
        for j, slope in enumerate(lib.slopes):
            sj = int(np.argmin(np.abs(shipped.slopes - slope)))
            assert shipped.feasible[si, sj]
            np.testing.assert_allclose(lib.params[i, j], shipped.params[si, sj], rtol=0, atol=1e-10)
            np.testing.assert_allclose(lib.events[i, j], shipped.events[si, sj], rtol=0, atol=1e-10)
    assert np.nanmax(np.abs(lib.residual_eq)) < 1e-8
    assert np.nanmin(lib.residual_ineq) > -1e-10
    # And the file it wrote is the library it returned.
    again = load_library(tmp_path / "sub.npz")
    np.testing.assert_array_equal(again.params, lib.params)


def test_shipped_library_meets_the_constraints() -> None:
    lib = load_library(None)
    ok = lib.feasible
    assert ok.sum() > 0.9 * ok.size
    assert np.nanmax(np.abs(lib.residual_eq[ok])) < 1e-8
    assert np.nanmin(lib.residual_ineq[ok]) > -1e-10
    assert np.nanmin(lib.min_grf_margin[ok]) > -1e-9
    assert np.all(lib.reason[~ok] != "")


def test_killed_build_resumes_to_the_identical_library(tmp_path: Path) -> None:
    reference = tmp_path / "reference.npz"
    assert subprocess.run(_cli(reference), check=False, capture_output=True, timeout=120).returncode == 0
    out = tmp_path / "resumed.npz"
    rng = random.Random(7)
    kills = 0
    for _ in range(3):
        proc = subprocess.Popen(_cli(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.9, 2.0))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
        # Never a partial library under the output name: absent or complete.
        if out.exists():
            load_library(out)
    assert kills >= 1
    assert subprocess.run(_cli(out), check=False, capture_output=True, timeout=120).returncode == 0
    a, b = load_library(reference), load_library(out)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.templates, b.templates)
    np.testing.assert_array_equal(a.feasible, b.feasible)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--speeds", "1.6:1.0:0.05", "--slopes", "0"], "below start"),
        (["--speeds", "1.0", "--slopes", "a:b"], "not start:stop:step"),
        (["--speeds", "1.0:1.6:-0.05", "--slopes", "0"], "step must be positive"),
        (["--speeds", "1.0", "--slopes", "-40:0:1"], "must lie in"),
        (["--speeds", "1.0", "--slopes", "0", "--jobs", "0"], "--jobs"),
    ],
)
def test_bad_arguments_exit_2_with_a_clear_message(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        build_main([*args, "--output", str(tmp_path / "x.npz")])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()
