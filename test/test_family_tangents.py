"""The gait family's two unsampled directions: tangents of the zero-cost set, the features' derivatives along
them, and the library arrays that hold them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.errors import LibraryError
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.library.assemble import TEMPLATE_CHANNELS, resimulate
from dualslip_ros.library.family import family_to_arrays
from dualslip_ros.library.family_measure import active_rows, problem_values, project
from dualslip_ros.library.family_tangents import (
    DEFAULT_BINS,
    DEFAULT_HYSTERESIS,
    DEFAULT_THRESHOLD_N,
    TANGENT_STEP,
    default_setup,
    feature_tangents,
    tangent_basis,
)
from dualslip_ros.library.family_tangents import main as tangents_main
from dualslip_ros.library.gait_library import GaitLibrary, load_library, save_library
from dualslip_ros.library.template_features import FEATURE_CHANNELS, FeatureUnits, template_features
from dualslip_ros.model.dual_slip import DualSlipModel
from dualslip_ros.model.optimiser import PARAM_SCALE

# The shipped file holds the tangents in float16 (a compact file: 11 significant bits, half an ulp 2^-11 of
# the value) of what the module computes to 1e-4 on another CPU.
STORED_RTOL = 1e-4 + 2.0**-11

CELL = (8, 19, 3)  # 1.40 m/s, -5.25 deg, the member 4 % shorter than the default gait


@pytest.fixture(scope="module")
def shipped() -> GaitLibrary:
    return load_library(None)


def _model(lib: GaitLibrary) -> DualSlipModel:
    return DualSlipModel(lib.mass, lib.stiffness, lib.gravity, lib.nominal_length)


def _gait(lib: GaitLibrary) -> tuple[float, float, np.ndarray]:
    i, j, k = CELL
    fam = lib.family
    assert fam is not None and fam.feasible[i, j, k]
    return float(lib.speeds[i]), float(lib.slopes[j]), fam.params[i, j, k]


def _features(lib: GaitLibrary, p: np.ndarray, speed: float, slope: float) -> np.ndarray:
    r = resimulate(_model(lib), p, speed, slope)
    rows = [TEMPLATE_CHANNELS.index(c) for c in FEATURE_CHANNELS]
    bins, on, off = default_setup(lib)
    units = FeatureUnits.of(lib.mass, lib.gravity, lib.nominal_length)
    return template_features(r.template[rows], r.events[2], lib.template_phase_samples, units, on, off, bins)[
        0
    ]


def test_tangents_are_orthonormal_and_keep_the_constraints(shipped: GaitLibrary) -> None:
    speed, slope, p = _gait(shipped)
    model = _model(shipped)
    basis = tangent_basis(model, speed, slope, p)
    assert basis.shape == (2, 11) and np.all(np.isfinite(basis))
    np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-10)
    val = problem_values(model, p, slope, speed)
    rows = active_rows(val, duration=True)
    # A step along a tangent leaves the active constraints and the step duration off by O(eps^2) only: ten
    # times smaller a step, a hundred times smaller a violation (a direction out of the set: ten times).
    violation = []
    for eps in (1e-2, 1e-3):
        moved = problem_values(model, p + eps * basis[0] * PARAM_SCALE, slope, speed)
        violation.append(float(np.max(np.abs(moved[rows] - val[rows]))))
    assert violation[0] / violation[1] > 50.0


def test_the_tangents_setup_is_the_estimators_default() -> None:
    """The library layer cannot import the estimator's config: its copies of the defaults must agree."""
    cfg = EstimatorConfig()
    assert (
        cfg.contact_threshold,
        cfg.contact_hysteresis,
        cfg.bins_per_phase,
    ) == (DEFAULT_THRESHOLD_N, DEFAULT_HYSTERESIS, DEFAULT_BINS)


def test_shipped_tangents_are_what_the_module_computes(shipped: GaitLibrary) -> None:
    fam = shipped.family
    assert fam is not None and fam.tangents is not None and fam.tangent_setup is not None
    bins, on, off = default_setup(shipped)
    np.testing.assert_allclose(fam.tangent_setup, [bins, on, off, TANGENT_STEP])
    speed, slope, p = _gait(shipped)
    units = FeatureUnits.of(shipped.mass, shipped.gravity, shipped.nominal_length)
    d = feature_tangents(
        _model(shipped), speed, slope, p, (bins, on, off), units, shipped.template_phase_samples
    )
    np.testing.assert_allclose(fam.tangents[CELL], d, rtol=STORED_RTOL, atol=1e-4 * np.nanmax(np.abs(d)))
    # every feasible member has a direction, most have both (76 % measured: 99 % of the default gaits, 46 %
    # of the -36 % members, where the family's short side nears its end)
    have = np.all(np.isfinite(fam.tangents), axis=(-1, -2)) & fam.feasible
    some = np.any(np.all(np.isfinite(fam.tangents), axis=-1), axis=-1) & fam.feasible
    assert have.sum() > 0.7 * fam.feasible.sum() and some.sum() == fam.feasible.sum()


def test_features_follow_the_tangents_linearly(shipped: GaitLibrary) -> None:
    """A gait of the family 0.1 (scaled units) along a tangent, at the same duration: its features are the
    member's plus ``D eta`` to a small fraction of how far they moved."""
    speed, slope, p = _gait(shipped)
    model = _model(shipped)
    fam = shipped.family
    assert fam is not None and fam.tangents is not None
    basis = tangent_basis(model, speed, slope, p)
    val = problem_values(model, p, slope, speed)
    rows = active_rows(val, duration=True)
    eta = np.array([0.1, -0.05])
    moved = project(model, p + (eta @ basis) * PARAM_SCALE, rows, slope, speed, val[rows])
    f0, f1 = _features(shipped, p, speed, slope), _features(shipped, moved, speed, slope)
    predicted = f0 + eta @ fam.tangents[CELL].astype(float)
    assert np.linalg.norm(f1 - predicted) < 0.05 * np.linalg.norm(f1 - f0)


def test_tangent_arrays_round_trip_and_are_checked(shipped: GaitLibrary, tmp_path: Path) -> None:
    i, j = slice(4, 7), slice(38, 43)
    fam = shipped.family
    assert fam is not None and fam.tangents is not None
    kw = {}
    for f in dataclasses.fields(GaitLibrary):
        v = getattr(shipped, f.name)
        if f.name == "speeds" or f.name == "slope_limits":
            v = v[i]
        elif f.name == "slopes":
            v = v[j]
        elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == shipped.shape:
            v = v[i, j]
        kw[f.name] = v
    small_family = dataclasses.replace(
        fam,
        **{n: getattr(fam, n)[i, j] for n in ("step_time", "params", "feasible", "events", "step_length")},
        templates=fam.templates[i, j],
        tangents=fam.tangents[i, j],
    )
    small = GaitLibrary(**{**kw, "family": small_family, "source": "<small>"})
    path = tmp_path / "t.npz"
    save_library(small, path)
    back = load_library(path).family
    assert back is not None and back.tangents is not None and back.tangent_setup is not None
    np.testing.assert_array_equal(back.tangents, small_family.tangents)
    np.testing.assert_array_equal(back.tangent_setup, fam.tangent_setup)
    # one of the two optional arrays alone, or tangents of the wrong shape, are refused by name
    arrays = dict(np.load(path))
    del arrays["family_tangent_setup"]
    np.savez_compressed(tmp_path / "half.npz", **arrays)
    with pytest.raises(LibraryError, match="family_tangent_setup"):
        load_library(tmp_path / "half.npz")
    bad = dataclasses.replace(small_family, tangents=small_family.tangents[..., :-1])
    with pytest.raises(LibraryError, match="family_tangents has shape"):
        save_library(dataclasses.replace(small, family=bad), tmp_path / "bad.npz")
    assert "family_tangents" in family_to_arrays(small_family)
    # the command adds them to a file without: the same numbers as the shipped library's
    plain = dataclasses.replace(
        small, family=dataclasses.replace(small_family, tangents=None, tangent_setup=None)
    )
    bare = tmp_path / "bare.npz"
    save_library(plain, bare)
    assert load_library(bare).family.tangents is None  # type: ignore[union-attr]
    assert tangents_main([str(bare)]) == 0
    added = load_library(bare).family
    assert added is not None and added.tangents is not None
    np.testing.assert_allclose(
        added.tangents, small_family.tangents, rtol=STORED_RTOL, atol=1e-6, equal_nan=True
    )
