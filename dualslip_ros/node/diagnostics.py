"""The content of the node's ``diagnostics`` status: a pure function of what the node counted.

:func:`diagnostics_content` turns a :class:`DiagnosticsInput` (the estimator's status and estimate, the
streams' health and the node's counters) into ``(level, message, key/values)``; the node only builds the
message and publishes it. Levels (doc/node.md): ERROR for a stale input or an internal error in the period
(actuation withheld), WARN for anything that is not "locked, estimating", else OK.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from dualslip_ros.estimator.config import stiffness_message
from dualslip_ros.estimator.config import stiffness_mismatch as estimator_stiffness_mismatch
from dualslip_ros.estimator.intent_estimator import EstimatorStatus, IntentEstimate
from dualslip_ros.library.gait_library import GaitLibrary

OK, WARN, ERROR = b"\x00", b"\x01", b"\x02"
"""``diagnostic_msgs/DiagnosticStatus`` levels (its byte constants OK, WARN, ERROR)."""


@dataclass(frozen=True)
class DiagnosticsInput:
    """Everything one diagnostics message reports.

    ``counters`` are the node's totals since start (``wrong_frame``, ``dropped_actuation``,
    ``internal_errors``); ``recent`` the same counters since the previous message. ``callback_ns`` is
    ``(sum, max, count)`` of the input callbacks' durations over the period, ``intent_ns`` the same of the
    intents' latencies (callback entry of the sample that completed the step to the intent's publish; the
    step is matched on the estimator's worker meanwhile).
    """

    status: EstimatorStatus
    estimate: IntentEstimate | None
    stale: Sequence[str]
    waiting: Sequence[str]
    received: Sequence[int]
    counters: Mapping[str, int]
    recent: Mapping[str, int]
    callback_ns: tuple[int, int, int]
    library: str
    frame: str
    stiffness_tolerance: float
    intent_ns: tuple[int, int, int] = (0, 0, 0)


def stiffness_mismatch(status: EstimatorStatus, tolerance: float) -> bool:
    """:func:`~dualslip_ros.estimator.config.stiffness_mismatch` on the estimator's status (a library of one
    stiffness: the told one against it; with stiffness slices the estimate is checked instead)."""
    if status.stiffness_fitted:
        return False
    return estimator_stiffness_mismatch(
        status.dimensionless_stiffness, status.library_dimensionless_stiffness, tolerance
    )


def stiffness_text(status: EstimatorStatus) -> str:
    """The warning for :func:`stiffness_mismatch` (start log and diagnostics)."""
    return stiffness_message(status.dimensionless_stiffness, status.library_dimensionless_stiffness)


def stiffness_setup_text(status: EstimatorStatus, told: bool, prior_sd: float) -> str:
    """How the wearer's stiffness is had, for the start log: fitted within the slices' range (with the told
    one as a prior), or a single library's."""
    k_w, k_l = status.dimensionless_stiffness, status.library_dimensionless_stiffness
    if not status.stiffness_fitted:
        return f"k L/(m g) = {k_w:.3g} (library {k_l:.3g})"
    lo, hi = status.stiffness_range
    text = f"k L/(m g) estimated from the steps within the library's {lo:.3g}-{hi:.3g}"
    return text + (f" (prior {k_w:.3g}, sd {100 * prior_sd:.0f} %)" if told else "")


def wearer_library_command(
    library: GaitLibrary, body_mass: float, leg_stiffness: float, leg_length: float
) -> str:
    """The ``build_library`` command that builds ``library``'s grid for this wearer's own model (the
    answer to a stiffness mismatch), and how the node loads it."""
    speeds, slopes = library.speeds, np.degrees(library.slopes)

    def span(values: np.ndarray) -> str:
        step = float(np.min(np.diff(values))) if values.size > 1 else 0.0
        return f"{values[0]:g}:{values[-1]:g}:{step:.4g}" if step else f"{values[0]:g}:{values[0]:g}:1"

    return (
        "build a library for this wearer with "
        f"`build_library --speeds {span(speeds)} --slopes {span(slopes)} --mass {body_mass:g} "
        f"--stiffness {leg_stiffness:g} --leg-length {leg_length:g} --jobs 2 "
        "--output FILE.npz` and start the node with `-p library:=FILE.npz`"
    )


def diagnostics_content(d: DiagnosticsInput) -> tuple[bytes, str, list[tuple[str, str]]]:
    """Level, summary and key/values of the node's state (module docstring for the levels)."""
    status, estimate, recent = d.status, d.estimate, d.recent
    errors: list[str] = []
    warns: list[str] = []
    if d.stale:
        errors.append(f"stale input {', '.join(d.stale)}: actuation withheld")
    if recent["internal_errors"]:
        errors.append(f"{recent['internal_errors']} samples dropped by internal errors (see log)")
    if d.waiting:
        warns.append(f"waiting for {', '.join(d.waiting)}")
    if status.state != "locked" and not d.stale:
        warns.append(f"estimator {status.state}, actuation not yet published")
    if recent["wrong_frame"]:
        warns.append(f"{recent['wrong_frame']} samples rejected: frame_id must be '{d.frame}'")
    if recent["dropped_actuation"]:
        warns.append(
            f"{recent['dropped_actuation']} actuation references dropped (non-finite or out of range)"
        )
    if stiffness_mismatch(status, d.stiffness_tolerance):
        warns.append(stiffness_text(status))
    if estimate is not None and "stiffness_outside_library" in estimate.flags:
        lo, hi = status.stiffness_range
        warns.append(
            f"estimated leg stiffness k L/(m g) = {_fmt(estimate.stiffness, 1)} lies outside the library's "
            f"{lo:.1f}-{hi:.1f}: its gaits may not be the wearer's"
        )
    if estimate is not None and not estimate.in_library:
        warns.append(f"walk outside the library ({', '.join(estimate.flags) or 'clamped'})")
    elif estimate is not None and "unlike_library" in estimate.flags:
        warns.append(
            f"walk unlike the library's gaits (reduced chi2 {_fmt(estimate.reduced_chi2, 1)}): "
            "actuation follows the fused estimate"
        )
    if errors:
        level, message = ERROR, "; ".join(errors + warns)
    elif warns:
        level, message = WARN, "; ".join(warns)
    else:
        level, message = OK, "locked, estimating"
    cb_sum, cb_max, n = d.callback_ns
    in_sum, in_max, n_in = d.intent_ns
    values = [
        ("state", status.state),
        ("speed [m/s]", _fmt(estimate.speed if estimate else math.nan, 3)),
        ("slope [deg]", _fmt(math.degrees(estimate.slope) if estimate else math.nan, 2)),
        ("speed std [m/s]", _fmt(_std(estimate, 0), 3)),
        ("slope std [deg]", _fmt(math.degrees(_std(estimate, 1)), 2)),
        ("confidence", _fmt(estimate.confidence if estimate else math.nan, 2)),
        ("in library", str(bool(estimate.in_library)) if estimate else "n/a"),
        ("flags", ", ".join(estimate.flags) if estimate else ""),
        ("provisional", str(bool(estimate.provisional)) if estimate else "n/a"),
        ("cadence [steps/min]", _fmt(estimate.cadence if estimate else math.nan, 1)),
        ("step time [s]", _fmt(estimate.step_time if estimate else math.nan, 3)),
        ("reduced chi2", _fmt(estimate.reduced_chi2 if estimate else math.nan, 1)),
        ("template speed [m/s]", _fmt(estimate.template_speed if estimate else math.nan, 3)),
        ("template slope [deg]", _fmt(math.degrees(estimate.template_slope) if estimate else math.nan, 2)),
        ("CoM velocity bias (vertical [m/s], horizontal scale)", _bias(estimate)),
        ("template error sd (speed [m/s], slope [deg])", _template_error(estimate)),
        ("CoM scale vs GRF impulse (scale, z, identified)", _scale(estimate)),
        ("steps seen", str(status.steps_seen)),
        ("estimator resets", str(status.resets)),
        ("library", d.library),
        ("samples received (com, grf/left, grf/right)", ", ".join(str(c) for c in d.received)),
        ("rejected samples", str(status.rejected_samples)),
        ("rejected wrong frame", str(d.counters["wrong_frame"])),
        ("dropped actuation", str(d.counters["dropped_actuation"])),
        ("internal errors", str(d.counters["internal_errors"])),
        ("stale streams", ", ".join(d.stale)),
        ("callback mean [us]", _fmt(cb_sum / n / 1e3 if n else math.nan, 1)),
        ("callback max [us]", _fmt(cb_max / 1e3 if n else math.nan, 1)),
        ("callbacks in period", str(n)),
        ("intent latency mean [ms]", _fmt(in_sum / n_in / 1e6 if n_in else math.nan, 2)),
        ("intent latency max [ms]", _fmt(in_max / 1e6 if n_in else math.nan, 2)),
        ("dimensionless stiffness (wearer)", _fmt(status.dimensionless_stiffness, 3)),
        ("dimensionless stiffness sd (estimated)", _fmt(status.stiffness_sd, 3)),
        ("dimensionless stiffness (library)", _stiffness_range(status)),
        ("world frame", d.frame),
        ("last problem", status.last_problem),
    ]
    return level, message, values


def _stiffness_range(status: EstimatorStatus) -> str:
    if status.stiffness_fitted:
        lo, hi = status.stiffness_range
        return f"{lo:.3g}-{hi:.3g}"
    return _fmt(status.library_dimensionless_stiffness, 3)


def _bias(estimate: IntentEstimate | None) -> str:
    if estimate is None:
        return "n/a"
    vertical, scale = estimate.velocity_bias
    return f"{_fmt(vertical, 4)}, {_fmt(scale, 4)}"


def _template_error(estimate: IntentEstimate | None) -> str:
    if estimate is None:
        return "n/a"
    speed, slope = estimate.template_error
    return f"{_fmt(speed, 4)}, {_fmt(math.degrees(slope), 3)}"


def _scale(estimate: IntentEstimate | None) -> str:
    if estimate is None:
        return "n/a"
    scale, z, identified = estimate.scale_evidence
    return f"{_fmt(scale, 4)}, {_fmt(z, 1)}, {'yes' if identified else 'no'}"


def _std(estimate: IntentEstimate | None, index: int) -> float:
    if estimate is None:
        return math.nan
    return math.sqrt(max(float(estimate.covariance[index][index]), 0.0))


def _fmt(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "n/a"
