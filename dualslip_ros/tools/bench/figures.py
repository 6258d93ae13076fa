"""The benchmark's statistics, its targets and its tables (plain numpy, no ROS).

Every benchmark returns a flat ``{name_with_unit: value}`` dict (NaN where nothing was measured);
:func:`format_table` prints one, :func:`format_targets` states each target with the run's value.
"""

from __future__ import annotations

import math
import os
import pathlib
from dataclasses import dataclass

import numpy as np


# ------------------------------------------------------------------------------------------------ statistics
def summary(values: np.ndarray | list[float]) -> tuple[float, float, float]:
    """(mean, 99th percentile, max) of ``values``; NaNs when there are none."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    return float(a.mean()), float(np.percentile(a, 99.0)), float(a.max())


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` and its live child processes so far (s), from
    /proc/<pid>/stat (fields 14, 15): the node's step process counts as the node's."""
    total = 0
    for p in (pid, *_children(pid)):
        try:
            fields = pathlib.Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # ended meanwhile
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in pathlib.Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def cpu_share(samples: list[tuple[int, float]], start_ns: int, end_ns: int) -> float:
    """CPU share (fraction of one core) between the first and last (wall ns, cpu s) samples in the window."""
    inside = [s for s in samples if start_ns <= s[0] <= end_ns]
    if len(inside) < 2 or inside[-1][0] == inside[0][0]:
        return math.nan
    return (inside[-1][1] - inside[0][1]) / ((inside[-1][0] - inside[0][0]) * 1e-9)


def latencies_ms(
    stamp_ns: np.ndarray, recv_ns: np.ndarray, fed_stamp_ns: np.ndarray, fed_pub_ns: np.ndarray
) -> np.ndarray:
    """Receive time minus the publish time of the fed sample with the same stamp (ms); unknown stamps go."""
    if stamp_ns.size == 0 or fed_stamp_ns.size == 0:
        return np.zeros(0)
    idx = np.clip(np.searchsorted(fed_stamp_ns, stamp_ns), 0, fed_stamp_ns.size - 1)
    known = fed_stamp_ns[idx] == stamp_ns
    return (recv_ns[known] - fed_pub_ns[idx[known]]) * 1e-6


# ------------------------------------------------------------------------------------------------ targets
@dataclass(frozen=True)
class Target:
    """One performance target of the package, checked on a run's numbers."""

    name: str
    key: str
    limit: float
    unit: str
    at_most: bool = True  # met when value <= limit (else value >= limit)

    def met(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        return value <= self.limit if self.at_most else value >= self.limit


TARGETS = (
    Target("library load", "library_load_s", 0.5, "s"),
    Target("node CPU at 3 x 1 kHz", "node_cpu_share_pct", 20.0, "% of one core"),
    Target("no lost input samples", "node_lost_samples", 0.0, "samples"),
    Target("no queue growth: actuation lag, last minus first tenth", "actuation_lag_growth_ms", 1.0, "ms"),
    Target("no queue growth: backlog after the last sample", "final_stamp_gap_ms", 2.0, "ms"),
    Target(
        "intent within 5 ms, node side (callback entry to publish), max",
        "intent_node_latency_max_ms",
        5.0,
        "ms",
    ),
    Target("intent within 5 ms, end to end (incl. DDS both ways), p99", "intent_latency_p99_ms", 5.0, "ms"),
    Target("intent within 5 ms, end to end (incl. DDS both ways), max", "intent_latency_max_ms", 5.0, "ms"),
    Target("per-sample callback p99 (in process, real time)", "node_callback_p99_us", 200.0, "us"),
    Target(
        "per-sample callback p99 while a step is matched", "node_callback_during_match_p99_us", 200.0, "us"
    ),
)


ESTIMATOR_TARGETS = TARGETS[:1]
NODE_TARGETS = TARGETS[1:]


def format_targets(results: dict[str, float], targets: tuple[Target, ...] = TARGETS) -> str:
    """Each of ``targets`` with this run's value and whether it is met (a missing value is not met)."""
    values = dict(results)
    values["actuation_lag_growth_ms"] = values.get("actuation_lag_last_tenth_ms", math.nan) - values.get(
        "actuation_lag_first_tenth_ms", math.nan
    )
    rows = []
    for t in targets:
        v = values.get(t.key, math.nan)
        shown = f"{v:.3f}" if math.isfinite(v) else "n/a"
        sign = "<=" if t.at_most else ">="
        rows.append(
            f"{'MET    ' if t.met(v) else 'NOT MET'}  {t.name}: {shown} {sign} {t.limit:g} {t.unit} ({t.key})"
        )
    title = "targets (estimator and node), measured in this run"
    return "\n".join([title, "-" * len(title), *rows])


# ------------------------------------------------------------------------------------------------ tables
def format_table(title: str, results: dict[str, float]) -> str:
    """``results`` as an aligned two-column table under ``title``."""
    width = max((len(k) for k in results), default=0)
    rows = [
        f"{k:<{width}}  {v:>12.6g}" if math.isfinite(v) else f"{k:<{width}}  {'n/a':>12}"
        for k, v in results.items()
    ]
    return "\n".join([title, "-" * len(title), *rows])
