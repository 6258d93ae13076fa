"""The gait family's two other directions: how a step's features change along them, at every member.

At a zero-cost gait ``p`` of ``(speed, slope)`` the active constraints (the six periodicity equalities of
Eqs 14-15, the inequalities of Eq 16 at zero) and the step duration ``t_END`` held fixed leave a solution
set of dimension ``11 - rank`` (:mod:`.family_measure`: the family is three-dimensional, so two at fixed
duration). The library samples the family along one coordinate, the step duration; a walker may be
anywhere in the other two. Their tangents at ``p`` are the null space ``N`` (2 x 11, orthonormal in
``PARAM_SCALE`` units) of the active rows' Jacobian, and a gait ``p + PARAM_SCALE * N^T eta`` (projected
back onto the set, a correction of order ``|eta|^2``) has the features ``h(p) + D eta`` to first order,
``D = d h / d eta`` (nf x 2) by central differences of the template's features (:mod:`.template_features`)
at ``eta = +-TANGENT_STEP``.

Measured on the evaluation gait at 1.40 m/s, -5.25 deg with a 6 % longer step than the library's: its
parameters differ from the library's member of equal duration by ``|dp| = 0.47`` (scaled), 99.9994 % of it
in that null space, and ``h(p) + D eta`` predicts its features to ``chi2`` 0.0 against 1679 for the member
itself (doc/gait_family.md).

``D`` depends on the contact thresholds and bins of the features; the library stores it for the
library's own body weight and the estimator's default threshold (60 N) and bins (10), in
``family_tangents`` with ``family_tangent_setup = (bins, threshold_on_bw, threshold_off_bw,
TANGENT_STEP)``. Run ``python -m dualslip_ros.library.family_tangents LIBRARY.npz [--jobs 2]`` to add them
to a library file (``make library`` does after the build).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from dualslip_ros.errors import DualSlipError, StepFailure
from dualslip_ros.library.assemble import TEMPLATE_CHANNELS, resimulate
from dualslip_ros.library.family import GaitFamily
from dualslip_ros.library.family_measure import active_rows, problem_jacobian, problem_values
from dualslip_ros.library.gait_library import GaitLibrary, load_library, save_library
from dualslip_ros.library.template_features import (
    FEATURE_CHANNELS,
    FeatureUnits,
    feature_count,
    template_features,
)
from dualslip_ros.model.dual_slip import DualSlipModel
from dualslip_ros.model.optimiser import PARAM_SCALE

TANGENT_STEP = 1e-3  # scaled parameter units: the central difference's half step
DEFAULT_THRESHOLD_N = 60.0  # the estimator's default contact threshold (EstimatorConfig.contact_threshold)
DEFAULT_HYSTERESIS = 0.5  # and its contact_hysteresis
DEFAULT_BINS = 10  # and its bins_per_phase
DIRECTIONS = 2


def tangent_basis(model: DualSlipModel, speed: float, slope: float, p: np.ndarray) -> np.ndarray:
    """The family's directions at fixed step duration at gait ``p``: (2, 11), orthonormal rows in
    ``PARAM_SCALE`` units; NaN rows where the null space has fewer than two dimensions. With more (an
    inequality not active), the two of the smallest singular values."""
    val = problem_values(model, p, slope, speed)
    rows = active_rows(val, duration=True)
    jac = problem_jacobian(model, p, slope, speed)[rows]
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-6 * sv[0]))
    out = np.full((DIRECTIONS, 11), np.nan)
    null = vt[rank:][:DIRECTIONS] if rank < 11 else np.zeros((0, 11))
    out[: null.shape[0]] = null
    return out


def feature_tangents(
    model: DualSlipModel,
    speed: float,
    slope: float,
    p: np.ndarray,
    setup: tuple[int, float, float],
    units: FeatureUnits,
    phase_samples: Sequence[int],
) -> np.ndarray:
    """``D`` (2, nf): the features' derivative along each tangent of :func:`tangent_basis` (NaN where there
    is none or a displaced step cannot be simulated). ``setup``: ``(bins, threshold_on_bw,
    threshold_off_bw)``."""
    bins, on, off = setup
    out = np.full((DIRECTIONS, feature_count(bins)), np.nan)
    rows = [TEMPLATE_CHANNELS.index(c) for c in FEATURE_CHANNELS]
    for d, n in enumerate(tangent_basis(model, speed, slope, p)):
        if not np.all(np.isfinite(n)):
            continue
        f = []
        try:
            for sign in (1.0, -1.0):
                r = resimulate(model, p + sign * TANGENT_STEP * n * PARAM_SCALE, speed, slope)
                f.append(
                    template_features(r.template[rows], r.events[2], phase_samples, units, on, off, bins)[0]
                )
        except (StepFailure, DualSlipError):
            continue
        out[d] = (f[0] - f[1]) / (2.0 * TANGENT_STEP)
    return out


def default_setup(library: GaitLibrary) -> tuple[int, float, float]:
    """``(bins, threshold_on_bw, threshold_off_bw)`` of the estimator's defaults at the library's weight."""
    on = DEFAULT_THRESHOLD_N / (library.mass * library.gravity)
    return DEFAULT_BINS, on, DEFAULT_HYSTERESIS * on


def _row(args: tuple[GaitLibrary, int, tuple[int, float, float]]) -> np.ndarray:
    library, i, setup = args
    fam = library.family
    assert fam is not None
    model = DualSlipModel(library.mass, library.stiffness, library.gravity, library.nominal_length)
    units = FeatureUnits.of(library.mass, library.gravity, library.nominal_length)
    phases = [int(v) for v in library.template_phase_samples]
    nt, nm = fam.feasible.shape[1:]
    out = np.full((nt, nm, DIRECTIONS, feature_count(setup[0])), np.nan)
    for j in range(nt):
        for k in range(nm):
            if fam.feasible[i, j, k]:
                out[j, k] = feature_tangents(
                    model,
                    float(library.speeds[i]),
                    float(library.slopes[j]),
                    fam.params[i, j, k],
                    setup,
                    units,
                    phases,
                )
    return out


def with_tangents(library: GaitLibrary, jobs: int = 1) -> GaitLibrary:
    """``library`` with ``family.tangents`` and ``family.tangent_setup`` computed (raises DualSlipError
    without a family)."""
    if library.family is None:
        raise DualSlipError(f"{library.source}: no gait family (format 1): nothing to take tangents of")
    setup = default_setup(library)
    tasks = [(library, i, setup) for i in range(library.shape[0])]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            rows = list(pool.map(_row, tasks))
    else:
        rows = [_row(t) for t in tasks]
    family: GaitFamily = replace(
        library.family,
        tangents=np.stack(rows).astype(np.float32),
        tangent_setup=np.array([setup[0], setup[1], setup[2], TANGENT_STEP]),
    )
    return replace(library, family=family)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="Add the gait family's tangent feature derivatives to a library file."
    )
    p.add_argument("library", type=Path, help="library .npz (rewritten in place)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument(
        "--compact",
        action="store_true",
        help="store the templates and tangents as float16 (a stiffness slice: doc/stiffness.md)",
    )
    args = p.parse_args(argv)
    start = time.perf_counter()
    lib = with_tangents(load_library(str(args.library)), max(1, args.jobs))
    save_library(lib, args.library, compact=args.compact)
    fam = lib.family
    assert fam is not None and fam.tangents is not None
    have = np.all(np.isfinite(fam.tangents), axis=(-1, -2)) & fam.feasible
    print(
        f"{args.library}: tangents of {int(have.sum())} of {int(fam.feasible.sum())} feasible members "
        f"in {time.perf_counter() - start:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
