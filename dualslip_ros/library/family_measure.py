"""Measuring the gait family at a cell: its dimension and its extent in step duration.

At a zero-cost periodic gait ``p`` the active constraints are the six equalities (periodicity,
Eqs 14-15) and the inequalities at zero (free minus actual length at TD and LO: Eq 16's cost is
their sum, so ``f = 0`` makes both active). Their Jacobian ``J`` (rows) over the 11 unknowns has rank
``r``; the solution set is locally a manifold of dimension ``11 - r``, tangent to the null space of
``J``. The rank is read off the singular values of ``J`` (columns in ``PARAM_SCALE`` units, central
differences) and confirmed by stepping: ``p + eps n`` for each null vector ``n``, projected back onto
the active rows by Gauss-Newton, needs a correction of order ``eps^2`` (a direction out of the set
would need one of order ``eps``), and the projected point is again a gait (inequalities, cost 0).

The extent in step duration is the family continuation (:func:`.family.family_sweep`) run on a wide
grid of relative durations until it stops.

The reach of the long side (:func:`measure_reach`), at cells whose continuation stops before the
grid's longest member: (1) the longest step on the branch the continuation is on, by steepest ascent
of ``t_END`` on the zero-cost set from the last member reached (:func:`longest_step`), and which
constraint ends it; (2)
whether the missing members exist elsewhere in the family: the full optimiser (SLSQP, 200 iterations)
with ``t_END`` fixed, seeded from the member of equal relative duration of the nearest cells that hold
one.

Run ``python -m dualslip_ros.library.family_measure`` for the tables of doc/gait_family.md
(``--reach N`` for the reach table at ``N`` sampled cells).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

import numpy as np

from dualslip_ros.errors import GaitNotFound
from dualslip_ros.library.family import FAMILY_RESIDUAL_TOLERANCE, family_sweep
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, simulate_step
from dualslip_ros.model.optimiser import PARAM_SCALE, OptimiserSettings, solve_gait

SAMPLE_CELLS: tuple[tuple[float, float], ...] = (
    (1.0, 0.0),
    (1.2, -5.25),
    (1.25, 3.5),
    (1.3, 0.0),
    (1.3, 2.25),
    (1.3, -5.0),
    (1.4, 8.0),
    (1.5, -9.0),
    (1.6, 0.0),
    (1.1, 6.0),
)


@dataclass(frozen=True)
class FamilyMeasure:
    speed: float
    slope: float  # rad
    active_rows: int
    singular_values: np.ndarray  # of the active rows' Jacobian, scaled columns
    rank: int
    correction_ratio: np.ndarray  # per null vector: correction(eps) / correction(eps / 10)
    null_steps_feasible: bool
    extent: tuple[float, float]  # lowest and highest relative step duration reached


def problem_values(model: DualSlipModel, p: np.ndarray, slope: float, speed: float) -> np.ndarray:
    out = np.empty(K.N_EVAL)
    K.evaluate(p, model.consts(slope), speed, model.step_size, model.t_max, out)
    return out


def problem_jacobian(
    model: DualSlipModel, p: np.ndarray, slope: float, speed: float, h: float = 1e-6
) -> np.ndarray:
    jac = np.empty((K.N_EVAL, 11))
    for k in range(11):
        e = np.zeros(11)
        e[k] = h * PARAM_SCALE[k]
        jac[:, k] = (
            problem_values(model, p + e, slope, speed) - problem_values(model, p - e, slope, speed)
        ) / (2 * h)
    return jac


ACTIVE = 1e-7  # an inequality of Eq 16 below this is active at a zero-cost gait


def active_rows(values: np.ndarray, duration: bool = False) -> list[int]:
    """Rows of :func:`problem_values` that hold at a zero-cost gait: the six equalities, the inequalities at
    zero, and with ``duration`` the step duration ``t_END`` (held fixed along the family's other
    directions)."""
    return (
        [1, 2, 3, 4, 5, 6] + [7 + k for k in range(3) if values[7 + k] < ACTIVE] + ([10] if duration else [])
    )


def project(
    model: DualSlipModel,
    x: np.ndarray,
    rows: list[int],
    slope: float,
    speed: float,
    target: np.ndarray | None = None,
) -> np.ndarray:
    """``x`` moved back onto ``problem_values(...)[rows] = target`` (zeros without) by Gauss-Newton."""
    goal = np.zeros(len(rows)) if target is None else target
    for _ in range(10):
        r = problem_values(model, x, slope, speed)[rows] - goal
        if np.max(np.abs(r)) < 1e-13:
            break
        jac = problem_jacobian(model, x, slope, speed)[rows]
        x = x + np.linalg.lstsq(jac, -r, rcond=None)[0] * PARAM_SCALE
    return x


def measure_cell(
    model: DualSlipModel,
    speed: float,
    slope: float,
    p: np.ndarray,
    settings: OptimiserSettings,
    eps: float = 1e-3,
    extent_grid: np.ndarray | None = None,
) -> FamilyMeasure:
    """Dimension and extent of the family at the zero-cost gait ``p`` of ``(speed, slope)``."""
    val = problem_values(model, p, slope, speed)
    rows = active_rows(val)
    jac = problem_jacobian(model, p, slope, speed)[rows]
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-6 * sv[0]))
    null = vt[rank:]
    ratios, feasible = [], True
    for n in null:
        corrections = []
        for e in (eps, eps / 10):
            start = p + e * n * PARAM_SCALE
            end = project(model, start, rows, slope, speed)
            corrections.append(float(np.linalg.norm((end - start) / PARAM_SCALE)))
            out = problem_values(model, end, slope, speed)
            step = simulate_step(model, end, slope)
            feasible &= bool(
                np.min(out[7:10]) > -1e-10 and abs(out[0]) < 1e-10 and step.min_normal_grf_margin > -1e-9
            )
        ratios.append(corrections[0] / max(corrections[1], 1e-300))
    grid = np.round(np.arange(-0.4, 0.4001, 0.02), 10) if extent_grid is None else extent_grid
    members = family_sweep(model, speed, slope, p, grid, settings)
    found = grid[np.isfinite(members[:, 0])]
    return FamilyMeasure(
        speed,
        slope,
        len(rows),
        sv,
        rank,
        np.array(ratios),
        feasible,
        (float(found.min()), float(found.max())),
    )


def measure_library(
    lib: GaitLibrary, cells: tuple[tuple[float, float], ...] = SAMPLE_CELLS
) -> list[FamilyMeasure]:
    model = DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)
    out = []
    for speed, slope_deg in cells:
        i = int(np.argmin(np.abs(lib.speeds - speed)))
        j = int(np.argmin(np.abs(lib.slopes - math.radians(slope_deg))))
        if lib.feasible[i, j]:
            out.append(
                measure_cell(
                    model, float(lib.speeds[i]), float(lib.slopes[j]), lib.params[i, j], OptimiserSettings()
                )
            )
    return out


@dataclass(frozen=True)
class LongSideReach:
    """The long side of one cell's family (relative durations ``r`` are of the cell's ``T_0``)."""

    speed: float
    slope: float  # rad
    last_reached: float  # r of the longest member of the library's family
    longest: float  # r of the longest step on that branch (:func:`longest_step`)
    longest_ms_margin: float  # mid-stance inequality there (m)
    longest_edge: str  # what ends the branch there (:func:`longest_step`)
    missing: tuple[float, ...]  # r of the grid members the library lacks on the long side
    restarted: tuple[float, ...]  # those of them the full optimiser found from neighbouring cells' members


_ZERO_COST_ROWS = [1, 2, 3, 4, 5, 6, 8, 9]


def _why_not_gait(model: DualSlipModel, speed: float, slope: float, x: np.ndarray, rows: list[int]) -> str:
    """``""`` when ``x`` is a gait on ``rows`` (to 1e-9, normal GRF >= 0), else what it breaks."""
    out = np.empty(K.N_EVAL)
    status = K.evaluate(x, model.consts(slope), speed, model.step_size, model.t_max, out)
    if status != K.OK or np.max(np.abs(out[rows])) >= FAMILY_RESIDUAL_TOLERANCE:
        return "event order"  # the step ends in another sequence of events, or is no longer periodic
    if out[7] < -1e-10:
        return "mid-stance"
    if simulate_step(model, x, slope).min_normal_grf_margin < -1e-9:
        return "GRF"
    return ""


def longest_step(
    model: DualSlipModel, speed: float, slope: float, p: np.ndarray, max_steps: int = 200
) -> tuple[np.ndarray, str]:
    """The longest step of the branch through the zero-cost gait ``p``, and what ends the branch there.

    Steepest ascent of ``t_END`` on the zero-cost set: each step moves ``eps`` (``PARAM_SCALE`` units)
    along the gradient of ``t_END`` projected onto the null space of the active rows (the equalities,
    TD and LO, and the mid-stance inequality once it is below 1e-4 m), then back onto them by
    Gauss-Newton; a step whose result is no gait (constraints to 1e-9, normal GRF >= 0) is halved,
    one that succeeds grows 1.5-fold. It ends as ``"mid-stance"`` where the projected gradient
    vanishes with the mid-stance inequality held (a maximum on that boundary), ``"fold"`` where it
    vanishes with it free (``t_END`` stationary on the family), and ``"GRF"`` (a leg in tension) or
    ``"event order"`` (the projected step is no periodic step with TD, LO, MS in order) when the
    smallest step, 1e-4, still breaks that; ``"stalled"`` when it is a gait but no longer a longer
    step (a fold to the ascent's resolution).
    """
    x = np.asarray(p, dtype=float).copy()
    eps = 1e-2
    why = ""
    for _ in range(max_steps):
        val = problem_values(model, x, slope, speed)
        rows = _ZERO_COST_ROWS + ([7] if val[7] < 1e-4 else [])
        jac = problem_jacobian(model, x, slope, speed)
        grad = jac[10]
        tangent = grad - np.linalg.pinv(jac[rows]) @ (jac[rows] @ grad)
        if np.linalg.norm(tangent) < 1e-3 * np.linalg.norm(grad):
            return x, "mid-stance" if 7 in rows else "fold"
        direction = tangent / np.linalg.norm(tangent) * PARAM_SCALE
        while eps >= 1e-4:
            trial = project(model, x + eps * direction, rows, slope, speed)
            why = _why_not_gait(model, speed, slope, trial, rows)
            if not why and problem_values(model, trial, slope, speed)[10] > val[10]:
                x, eps = trial, min(1.5 * eps, 3e-2)
                break
            eps *= 0.5
        else:
            return x, why or "stalled"
    return x, "step limit"


def _restart(lib: GaitLibrary, model: DualSlipModel, i: int, j: int, k: int, seeds: int) -> bool:
    """Member ``k`` of cell ``(i, j)`` from the ``seeds`` nearest cells' members ``k`` (full SLSQP)."""
    fam = lib.family
    assert fam is not None
    settings = replace(OptimiserSettings(), residual_tolerance=FAMILY_RESIDUAL_TOLERANCE)
    t0 = float(fam.step_time[i, j, fam.default_member])
    target = t0 * (1.0 + float(fam.relative_step_time[k]))
    holders = np.argwhere(fam.feasible[..., k])
    # One speed step is 5 slope steps: neighbours along slope first, as the slope continuation goes.
    distance = 5 * np.abs(holders[:, 0] - i) + np.abs(holders[:, 1] - j)
    for a, b in holders[np.argsort(distance, kind="stable")[:seeds]]:
        seed = GaitParameters.from_array(fam.params[a, b, k])
        try:
            sol = solve_gait(model, float(lib.speeds[i]), float(lib.slopes[j]), seed, settings, target)
        except GaitNotFound:
            continue
        step = simulate_step(model, sol.params, float(lib.slopes[j]))
        if abs(step.t_end - target) < FAMILY_RESIDUAL_TOLERANCE and step.min_normal_grf_margin > -1e-9:
            return True
    return False


def early_stopping_cells(lib: GaitLibrary, n: int, seed: int = 0) -> list[tuple[int, int]]:
    """``n`` random feasible cells (indices) whose family lacks its longest member."""
    fam = lib.family
    if fam is None:
        return []
    early = np.argwhere(lib.feasible & ~np.asarray(fam.feasible)[..., -1])
    pick = np.random.default_rng(seed).choice(len(early), min(n, len(early)), replace=False)
    return [(int(a), int(b)) for a, b in early[np.sort(pick)]]


def measure_reach(lib: GaitLibrary, cells: list[tuple[int, int]], seeds: int = 3) -> list[LongSideReach]:
    """The long side's reach at ``cells`` (indices into the library's grid): see the module docstring."""
    fam = lib.family
    if fam is None:
        return []
    model = DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)
    r = np.asarray(fam.relative_step_time)
    out = []
    for i, j in cells:
        speed, slope = float(lib.speeds[i]), float(lib.slopes[j])
        last = int(np.flatnonzero(fam.feasible[i, j]).max())
        t0 = float(fam.step_time[i, j, fam.default_member])
        p = np.asarray(fam.params[i, j, last])
        x, edge = longest_step(model, speed, slope, p)
        v = problem_values(model, x, slope, speed)
        longest, ms = float(v[10] / t0 - 1.0), float(v[7])
        missing = list(range(last + 1, r.size))
        found = [k for k in missing if seeds > 0 and _restart(lib, model, i, j, k, seeds)]
        out.append(
            LongSideReach(
                speed,
                slope,
                float(r[last]),
                longest,
                ms,
                edge,
                tuple(float(r[k]) for k in missing),
                tuple(float(r[k]) for k in found),
            )
        )
    return out


def family_shares(lib: GaitLibrary, members: int = 5, span: float = 0.10) -> dict[str, float]:
    """Shares of the feasible cells whose family holds at least ``members`` members, reaches the grid's
    shortest and longest member, and spans ``-span .. +span`` of ``T_0`` (doc/gait_family.md: a family of
    at least 5 members spanning +-10 % at 80 % of the feasible cells)."""
    fam = lib.family
    if fam is None:
        return {}
    cells = np.asarray(lib.feasible)
    f = np.asarray(fam.feasible)[cells]
    r = np.asarray(fam.relative_step_time)
    short = f[:, r <= -span + 1e-12].any(axis=1)
    long = f[:, r >= span - 1e-12].any(axis=1)
    return {
        "cells": float(cells.sum()),
        f">= {members} members": float(np.mean(f.sum(axis=1) >= members)),
        f"reach {100 * r[0]:+.0f} %": float(np.mean(f[:, 0])),
        f"reach {100 * r[-1]:+.0f} %": float(np.mean(f[:, -1])),
        f"span +-{100 * span:.0f} %": float(np.mean(short & long)),
    }


def _print_reach(results: list[LongSideReach], restarts: bool) -> None:
    print(
        "| speed (m/s) | slope (deg) | last member | longest step on its branch "
        "| mid-stance margin there (m) | ends by "
        "| missing members found by restarts |"
    )
    print("|---|---|---|---|---|---|---|")
    for m in results:
        found = ", ".join(f"{100 * x:+.0f} %" for x in m.restarted) or "none"
        found = f"{found} of {len(m.missing)}" if restarts else f"not tried ({len(m.missing)} missing)"
        print(
            f"| {m.speed:.2f} | {math.degrees(m.slope):+.2f} | {100 * m.last_reached:+.0f} % | "
            f"{100 * m.longest:+.1f} % | {m.longest_ms_margin:.1e} | {m.longest_edge} | "
            f"{found} |"
        )
    below = sum(1 for m in results if m.longest < m.missing[0] - 1e-9)
    ends: dict[str, int] = {}
    for m in results:
        ends[m.longest_edge] = ends.get(m.longest_edge, 0) + 1
    print(
        f"\n{len(results)} cells; the branch's longest step is below the next grid member "
        f"at {below}; it ends by: {', '.join(f'{k} {v}' for k, v in sorted(ends.items()))}; "
        + (
            f"missing members found by restarts: {sum(len(m.restarted) for m in results)} "
            f"of {sum(len(m.missing) for m in results)}"
            if restarts
            else f"{sum(len(m.missing) for m in results)} members missing (no restarts)"
        )
    )


def main() -> int:
    parser = argparse.ArgumentParser(description="Dimension, extent and long-side reach of the gait family")
    parser.add_argument("library", nargs="?", default=None, help="library file (default: the shipped one)")
    parser.add_argument("--reach", type=int, default=0, metavar="N", help="reach table at N early cells")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the cell sample")
    parser.add_argument(
        "--restart-seeds", type=int, default=3, metavar="K", help="restarts per missing member (0: none)"
    )
    parser.add_argument(
        "--shares",
        action="store_true",
        help="shares of the feasible cells whose family holds at least 5 members and spans +-10 %%",
    )
    args = parser.parse_args()
    lib = load_library(args.library)
    if args.shares:
        for name, value in family_shares(lib).items():
            print(f"{name}: {value:.0f}" if name == "cells" else f"{name}: {100 * value:.1f} %")
        return 0
    if args.reach > 0:
        _print_reach(
            measure_reach(lib, early_stopping_cells(lib, args.reach, args.seed), args.restart_seeds),
            args.restart_seeds > 0,
        )
        return 0
    print(
        "| speed (m/s) | slope (deg) | active rows | rank | dimension | smallest singular value | "
        "correction ratio eps/(eps/10) | null steps feasible | step duration extent |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for m in measure_library(lib):
        print(
            f"| {m.speed:.2f} | {math.degrees(m.slope):+.2f} | {m.active_rows} | {m.rank} | {11 - m.rank} | "
            f"{m.singular_values.min():.3f} | {', '.join(f'{r:.0f}' for r in m.correction_ratio)} | "
            f"{'yes' if m.null_steps_feasible else 'no'} | "
            f"{100 * m.extent[0]:+.0f} % .. {100 * m.extent[1]:+.0f} % |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
