"""The build's units of work: pure functions of their arguments, run in any worker process.

* :func:`sweep_chunk` - up to ``max_gaits`` grid gaits of one speed's slope continuation in one
  direction, from a recorded grid gait. The state of a continuation at a grid slope is just
  ``(slope, gait)`` (:mod:`dualslip_ros.model.continuation`), so the chunks of a sweep reproduce the
  uninterrupted sweep exactly.
* :func:`family_chunk` - the gait families of a few cells of one speed, from their default gaits.

Both return their results (small arrays) instead of writing anything: the process driving the
build records them in its checkpoints, so workers need no shared disk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualslip_ros.library.family import family_sweep
from dualslip_ros.library.spec import BuildSpec
from dualslip_ros.model.continuation import SweepPoint, sweep_direction
from dualslip_ros.model.dual_slip import GaitParameters
from dualslip_ros.model.optimiser import GaitSolution


@dataclass(frozen=True)
class SweepChunk:
    """Grid gaits ``(sweep slope index, params (11,))`` found by one chunk of a continuation."""

    speed_index: int
    side: int  # 0: towards negative slopes, 1: towards positive slopes
    gaits: tuple[tuple[int, np.ndarray], ...]
    finished: bool  # the continuation ended in this chunk (limit reached or grid exhausted)
    limit: float  # last feasible slope (rad) when finished, else NaN


@dataclass(frozen=True)
class FamilyChunk:
    """Family members ``(len(slope_indices), nf, 11)`` of cells ``slope_indices`` at one speed."""

    speed_index: int
    slope_indices: tuple[int, ...]
    members: np.ndarray


class _ChunkFull(Exception):
    """Stops a continuation after a chunk's last grid gait (never leaves this module)."""


def sweep_chunk(
    spec: BuildSpec, speed_index: int, side: int, start_index: int, start_params: np.ndarray, max_gaits: int
) -> SweepChunk:
    """Continue the sweep at ``spec.speeds[speed_index]`` from grid gait ``start_index`` for ``max_gaits``."""
    speed = float(spec.speeds[speed_index])
    gaits: list[tuple[int, np.ndarray]] = []

    def on_gait(index: int, sol: GaitSolution) -> None:
        gaits.append((index, sol.params.as_array()))
        if len(gaits) >= max_gaits:
            raise _ChunkFull

    start = SweepPoint(start_index, GaitParameters.from_array(start_params))
    try:
        limit = sweep_direction(
            spec.model, speed, start, spec.sweep_slopes, 1 if side == 1 else -1,
            spec.settings, spec.min_increment_deg, on_gait,
        )
    except _ChunkFull:
        return SweepChunk(speed_index, side, tuple(gaits), False, math.nan)
    return SweepChunk(speed_index, side, tuple(gaits), True, float(limit))


def family_chunk(
    spec: BuildSpec, speed_index: int, slope_indices: tuple[int, ...], defaults: np.ndarray
) -> FamilyChunk:
    """The families of cells ``slope_indices`` (sweep slope indices) from their default gaits ``(k, 11)``."""
    speed = float(spec.speeds[speed_index])
    relative = np.asarray(spec.relative_step_time)
    members = np.full((len(slope_indices), relative.size, 11), np.nan)
    for n, k in enumerate(slope_indices):
        members[n] = family_sweep(
            spec.model, speed, float(spec.sweep_slopes[k]), defaults[n], relative,
            spec.settings, spec.family_min_increment,
        )
    return FamilyChunk(speed_index, tuple(slope_indices), members)
