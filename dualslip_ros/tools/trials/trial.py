"""One trial of ``estimate``: a bag, C3D or CSV walk through the estimator in process, to tables and a plot.

The input becomes :class:`~dualslip_ros.estimator.feed.SampleStreams`: a bag's ``/com``, ``/grf/left``,
``/grf/right`` as the node reads them (:func:`~.walk_bag.read_bag_walk`), a lab file through
:func:`~dualslip_ros.lab.formats.load_walk`. The estimator is configured from the node's parameters
(:mod:`dualslip_ros.node.params`: the node's defaults, then what was told; ``body_mass`` untold is the
walk's own where it has one, an imported bag's ``body_mass_kg`` or a lab file's, else the node's 80 kg)
and fed by :func:`~dualslip_ros.estimator.feed.play`: synchronously, in stamp order, a stamp's GRF before
its CoM, ``actuation()`` asked at every CoM sample. The node, fed the same samples in that order, publishes
the same estimates (``test/test_estimate.py``).

:func:`run_trial` is a pure function of its arguments (the file's bytes in, tables and a PNG out), so it
runs in this process, in a local pool or on a Dask worker without a shared disk. An estimator costs
seconds to build (its template banks), so each process keeps one pristine estimator per configuration and
starts every trial from a copy of it.
"""

from __future__ import annotations

import copy
import math
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dualslip_ros.errors import DualSlipError, user_message
from dualslip_ros.estimator.actuation.reference import ActuationReference
from dualslip_ros.estimator.feed import SampleStreams, play
from dualslip_ros.estimator.intent_estimator import IntentEstimator
from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.lab.formats import READERS, load_walk
from dualslip_ros.lab.recording import ImportOptions
from dualslip_ros.library.stiffness_set import StiffnessSet, load_stiffness_set
from dualslip_ros.node.params import NODE_PARAMETERS, NodeSettings, estimator_config, settings_from, wearer_of
from dualslip_ros.tools.accuracy.kinematic_baseline import touchdown_times
from dualslip_ros.tools.demo_summary import (
    FIRST_STEP_GUESS_S,
    SETTLE_ESTIMATES,
    IntentSample,
    StepRow,
    Truth,
    estimate_row,
    summarise,
)

SUFFIXES = (".mcap", *READERS)
NO_TRUTH = Truth(np.zeros(0), np.zeros(0), np.zeros(0))
ESTIMATOR_PARAMETERS = (
    "library",
    "body_mass",
    "leg_length",
    "leg_stiffness",
    "world_frame",
    "contact_threshold",
    "stale_timeout",
    "com_source",
    "com_offset_sd",
    "com_scale_sd",
    "provisional_estimates",
)
"""The node parameters that ``estimate`` takes (the others concern publishing and diagnostics)."""


@dataclass(frozen=True)
class TrialOptions:
    """``parameters``: node parameter values told (name, value); ``lab``: how lab files are read;
    ``per_sample``: also the per-sample actuation table; ``plot``: the PNG."""

    parameters: tuple[tuple[str, object], ...] = ()
    lab: ImportOptions = field(default_factory=ImportOptions)
    per_sample: bool = False
    plot: bool = True


@dataclass(frozen=True)
class Trial:
    """A walk ready for the estimator: its streams, truth (NO_TRUTH without), the body mass it states
    (None: none), and what the reading left out."""

    name: str
    format: str
    streams: SampleStreams
    truth: Truth
    body_mass: float | None
    wrong_frame: int = 0


def load_trial(path: Path, options: TrialOptions, name: str | None = None) -> Trial:
    """The walk in ``path`` (``.mcap``, ``.c3d``, ``.csv``); BagError or RecordingError if it cannot be."""
    name = name or path.name
    if path.suffix.lower() == ".mcap":
        from dualslip_ros.tools.trials.walk_bag import read_bag_walk

        frame = str(dict(options.parameters).get("world_frame", "odom"))
        bag = read_bag_walk(path, frame)
        mass = bag.metadata.get("body_mass_kg")
        return Trial(
            name, "mcap", bag.streams, bag.truth or NO_TRUTH, float(mass) if mass else None, bag.wrong_frame
        )
    walk = load_walk(path, options.lab)
    streams = SampleStreams(
        com_time=walk.com_time,
        com_position=walk.com_position,
        com_velocity=walk.com_velocity,
        left_time=walk.grf_time,
        left_force=walk.grf_left,
        right_time=walk.grf_time,
        right_force=walk.grf_right,
    )
    return Trial(name, walk.format, streams, NO_TRUTH, walk.body_mass)


def settings_for(trial: Trial, options: TrialOptions) -> NodeSettings:
    """The node's settings for ``trial``: defaults, the walk's body mass unless one is told, then what was
    told (ParameterError naming the range of a bad value)."""
    values: dict[str, object] = {spec.name: spec.default for spec in NODE_PARAMETERS}
    told = dict(options.parameters)
    if "body_mass" not in told and trial.body_mass is not None:
        values["body_mass"] = float(trial.body_mass)
    values.update(told)
    return settings_from(values)


_LIBRARIES: dict[str, StiffnessSet] = {}
_PRISTINE: dict[tuple[object, ...], IntentEstimator] = {}
_BUILT: Counter[tuple[object, ...]] = Counter()


def fresh_estimator(settings: NodeSettings) -> IntentEstimator:
    """A new estimator as the node builds it from ``settings``: the first one of a configuration built,
    later ones copied from a pristine one kept per process, of the configuration last seen twice (a copy
    of a fresh estimator is a fresh one)."""
    if settings.library not in _LIBRARIES:
        _LIBRARIES[settings.library] = load_stiffness_set(settings.library or None)
    libraries = _LIBRARIES[settings.library]
    config = estimator_config(settings)
    wearer = wearer_of(settings, libraries.primary_library)
    key = (settings.library, wearer, config)
    if key in _PRISTINE:
        return copy.deepcopy(_PRISTINE[key])
    _BUILT[key] += 1
    estimator = IntentEstimator(libraries, wearer, config)
    if _BUILT[key] > 1:  # a second trial of this configuration: keep a pristine one for the next ones
        _PRISTINE.clear()  # one kept (some 370 MB of template banks): a study's trials come by wearer
        _PRISTINE[key] = copy.deepcopy(estimator)
    return estimator


@dataclass(frozen=True)
class EstimatorRun:
    """What the estimator gave on a walk: every published estimate; per CoM sample its stamp and the
    actuation reference (None where withheld); the processing time (s)."""

    estimates: tuple[IntentEstimate, ...]
    stamps: np.ndarray
    references: tuple[ActuationReference | None, ...]
    seconds: float


def estimate_streams(estimator: IntentEstimator, streams: SampleStreams) -> EstimatorRun:
    """``streams`` through ``estimator`` (:func:`~dualslip_ros.estimator.feed.play`)."""
    start = time.perf_counter()
    estimates: list[IntentEstimate] = []
    stamps: list[float] = []
    refs: list[ActuationReference | None] = []
    for t, estimate, reference in play(estimator, streams):
        if estimate is not None:
            estimates.append(estimate)
        stamps.append(t)
        refs.append(reference)
    return EstimatorRun(tuple(estimates), np.array(stamps), tuple(refs), time.perf_counter() - start)


def step_time(streams: SampleStreams) -> float:
    """The median interval between touchdowns of either foot (s), as ``demo`` reads a bag's."""
    weight = float(np.mean(streams.left_force[:, 2])) + float(np.mean(streams.right_force[:, 2]))
    tds = np.sort(
        np.concatenate(
            [
                touchdown_times(streams.left_time, streams.left_force[:, 2], weight),
                touchdown_times(streams.right_time, streams.right_force[:, 2], weight),
            ]
        )
    )
    return float(np.median(np.diff(tds))) if tds.size > 2 else FIRST_STEP_GUESS_S


def step_rows(estimates: Sequence[IntentEstimate], truth: Truth, step: float) -> list[StepRow]:
    """Each estimate as the demo's row, against the truth half a step before its stamp (NaN without)."""
    rows = []
    for k, e in enumerate(estimates):
        cov = np.asarray(e.covariance, dtype=float)
        sample = IntentSample(
            float(e.stamp),
            float(e.speed),
            float(e.slope),
            math.sqrt(max(cov[0, 0], 0.0)),
            math.sqrt(max(cov[1, 1], 0.0)),
        )
        if truth.stamps.size:
            rows.append(estimate_row(k + 1, sample, truth, step))
        else:
            rows.append(StepRow(k + 1, sample, math.nan, math.nan, sample.stamp - step))
    return rows


def _g(x: float) -> str:
    return f"{x:.12g}"


STEP_COLUMNS = (
    "step,stamp_s,provisional,speed_mps,speed_sd_mps,slope_deg,slope_sd_deg,cov_speed_speed,cov_speed_slope,"
    "cov_slope_slope,confidence,in_library,steps,step_time_s,cadence_spm,reduced_chi2,template_speed_mps,"
    "template_slope_deg,stiffness,stiffness_sd,true_speed_mps,true_slope_deg,flags"
)


def steps_csv(estimates: Sequence[IntentEstimate], rows: Sequence[StepRow]) -> str:
    """The per-step table: one row per published estimate (module ``doc/your_walks.md`` lists the columns)."""
    lines = [STEP_COLUMNS]
    for e, r in zip(estimates, rows, strict=True):
        cov = np.asarray(e.covariance, dtype=float)
        cells = [
            str(r.step),
            f"{e.stamp:.9f}",
            str(int(e.provisional)),
            _g(e.speed),
            _g(r.estimate.speed_std),
            _g(math.degrees(e.slope)),
            _g(math.degrees(r.estimate.slope_std)),
            _g(cov[0, 0]),
            _g(cov[0, 1]),
            _g(cov[1, 1]),
            _g(e.confidence),
            str(int(e.in_library)),
            str(e.steps),
            _g(e.step_time),
            _g(e.cadence),
            _g(e.reduced_chi2),
            _g(e.template_speed),
            _g(math.degrees(e.template_slope)),
            _g(e.stiffness),
            _g(e.stiffness_sd),
            _g(r.true_speed),
            _g(math.degrees(r.true_slope)),
            " ".join(e.flags),
        ]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


SAMPLE_COLUMNS = (
    "stamp_s,actuation,phase,left_free_length_m,left_rate_mps,left_axial_force_n,left_stance,"
    "right_free_length_m,right_rate_mps,right_axial_force_n,right_stance"
)


def samples_csv(run: EstimatorRun) -> str:
    """The per-sample table: every CoM sample's actuation reference (empty cells where withheld)."""
    lines = [SAMPLE_COLUMNS]
    for t, ref in zip(run.stamps.tolist(), run.references):
        if ref is None:
            lines.append(f"{t:.9f},0" + "," * 9)
            continue
        cells = [f"{t:.9f}", "1", _g(ref.phase)]
        for leg in (ref.left, ref.right):
            cells += [
                _g(leg.free_length),
                _g(leg.free_length_rate),
                _g(leg.axial_force),
                str(int(leg.in_stance)),
            ]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class TrialResult:
    """One trial's outcome: its summary row (:data:`SUMMARY_COLUMNS`) and, when it ran, its tables and
    PNG; ``timing`` (s): reading, the estimator's set-up (built or copied), its run, outputs."""

    name: str
    summary: dict[str, str]
    steps_csv: str = ""
    samples_csv: str | None = None
    png: bytes | None = None
    timing: dict[str, float] = field(default_factory=dict)


SUMMARY_COLUMNS = (
    "trial",
    "format",
    "status",
    "duration_s",
    "body_mass_kg",
    "steps",
    "provisional",
    "speed_mean_mps",
    "speed_sd_mps",
    "slope_mean_deg",
    "slope_sd_deg",
    "flags",
    "actuation_share",
    "rmse_speed_mps",
    "rmse_slope_deg",
    "error",
)


def summary_row(
    trial: Trial, settings: NodeSettings, run: EstimatorRun, rows: Sequence[StepRow]
) -> dict[str, str]:
    """The study table's row of a trial that ran: means and sds of the whole steps' estimates from the
    SETTLE_ESTIMATES-th on, the flags' counts over every estimate, the share of CoM samples from the 4th
    whole step on that had an actuation, and with truth the demo's RMSE (from the SETTLE_ESTIMATES-th)."""
    whole = [e for e in run.estimates if not e.provisional]
    late = whole[SETTLE_ESTIMATES - 1 :]
    speeds = np.array([e.speed for e in late])
    slopes = np.degrees([e.slope for e in late])
    flags = Counter(f for e in run.estimates for f in e.flags)
    after = whole[3].stamp if len(whole) > 3 else math.inf
    served = [ref is not None for t, ref in zip(run.stamps.tolist(), run.references) if t >= after]
    nan = math.nan
    summary = summarise([r for r, e in zip(rows, run.estimates) if not e.provisional], trial.truth)
    return {
        "trial": trial.name,
        "format": trial.format,
        "status": "ok",
        "duration_s": f"{trial.streams.duration:.3f}",
        "body_mass_kg": f"{settings.body_mass:.2f}",
        "steps": str(len(whole)),
        "provisional": str(len(run.estimates) - len(whole)),
        "speed_mean_mps": _f(float(speeds.mean()) if speeds.size else nan),
        "speed_sd_mps": _f(float(speeds.std(ddof=1)) if speeds.size > 1 else nan),
        "slope_mean_deg": _f(float(slopes.mean()) if slopes.size else nan),
        "slope_sd_deg": _f(float(slopes.std(ddof=1)) if slopes.size > 1 else nan),
        "flags": " ".join(f"{k}:{v}" for k, v in sorted(flags.items())),
        "actuation_share": _f(float(np.mean(served)) if served else nan),
        "rmse_speed_mps": _f(summary.rmse_speed if trial.truth.stamps.size else nan),
        "rmse_slope_deg": _f(summary.rmse_slope_deg if trial.truth.stamps.size else nan),
        "error": "",
    }


def _f(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6f}"


def failed_row(name: str, suffix: str, exc: BaseException) -> dict[str, str]:
    """The study table's row of a trial that could not run: its error in one line."""
    row = dict.fromkeys(SUMMARY_COLUMNS, "")
    row.update(
        trial=name, format=suffix.lstrip(".").lower(), status="error", error=user_message("estimate", exc)
    )
    return row


def run_trial(name: str, data: bytes, suffix: str, options: TrialOptions) -> TrialResult:
    """The trial ``name`` whose file's bytes are ``data`` (module docstring). A trial that cannot be read
    or estimated returns its error in the summary row instead of raising."""
    try:
        with tempfile.TemporaryDirectory(prefix="estimate-") as tmp:
            path = Path(tmp) / f"walk{suffix}"
            path.write_bytes(data)
            start = time.perf_counter()
            trial = load_trial(path, options, name)
            read = time.perf_counter() - start
        settings = settings_for(trial, options)
        start = time.perf_counter()
        estimator = fresh_estimator(settings)
        setup = time.perf_counter() - start
        run = estimate_streams(estimator, trial.streams)
        start = time.perf_counter()
        rows = step_rows(run.estimates, trial.truth, step_time(trial.streams))
        summary = summary_row(trial, settings, run, rows)
        png = _png(rows, trial.truth, name) if options.plot else None
        result = TrialResult(
            name,
            summary,
            steps_csv(run.estimates, rows),
            samples_csv(run) if options.per_sample else None,
            png,
            {
                "read_s": read,
                "setup_s": setup,
                "estimator_s": run.seconds,
                "outputs_s": time.perf_counter() - start,
            },
        )
    except (DualSlipError, OSError) as exc:
        return TrialResult(name, failed_row(name, suffix, exc))
    except Exception as exc:  # noqa: BLE001 - one trial's failure is its row's error; the study goes on
        return TrialResult(name, failed_row(name, suffix, DualSlipError(f"{type(exc).__name__}: {exc}")))
    return result


def _png(rows: Sequence[StepRow], truth: Truth, title: str) -> bytes:
    from dualslip_ros.tools.demo_summary import plot

    with tempfile.TemporaryDirectory(prefix="estimate-") as tmp:
        path = plot(rows, truth, Path(tmp) / "plot.png", title)
        return path.read_bytes()
