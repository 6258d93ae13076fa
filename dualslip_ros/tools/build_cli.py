"""``build_library``: the offline gait library from the command line.

Example (the shipped default)::

    build_library --speeds 1.0:1.6:0.05 --slopes -10:10:0.25 --output gait_library.npz --jobs 2
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from dualslip_ros.errors import DualSlipError
from dualslip_ros.library.build import BuildSpec, Progress, build_library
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
    p.add_argument("--speeds", required=True, type=lambda s: parse_range(s, 0.3, 3.0, "m/s"),
                   help="speeds in m/s as start:stop:step, inclusive (e.g. 1.0:1.6:0.05)")
    p.add_argument("--slopes", required=True, type=lambda s: parse_range(s, -30.0, 30.0, "deg"),
                   help="slopes in degrees as start:stop:step, inclusive (e.g. -10:10:0.25)")
    p.add_argument("--output", required=True, type=Path, help="library file to write (.npz)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes, one speed each (default 1)")
    p.add_argument("--tie-break", choices=TIE_BREAKS, default="warm-start",
                   help="how to choose among zero-cost gaits (default: warm-start)")
    p.add_argument("--checkpoint-dir", type=Path, default=None,
                   help="where per-speed checkpoints go (default: next to --output)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _bar(p: Progress) -> None:
    width = 30
    frac = (p.done + p.failed) / p.total if p.total else 1.0
    left = p.remaining_seconds
    eta = "--" if math.isnan(left) else f"{left:5.0f}s"
    sys.stderr.write(
        f"\r[{'#' * int(frac * width):<{width}}] {p.done}/{p.total} gaits, {p.failed} infeasible, "
        f"{p.elapsed:5.0f}s elapsed, {eta} left"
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
    if args.jobs < 1 or args.jobs > 64:
        parser.error("--jobs must be between 1 and 64")
    if args.output.suffix != ".npz":
        parser.error(f"--output {args.output}: the library is an .npz file")
    spec = BuildSpec(speeds=args.speeds, slopes_deg=args.slopes, settings=OptimiserSettings(tie_break=args.tie_break))
    log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    try:
        lib = build_library(spec, args.output, jobs=args.jobs, checkpoint_dir=args.checkpoint_dir, log=log,
                            progress=None if args.quiet else _bar)
    except KeyboardInterrupt:
        print("\ninterrupted: run the same command again to resume from the checkpoints", file=sys.stderr)
        return 130
    except DualSlipError as exc:
        print(f"build_library: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        sys.stderr.write("\n")
    print(f"wrote {args.output}: {int(lib.feasible.sum())}/{lib.feasible.size} feasible gaits")
    for speed, (lo, hi) in zip(lib.speeds, lib.slope_limits):
        lo_s = "none" if math.isnan(lo) else f"{math.degrees(lo):+7.3f}"
        hi_s = "none" if math.isnan(hi) else f"{math.degrees(hi):+7.3f}"
        print(f"  {speed:.2f} m/s: feasible slopes {lo_s} .. {hi_s} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
