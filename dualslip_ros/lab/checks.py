"""The checks every lab reader runs, each with its own :class:`~dualslip_ros.errors.RecordingError`.

* Time (:func:`check_time`): finite and strictly increasing (the first offending row is named) and no
  interval longer than ``max_gap`` (its start and length named).
* NaN: in a force channel or column, an error naming it and the count (:func:`require_finite`); in a
  marker or CoM trajectory (:func:`fill_nan`), runs at the start or end of the trial are dropped (the
  samples are cut), inner runs up to ``max_fill`` seconds interpolated linearly, longer ones an error
  naming the column, the count and where the run starts.
* Length units against the values (:func:`check_length_units`): a walking CoM rises and falls by 0.01 to
  0.15 m within each step; an excursion about its 1 s moving mean (1st to 99th percentile) above 0.5 m
  means millimetres read as metres, one below 3 mm metres read as millimetres.
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.errors import RecordingError

MAX_EXCURSION_M = 0.5  # the CoM's vertical excursion (1st-99th percentile) walking: 0.01-0.15 m
MIN_EXCURSION_M = 0.003
TREND_WINDOW_S = 1.0  # the moving mean taken off the CoM's height: about two steps


def check_time(
    source: object, where: str, t: np.ndarray, max_gap: float, row: str = "row", first: int = 0
) -> None:
    """``t`` finite, strictly increasing, no interval above ``max_gap`` s; rows are named ``first + i``."""
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise RecordingError(
            source, f"{where}, {row} {first + bad[0]}", f"time is {t[bad[0]]} ({bad.size} such)"
        )
    if t.size < 2:
        raise RecordingError(source, where, f"{t.size} sample(s): a walk needs many")
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0.0)
    if back.size:
        i = back[0] + 1
        raise RecordingError(
            source,
            f"{where}, {row} {first + i}",
            f"time {t[i]:.6f} s does not increase (previous {row} {t[i - 1]:.6f} s; {back.size} such)",
        )
    gaps = np.flatnonzero(dt > max_gap)
    if gaps.size:
        i = gaps[0]
        raise RecordingError(
            source,
            f"{where}, {row}s {first + i}-{first + i + 1}",
            f"a gap of {dt[i]:.3f} s from {t[i]:.3f} s (longer than the limit {max_gap:g} s; "
            f"{gaps.size} such)",
        )


def require_finite(source: object, name: str, values: np.ndarray) -> None:
    """An error naming ``name`` if ``values`` holds a NaN or an infinity (forces are never interpolated)."""
    bad = ~np.isfinite(values)
    if bad.any():
        rows = np.flatnonzero(bad.reshape(len(values), -1).any(axis=1))
        raise RecordingError(
            source,
            name,
            f"{int(bad.sum())} NaN or infinite values in {rows.size} samples, the first at sample {rows[0]}",
        )


def fill_nan(
    source: object, names: tuple[str, ...], t: np.ndarray, values: np.ndarray, max_fill: float
) -> tuple[np.ndarray, slice, int]:
    """``values`` (n, k) with inner NaN runs of at most ``max_fill`` s interpolated, the samples to keep
    (leading and trailing rows with a NaN cut) and the number of values interpolated."""
    bad = ~np.isfinite(values)
    rows = bad.any(axis=1)
    good = np.flatnonzero(~rows)
    if good.size < 2:
        raise RecordingError(source, ", ".join(names), f"{int(rows.sum())} of {len(t)} samples are NaN")
    keep = slice(int(good[0]), int(good[-1]) + 1)
    out = values.copy()
    filled = 0
    for k, name in enumerate(names):
        col = bad[keep, k]
        if not col.any():
            continue
        tt = t[keep]
        edges = np.diff(np.concatenate(([0], col.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for a, b in zip(starts, ends):
            length = tt[b] - tt[a - 1]  # from the last good sample to the next one
            if length - (tt[1] - tt[0]) > max_fill:
                raise RecordingError(
                    source,
                    name,
                    f"{int(col.sum())} NaN; a run of {b - a} samples ({length:.3f} s) from {tt[a]:.3f} s is "
                    f"longer than the {max_fill:g} s interpolated",
                )
        seg = out[keep, k]
        seg[col] = np.interp(tt[col], tt[~col], seg[~col])
        out[keep, k] = seg
        filled += int(col.sum())
    return out, keep, filled


def check_length_units(source: object, where: str, t: np.ndarray, up_position: np.ndarray, unit: str) -> None:
    """The CoM's vertical excursion (m, along up) must be a walker's (module docstring): the 1st to 99th
    percentile range of its height less its centred 1 s moving mean (which takes out a slope's rise)."""
    dt = float(np.median(np.diff(t)))
    window = max(3, int(round(TREND_WINDOW_S / dt)) | 1)
    if len(up_position) > window:
        csum = np.cumsum(np.concatenate(([0.0], up_position)))
        trend = (csum[window:] - csum[:-window]) / window
        half = window // 2
        wobble = up_position[half : half + trend.size] - trend
    else:
        wobble = up_position - np.mean(up_position)
    lo, hi = np.percentile(wobble, [1.0, 99.0])
    excursion = float(hi - lo)
    if excursion > MAX_EXCURSION_M:
        raise RecordingError(
            source,
            where,
            f"the CoM rises and falls by {excursion:.3g} m within a step (a walker's: 0.01-0.15 m); the "
            f"values look like millimetres, but the file says {unit!r}",
        )
    if excursion < MIN_EXCURSION_M:
        raise RecordingError(
            source,
            where,
            f"the CoM rises and falls by {excursion:.3g} m within a step (a walker's: 0.01-0.15 m); the "
            f"values look like metres, but the file says {unit!r} (or the points are not a walking CoM)",
        )
