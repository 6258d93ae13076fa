"""The library's stiffness axis: the embedded set, loading a file or a directory, compact files, bad sets."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.errors import LibraryError
from dualslip_ros.library.gait_library import default_library_path, load_library, save_library
from dualslip_ros.library.stiffness_set import SLICE_DIRECTORY, StiffnessSet, load_stiffness_set, subsample

FLOAT16_EPS = 2.0**-11  # float16's relative rounding (11 significant bits)


@pytest.fixture(scope="module")
def embedded() -> StiffnessSet:
    return load_stiffness_set(None)


def test_embedded_set_spans_the_wearers(embedded: StiffnessSet) -> None:
    k = embedded.stiffness
    assert embedded.size >= 5
    assert np.all(np.diff(k) > 0)
    assert k[0] <= 16.5 and k[-1] >= 35.0  # where people's walking stiffness lies (about 15-35)
    assert np.max(np.diff(np.log(k))) < math.log(1.3)  # no gap wider than 30 %
    primary = embedded.primary_library
    assert primary.source == str(default_library_path())
    assert math.isclose(primary.dimensionless_stiffness, 25.48, abs_tol=0.01)
    for lib in embedded.libraries:  # one model: only the stiffness differs
        model = (lib.mass, lib.nominal_length, lib.gravity)
        assert model == (primary.mass, primary.nominal_length, primary.gravity)


def test_embedded_set_fits_the_size_budget_and_shares_one_member_grid(embedded: StiffnessSet) -> None:
    files = [Path(lib.source) for lib in embedded.libraries]
    assert sum(f.stat().st_size for f in files) < 60e6  # the budget for the shipped libraries' data
    grids = {tuple(np.round(lib.family.relative_step_time, 9)) for lib in embedded.libraries if lib.family}
    assert len(grids) == 1 and min(next(iter(grids))) <= -0.3  # the family's short side reaches far


def test_comparable_libraries_share_one_grid_and_the_primary_is_subsampled(embedded: StiffnessSet) -> None:
    libs = embedded.comparable()
    ref = libs[0]
    for lib in libs:
        np.testing.assert_array_equal(lib.speeds, ref.speeds)
        np.testing.assert_allclose(lib.slopes, ref.slopes, atol=1e-9)
    sub, full = libs[embedded.primary], embedded.primary_library
    ii = [int(np.argmin(np.abs(full.speeds - v))) for v in sub.speeds]
    jj = [int(np.argmin(np.abs(full.slopes - t))) for t in sub.slopes]
    cells = np.ix_(ii, jj)
    np.testing.assert_array_equal(sub.feasible, full.feasible[cells])
    np.testing.assert_array_equal(sub.params, full.params[cells])  # the same numbers, not recomputed
    assert sub.family is not None and full.family is not None and full.family.tangents is not None
    np.testing.assert_array_equal(sub.family.templates, full.family.templates[cells])
    assert sub.family.tangents is not None
    np.testing.assert_array_equal(sub.family.tangents, full.family.tangents[cells])


def test_a_file_is_a_set_of_one_and_a_directory_all_its_libraries(tmp_path: Path) -> None:
    one = load_stiffness_set(default_library_path())
    assert one.size == 1 and one.comparable() == one.libraries
    slices = sorted((default_library_path().parent / SLICE_DIRECTORY).glob("*.npz"))
    for f in slices[:2]:
        shutil.copy(f, tmp_path / f.name)
    two = load_stiffness_set(tmp_path)
    assert two.size == 2
    assert two.libraries[two.primary].source == str(sorted(tmp_path.glob("*.npz"))[1])  # the middle one
    shutil.copy(default_library_path(), tmp_path / "gait_library.npz")
    three = load_stiffness_set(tmp_path)
    assert three.primary_library.source.endswith("gait_library.npz")


def test_bad_sets_are_refused_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(LibraryError, match="without any gait library"):
        load_stiffness_set(tmp_path)
    with pytest.raises(LibraryError, match="no such file"):
        load_stiffness_set(tmp_path / "missing.npz")
    lib = load_library(sorted((default_library_path().parent / SLICE_DIRECTORY).glob("*.npz"))[0])
    with pytest.raises(LibraryError, match="nearly the same k L/\\(m g\\)"):
        StiffnessSet((lib, dataclasses.replace(lib, source="again")), 0, "test")
    heavier = dataclasses.replace(lib, mass=90.0, stiffness=lib.stiffness * 2.0, source="heavier")
    with pytest.raises(LibraryError, match="another mass"):
        StiffnessSet((lib, heavier), 0, "test")
    with pytest.raises(LibraryError, match="at least one"):
        StiffnessSet((), 0, "test")
    assert lib.family is not None
    other_grid = dataclasses.replace(lib.family, relative_step_time=lib.family.relative_step_time * 0.5)
    regridded = dataclasses.replace(lib, family=other_grid, stiffness=lib.stiffness * 2.0, source="regridded")
    with pytest.raises(LibraryError, match="shares one member grid"):
        StiffnessSet((lib, regridded), 0, "test")
    primary = load_library(None)
    assert lib.dimensionless_stiffness < primary.dimensionless_stiffness
    narrow = subsample(lib, lib.speeds[:3], lib.slopes[:5])
    stiffer = dataclasses.replace(narrow, stiffness=lib.stiffness * 2.0, source="narrow")
    with pytest.raises(LibraryError, match="different speed and slope grids"):
        StiffnessSet((lib, primary, stiffer), 1, "test").comparable()
    with pytest.raises(LibraryError, match="does not contain"):
        subsample(narrow, lib.speeds, lib.slopes)


def test_compact_file_is_float16_on_disk_and_float32_within_its_rounding(tmp_path: Path) -> None:
    lib = load_library(sorted((default_library_path().parent / SLICE_DIRECTORY).glob("*.npz"))[0])
    small = subsample(lib, lib.speeds[:2], lib.slopes[:3])
    path = tmp_path / "compact.npz"
    save_library(small, path, compact=True)
    with np.load(path) as npz:
        assert npz["family_templates"].dtype == np.float16
        assert npz["templates"].dtype == np.float16
        assert npz["params"].dtype == np.float64  # the gaits themselves stay exact
    back = load_library(path)
    assert back.family is not None and small.family is not None
    assert back.family.templates.dtype == np.float32
    a, b = small.family.templates, back.family.templates
    ok = np.isfinite(a)
    np.testing.assert_array_equal(ok, np.isfinite(b))
    # float16 keeps 11 significant bits: each value within half an ulp of its float32
    np.testing.assert_array_less(np.abs(a[ok] - b[ok]), FLOAT16_EPS * np.abs(a[ok]) + 1e-7)
    np.testing.assert_array_equal(back.params, small.params)
