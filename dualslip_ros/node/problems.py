"""The node's own problem counters and its throttled warnings.

Counted (:data:`COUNTERS`): samples rejected for their frame, actuation references dropped by the guard,
exceptions contained in a callback. The diagnostics report the totals and the counts since the previous
message. A warning is logged at most once every :data:`WARN_THROTTLE_S` per key, its text built only then.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

WARN_THROTTLE_S = 5.0
COUNTERS = ("wrong_frame", "dropped_actuation", "internal_errors")


class NodeProblems:
    """Counters of :data:`COUNTERS` and throttled warnings through ``logger()`` (the node's ``get_logger``,
    asked at every warning)."""

    def __init__(self, logger: Callable[[], Any]) -> None:
        self._logger = logger
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._reported = dict(self._counts)  # the counts at the last diagnostics message
        self._last_warn: dict[str, float] = {}

    def count(self, counter: str, key: str, text: Callable[[], str]) -> None:
        """One more of ``counter``; warn ``text()`` under ``key`` (throttled)."""
        self._counts[counter] += 1
        self.warn(key, text)

    def warn(self, key: str, text: Callable[[], str]) -> None:
        """Log ``text()`` at most every WARN_THROTTLE_S per key (the text is only built when logged)."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= WARN_THROTTLE_S:
            self._last_warn[key] = now
            self._logger().warning(text())

    @property
    def counts(self) -> dict[str, int]:
        """The totals since start."""
        return dict(self._counts)

    @property
    def recent(self) -> dict[str, int]:
        """The counts since the last :meth:`mark_reported`."""
        return {k: v - self._reported[k] for k, v in self._counts.items()}

    def mark_reported(self) -> None:
        """The current counts have been reported (a diagnostics message went out)."""
        self._reported = dict(self._counts)
