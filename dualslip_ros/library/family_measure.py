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

Run ``python -m dualslip_ros.library.family_measure`` for the table of doc/gait_family.md.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from dualslip_ros.library.family import family_sweep
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.dual_slip import DualSlipModel, simulate_step
from dualslip_ros.model.optimiser import PARAM_SCALE, OptimiserSettings

SAMPLE_CELLS: tuple[tuple[float, float], ...] = (
    (1.0, 0.0), (1.2, -5.25), (1.25, 3.5), (1.3, 0.0), (1.3, 2.25), (1.3, -5.0),
    (1.4, 8.0), (1.5, -9.0), (1.6, 0.0), (1.1, 6.0),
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


def _values(model: DualSlipModel, p: np.ndarray, slope: float, speed: float) -> np.ndarray:
    out = np.empty(K.N_EVAL)
    K.evaluate(p, model.consts(slope), speed, model.step_size, model.t_max, out)
    return out


def _jacobian(model: DualSlipModel, p: np.ndarray, slope: float, speed: float, h: float = 1e-6) -> np.ndarray:
    jac = np.empty((K.N_EVAL, 11))
    for k in range(11):
        e = np.zeros(11)
        e[k] = h * PARAM_SCALE[k]
        jac[:, k] = (_values(model, p + e, slope, speed) - _values(model, p - e, slope, speed)) / (2 * h)
    return jac


def _project(model: DualSlipModel, x: np.ndarray, rows: list[int], slope: float, speed: float) -> np.ndarray:
    for _ in range(10):
        r = _values(model, x, slope, speed)[rows]
        if np.max(np.abs(r)) < 1e-13:
            break
        jac = _jacobian(model, x, slope, speed)[rows]
        x = x + np.linalg.lstsq(jac, -r, rcond=None)[0] * PARAM_SCALE
    return x


def measure_cell(
    model: DualSlipModel, speed: float, slope: float, p: np.ndarray, settings: OptimiserSettings,
    eps: float = 1e-3, extent_grid: np.ndarray | None = None,
) -> FamilyMeasure:
    """Dimension and extent of the family at the zero-cost gait ``p`` of ``(speed, slope)``."""
    val = _values(model, p, slope, speed)
    rows = [1, 2, 3, 4, 5, 6] + [7 + k for k in range(3) if val[7 + k] < 1e-7]
    jac = _jacobian(model, p, slope, speed)[rows]
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-6 * sv[0]))
    null = vt[rank:]
    ratios, feasible = [], True
    for n in null:
        corrections = []
        for e in (eps, eps / 10):
            start = p + e * n * PARAM_SCALE
            end = _project(model, start, rows, slope, speed)
            corrections.append(float(np.linalg.norm((end - start) / PARAM_SCALE)))
            out = _values(model, end, slope, speed)
            step = simulate_step(model, end, slope)
            feasible &= bool(np.min(out[7:10]) > -1e-10 and abs(out[0]) < 1e-10 and step.min_normal_grf_margin > -1e-9)
        ratios.append(corrections[0] / max(corrections[1], 1e-300))
    grid = np.round(np.arange(-0.4, 0.4001, 0.02), 10) if extent_grid is None else extent_grid
    members = family_sweep(model, speed, slope, p, grid, settings)
    found = grid[np.isfinite(members[:, 0])]
    return FamilyMeasure(speed, slope, len(rows), sv, rank, np.array(ratios), feasible,
                         (float(found.min()), float(found.max())))


def measure_library(lib: GaitLibrary, cells: tuple[tuple[float, float], ...] = SAMPLE_CELLS) -> list[FamilyMeasure]:
    model = DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)
    out = []
    for speed, slope_deg in cells:
        i = int(np.argmin(np.abs(lib.speeds - speed)))
        j = int(np.argmin(np.abs(lib.slopes - math.radians(slope_deg))))
        if lib.feasible[i, j]:
            out.append(measure_cell(model, float(lib.speeds[i]), float(lib.slopes[j]), lib.params[i, j],
                                    OptimiserSettings()))
    return out


def main() -> int:
    lib = load_library(sys.argv[1] if len(sys.argv) > 1 else None)
    print("| speed (m/s) | slope (deg) | active rows | rank | dimension | smallest singular value | "
          "correction ratio eps/(eps/10) | null steps feasible | step duration extent |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in measure_library(lib):
        print(f"| {m.speed:.2f} | {math.degrees(m.slope):+.2f} | {m.active_rows} | {m.rank} | {11 - m.rank} | "
              f"{m.singular_values.min():.3f} | {', '.join(f'{r:.0f}' for r in m.correction_ratio)} | "
              f"{'yes' if m.null_steps_feasible else 'no'} | {100 * m.extent[0]:+.0f} % .. {100 * m.extent[1]:+.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
