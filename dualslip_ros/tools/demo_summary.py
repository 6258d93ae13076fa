"""The demo's analysis and output: intent messages back to speed and slope, errors against truth, table, plot.

The speed ``v`` and slope ``theta`` come back from the intent twist ``(vx, vz) = v (cos theta, sin theta)``
as ``v = hypot(vx, vz)``, ``theta = atan2(vz, |vx|)``
(:func:`~dualslip_ros.model.ground_frame.speed_and_slope`), and their covariance as ``J^-1 B J^-T`` from the
twist's (x, z) covariance block ``B`` with ``J = [[cos theta, -v sin theta], [sin theta, v cos theta]]``
(the inverse of :func:`dualslip_ros.node.conversions.intent_covariance`). The truth of an estimate is the
bag's ``/truth/intent`` midway between this estimate's stamp and the previous one's (an estimate is
published when a step completes and describes that step). No ROS here but the bag reader:
:mod:`dualslip_ros.tools.demo` runs the processes and listens.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dualslip_ros.errors import BagError
from dualslip_ros.model.ground_frame import speed_and_slope
from dualslip_ros.tools.accuracy.kinematic_baseline import stride_velocities, touchdown_times

TRUTH_TOPIC = "/truth/intent"
SETTLE_ESTIMATES = 3  # RMSE and coverage from the third estimate on
FIRST_STEP_GUESS_S = 0.5  # s: the first estimate has no predecessor; a step of a walk lasts about this
FOLLOW_SLOPE_DEG = 1.0  # a change is followed once the error stays below these (the end-to-end test's too)
FOLLOW_SPEED = 0.05


# ------------------------------------------------------------------------------------------ maths
@dataclass(frozen=True)
class IntentSample:
    """One ``intent`` message as speed (m/s along the ground) and slope (rad) with standard deviations."""

    stamp: float
    speed: float
    slope: float
    speed_std: float
    slope_std: float


def intent_from_twist(stamp: float, vx: float, vz: float, covariance: Sequence[float]) -> IntentSample:
    """Invert ``(vx, vz) = v (cos theta, sin theta)`` and propagate the (x, z) covariance block back
    (module docstring): ``C = J^-1 B J^-T``, ``J^-1 = [[cos, sin], [-sin / v, cos / v]]``."""
    speed, slope = speed_and_slope(vx, vz)
    cov = np.asarray(covariance, dtype=np.float64).reshape(6, 6)
    block = cov[np.ix_((0, 2), (0, 2))]
    c, s = math.cos(slope), math.sin(slope)
    inv = np.array([[c, s], [-s / speed, c / speed]]) if speed > 0.0 else np.full((2, 2), np.nan)
    back = inv @ block @ inv.T
    return IntentSample(
        stamp, speed, slope, math.sqrt(max(float(back[0, 0]), 0.0)), math.sqrt(max(float(back[1, 1]), 0.0))
    )


@dataclass(frozen=True)
class Truth:
    """The bag's ground truth as a piecewise-constant signal (each value holds until the next sample)."""

    stamps: np.ndarray  # s, increasing
    speed: np.ndarray  # m/s
    slope: np.ndarray  # rad

    def at(self, stamp: float) -> tuple[float, float]:
        """(speed, slope) of the latest truth sample at or before ``stamp`` (the first one before it)."""
        i = max(int(np.searchsorted(self.stamps, stamp, side="right")) - 1, 0)
        return float(self.speed[i]), float(self.slope[i])

    def change_times(self) -> np.ndarray:
        """Stamps at which the true speed or slope changes."""
        changed = (np.abs(np.diff(self.speed)) > 1e-9) | (np.abs(np.diff(self.slope)) > 1e-9)
        return self.stamps[1:][changed]


def load_truth(path: Path) -> Truth:
    """``/truth/intent`` of a bag (speed = norm, slope = atan2(z, x)); BagError if it has none."""
    from dualslip_ros.bags.rosbag_io import (
        read_bag,  # rclpy's CDR: imported with the ROS side, not at module import
    )

    rows = []
    for item in read_bag(path, [TRUTH_TOPIC]):
        stamp = item.msg.header.stamp
        lin = item.msg.twist.twist.linear
        rows.append((stamp.sec + stamp.nanosec * 1e-9, *speed_and_slope(lin.x, lin.z)))
    if not rows:
        raise BagError(
            f"{path} has no {TRUTH_TOPIC}: the demo needs a synthesised walk with its ground truth"
        )
    rows.sort()
    data = np.array(rows)
    return Truth(data[:, 0], data[:, 1], data[:, 2])


def bag_step_time(path: Path) -> float:
    """The median interval between the bag's touchdowns (either foot, from ``/grf/*`` as the kinematic
    baseline detects them): the walk's step time (s); FIRST_STEP_GUESS_S without two touchdowns."""
    from dualslip_ros.bags.rosbag_io import read_bag  # rclpy's CDR, as in load_truth

    grf: dict[str, list[tuple[float, float]]] = {"left": [], "right": []}
    for item in read_bag(path, ["/grf/left", "/grf/right"]):
        stamp = item.msg.header.stamp.sec + item.msg.header.stamp.nanosec * 1e-9
        grf[item.topic.rsplit("/", 1)[1]].append((stamp, item.msg.wrench.force.z))
    if not all(grf.values()):
        return FIRST_STEP_GUESS_S
    feet = {side: np.array(sorted(rows)) for side, rows in grf.items()}
    weight = sum(float(np.mean(f[:, 1])) for f in feet.values())
    tds = np.sort([t for f in feet.values() for t in touchdown_times(f[:, 0], f[:, 1], weight)])
    return float(np.median(np.diff(tds))) if tds.size > 2 else FIRST_STEP_GUESS_S


def estimate_row(n: int, sample: IntentSample, truth: Truth, step_time: float) -> StepRow:
    """The ``n``-th estimate against the truth of the step it measured, half a step time before its stamp:
    the estimate about a step comes at the touchdown that ends its second single support, 0.3-0.4 of a
    step after the step (mid-stance to mid-stance) ended, and a provisional one 0.04-0.14 of a step after it
    (doc/estimator.md, section 5); the step measured is taken to start a step time before the stamp."""
    speed, slope = truth.at(sample.stamp - 0.5 * step_time)
    return StepRow(n, sample, speed, slope, sample.stamp - step_time)


def kinematic_baseline_rows(path: Path, truth: Truth) -> list[StepRow]:
    """The model-free baseline on the bag's own ``/com`` and ``/grf/*`` (the mean CoM velocity of each
    stride, :mod:`dualslip_ros.tools.accuracy.kinematic_baseline`), as rows against the truth at mid-stride.

    The walker's weight for the touchdown threshold is the time mean of both feet's vertical force, which
    in steady walking is ``m g`` whatever the slope; no parameter of the node or the library is used."""
    from dualslip_ros.bags.rosbag_io import read_bag  # rclpy's CDR, as in load_truth

    com: list[tuple[float, float, float, float]] = []
    grf: dict[str, list[tuple[float, float]]] = {"left": [], "right": []}
    for item in read_bag(path, ["/com", "/grf/left", "/grf/right"]):
        stamp = item.msg.header.stamp.sec + item.msg.header.stamp.nanosec * 1e-9
        if item.topic == "/com":
            v = item.msg.twist.twist.linear
            com.append((stamp, v.x, v.y, v.z))
        else:
            grf[item.topic.rsplit("/", 1)[1]].append((stamp, item.msg.wrench.force.z))
    if not com or not all(grf.values()):
        return []
    com_arr = np.array(sorted(com))
    feet = {side: np.array(sorted(rows)) for side, rows in grf.items()}
    weight = sum(float(np.mean(f[:, 1])) for f in feet.values())
    touchdowns = sorted(
        (t, side) for side, f in feet.items() for t in touchdown_times(f[:, 0], f[:, 1], weight)
    )
    rows: list[StepRow] = []
    for k, stride in enumerate(stride_velocities(com_arr[:, 0], com_arr[:, 1:], touchdowns)):
        start = rows[-1].estimate.stamp if rows else stride.stamp - 2 * FIRST_STEP_GUESS_S
        speed, slope = truth.at(0.5 * (start + stride.stamp))
        sample = IntentSample(stride.stamp, stride.speed, stride.slope, math.nan, math.nan)
        rows.append(StepRow(k + 1, sample, speed, slope, start))
    return rows


def format_baseline(rows: Sequence[StepRow], settle: int = SETTLE_ESTIMATES) -> str:
    """One line: the baseline's RMSE from its ``settle``-th stride on, as the estimator's is counted."""
    late = list(rows[settle - 1 :])
    if not late:
        return "kinematic baseline: too few strides in the bag"
    return (
        f"kinematic baseline (mean CoM velocity of each stride, same walk) from stride {settle} on "
        f"({len(late)} strides): speed {_rms([r.speed_error for r in late]):.4f} m/s, "
        f"slope {math.degrees(_rms([r.slope_error for r in late])):.3f} deg"
    )


@dataclass(frozen=True)
class StepRow:
    """One row of the table: the n-th estimate against the truth of the step it measured."""

    step: int
    estimate: IntentSample
    true_speed: float
    true_slope: float
    window_start: float  # s: the previous estimate's stamp (the step measured lies in between)

    @property
    def speed_error(self) -> float:
        return self.estimate.speed - self.true_speed

    @property
    def slope_error(self) -> float:
        return self.estimate.slope - self.true_slope


@dataclass(frozen=True)
class Summary:
    """Accuracy of the estimates from the ``settle``-th on (errors in m/s and deg)."""

    estimates: int
    settled: int
    rmse_speed: float
    rmse_slope_deg: float
    coverage_speed: float  # share of settled estimates with |error| <= 2 sigma
    coverage_slope: float
    follow_steps: tuple[int | None, ...]  # per change of truth: estimates until the error stays small
    straddling: int  # settled estimates that are the first after a change of truth (their step straddles it)
    rmse_speed_steady: float  # the same without those
    rmse_slope_steady_deg: float


def summarise(rows: Sequence[StepRow], truth: Truth, settle: int = SETTLE_ESTIMATES) -> Summary:
    """RMSE and 2-sigma coverage over ``rows[settle - 1:]``, and for each change of the truth the number
    of estimates after it until the error stays within FOLLOW_SLOPE_DEG and FOLLOW_SPEED (None: never)."""
    late = list(rows[settle - 1 :])
    firsts = {r.step for r in rows for t in truth.change_times() if r.window_start < t <= r.estimate.stamp}
    steady = [r for r in late if r.step not in firsts]
    dv = np.array([r.speed_error for r in late])
    dth = np.array([r.slope_error for r in late])
    sv = np.array([r.estimate.speed_std for r in late])
    sth = np.array([r.estimate.slope_std for r in late])
    nan = math.nan
    follow: list[int | None] = []
    for t_change in truth.change_times():
        after = [r for r in rows if r.estimate.stamp > t_change]
        good = [
            abs(r.speed_error) < FOLLOW_SPEED and abs(math.degrees(r.slope_error)) < FOLLOW_SLOPE_DEG
            for r in after
        ]
        bad = [k for k, ok in enumerate(good) if not ok]
        follow.append(
            None if not after or (bad and bad[-1] == len(after) - 1) else (bad[-1] + 2 if bad else 1)
        )
    return Summary(
        estimates=len(rows),
        settled=len(late),
        rmse_speed=float(np.sqrt(np.mean(dv**2))) if late else nan,
        rmse_slope_deg=math.degrees(float(np.sqrt(np.mean(dth**2)))) if late else nan,
        coverage_speed=float(np.mean(np.abs(dv) <= 2.0 * sv)) if late else nan,
        coverage_slope=float(np.mean(np.abs(dth) <= 2.0 * sth)) if late else nan,
        follow_steps=tuple(follow),
        straddling=len(late) - len(steady),
        rmse_speed_steady=_rms([r.speed_error for r in steady]),
        rmse_slope_steady_deg=math.degrees(_rms([r.slope_error for r in steady])),
    )


def _rms(values: Sequence[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else math.nan


@dataclass(frozen=True)
class Processing:
    """The node's callback cost and intent latency as its diagnostics report them (None where not
    reported)."""

    mean_us: float | None
    max_us: float | None
    callbacks: int
    intent_max_ms: float | None = None


def processing_from(diagnostics: Sequence[dict[str, str]]) -> Processing:
    """Combine the per-period ``callback mean/max [us]``, ``callbacks in period`` and ``intent latency max
    [ms]`` values."""
    total = weight = 0.0
    worst: float | None = None
    intent: float | None = None
    count = 0
    for values in diagnostics:
        try:
            n = int(values.get("callbacks in period", "0"))
            mean = float(values.get("callback mean [us]", "nan"))
            peak = float(values.get("callback max [us]", "nan"))
            late = float(values.get("intent latency max [ms]", "nan"))
        except ValueError:
            continue
        if math.isfinite(late):
            intent = late if intent is None else max(intent, late)
        if n > 0 and math.isfinite(mean):
            total += mean * n
            weight += n
            count += n
        if math.isfinite(peak):
            worst = peak if worst is None else max(worst, peak)
    return Processing(total / weight if weight else None, worst, count, intent)


# ------------------------------------------------------------------------------------------ output
HEADER = (
    f"{'step':>4} {'time [s]':>9} | {'v true':>7} {'v est':>7} {'±2σ':>6} [m/s] | "
    f"{'θ true':>7} {'θ est':>7} {'±2σ':>6} [deg]"
)


def format_row(row: StepRow) -> str:
    e = row.estimate
    return (
        f"{row.step:>4} {e.stamp:>9.3f} | "
        f"{row.true_speed:>7.3f} {e.speed:>7.3f} {2 * e.speed_std:>6.3f}       | "
        f"{math.degrees(row.true_slope):>7.2f} {math.degrees(e.slope):>7.2f} "
        f"{math.degrees(2 * e.slope_std):>6.2f}"
    )


def format_summary(
    summary: Summary, truth: Truth, processing: Processing, actuation_messages: int
) -> list[str]:
    def pct(x: float) -> str:
        return f"{100 * x:.0f} %" if math.isfinite(x) else "n/a"

    lines = [
        f"estimates: {summary.estimates}; actuation messages: {actuation_messages}",
        (
            f"RMSE from estimate {SETTLE_ESTIMATES} on ({summary.settled} estimates): "
            f"speed {summary.rmse_speed:.4f} m/s, slope {summary.rmse_slope_deg:.3f} deg"
        ),
        (
            f"  without the {summary.straddling} estimate(s) whose step straddles a change of truth: speed "
            f"{summary.rmse_speed_steady:.4f} m/s, slope {summary.rmse_slope_steady_deg:.3f} deg"
        ),
        (
            f"2-sigma coverage (from estimate {SETTLE_ESTIMATES} on): speed {pct(summary.coverage_speed)}, "
            f"slope {pct(summary.coverage_slope)}"
        ),
    ]
    changes = list(zip(truth.change_times(), summary.follow_steps, strict=True))
    if len(changes) > 3:  # a ramp: the truth changes every step; only its end says something
        lines.append(f"{len(changes)} changes of truth (a ramp); the last one:")
        changes = changes[-1:]
    for t_change, steps in changes:
        to = truth.at(float(t_change))
        text = "not followed" if steps is None else f"followed within {steps} estimate(s)"
        lines.append(
            f"change of truth at {t_change:.3f} s (to {to[0]:.3f} m/s, {math.degrees(to[1]):.2f} deg): "
            f"{text} "
            f"(error < {FOLLOW_SLOPE_DEG:g} deg and {FOLLOW_SPEED:g} m/s)"
        )
    if processing.mean_us is None and processing.max_us is None:
        lines.append("node processing: no diagnostics received")
    else:
        lines.append(
            f"node processing (diagnostics): callback mean {processing.mean_us or math.nan:.0f} us, "
            f"max {processing.max_us or math.nan:.0f} us over {processing.callbacks} callbacks; intent at "
            f"most {processing.intent_max_ms or math.nan:.1f} ms after its step's last sample (the match "
            "runs in the node's step process)"
        )
    return lines


def plot(rows: Sequence[StepRow], truth: Truth, path: Path, title: str) -> Path:
    """Speed and slope (deg) against time: the estimate with its 2-sigma band, and the truth (where
    ``truth`` has samples)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r.estimate.stamp for r in rows])
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6), constrained_layout=True)
    panels = (
        ("speed [m/s]", truth.speed, [r.estimate.speed for r in rows], [r.estimate.speed_std for r in rows]),
        (
            "slope [deg]",
            np.degrees(truth.slope),
            [math.degrees(r.estimate.slope) for r in rows],
            [math.degrees(r.estimate.slope_std) for r in rows],
        ),
    )
    for ax, (label, true, est, std) in zip(axes, panels, strict=True):
        est_a, std_a = np.array(est), np.array(std)
        if truth.stamps.size:  # a walk without ground truth (a recorded one) shows the estimate alone
            ax.plot(truth.stamps, true, color="black", drawstyle="steps-post", label="truth")
        if len(rows):
            ax.fill_between(
                t,
                est_a - 2 * std_a,
                est_a + 2 * std_a,
                step="post",
                alpha=0.3,
                color="tab:blue",
                label="estimate ± 2σ",
            )
            ax.plot(t, est_a, "o", color="tab:blue", drawstyle="steps-post", linestyle="-", label="estimate")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[0].set_title(title)
    axes[1].set_xlabel("bag time [s]")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_csv(rows: Sequence[StepRow], path: Path) -> Path:
    lines = [
        "step,stamp_s,true_speed_mps,est_speed_mps,speed_std_mps,true_slope_deg,est_slope_deg,slope_std_deg"
    ]
    for r in rows:
        e = r.estimate
        lines.append(
            f"{r.step},{e.stamp:.6f},{r.true_speed:.6f},{e.speed:.6f},{e.speed_std:.6f},"
            f"{math.degrees(r.true_slope):.6f},{math.degrees(e.slope):.6f},{math.degrees(e.slope_std):.6f}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
