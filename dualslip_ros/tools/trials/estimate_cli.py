"""``estimate``: the intent estimator over recorded walks (bags, C3D, CSV) in process, to tables and plots.

Examples::

    estimate walk.mcap --output out/
    estimate trial01.c3d --output out/ --body-mass 72 --leg-length 0.93 --plate left=1,right=2 --per-sample
    estimate study/ --output out/ --jobs 2                      # every walk of a folder, one table
    estimate study/ --output out/ --scheduler tcp://HOST:8786   # on a Dask cluster

Per trial ``<name>_steps.csv`` (every estimate), with ``--per-sample`` ``<name>_samples.csv`` (every CoM
sample's actuation reference) and ``<name>.png`` (the demo's plot; with the bag's truth where it has
one); for the study ``study.csv`` and ``study.md``. The estimator's options are the node's parameters
(``intent_node``'s, same names with dashes, same ranges); the lab options are ``import_walk``'s.
Exit status: 0 every trial estimated, 1 some failed (their errors are in the table), 2 bad arguments or
a single walk that cannot be read (one line, nothing written).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from dualslip_ros.errors import DualSlipError, ParameterError, RecordingError, user_message
from dualslip_ros.node.params import SPECS_BY_NAME
from dualslip_ros.tools.trials.import_cli import add_lab_arguments, lab_options
from dualslip_ros.tools.trials.study import (
    discover,
    run_study,
    study_csv,
    study_markdown,
    write_atomic,
    write_trial,
)
from dualslip_ros.tools.trials.trial import ESTIMATOR_PARAMETERS, TrialOptions, TrialResult

EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE = 0, 1, 2


def _bool(text: str) -> bool:
    if text.lower() in ("true", "1", "yes"):
        return True
    if text.lower() in ("false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r}: true or false")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="estimate", description=__doc__.splitlines()[0])
    p.add_argument("inputs", nargs="+", type=Path, help="walks (.mcap, .c3d, .csv) or folders of them")
    p.add_argument("--output", required=True, type=Path, help="directory for the tables and plots")
    p.add_argument("--per-sample", action="store_true", help="also write every CoM sample's actuation")
    p.add_argument("--no-plot", action="store_true", help="no PNG per trial")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default 1)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the trials on a Dask cluster, e.g. tcp://10.0.0.5:8786 "
        "(pip install 'dualslip_ros[cluster]')",
    )
    g = p.add_argument_group("estimator (the node's parameters; --body-mass is below)")
    for name in ESTIMATOR_PARAMETERS:
        if name == "body_mass":
            continue
        spec = SPECS_BY_NAME[name]
        kind = float if spec.is_float else (_bool if isinstance(spec.default, bool) else str)
        text = f"{spec.description}; {spec.range_text()}" if spec.is_float else spec.description
        text = text.replace("%", "%%")  # argparse formats help strings with %
        g.add_argument(
            f"--{name.replace('_', '-')}", type=kind, default=None, help=f"{text} (default {spec.default!r})"
        )
    add_lab_arguments(p)
    return p


def _told(args: argparse.Namespace) -> tuple[tuple[str, object], ...]:
    told = [
        (n, getattr(args, n))
        for n in ESTIMATOR_PARAMETERS
        if n != "body_mass" and getattr(args, n) is not None
    ]
    if args.body_mass is not None:
        told.append(("body_mass", float(args.body_mass)))
    return tuple(told)


def _line(result: TrialResult) -> str:
    s = result.summary
    if s["status"] != "ok":
        return f"{result.name}: {s['error']}"
    t = result.timing
    duration = float(s["duration_s"])
    factor = duration / t["estimator_s"] if t.get("estimator_s") else float("nan")
    return (
        f"{result.name}: {s['steps']} steps ({s['provisional']} provisional estimates), speed "
        f"{s['speed_mean_mps'] or '-'} m/s, slope {s['slope_mean_deg'] or '-'} deg; {duration:.1f} s of "
        f"walk: read {t['read_s']:.2f} s, estimator set-up {t['setup_s']:.2f} s and run "
        f"{t['estimator_s']:.2f} s ({factor:.0f}x real time), outputs {t['outputs_s']:.2f} s"
    )


def main(argv: list[str] | None = None) -> int:
    start = time.perf_counter()
    parser = _parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.scheduler is not None and args.jobs is not None:
        parser.error("--jobs and --scheduler exclude each other (the cluster's workers do the work)")
    jobs = 1 if args.jobs is None else args.jobs
    if not 1 <= jobs <= 64:
        parser.error("--jobs must be between 1 and 64")
    try:
        options = TrialOptions(
            _told(args), lab_options(args), per_sample=args.per_sample, plot=not args.no_plot
        )
        for name, value in options.parameters:
            problem = _check(name, value)
            if problem:
                raise ParameterError(problem)
        walks = discover(args.inputs)
        if not args.output.is_dir():
            args.output.mkdir(parents=True, exist_ok=True)
        results = run_study(
            walks, options, jobs, args.scheduler, on_result=lambda r: print(_line(r), flush=True)
        )
    except (ParameterError, RecordingError, OSError) as exc:
        print(user_message("estimate", exc), file=sys.stderr)
        return EXIT_USAGE
    except DualSlipError as exc:  # the cluster could not be reached
        print(user_message("estimate", exc), file=sys.stderr)
        return EXIT_SOME_FAILED
    failed = [r for r in results if r.summary["status"] != "ok"]
    if len(results) == 1 and failed:  # one walk given and it cannot be read: a usage error, nothing written
        print(failed[0].summary["error"], file=sys.stderr)
        return EXIT_USAGE
    for result in results:
        write_trial(result, args.output)
    write_atomic(args.output / "study.csv", study_csv(results))
    write_atomic(args.output / "study.md", study_markdown(results))
    print(
        f"wrote {args.output}/study.csv and study.md: {len(results)} trials, {len(failed)} failed; "
        f"{time.perf_counter() - start:.1f} s in all"
    )
    return EXIT_SOME_FAILED if failed else EXIT_OK


def _check(name: str, value: object) -> str | None:
    from dualslip_ros.node.params import check_parameter

    return check_parameter(SPECS_BY_NAME[name], value)


if __name__ == "__main__":
    sys.exit(main())
