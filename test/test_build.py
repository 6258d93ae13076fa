"""Building the gait library: reproducibility against the shipped file, the gait family, other wearers,
resumption, CLI errors."""

from __future__ import annotations

import math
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
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.dual_slip import DualSlipModel, simulate_step
from dualslip_ros.model.optimiser import WALK_RATIO, passive_seed
from dualslip_ros.tools.build_cli import main as build_main

SUBGRID = BuildSpec(speeds=(1.25, 1.3), slopes_deg=tuple(np.round(np.arange(-1.0, 1.01, 0.25), 10)))

# How closely a library rebuilt on another machine reproduces the shipped one (parameters in their SI units,
# events in s). The optimiser pins a gait only across the zero-cost set (the polish takes its equalities and
# active inequalities below 1e-12); along the set's three dimensions the gait is where SLSQP's path from the
# seed ends, and that path follows the last bit of every iterate: the forward-difference Jacobians divide
# the simulation's rounding noise (sigma = 1.4e-14 in the equality rows, measured over 401 one-ulp moves of a
# shipped gait) by fd_step = 1e-7, so another rounding (OpenBLAS's kernel for the CPU in SLSQP, lstsq and
# pinv; glibc's FMA or plain sin and cos) tilts them by sigma / (fd_step |J|) = 7e-9, and the gait moves by
# that times its way from the level gait (0.074 at most here, in parameter units) times SLSQP's
# quasi-Newton amplification. Measured here: up to 2.4e-9 (four OpenBLAS kernels, Prescott to SkylakeX),
# 1.3e-9 (glibc's non-FMA libm), 7.3e-10 (another machine's CPU), 0 with numba compiling for a generic x86-64
# or not at all (the kernels use no fastmath); the whole library's longer continuations reach 1.7e-8. 4x
# the largest here. Changes the shipped library must follow fail it: fd_step 1.1e-7 moves the gaits by
# 5.9e-8, 1e-5 more mass by 1.5e-6; RK4's step 2.4e-4 for 2.5e-4 (at most 7e-9) does not, nor need it.
REBUILD_ATOL = 1e-8
# Where a family member's path forks, the member lands elsewhere on its two-dimensional set of gaits: a
# predictor's chord (the seed's Jacobian throughout) converges to 1e-12 within its steps or, short of it
# by a hair, gives way to Gauss-Newton with fresh Jacobians, which converges or not, and the continuation
# then goes on or halves its step; the ends differ by O(curvature * step^2). In a rebuild of the whole
# library with another CPU's rounding (Zen kernels) 2 of 6068 members forked: by 1.1e-5 (a chord that
# converges from the shipped seed and not from one 1e-12 away) and 5e-7 (a step of 2 % that converged on
# one CPU and was halved on the other). None of this subgrid's 88 did under any emulated CPU
# (88 x 2 / 6068 = 0.03 forks expected): one is allowed, to 10x the largest seen.
FORK_ATOL = 1e-4
MAX_FORKS = 1


def _cli(out: Path) -> list[str]:
    # About 4 s of work here (0.7 s of it interpreter start and JIT-cache load).
    return [
        sys.executable,
        "-m",
        "dualslip_ros.tools.build_cli",
        "--speeds",
        "1.0:1.3:0.05",
        "--slopes",
        "-3:3:0.25",
        "--family-steps",
        "5",
        "--family-range",
        "8",
        "--family-short",
        "8",
        "--output",
        str(out),
        "--quiet",
    ]


@pytest.fixture(scope="module")
def subgrid(tmp_path_factory: pytest.TempPathFactory) -> GaitLibrary:
    path = tmp_path_factory.mktemp("sub") / "sub.npz"
    built = build_library(SUBGRID, path, log=lambda _: None)
    lib = load_library(path)  # the file it wrote is the library it returned
    np.testing.assert_array_equal(lib.params, built.params)
    assert built.family is not None and lib.family is not None
    np.testing.assert_array_equal(lib.family.params, built.family.params)
    return lib


def _assert_members_are_gaits(lib: GaitLibrary, tol: float = 1e-9) -> int:
    """Re-simulate every family member: constraints to ``tol`` and the asked step duration."""
    fam = lib.family
    assert fam is not None
    model = DualSlipModel(
        mass=lib.mass, stiffness=lib.stiffness, gravity=lib.gravity, nominal_length=lib.nominal_length
    )
    checked = 0
    for i, j, m in np.argwhere(fam.feasible):
        p, slope, speed = fam.params[i, j, m], float(lib.slopes[j]), float(lib.speeds[i])
        out = np.empty(K.N_EVAL)
        assert K.evaluate(p, model.consts(slope), speed, model.step_size, model.t_max, out) == K.OK
        assert np.max(np.abs(out[1:7])) < tol, (i, j, m, out[1:7])
        assert np.min(out[7:10]) > -tol
        assert abs(out[0]) < tol  # Eq 16: zero cost, as the default gaits
        step = simulate_step(model, p, slope)
        assert step.min_normal_grf_margin > -tol
        asked = lib.events[i, j, 2] * (1.0 + fam.relative_step_time[m])
        assert abs(step.t_end - asked) < tol
        assert abs(fam.step_time[i, j, m] - asked) < tol
        assert abs(step.step_length - speed * asked) < 1e-8
        checked += 1
    return checked


def _assert_flip_is_at_the_familys_end(lib: GaitLibrary, i: int, j: int, k: int, both: np.ndarray) -> None:
    """Member ``k`` of cell ``(i, j)`` is in ``lib`` but not in the other build: allowed only as the end of
    the family moving across it. A family ends where its continuation finds no gait with steps down to the
    build's smallest increment, and some of those pass/fail decisions are descent tests on residuals of a
    few 1e-12, as close to each other as the simulation's rounding noise (1.4e-14; in one rebuild of this
    subgrid a trial 1.0007 times the current 4.5e-12 was refused), so another CPU may end a family a member
    earlier or later (4 of 7371 members in a rebuild of the whole library), but not inside it. So: every
    member between ``k`` and the default gait is in both builds, and one smallest increment beyond ``k``
    there is no gait (the family ends within it)."""
    from dualslip_ros.errors import GaitNotFound
    from dualslip_ros.library.family import family_settings
    from dualslip_ros.model.dual_slip import GaitParameters
    from dualslip_ros.model.optimiser import solve_gait

    fam = lib.family
    assert fam is not None
    mid = fam.default_member
    out = 1 if k > mid else -1
    assert k != mid and both[mid:k:out].all(), (i, j, k, "a member inside the family differs between builds")
    model = DualSlipModel(
        mass=lib.mass, stiffness=lib.stiffness, gravity=lib.gravity, nominal_length=lib.nominal_length
    )
    beyond = lib.events[i, j, 2] * (1.0 + fam.relative_step_time[k] + out * SUBGRID.family_min_increment)
    seed = GaitParameters.from_array(fam.params[i, j, k])
    try:
        solve_gait(model, lib.speeds[i], lib.slopes[j], seed, family_settings(SUBGRID.settings), beyond)
    except GaitNotFound:
        return
    pytest.fail(f"member {k} of cell {(i, j)} is in one build only, and the family goes on beyond it")


@pytest.mark.slow
def test_subgrid_rebuilt_from_scratch_matches_shipped_library(subgrid: GaitLibrary) -> None:
    shipped = load_library(None)
    lib = subgrid
    assert lib.feasible.all()
    forks: list[tuple[int, int, float]] = []
    for i, speed in enumerate(SUBGRID.speeds):
        si = int(np.argmin(np.abs(shipped.speeds - speed)))
        for j, slope in enumerate(lib.slopes):
            sj = int(np.argmin(np.abs(shipped.slopes - slope)))
            assert shipped.feasible[si, sj]
            np.testing.assert_allclose(lib.params[i, j], shipped.params[si, sj], rtol=0, atol=REBUILD_ATOL)
            np.testing.assert_allclose(lib.events[i, j], shipped.events[si, sj], rtol=0, atol=REBUILD_ATOL)
            assert lib.family is not None and shipped.family is not None
            ours, theirs = lib.family.feasible[i, j], shipped.family.feasible[si, sj]
            both = ours & theirs
            for k in np.flatnonzero(ours != theirs):  # none measured; see the helper
                at = (lib, i, j) if ours[k] else (shipped, si, sj)
                _assert_flip_is_at_the_familys_end(*at, k, both)
            moved = np.max(
                np.abs(lib.family.params[i, j][both] - shipped.family.params[si, sj][both]), axis=1
            )
            assert np.all(moved <= FORK_ATOL), (i, j, moved)
            forks += [(i, j, float(d)) for d in moved[moved > REBUILD_ATOL]]
    assert len(forks) <= MAX_FORKS, forks  # none measured in this subgrid
    assert np.nanmax(np.abs(lib.residual_eq)) < 1e-8
    assert np.nanmin(lib.residual_ineq) > -1e-10
    assert lib.format_version == 2


@pytest.mark.slow
def test_family_members_are_periodic_gaits_of_the_asked_duration(subgrid: GaitLibrary) -> None:
    fam = subgrid.family
    assert fam is not None and fam.size == 9
    assert _assert_members_are_gaits(subgrid) >= 0.7 * fam.feasible.size
    # Shorter steps are always reached here; the step length follows d = v T.
    assert fam.feasible[:, :, : fam.default_member + 1].all()
    assert np.all(np.diff(fam.step_length, axis=2)[fam.feasible[:, :, 1:] & fam.feasible[:, :, :-1]] > 0)


def test_library_for_another_wearer(tmp_path: Path) -> None:
    out = tmp_path / "wearer.npz"
    args = [
        "--speeds",
        "1.1",
        "--slopes",
        "-0.5:0.5:0.25",
        "--mass",
        "62",
        "--stiffness",
        "15000",
        "--leg-length",
        "0.9",
        "--family-steps",
        "3",
        "--family-range",
        "6",
        "--family-short",
        "9",
        "--output",
        str(out),
        "--quiet",
    ]
    assert build_main(args) == 0
    lib = load_library(out)
    assert (lib.mass, lib.stiffness, lib.nominal_length) == (62.0, 15000.0, 0.9)
    assert lib.feasible.all()
    assert np.nanmax(np.abs(lib.residual_eq)) < 1e-8
    np.testing.assert_allclose(lib.family.relative_step_time, [-0.09, 0.0, 0.06])  # the short side further
    assert _assert_members_are_gaits(lib) > 0
    # Another wearer walks another gait: the passive seed's walk ratio scales with leg length.
    shipped = load_library(None)
    si, sj = int(np.argmin(np.abs(shipped.speeds - 1.1))), int(np.argmin(np.abs(shipped.slopes)))
    assert abs(lib.events[0, 2, 2] - shipped.events[si, sj, 2]) > 1e-3


def test_shipped_library_meets_the_constraints() -> None:
    lib = load_library(None)
    ok = lib.feasible
    assert ok.sum() > 0.9 * ok.size
    assert np.nanmax(np.abs(lib.residual_eq[ok])) < 1e-8
    assert np.nanmin(lib.residual_ineq[ok]) > -1e-10
    assert np.nanmin(lib.min_grf_margin[ok]) > -1e-9
    assert np.all(lib.reason[~ok] != "")


@pytest.mark.slow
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
    # Exact: both libraries are built on this machine, where a build is deterministic (doc/building.md).
    a, b = load_library(reference), load_library(out)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.templates, b.templates)
    np.testing.assert_array_equal(a.feasible, b.feasible)
    assert a.family is not None and b.family is not None
    np.testing.assert_array_equal(a.family.params, b.family.params)
    np.testing.assert_array_equal(a.family.feasible, b.family.feasible)
    np.testing.assert_array_equal(a.family.templates, b.family.templates)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--speeds", "1.6:1.0:0.05", "--slopes", "0"], "below start"),
        (["--speeds", "1.0", "--slopes", "a:b"], "not start:stop:step"),
        (["--speeds", "1.0:1.6:-0.05", "--slopes", "0"], "step must be positive"),
        (["--speeds", "1.0", "--slopes", "-40:0:1"], "must lie in"),
        (["--speeds", "1.0", "--slopes", "0", "--jobs", "0"], "--jobs"),
        (["--speeds", "1.0", "--slopes", "0", "--family-steps", "4"], "odd number"),
        (["--speeds", "1.0", "--slopes", "0", "--family-range", "60"], "family range"),
        (["--speeds", "1.0", "--slopes", "0", "--family-short", "0"], "family range"),
        (["--speeds", "1.0", "--slopes", "0", "--mass", "0"], "--mass"),
        (["--speeds", "1.0", "--slopes", "0", "--leg-length", "3"], "--leg-length"),
        (["--speeds", "1.0", "--slopes", "0", "--stiffness", "nan"], "--stiffness"),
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


def test_a_wearer_without_gaits_is_named_with_its_stiffness(tmp_path: Path, capsys) -> None:
    """k = 2354 N/m for 80 kg and 1 m (k L / (m g) = 3.0) has no walking gait at 1.3 m/s on level ground:
    the one line names the wearer's dimensionless stiffness, the region tried and what to do next."""
    out = tmp_path / "soft.npz"
    argv = ["--speeds", "1.3", "--slopes", "0", "--stiffness", "2354", "--family-steps", "3", "--output"]
    assert build_main([*argv, str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "k L / (m g) = 3.0" in err and "1.3-1.3 m/s" in err and "0..0 deg" in err, err
    assert "memory" not in err and "; try other speeds" in err and "8-55" in err, err
    assert not out.exists()


def test_a_stiff_wearer_is_seeded_by_a_shorter_passive_step(tmp_path: Path) -> None:
    """k L / (m g) = 34.0 (26667 N/m) has no passive gait of the walk ratio's step time at 1.3 m/s (a build
    seeded by the walk ratio alone ends with no gait); a 10 % shorter one exists and seeds the level gait."""
    model = DualSlipModel(mass=80.0, stiffness=26667.0, nominal_length=1.0)
    seed = passive_seed(model, 1.3)
    walk_ratio_time = math.sqrt(60.0 * WALK_RATIO * 1.3) / 1.3
    assert seed.valid and seed.step_time_target < 0.97 * walk_ratio_time
    out = tmp_path / "stiff.npz"
    argv = ["--speeds", "1.3", "--slopes", "0", "--stiffness", "26667", "--family-steps", "1", "--output"]
    assert build_main([*argv, str(out), "--quiet"]) == 0
    lib = load_library(out)
    assert lib.feasible.all() and math.isclose(lib.dimensionless_stiffness, 33.98, abs_tol=0.01)
