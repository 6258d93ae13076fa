"""Continuation of periodic gaits over ground slope, exactly as the paper describes.

For a given speed, a level gait is found first (seeded by the passive dual-SLIP gait, or by the
neighbouring speed's level gait where no valid passive gait exists). From 0 deg the slope is then
incremented by the grid spacing (0.25 deg) towards each end of the range, the last solution seeding
the next. When no feasible solution is found the increment is halved, down to a lower bound; the
last feasible slope is then the limit at that speed and every grid slope beyond it is infeasible.

After a success at an intermediate (halved) slope the next target is the next grid slope, so the
state of a sweep at a grid slope is just (slope, gait): a sweep resumed from a recorded grid gait
replays exactly what an uninterrupted sweep does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import GaitNotFound
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters
from dualslip_ros.model.optimiser import GaitSolution, OptimiserSettings, passive_seed, solve_gait


@dataclass(frozen=True)
class LevelGait:
    """The level-ground gait that starts the slope continuation at one speed."""

    speed: float
    params: GaitParameters | None
    note: str  # how it was seeded, or why there is none


def level_gaits(
    model: DualSlipModel, speeds: np.ndarray, settings: OptimiserSettings, log: Callable[[str], None] = print
) -> list[LevelGait]:
    """Level gaits for ascending ``speeds``.

    The previous speed's gait is the seed where the passive one is invalid.
    """
    out: list[LevelGait] = []
    previous: GaitParameters | None = None
    for speed in speeds:
        seed = passive_seed(model, float(speed))
        if seed.valid:
            start, note = seed.params, "seeded by the passive dual-SLIP gait"
        elif previous is not None:
            start = previous
            note = (
                f"no valid passive gait ({seed.problem}); seeded by the level gait at the neighbouring speed"
            )
        else:
            log(
                f"speed {speed:.3f} m/s: no valid passive gait ({seed.problem}) and no neighbour to seed from"
            )
            out.append(LevelGait(float(speed), None, f"no seed: {seed.problem}"))
            continue
        assert start is not None
        try:
            sol = solve_gait(model, float(speed), 0.0, start, settings)
        except GaitNotFound as exc:
            log(f"speed {speed:.3f} m/s: level gait not found: {exc}")
            out.append(LevelGait(float(speed), None, f"level gait not found: {exc}"))
            continue
        log(f"speed {speed:.3f} m/s: level gait {note}")
        previous = sol.params
        out.append(LevelGait(float(speed), sol.params, note))
    return out


@dataclass(frozen=True)
class SweepPoint:
    """A recorded grid gait of a sweep: enough to resume from it."""

    slope_index: int
    params: GaitParameters


def sweep_direction(
    model: DualSlipModel,
    speed: float,
    start: SweepPoint,
    slopes: np.ndarray,
    direction: int,
    settings: OptimiserSettings,
    min_increment_deg: float,
    on_gait: Callable[[int, GaitSolution], None],
) -> float:
    """Continue from grid gait ``start`` towards ``slopes`` in ``direction`` (+1 or -1).

    Calls ``on_gait(slope_index, solution)`` at every grid slope solved and returns the last feasible
    slope (rad), the limit at this speed in that direction.
    """
    index = start.slope_index
    current = start.params
    theta = float(slopes[index])
    min_increment = math.radians(min_increment_deg)
    while 0 <= index + direction < len(slopes):
        target = float(slopes[index + direction])
        increment = abs(target - theta)
        while True:
            trial = theta + direction * increment
            reached = abs(trial - target) < 1e-12
            if reached:
                trial = target
            try:
                sol = solve_gait(model, speed, trial, current, settings)
            except GaitNotFound:
                increment *= 0.5
                if increment < min_increment:
                    return theta
                continue
            current, theta = sol.params, trial
            if reached:
                index += direction
                on_gait(index, sol)
                break
            increment = abs(target - theta)
    return theta
