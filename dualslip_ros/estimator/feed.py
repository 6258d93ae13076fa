"""Feeding recorded streams to an :class:`~.intent_estimator.IntentEstimator` in process, in stamp order.

:class:`SampleStreams` holds a walk's three input streams, each with its own stamps (the CoM and the two
feet's GRF may come at different rates, e.g. markers at 200 Hz and force plates at 1 kHz), in the world
frame of the interface (x forward horizontal, z up; m, m/s, N). :func:`play` merges them by stamp and
feeds the estimator as the node is fed by a synchronised source: in stamp order and, at one stamp, the
left GRF, the right GRF, then the CoM (a step completes on a CoM sample, with that stamp's forces already
in). At every CoM sample it yields the estimate ``add_com`` returned and the actuation reference there.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import ParameterError
from dualslip_ros.estimator.actuation.reference import ActuationReference
from dualslip_ros.estimator.intent_estimator import IntentEstimator
from dualslip_ros.estimator.results import IntentEstimate

LEFT, RIGHT, COM = 0, 1, 2  # the feed order at one stamp


@dataclass(frozen=True)
class SampleStreams:
    """A walk's input streams in the world frame; each stream's stamps (s) need not be the others'.

    ``com_position``, ``com_velocity``: (n, 3) m and m/s at ``com_time`` (n,); ``left_force``,
    ``right_force``: (m, 3) N, the ground reaction force on the body through that foot, at ``left_time``
    and ``right_time``.
    """

    com_time: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray
    left_time: np.ndarray
    left_force: np.ndarray
    right_time: np.ndarray
    right_force: np.ndarray

    def __post_init__(self) -> None:
        for name, t, values in (
            ("com_position", self.com_time, self.com_position),
            ("com_velocity", self.com_time, self.com_velocity),
            ("left_force", self.left_time, self.left_force),
            ("right_force", self.right_time, self.right_force),
        ):
            if np.ndim(t) != 1 or np.shape(values) != (len(t), 3):
                raise ParameterError(f"SampleStreams.{name} must be (n, 3) for {len(t)} stamps")

    @property
    def duration(self) -> float:
        """Seconds from the first to the last stamp of any stream (0 for an empty walk)."""
        times = [t for t in (self.com_time, self.left_time, self.right_time) if len(t)]
        if not times:
            return 0.0
        return float(max(t[-1] for t in times) - min(t[0] for t in times))

    def order(self) -> tuple[np.ndarray, np.ndarray]:
        """``(stream, index)`` of every sample in feed order: by stamp, then LEFT, RIGHT, COM."""
        stamps = np.concatenate((self.left_time, self.right_time, self.com_time))
        kind = np.concatenate(
            (
                np.full(len(self.left_time), LEFT),
                np.full(len(self.right_time), RIGHT),
                np.full(len(self.com_time), COM),
            )
        )
        index = np.concatenate(
            (np.arange(len(self.left_time)), np.arange(len(self.right_time)), np.arange(len(self.com_time)))
        )
        order = np.lexsort((kind, stamps))
        return kind[order], index[order]


def play(
    estimator: IntentEstimator, streams: SampleStreams
) -> Iterator[tuple[float, IntentEstimate | None, ActuationReference | None]]:
    """Feed ``streams`` to ``estimator`` in stamp order (a stamp's GRF before its CoM, see the module
    docstring); per CoM sample, its stamp, the estimate ``add_com`` returned and the actuation there
    (None where withheld)."""
    kinds, indices = streams.order()
    sources = {
        LEFT: ("left", streams.left_time, streams.left_force),
        RIGHT: ("right", streams.right_time, streams.right_force),
    }
    com_t, com_p, com_v = streams.com_time, streams.com_position, streams.com_velocity
    for kind, i in zip(kinds.tolist(), indices.tolist()):
        if kind == COM:
            t = float(com_t[i])
            estimate = estimator.add_com(t, com_p[i], com_v[i])
            yield t, estimate, estimator.actuation(t)
        else:
            side, times, force = sources[kind]
            estimator.add_grf(float(times[i]), side, force[i])
