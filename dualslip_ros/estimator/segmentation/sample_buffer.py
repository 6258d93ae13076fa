"""The recent samples of the input streams: a time-ordered buffer per stream, O(1) per append, sliceable by
time, and the windows of them a step reads (:class:`StreamBuffers`)."""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.segmentation.gait_events import SIDES, StepWindow

Window = tuple[np.ndarray, np.ndarray]  # a stream's stamps (n,) and values (n, width) over a span


class SampleBuffer:
    """Keeps the last ``capacity`` samples ``(t, values[width])`` with strictly increasing ``t``.

    When full, the older half is dropped in one copy, so appends cost O(1) amortised and windows
    are contiguous views (no wrap-around), which ``np.searchsorted`` and ``np.interp`` need.
    """

    def __init__(self, width: int, capacity: int = 16384) -> None:
        self._t = np.empty(capacity)
        self._v = np.empty((capacity, width))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        self._n = 0

    def append(self, t: float, values: tuple[float, ...]) -> None:
        if self._n == self._t.size:
            keep = self._t.size // 2
            self._t[:keep] = self._t[self._n - keep : self._n]
            self._v[:keep] = self._v[self._n - keep : self._n]
            self._n = keep
        n = self._n
        self._t[n] = t
        self._v[n] = values
        self._n = n + 1

    @property
    def first_time(self) -> float:
        return float(self._t[0]) if self._n else float("nan")

    def window(self, t0: float, t1: float) -> Window:
        """Samples with ``t0 <= t <= t1`` plus one neighbour on each side when there is one (views)."""
        t = self._t[: self._n]
        a = max(int(np.searchsorted(t, t0, side="left")) - 1, 0)
        b = min(int(np.searchsorted(t, t1, side="right")) + 1, self._n)
        return t[a:b], self._v[a:b]


class StreamBuffers:
    """The CoM's samples ``(t; x, z, v_x, v_z)`` and each leg's GRF ``(t; F_x, F_z)`` (world frame), and the
    windows of them a step or an interval reads."""

    def __init__(self, capacity: int) -> None:
        self.com = SampleBuffer(4, capacity)
        self.grf = {s: SampleBuffer(2, capacity) for s in SIDES}

    def clear(self) -> None:
        for b in (self.com, *self.grf.values()):
            b.clear()

    def step(self, win: StepWindow, until: float | None = None) -> tuple[Window, Window, Window]:
        """The CoM and leg A's and leg B's GRF over the step's span (leg B's lift-off before it to leg A's
        next touchdown): views, or with ``until`` copies without the CoM samples after ``until`` (what a
        worker is handed: the buffers move on meanwhile)."""
        lo, hi = win.lo_b_prev, win.td_a_next
        com, grf_a, grf_b = (
            self.com.window(lo, hi),
            self.grf[win.side_a].window(lo, hi),
            self.grf[win.side_b].window(lo, hi),
        )
        if until is None:
            return com, grf_a, grf_b
        return _until(com, until), (grf_a[0].copy(), grf_a[1].copy()), (grf_b[0].copy(), grf_b[1].copy())

    def com_between(self, start: float, end: float, until: float | None = None) -> tuple[Window]:
        """The CoM samples over ``[start, end]``: a view, or with ``until`` a copy without the samples after
        it."""
        com = self.com.window(start, end)
        return (com if until is None else _until(com, until),)


def _until(window: Window, until: float) -> Window:
    """A copy of ``window`` without its samples after ``until``."""
    keep = window[0] <= until
    return window[0][keep].copy(), window[1][keep].copy()
