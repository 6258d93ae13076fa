"""``build_library``: the offline gait library from the command line.

Example (the shipped default: the paper's 80 kg, 20 kN/m, 1 m model, 7 family members over +-12 %)::

    build_library --speeds 1.0:1.6:0.05 --slopes -10:10:0.25 --output gait_library.npz --jobs 2

A library for another wearer: ``--mass KG --stiffness N_PER_M --leg-length M``; the node loads it
with ``-p library:=FILE``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from dualslip_ros.errors import DualSlipError, ParameterError, user_message
from dualslip_ros.library.build import BuildSpec, Progress, build_library
from dualslip_ros.library.cluster import dask_runner
from dualslip_ros.library.family import (
    DEFAULT_FAMILY_RANGE,
    DEFAULT_FAMILY_SHORT,
    DEFAULT_FAMILY_STEPS,
    relative_step_time_grid,
)
from dualslip_ros.model.dual_slip import DualSlipModel
from dualslip_ros.model.optimiser import TIE_BREAKS, OptimiserSettings


def parse_range(text: str, lo: float, hi: float, unit: str) -> tuple[float, ...]:
    """``start:stop:step`` (inclusive) or a single value, within [lo, hi]; argparse-style errors."""
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not start:stop:step or a number") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: values must be finite")
    if len(values) == 1:
        grid = np.array(values)
    elif len(values) == 3:
        start, stop, step = values
        if step <= 0:
            raise argparse.ArgumentTypeError(f"{text!r}: step must be positive")
        if stop < start:
            raise argparse.ArgumentTypeError(f"{text!r}: stop {stop:g} is below start {start:g}")
        n = round((stop - start) / step)
        if not math.isclose(start + n * step, stop, abs_tol=1e-9 * max(1.0, abs(stop))):
            raise argparse.ArgumentTypeError(f"{text!r}: (stop - start) is not a whole number of steps")
        grid = start + step * np.arange(n + 1)
    else:
        raise argparse.ArgumentTypeError(f"{text!r} is not start:stop:step or a number")
    if grid.min() < lo - 1e-12 or grid.max() > hi + 1e-12:
        raise argparse.ArgumentTypeError(f"{text!r}: values must lie in [{lo:g}, {hi:g}] {unit}")
    # Rounded so that 1.0 + 12 * 0.05 is 1.6 exactly: the grid is part of the file's identity.
    return tuple(float(v) for v in np.round(grid, 10))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="build_library", description=__doc__.splitlines()[0])
    p.add_argument(
        "--speeds",
        required=True,
        type=lambda s: parse_range(s, 0.3, 3.0, "m/s"),
        help="speeds in m/s as start:stop:step, inclusive (e.g. 1.0:1.6:0.05)",
    )
    p.add_argument(
        "--slopes",
        required=True,
        type=lambda s: parse_range(s, -30.0, 30.0, "deg"),
        help="slopes in degrees as start:stop:step, inclusive (e.g. -10:10:0.25)",
    )
    p.add_argument("--output", required=True, type=Path, help="library file to write (.npz)")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default 1)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the tasks on a Dask cluster, e.g. tcp://10.0.0.5:8786 (a running `dask scheduler` "
        "with `dask worker` processes; needs pip install 'dualslip_ros[cluster]')",
    )
    p.add_argument(
        "--tie-break",
        choices=TIE_BREAKS,
        default="warm-start",
        help="how to choose among zero-cost gaits (default: warm-start)",
    )
    p.add_argument(
        "--family-steps",
        type=int,
        default=DEFAULT_FAMILY_STEPS,
        help=f"gait family members per cell, odd, the middle one the default gait "
        f"(default {DEFAULT_FAMILY_STEPS}; 1: no other member)",
    )
    p.add_argument(
        "--family-range",
        type=float,
        default=100 * DEFAULT_FAMILY_RANGE,
        metavar="PCT",
        help=f"the family spans +-PCT %% of each cell's default step duration "
        f"(default {100 * DEFAULT_FAMILY_RANGE:g})",
    )
    p.add_argument(
        "--family-short",
        type=float,
        default=100 * DEFAULT_FAMILY_SHORT,
        metavar="PCT",
        help=f"the family's short side reaches -PCT %% of it (default {100 * DEFAULT_FAMILY_SHORT:g}: the "
        "family reaches much further to shorter steps)",
    )
    p.add_argument("--mass", type=float, default=80.0, metavar="KG", help="wearer's mass (default 80 kg)")
    p.add_argument(
        "--stiffness",
        type=float,
        default=20000.0,
        metavar="N_PER_M",
        help="leg stiffness of the model (default 20000 N/m)",
    )
    p.add_argument(
        "--leg-length", type=float, default=1.0, metavar="M", help="nominal free leg length (default 1 m)"
    )
    p.add_argument(
        "--checkpoint-dir",
        type=Path,
        default=None,
        help="where per-speed checkpoints go (default: next to --output)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _bar(p: Progress) -> None:
    width = 30
    frac = (p.done + p.failed) / p.total if p.total else 1.0
    left = p.remaining_seconds
    eta = "--" if math.isnan(left) else f"{left:5.0f}s"
    sys.stderr.write(
        f"\r[{'#' * int(frac * width):<{width}}] {p.done}/{p.total} gaits, {p.failed} infeasible, "
        f"{p.running} tasks on {p.workers} workers, {p.elapsed:5.0f}s elapsed, {eta} left"
    )
    sys.stderr.flush()


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--slopes -10:10:0.25`` -> ``--slopes=-10:10:0.25``: argparse takes ``-10:...`` for an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in ("--speeds", "--slopes") and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(_join_negative_ranges(sys.argv[1:] if argv is None else argv))
    if args.scheduler is not None and args.jobs is not None:
        parser.error("--jobs and --scheduler exclude each other (the cluster's workers do the work)")
    jobs = 1 if args.jobs is None else args.jobs
    if jobs < 1 or jobs > 64:
        parser.error("--jobs must be between 1 and 64")
    if args.output.suffix != ".npz":
        parser.error(f"--output {args.output}: the library is an .npz file")
    for name, lo, hi, unit in (
        ("mass", 20.0, 300.0, "kg"),
        ("stiffness", 1000.0, 200000.0, "N/m"),
        ("leg_length", 0.4, 1.5, "m"),
    ):
        value = getattr(args, name)
        if not (math.isfinite(value) and lo <= value <= hi):
            parser.error(f"--{name.replace('_', '-')} {value:g}: must lie in [{lo:g}, {hi:g}] {unit}")
    try:
        relative = relative_step_time_grid(
            args.family_steps, args.family_range / 100.0, args.family_short / 100.0
        )
    except ParameterError as exc:
        parser.error(f"--family-steps/--family-range/--family-short: {exc}")
    model = DualSlipModel(mass=args.mass, stiffness=args.stiffness, nominal_length=args.leg_length)
    settings = OptimiserSettings(tie_break=args.tie_break).for_leg_length(args.leg_length)
    spec = BuildSpec(
        speeds=args.speeds,
        slopes_deg=args.slopes,
        model=model,
        settings=settings,
        relative_step_time=tuple(float(v) for v in np.round(relative, 12)),
    )
    log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    bar = None if args.quiet else _bar
    runner = None
    if args.scheduler is not None:
        try:
            runner = dask_runner(args.scheduler, progress=bar, log=log)
        except ParameterError as exc:
            print(user_message("build_library", exc), file=sys.stderr)
            return 2
    try:
        lib = build_library(
            spec,
            args.output,
            jobs=jobs,
            checkpoint_dir=args.checkpoint_dir,
            log=log,
            progress=bar,
            runner=runner,
        )
    except KeyboardInterrupt:
        print("\ninterrupted: run the same command again to resume from the checkpoints", file=sys.stderr)
        return 130
    except DualSlipError as exc:
        print(user_message("build_library", exc), file=sys.stderr)
        return 1
    if not args.quiet:
        sys.stderr.write("\n")
    print(f"wrote {args.output}: {int(lib.feasible.sum())}/{lib.feasible.size} feasible gaits")
    if lib.family is not None and lib.family.size > 1:
        fam = lib.family
        print(
            f"  family: {int(fam.feasible.sum())}/{fam.feasible.size} members, "
            f"{fam.size} per cell over {100 * fam.relative_step_time[0]:+.1f}.."
            f"{100 * fam.relative_step_time[-1]:+.1f} %"
        )
    for speed, (lo, hi) in zip(lib.speeds, lib.slope_limits):
        lo_s = "none" if math.isnan(lo) else f"{math.degrees(lo):+7.3f}"
        hi_s = "none" if math.isnan(hi) else f"{math.degrees(hi):+7.3f}"
        print(f"  {speed:.2f} m/s: feasible slopes {lo_s} .. {hi_s} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
