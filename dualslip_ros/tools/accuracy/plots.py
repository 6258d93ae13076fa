"""Estimate against truth per walk: speed and slope over time, every method beside the truth (PNG)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dualslip_ros.tools.accuracy.evaluation_set import EvalWalk
from dualslip_ros.tools.accuracy.methods import MethodResult

STYLE = {
    "estimator": ("tab:blue", "o"),
    "templates": ("tab:purple", "x"),
    "drift_free": ("tab:cyan", "D"),
    "grf_only": ("tab:orange", "s"),
    "kinematic_baseline": ("tab:green", "^"),
}


def plot_walk(walk: EvalWalk, results: list[MethodResult], path: Path) -> None:
    """Write ``path``: truth as a line, each method's estimates as markers (2 sigma bars where given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = walk.walk
    fig, (ax_v, ax_t) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax_v.plot(w.t, w.truth_speed, "k-", lw=1.5, label="truth")
    ax_t.plot(w.t, np.degrees(w.truth_slope), "k-", lw=1.5, label="truth")
    for res in results:
        if not res.estimates:
            continue
        color, marker = STYLE.get(res.method, ("tab:gray", "."))
        t = np.array([e.stamp for e in res.estimates])
        v = np.array([e.speed for e in res.estimates])
        th = np.degrees([e.slope for e in res.estimates])
        sv = np.array([e.speed_sd for e in res.estimates])
        st = np.degrees([e.slope_sd for e in res.estimates])
        share = "" if math.isnan(res.actuation_share) else f", actuation {100 * res.actuation_share:.0f} %"
        kw = {
            "color": color,
            "marker": marker,
            "ms": 4,
            "ls": "none",
            "label": res.method + share,
            "zorder": 3,
        }
        if np.all(np.isfinite(sv)):
            ax_v.errorbar(t, v, yerr=2 * sv, elinewidth=0.6, **kw)
            ax_t.errorbar(t, th, yerr=2 * st, elinewidth=0.6, **kw)
        else:  # drawn hollow and larger, over the others (it often coincides with the estimator)
            kw.update(ms=7, mfc="none", zorder=4)
            ax_v.plot(t, v, **kw)
            ax_t.plot(t, th, **kw)
    ax_v.set_ylabel("speed (m/s)")
    ax_t.set_ylabel("slope (deg)")
    ax_t.set_xlabel("time (s)")
    ax_v.set_title(f"{walk.name} ({walk.kind}, {walk.split}): {walk.how_made}", fontsize=8)
    ax_v.legend(fontsize=7, loc="best")
    ax_v.grid(alpha=0.3)
    ax_t.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
