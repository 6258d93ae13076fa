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
        ct=t,
        cv=v,
        ta=t,
        fa=v,
        tb=t,
        fb=v,
        lo_b_prev=0.05,
        td_b=0.3,
        lo_a=0.6,
        td_a_next=0.95,
        sin_s=np.sin(slopes),
        cos_s=np.cos(slopes),
        bins=bins,
        speed_unit=1.0,
        weight=1.0,
        time_unit=1.0,
        velocity_noise=0.01,
        grf_noise=0.01,
        event_time_noise=0.01,
        offset_free=False,
    )
    features = np.zeros((2, nt, nf))
    feasible = np.ones((2, nt), dtype=np.bool_)
    rows32 = features.astype(np.float32)
    chi2 = _search.chi2_grid(
        z=z, var=var + 1.0, model_var=np.ones(nf), features=rows32, feasible=feasible, huber=3.0
    )
    _search.chi2_window(
        z=z,
        var=var + 1.0,
        model_var=np.ones(nf),
        features=rows32,
        feasible=feasible,
        huber=3.0,
        i_lo=0,
        i_hi=1,
        j_lo=0,
        j_hi=1,
        j_step=1,
    )
    for prior in (np.zeros(0), np.ones(5)):
        _search.best_node(chi2=chi2, speeds=np.arange(2.0), slopes=np.arange(2.0), prior=prior, gate=16.0)
    cells = np.array([[0, 1, 0, 1]], dtype=np.int64)
    _search.solve_cells(z=z, var=var + 1.0, model_var=np.ones(nf), features=features, cells=cells)
    cell_ok = np.ones((1, 1), dtype=np.bool_)
    _search.solve_near(
        z=z, var=var + 1.0, model_var=np.ones(nf), features=features, cell_ok=cell_ok, i=0, j=0
    )
    member_features, directions = np.ascontiguousarray(features[:, :, None, :]), np.zeros((2, nt, 1, 3, nf))
    member_feasible, weight = np.ones((2, nt, 1), dtype=np.bool_), np.ones_like(z)
    family = {
        "z": z,
        "var": var + 1.0,
        "weight": weight,
        "model_var": np.ones(nf),
        "features": member_features,
        "directions": directions,
        "feasible": member_feasible,
        "prior": np.eye(3),
    }
    _family.family_profile(**family, i_lo=0, i_hi=2, j_lo=0, j_hi=nt, k_lo=0, k_hi=1)
    _family.family_step(**family, speeds=np.arange(2.0), slopes=np.arange(float(nt)), i=0, j=0, k=0)
    weighted = np.zeros(nt, dtype=np.bool_)
    _family.huber_columns(
        z=z,
        var=var + 1.0,
        model_var=np.ones(nf),
        template=member_features[0, 0, 0],
        huber=3.0,
        c_lo=0,
        c_hi=nt,
        weight=weight,
        weighted=weighted,
    )
