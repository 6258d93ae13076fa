"""``accuracy``: run every method on the evaluation set; write accuracy.csv, accuracy.md and plots.

Examples::

    accuracy --output out/accuracy
    accuracy --output out/accuracy --split test --no-plots
    accuracy --solve-gaits dualslip_ros/data/eval_gaits.csv   # re-solve the shipped gaits (minutes)
    accuracy --add-gaits dualslip_ros/data/eval_gaits.csv     # solve only the gaits it lacks
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

from dualslip_ros.errors import DualSlipError, ParameterError, user_message
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.library.stiffness_set import load_stiffness_set
from dualslip_ros.tools.accuracy.evaluation_set import evaluation_set
from dualslip_ros.tools.accuracy.family import solve_all, solve_missing
from dualslip_ros.tools.accuracy.methods import METHODS, MethodResult, run_method, templates_of
from dualslip_ros.tools.accuracy.metrics import COLUMNS, Score, score
from dualslip_ros.tools.accuracy.plots import plot_walk
from dualslip_ros.tools.accuracy.recipes import KINDS, all_specs


def progress(done: int, total: int, label: str, start: float) -> None:
    """A one-line progress bar on stderr."""
    width = 30
    fill = int(width * done / total) if total else width
    elapsed = time.monotonic() - start
    sys.stderr.write(
        f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} {elapsed:5.0f} s {label[:40]:<40}"
    )
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


BOUND_SLOPE_DEG = 0.03  # deg: the least margin over the baseline's slope RMSE that within_bound allows
BOUND_SPEED = 0.003  # m/s: the same for the speed


def _fmt(v: float, digits: int) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return f"{v:.{digits}f}"


def markdown(scores: list[Score]) -> str:
    """The table of ``accuracy.md``: one row per walk and method, then the mean per kind and method."""
    lines = [
        (
            "| walk | split | method | slope RMSE (deg) | speed RMSE (m/s) | slope bias (deg) "
            "| speed bias (m/s) | coverage 2 sigma | actuation | steps to follow | flags |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in scores:
        share = "-" if math.isnan(s.actuation_share) else f"{100 * s.actuation_share:.0f} %"
        cov = "-" if math.isnan(s.coverage_2sigma) else f"{100 * s.coverage_2sigma:.0f} %"
        lines.append(
            f"| {s.walk} | {s.split} | {s.method} | {_fmt(s.slope_rmse_deg, 3)} "
            f"| {_fmt(s.speed_rmse_mps, 4)} | {_fmt(s.slope_bias_deg, 3)} | {_fmt(s.speed_bias_mps, 4)} "
            f"| {cov} | {share} "
            f"| {_fmt(s.steps_to_follow_change, 0)} | {s.flags} |"
        )
    lines += [
        "",
        "Mean over the walks of each kind:",
        "",
        (
            "| kind | method | slope RMSE (deg) | speed RMSE (m/s) | actuation "
            "| beats the kinematic baseline (slope and speed) | within 10 % of it or better "
            "| within 1.1 x or +0.03 deg / +0.003 m/s of it |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    base = {s.walk: s for s in scores if s.method == "kinematic_baseline"}
    for kind in KINDS:
        for method in METHODS:
            rows = [s for s in scores if s.kind == kind and s.method == method]
            if not rows:
                continue
            slope = sum(r.slope_rmse_deg for r in rows) / len(rows)
            speed = sum(r.speed_rmse_mps for r in rows) / len(rows)
            acts = [r.actuation_share for r in rows if not math.isnan(r.actuation_share)]
            act = f"{100 * sum(acts) / len(acts):.0f} %" if acts else "-"
            if method == "kinematic_baseline":
                beats = close = bound = "-"
            else:
                beats = f"{_versus(rows, base, 1.0)} of {len(rows)}"
                close = f"{_versus(rows, base, 1.1)} of {len(rows)}"
                bound = f"{sum(1 for r in rows if within_bound(r, base.get(r.walk)))} of {len(rows)}"
            lines.append(
                f"| {kind} | {method} | {_fmt(slope, 3)} | {_fmt(speed, 4)} | {act} | {beats} | {close} "
                f"| {bound} |"
            )
    lines += ["", _pooled_coverage(scores), "", *_calibration(scores), *_transitions(scores)]
    lines += _provisional(scores)
    lines += _stiffness(scores)
    return "\n".join(lines) + "\n"


def _stiffness(scores: list[Score]) -> list[str]:
    """One row per walk of a walker of another leg stiffness (the wearer walks, the stiffness mismatches):
    the estimator's estimate of it after 10 steps beside the truth, and the templates alone beside the
    kinematic baseline."""
    rows = {(s.walk, s.method): s for s in scores}
    walks = [
        s.walk
        for s in scores
        if s.method == "estimator" and (s.kind == "wearer" or s.walk.startswith("mismatch_stiffness"))
    ]
    if not walks:
        return []
    lines = [
        "",
        "Walkers of another leg stiffness (told mass and leg length only; k = k L/(m g)):",
        "",
        (
            "| walk | split | k true | k after 10 steps (sd) | error | templates slope / speed RMSE "
            "| estimator slope / speed RMSE | kinematic baseline | actuation |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for walk in walks:
        est, tmpl, base = (rows.get((walk, m)) for m in ("estimator", "templates", "kinematic_baseline"))
        if est is None or tmpl is None or base is None:
            continue
        share = "-" if math.isnan(est.actuation_share) else f"{100 * est.actuation_share:.0f} %"
        lines.append(
            f"| {walk} | {est.split} | {_fmt(est.true_stiffness, 1)} | {_fmt(est.stiffness_after_10, 1)} "
            f"({_fmt(est.stiffness_sd_after_10, 2)}) | {_fmt(100 * est.stiffness_error_after_10, 1)} % "
            f"| {_fmt(tmpl.slope_rmse_deg, 3)} / {_fmt(tmpl.speed_rmse_mps, 4)} "
            f"| {_fmt(est.slope_rmse_deg, 3)} / {_fmt(est.speed_rmse_mps, 4)} "
            f"| {_fmt(base.slope_rmse_deg, 3)} / {_fmt(base.speed_rmse_mps, 4)} | {share} |"
        )
    return lines


def _transitions(scores: list[Score]) -> list[str]:
    """One row per transition walk: the estimator beside the kinematic baseline around its change."""
    rows = {(s.walk, s.method): s for s in scores if s.kind == "transition"}
    walks = list(dict.fromkeys(walk for walk, _ in rows))
    if not walks:
        return []
    lines = [
        "",
        "Transitions (from the change of intent, estimator / kinematic baseline; the 3 steps after it):",
        "",
        (
            "| walk | split | change | steps to within (est / base) | seconds to within (est / base) "
            "| steps observed to within (est) | actuation after change (est) "
            "| slope RMSE after change, deg (est / base / floor) |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for walk in walks:
        est, base = rows.get((walk, "estimator")), rows.get((walk, "kinematic_baseline"))
        if est is None or base is None:
            continue
        share = est.actuation_share_after_change
        act = "-" if math.isnan(share) else f"{100 * share:.0f} %"
        lines.append(
            f"| {walk} | {est.split} | {est.change} "
            f"| {_fmt(est.steps_to_within, 2)} / {_fmt(base.steps_to_within, 2)} "
            f"| {_fmt(est.seconds_to_within, 2)} / {_fmt(base.seconds_to_within, 2)} "
            f"| {_fmt(est.steps_observed_to_within, 2)} | {act} "
            f"| {_fmt(est.slope_rmse_after_change_deg, 2)} / {_fmt(base.slope_rmse_after_change_deg, 2)} "
            f"/ {_fmt(est.slope_rmse_floor_deg, 2)} |"
        )
    return lines


def _provisional(scores: list[Score]) -> list[str]:
    """One row per walk with provisional estimates: theirs beside the whole steps' RMSEs (the estimator)."""
    rows = [s for s in scores if s.method == "estimator" and s.n_provisional > 0]
    if not rows:
        return []
    lines = [
        "",
        "Provisional estimates (the estimator's, at the gait events within a step; scored as the steps):",
        "",
        "| walk | split | provisional estimates | their slope / speed RMSE | the whole steps' slope / speed "
        "RMSE |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.walk} | {r.split} | {r.n_provisional} "
            f"| {_fmt(r.provisional_slope_rmse_deg, 3)} deg / {_fmt(r.provisional_speed_rmse_mps, 4)} m/s "
            f"| {_fmt(r.slope_rmse_deg, 3)} deg / {_fmt(r.speed_rmse_mps, 4)} m/s |"
        )
    return lines


def _calibration(scores: list[Score]) -> list[str]:
    """Per kind of walk, ``matched_source``'s pooled 2-sigma coverage and its published slope sd over its
    slope RMSE (median over the walks): whether the covariance a user who names the CoM source gets is
    the error's."""
    lines = [
        "Told the CoM source (`matched_source`), per kind of walk:",
        "",
        "| kind | 2-sigma coverage (pooled) | published slope sd / slope RMSE (median, range) |",
        "|---|---|---|",
    ]
    for kind in KINDS:
        rows = [s for s in scores if s.kind == kind and s.method == "matched_source"]
        rows = [r for r in rows if not math.isnan(r.coverage_2sigma)]
        if not rows:
            continue
        n = sum(r.n_scored for r in rows)
        cov = sum(r.coverage_2sigma * r.n_scored for r in rows) / n if n else math.nan
        ratios = sorted(r.slope_sd_deg / r.slope_rmse_deg for r in rows if r.slope_rmse_deg > 0.0)
        mid = ratios[len(ratios) // 2] if ratios else math.nan
        span = f"{ratios[0]:.1f}-{ratios[-1]:.1f}" if ratios else "-"
        lines.append(f"| {kind} | {100 * cov:.0f} % | {mid:.1f} ({span}) |")
    return lines


def _pooled_coverage(scores: list[Score]) -> str:
    """The estimator's 2-sigma coverage over the scored steps of all walks, and of each split."""

    def pooled(rows: list[Score]) -> str:
        rows = [r for r in rows if not math.isnan(r.coverage_2sigma)]
        n = sum(r.n_scored for r in rows)
        return f"{100 * sum(r.coverage_2sigma * r.n_scored for r in rows) / n:.0f} %" if n else "-"

    est = [s for s in scores if s.method == "estimator"]
    return (
        f"Estimator 2-sigma coverage pooled over the scored steps: {pooled(est)} "
        f"(train {pooled([s for s in est if s.split == 'train'])}, "
        f"test {pooled([s for s in est if s.split == 'test'])})."
    )


def within_bound(row: Score, base: Score | None) -> bool:
    """Whether ``row``'s slope and speed RMSE are each within 1.1 times the kinematic baseline's on the same
    walk or within ``BOUND_SLOPE_DEG`` / ``BOUND_SPEED`` of it, whichever is larger (the bound a clean CoM
    is held to: no worse than the mean CoM velocity the estimator is given)."""
    if base is None:
        return False
    slope = max(1.1 * base.slope_rmse_deg, base.slope_rmse_deg + BOUND_SLOPE_DEG)
    speed = max(1.1 * base.speed_rmse_mps, base.speed_rmse_mps + BOUND_SPEED)
    return row.slope_rmse_deg <= slope and row.speed_rmse_mps <= speed


def _versus(rows: list[Score], base: dict[str, Score], factor: float) -> int:
    """How many of ``rows`` have both RMSEs below ``factor`` times the kinematic baseline's on the same
    walk."""

    def ok(r: Score) -> bool:
        b = base.get(r.walk)
        if b is None:
            return False
        if factor == 1.0:
            return r.slope_rmse_deg < b.slope_rmse_deg and r.speed_rmse_mps < b.speed_rmse_mps
        return r.slope_rmse_deg <= factor * b.slope_rmse_deg and r.speed_rmse_mps <= factor * b.speed_rmse_mps

    return sum(1 for r in rows if ok(r))


def run(
    output: Path, split: str | None, plots: bool, library_path: str, names: tuple[str, ...] = ()
) -> list[Score]:
    """Evaluate every method on the set; write the CSV, the table and the plots into ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    library = load_stiffness_set(library_path or None)  # the walks come from its primary library
    start = time.monotonic()
    sys.stderr.write("building the evaluation set...\n")
    walks = evaluation_set(split, library.primary_library.source if library_path else "")
    if names:
        unknown = set(names) - {w.name for w in walks}
        if unknown:
            raise ParameterError(f"no walk named {', '.join(sorted(unknown))} in the set")
        walks = tuple(w for w in walks if w.name in names)
    total = len(walks) * len(METHODS)
    scores: list[Score] = []
    done = 0
    for walk in walks:
        results: dict[str, MethodResult] = {}
        for method in METHODS:
            progress(done, total, f"{walk.name} {method}", start)
            # The template matches come from the estimator's own run on the walk (METHODS lists it first).
            if method == "templates" and "estimator" in results:
                res = templates_of(results["estimator"])
            else:
                res = run_method(walk, method, library)
            results[method] = res
            scores.append(score(walk, res))
            done += 1
        if plots:
            plot_walk(walk, list(results.values()), output / f"{walk.name}.png")
    progress(done, total, "done", start)
    with open(output / "accuracy.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(COLUMNS)
        writer.writerows(s.row() for s in scores)
    (output / "accuracy.md").write_text(markdown(scores))
    return scores


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="accuracy", description=__doc__.splitlines()[0])
    p.add_argument("--output", type=Path, help="directory for accuracy.csv, accuracy.md and the plots")
    p.add_argument("--split", choices=("train", "test"), default=None, help="only these walks (default: all)")
    p.add_argument("--walks", default="", help="only these walks, comma-separated names (default: all)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--library",
        default="",
        help="gait library file, or a directory of stiffness slices (default: the embedded set)",
    )
    p.add_argument(
        "--solve-gaits",
        type=Path,
        default=None,
        metavar="CSV",
        help="re-solve the evaluation gaits with the scipy baseline and write them to this CSV",
    )
    p.add_argument(
        "--add-gaits",
        type=Path,
        default=None,
        metavar="CSV",
        help="solve only the evaluation gaits this CSV lacks and append them (its rows left as they are)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if args.solve_gaits is not None:
            library = load_library(args.library or None)
            return 1 if solve_all(library, all_specs(library), args.solve_gaits) else 0
        if args.add_gaits is not None:
            library = load_library(args.library or None)
            return 1 if solve_missing(library, all_specs(library), args.add_gaits) else 0
        if args.output is None:
            _parser().error("--output is required")
        names = tuple(n.strip() for n in args.walks.split(",") if n.strip())
        scores = run(args.output, args.split, not args.no_plots, args.library, names)
    except DualSlipError as exc:
        print(user_message("accuracy", exc), file=sys.stderr)
        return 1
    print(f"wrote {args.output / 'accuracy.csv'} ({len(scores)} rows) and {args.output / 'accuracy.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
