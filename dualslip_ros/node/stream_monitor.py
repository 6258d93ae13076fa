"""Arrival-based staleness of the node's three input streams, on the node clock.

Header stamps cannot show a stream that stopped completely (there is no new stamp to compare), so the
node also watches arrivals: the callbacks only count (:meth:`StreamMonitor.arrived`) and a timer calls
:meth:`StreamMonitor.tick`, which turns "count unchanged for longer than the timeout" into stale.
"""

from __future__ import annotations

from dualslip_ros.estimator.intent_estimator import STREAMS

COM, GRF_LEFT, GRF_RIGHT = 0, 1, 2
"""Indices of the streams in :data:`~dualslip_ros.estimator.intent_estimator.STREAMS`."""


class StreamMonitor:
    """Arrival counts and staleness of ``com``, ``grf/left``, ``grf/right`` (ROS time under use_sim_time)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.count = [0, 0, 0]
        self.stale = [False, False, False]
        self.any_stale = False
        self._seen = [0, 0, 0]
        self._last_change = [0.0, 0.0, 0.0]

    def tick(self, now: float) -> list[int]:
        """Update from the counts at node time ``now`` (s); returns the streams that just became stale."""
        became: list[int] = []
        for k in range(3):
            if (
                self.count[k] != self._seen[k] or now < self._last_change[k]
            ):  # new data, or the clock went back
                self._seen[k] = self.count[k]
                self._last_change[k] = now
            elif self.count[k] and not self.stale[k] and now - self._last_change[k] > self.timeout:
                self.stale[k] = True
                became.append(k)
        self.any_stale = any(self.stale)
        return became

    def arrived(self, k: int) -> bool:
        """Count one sample on stream ``k``; True if that ends a stale spell."""
        self.count[k] += 1
        if self.stale[k]:
            self.stale[k] = False
            self.any_stale = any(self.stale)
            return True
        return False

    def received(self) -> tuple[int, int, int]:
        """Samples that arrived on (com, grf/left, grf/right)."""
        return self.count[0], self.count[1], self.count[2]

    def stale_names(self) -> list[str]:
        """Names of the streams stale now."""
        return [STREAMS[k] for k in range(3) if self.stale[k]]

    def waiting(self) -> list[str]:
        """Names of the streams that never sent a sample."""
        return [STREAMS[k] for k in range(3) if self.count[k] == 0]
