"""The matching kernels compiled before the first step: numba compiles a kernel at its first call, which
would stall the first step of a running estimator by seconds.
"""

from __future__ import annotations

import numpy as np

from dualslip_ros.estimator.matching import _family_kernels as _family
from dualslip_ros.estimator.matching import _match_kernels as _kernels
from dualslip_ros.estimator.matching import _search_kernels as _search
from dualslip_ros.library.template_features import feature_count


def compile_kernels() -> None:
    """Compile (or load from numba's cache) every kernel of :mod:`._match_kernels`, :mod:`._search_kernels`
    and :mod:`._family_kernels` for the types matching uses, on a toy step, so that no step of a running
    estimator waits for the compiler."""
    k = _kernels
    t = np.linspace(0.0, 1.0, 101)
    v = np.stack([np.ones_like(t), np.cos(2.0 * np.pi * t)], axis=1)
    slopes = np.zeros(2)
    bins, nt = 2, 2
    nf = feature_count(bins)
    _, z, var, _, _ = k.observe(
        t,
        v,
        t,
        v,
        t,
        v,
        0.05,
        0.3,
        0.6,
        0.95,
        np.sin(slopes),
        np.cos(slopes),
        bins,
        1.0,
        1.0,
        1.0,
        0.01,
        0.01,
        0.01,
        False,
    )
    features = np.zeros((2, nt, nf))
    feasible = np.ones((2, nt), dtype=np.bool_)
    chi2 = _search.chi2_grid(z, var + 1.0, np.ones(nf), features.astype(np.float32), feasible, 3.0)
    _search.chi2_window(z, var + 1.0, np.ones(nf), features.astype(np.float32), feasible, 3.0, 0, 1, 0, 1, 1)
    for prior in (np.zeros(0), np.ones(5)):
        _search.best_node(chi2, np.arange(2.0), np.arange(2.0), prior, 16.0)
    _search.solve_cells(z, var + 1.0, np.ones(nf), features, np.array([[0, 1, 0, 1]], dtype=np.int64))
    _search.solve_near(z, var + 1.0, np.ones(nf), features, np.ones((1, 1), dtype=np.bool_), 0, 0)
    member_features, directions = np.ascontiguousarray(features[:, :, None, :]), np.zeros((2, nt, 1, 3, nf))
    member_feasible, weight = np.ones((2, nt, 1), dtype=np.bool_), np.ones_like(z)
    _family.family_profile(
        z, var + 1.0, weight, np.ones(nf), member_features, directions, member_feasible, np.eye(3),
        0, 2, 0, nt, 0, 1,
    )  # fmt: skip
    _family.family_step(
        z, var + 1.0, weight, np.ones(nf), member_features, directions, member_feasible, np.eye(3),
        np.arange(2.0), np.arange(float(nt)), 0, 0, 0,
    )  # fmt: skip
    weighted = np.zeros(nt, dtype=np.bool_)
    _family.huber_columns(z, var + 1.0, np.ones(nf), member_features[0, 0, 0], 3.0, 0, nt, weight, weighted)
