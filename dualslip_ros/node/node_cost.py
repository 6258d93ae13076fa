"""The node's own cost per diagnostics period, for its ``diagnostics``: callback mean and max, intent latency.

Durations are ``time.perf_counter_ns()`` differences from a callback's entry: to its exit for every input
callback, to the moment after the publish for each ``intent`` (the step is matched in the estimator's step
process meanwhile). The node adds them; each diagnostics message reports and restarts them.
"""

from __future__ import annotations

import time


class PeriodCost:
    """Sum, maximum and count of durations (ns) since the last :meth:`restart`."""

    def __init__(self) -> None:
        self.total_ns = self.max_ns = self.count = 0

    def add(self, entry_ns: int) -> None:
        """Count the duration from ``entry_ns`` (``perf_counter_ns``) to now."""
        dt = time.perf_counter_ns() - entry_ns
        self.total_ns += dt
        self.max_ns = max(self.max_ns, dt)
        self.count += 1

    @property
    def figures(self) -> tuple[int, int, int]:
        """``(sum, max, count)``: what :class:`~.diagnostics.DiagnosticsInput` takes."""
        return self.total_ns, self.max_ns, self.count

    def restart(self) -> None:
        self.total_ns = self.max_ns = self.count = 0


class NodeCost:
    """The input callbacks' durations and the intents' latencies over one diagnostics period."""

    def __init__(self) -> None:
        self.callbacks = PeriodCost()
        self.intents = PeriodCost()

    def restart(self) -> None:
        self.callbacks.restart()
        self.intents.restart()
