"""A time-ordered buffer of recent samples of one stream, O(1) per append, sliceable by time."""

from __future__ import annotations

import numpy as np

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
