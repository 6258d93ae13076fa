"""``report``: compare a gait library with the paper's results (Figs 4-5, Tables 2-5, Results trends).

Example::

    report --library gait_library.npz --output report/     # --library omitted: the embedded library

Writes into the output directory: ``fig4a_x_i.png``, ``fig4b_xdot_i.png``, ``fig5a_beta_a.png``,
``fig5b_beta_b.png``, ``trend_*.png``, ``trends_vs_speed.png``, ``regression_tables.csv``,
``regression_comparison.md``, ``trends.csv`` and ``report.md``. Exit code 0 on success, 2 for bad input
(library, reference table or output directory) with one line on stderr saying what is wrong.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
from importlib import resources

from dualslip_ros.errors import DualSlipError, user_message
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.tools.report.checks import check_trends
from dualslip_ros.tools.report.plots import write_figures
from dualslip_ros.tools.report.regressions import compare_regressions, read_reference, regression_tables
from dualslip_ros.tools.report.render import comparison_markdown, regression_csv, report_markdown, trends_csv
from dualslip_ros.tools.report.trends import family_band, feasibility, gait_trends

REFERENCE_NAME = pathlib.Path("shared", "reference", "paper_regression_tables.csv")


def default_reference() -> pathlib.Path:
    """``../shared/reference/...`` from the working directory, then from the repository, else the packaged
    copy."""
    repository = pathlib.Path(__file__).resolve().parents[3]
    for base in (pathlib.Path.cwd().parent, repository.parent):
        candidate = base / REFERENCE_NAME
        if candidate.is_file():
            return candidate
    return pathlib.Path(str(resources.files("dualslip_ros").joinpath("data", "paper_tables.csv")))


def _write_text(path: pathlib.Path, text: str) -> None:
    """Atomic: a reader never sees half a file, and a failed run leaves the previous one intact."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; a report is for everyone to read, like the PNGs
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="report", description=__doc__.splitlines()[0])
    p.add_argument(
        "--library", default=None, help="gait library (.npz); default: the library embedded in the package"
    )
    p.add_argument("--output", required=True, type=pathlib.Path, help="directory for the report (created)")
    p.add_argument(
        "--reference",
        type=pathlib.Path,
        default=None,
        help="the paper's Tables 2-5 as CSV (default: ../shared/reference/paper_regression_tables.csv "
        "if present, else the copy in the package)",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        library = load_library(args.library)
        reference = args.reference if args.reference is not None else default_reference()
        paper = read_reference(reference)
        args.output.mkdir(parents=True, exist_ok=True)
    except (DualSlipError, OSError) as exc:
        print(user_message("report", exc), file=sys.stderr)
        return 2

    ours = regression_tables(library)
    comparisons = compare_regressions(ours, paper)
    trends = gait_trends(library)
    per_speed, reasons = feasibility(library)
    band = family_band(library)
    try:
        figures = write_figures(
            args.output, library.params, library.param_names, trends.feasible, trends, band
        )
        texts = {
            "regression_tables.csv": regression_csv(ours),
            "regression_comparison.md": comparison_markdown(ours, paper, comparisons, str(reference)),
            "trends.csv": trends_csv(trends),
        }
        files = tuple(sorted([f.name for f in figures] + list(texts) + ["report.md"]))
        texts["report.md"] = report_markdown(
            library.source,
            library.describe(),
            trends,
            check_trends(trends),
            comparisons,
            per_speed,
            reasons,
            files,
            band,
        )
        for name, text in texts.items():
            _write_text(args.output / name, text)
    except OSError as exc:
        print(
            user_message(
                "report", exc, f"cannot write to {args.output}: check its permissions and free space"
            ),
            file=sys.stderr,
        )
        return 2
    print(f"wrote {len(files)} files to {args.output}: {library.describe()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
