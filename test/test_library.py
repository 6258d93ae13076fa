"""The gait-library file: round trip, the embedded default, rejection of damaged files, interpolation."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from dualslip_ros.errors import LibraryError, ParameterError
from dualslip_ros.library.family import FAMILY_ARRAYS, GaitFamily, family_to_arrays, relative_step_time_grid
from dualslip_ros.library.gait_library import GaitLibrary, default_library_path, load_library, save_library


@pytest.fixture(scope="module")
def shipped() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def small(shipped: GaitLibrary) -> GaitLibrary:
    """A 3 x 5 corner of the shipped library (all feasible, so it is a valid library of its own)."""
    i = slice(4, 7)
    j = slice(38, 43)
    kw = {}
    for f in dataclasses.fields(GaitLibrary):
        v = getattr(shipped, f.name)
        if f.name in ("speeds",):
            v = v[i]
        elif f.name == "slopes":
            v = v[j]
        elif f.name == "slope_limits":
            v = v[i]
        elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == shipped.shape:
            v = v[i, j]
        elif isinstance(v, GaitFamily):
            v = GaitFamily(
                **{
                    n: getattr(v, n) if n == "relative_step_time" else getattr(v, n)[i, j]
                    for n in FAMILY_ARRAYS
                }
            )
        kw[f.name] = v
    kw["source"] = "<small>"
    lib = GaitLibrary(**kw)
    assert lib.feasible.all()
    return lib


def _write_raw(path: Path, lib: GaitLibrary, drop: tuple[str, ...] = (), **override: object) -> Path:
    """Write ``lib`` without any checks (to fabricate damaged files)."""
    arrays = {}
    for f in dataclasses.fields(GaitLibrary):
        if f.name == "source" or f.name in drop:
            continue
        if f.name == "family":
            if lib.family is not None:
                arrays.update({k: a for k, a in family_to_arrays(lib.family).items() if k not in drop})
            continue
        v = override.get(f.name, getattr(lib, f.name))
        arrays[f.name] = np.array(list(v)) if isinstance(v, tuple) else np.asarray(v)
    np.savez_compressed(path, **arrays)
    return path


def test_family_grid_may_reach_further_to_shorter_steps() -> None:
    r = relative_step_time_grid()  # the shipped libraries' grid
    np.testing.assert_allclose(r, [-0.36, -0.27, -0.18, -0.09, 0.0, 0.03, 0.06, 0.09, 0.12])
    np.testing.assert_allclose(relative_step_time_grid(7, 0.12, None), np.linspace(-0.12, 0.12, 7))
    assert r[r.size // 2] == 0.0  # the middle member is the default gait
    np.testing.assert_array_equal(relative_step_time_grid(1, 0.12, 0.3), [0.0])
    with pytest.raises(ParameterError, match="family range"):
        relative_step_time_grid(7, 0.12, 0.5)


def test_round_trip_keeps_every_array(small: GaitLibrary, tmp_path: Path) -> None:
    out = tmp_path / "lib.npz"
    save_library(small, out)
    again = load_library(out)
    assert again.source == str(out)
    for f in dataclasses.fields(GaitLibrary):
        if f.name == "source":
            continue
        a, b = getattr(small, f.name), getattr(again, f.name)
        if isinstance(a, GaitFamily):
            for n in FAMILY_ARRAYS:
                x, y = getattr(a, n), getattr(b, n)
                assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), n
            continue
        if isinstance(a, np.ndarray):
            assert a.shape == b.shape, f.name
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name
        else:
            assert a == b, f.name
    # readable without this package, no pickles
    with np.load(out, allow_pickle=False) as npz:
        assert int(npz["format_version"]) == 2
        assert npz["templates"].dtype == np.float32
        assert npz["family_templates"].dtype == np.float32
        assert npz["family_params"].shape == (*small.shape, small.family.size, 11)


def test_save_is_atomic_and_refuses_an_invalid_library(small: GaitLibrary, tmp_path: Path) -> None:
    out = tmp_path / "lib.npz"
    save_library(small, out)
    before = out.read_bytes()
    bad = dataclasses.replace(small, speeds=small.speeds[::-1].copy())
    with pytest.raises(LibraryError):
        save_library(bad, out)
    assert out.read_bytes() == before
    save_library(small, out)  # overwriting works
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.npz"]  # no temp files left


def test_default_library_is_packaged_and_loads() -> None:
    path = default_library_path()
    assert path.name == "gait_library.npz" and path.parent.name == "data"
    assert path.is_file()
    t0 = time.perf_counter()
    lib = load_library("")
    elapsed = time.perf_counter() - t0
    # Not a benchmark (`bench` prints the load time): a bound an order of magnitude above it, so that
    # only a pathological load path (per-cell work in Python, say) fails here on a loaded machine.
    assert elapsed < 5.0, f"loading the default library took {elapsed:.3f} s"
    assert lib.feasible_count > 0
    line = lib.describe()
    assert "\n" not in line and f"{lib.feasible_count} feasible" in line and str(path) in line


def _expect(path: Path, *words: str) -> None:
    with pytest.raises(LibraryError) as err:
        load_library(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_missing_file(tmp_path: Path) -> None:
    _expect(tmp_path / "nope.npz", "no such file")


def test_truncated_file(small: GaitLibrary, tmp_path: Path) -> None:
    good = tmp_path / "good.npz"
    save_library(small, good)
    data = good.read_bytes()
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(data[: len(data) // 2])
    _expect(bad, "npz")


def test_not_an_npz(tmp_path: Path) -> None:
    bad = tmp_path / "text.npz"
    bad.write_text("speeds,slopes\n1,2\n")
    _expect(bad, "npz")


def test_wrong_format_version(small: GaitLibrary, tmp_path: Path) -> None:
    _expect(_write_raw(tmp_path / "v3.npz", small, format_version=np.int64(3)), "format_version 3")


def test_missing_array(small: GaitLibrary, tmp_path: Path) -> None:
    _expect(_write_raw(tmp_path / "m.npz", small, drop=("templates",)), "missing", "templates")


def test_misshaped_array(small: GaitLibrary, tmp_path: Path) -> None:
    _expect(_write_raw(tmp_path / "s.npz", small, cost=small.cost[:, :-1]), "cost", "shape")


def test_templates_of_wrong_shape(small: GaitLibrary, tmp_path: Path) -> None:
    _expect(_write_raw(tmp_path / "t.npz", small, templates=small.templates[..., :-3]), "templates", "shape")


def test_nan_in_feasible_cell(small: GaitLibrary, tmp_path: Path) -> None:
    params = small.params.copy()
    params[1, 2, 9] = np.nan
    _expect(_write_raw(tmp_path / "n.npz", small, params=params), "params", "[1, 2]")
    tm = small.templates.copy()
    tm[0, 0, small.channel("force_a_y"), 5] = np.nan
    _expect(_write_raw(tmp_path / "nt.npz", small, templates=tm), "templates")


def test_nan_in_infeasible_cell_is_fine(small: GaitLibrary, tmp_path: Path) -> None:
    feasible = small.feasible.copy()
    feasible[0, 0] = False
    params = small.params.copy()
    params[0, 0] = np.nan
    reason = small.reason.copy()
    reason[0, 0] = "beyond continuation limit"
    lib = load_library(
        _write_raw(tmp_path / "ok.npz", small, feasible=feasible, params=params, reason=reason)
    )
    assert lib.feasible_count == small.feasible_count - 1


def test_inconsistent_grid(small: GaitLibrary, tmp_path: Path) -> None:
    sp = small.speeds.copy()
    sp[[0, 1]] = sp[[1, 0]]
    _expect(_write_raw(tmp_path / "sp.npz", small, speeds=sp), "speeds", "increasing")
    sl = small.slopes.copy()
    sl[2] = sl[1]
    _expect(_write_raw(tmp_path / "sl.npz", small, slopes=sl), "slopes", "increasing")
    ev = small.events.copy()
    ev[0, 0, 1] = ev[0, 0, 2] + 0.1
    _expect(_write_raw(tmp_path / "ev.npz", small, events=ev), "events")


def test_interpolation_is_exact_on_the_grid_and_linear_between(small: GaitLibrary) -> None:
    i, j = 1, 2
    v, th = float(small.speeds[i]), float(small.slopes[j])
    assert np.allclose(small.interpolate_params(v, th), small.params[i, j])
    mid_v = 0.5 * (small.speeds[i] + small.speeds[i + 1])
    expect = 0.5 * (small.params[i, j] + small.params[i + 1, j])
    assert np.allclose(small.interpolate_params(mid_v, th), expect)
    tm = small.interpolate_template(mid_v, th)
    assert tm.shape == small.templates.shape[2:]
    ci, _cj, w = small.neighbours(mid_v, 0.5 * (small.slopes[j] + small.slopes[j + 1]))
    assert len(ci) == 4 and math.isclose(float(w.sum()), 1.0) and np.allclose(w, 0.25)
    ev = small.interpolate_events(mid_v, th)
    assert np.allclose(ev, 0.5 * (small.events[i, j] + small.events[i + 1, j]))


def test_clamp_and_feasible_region(shipped: GaitLibrary) -> None:
    lo, hi = shipped.speed_range
    s, t, moved = shipped.clamp(hi + 1.0, math.radians(30.0))
    assert moved and s == hi
    _, s_hi = shipped.slope_range(s)
    assert t == s_hi and s_hi <= shipped.slopes.max()
    s, t, moved = shipped.clamp(0.5 * (lo + hi), 0.0)
    assert not moved
    # every point of the feasible region interpolates between feasible cells only
    ci, cj, w = shipped.neighbours(hi + 5.0, math.radians(-40.0))
    assert shipped.feasible[ci, cj].all() and math.isclose(float(w.sum()), 1.0)


def test_format_1_file_loads_without_a_family(small: GaitLibrary, tmp_path: Path) -> None:
    # A format 1 file as the previous writer made it: no family_* arrays.
    path = _write_raw(tmp_path / "v1.npz", dataclasses.replace(small, format_version=1, family=None))
    lib = load_library(path)
    assert lib.format_version == 1 and lib.family is None
    np.testing.assert_array_equal(lib.params, small.params)
    # A format 1 file carrying family arrays is not a format 1 file.
    with pytest.raises(LibraryError, match="format 1 library has no family"):
        save_library(dataclasses.replace(small, format_version=1), tmp_path / "bad.npz")


def test_family_arrays_are_checked(small: GaitLibrary, tmp_path: Path) -> None:
    assert small.family is not None
    _expect(
        _write_raw(tmp_path / "partial.npz", small, drop=("family_templates",)),
        "missing arrays family_templates",
    )
    fam = small.family
    bad = dataclasses.replace(fam, step_time=fam.step_time[:, :, :-1])
    _expect(
        _write_raw(tmp_path / "shape.npz", dataclasses.replace(small, family=bad)),
        "family_step_time has shape",
    )
    params = fam.params.copy()
    k = np.argwhere(fam.feasible)[0]
    params[tuple(k)] = np.nan
    _expect(
        _write_raw(
            tmp_path / "nan.npz", dataclasses.replace(small, family=dataclasses.replace(fam, params=params))
        ),
        "family_params has NaN",
    )
    events = fam.events.copy()
    events[tuple(k)][2] = events[tuple(k)][1] - 0.01
    _expect(
        _write_raw(
            tmp_path / "ev.npz", dataclasses.replace(small, family=dataclasses.replace(fam, events=events))
        ),
        "family_events are not",
    )


def test_shipped_library_holds_the_family(shipped: GaitLibrary) -> None:
    fam = shipped.family
    assert shipped.format_version == 2 and fam is not None
    np.testing.assert_allclose(fam.relative_step_time, relative_step_time_grid(), atol=1e-12)
    mid = fam.default_member
    f = shipped.feasible
    # Exact: one file, and the build stores the default gait itself as the middle member.
    np.testing.assert_array_equal(fam.params[:, :, mid][f], shipped.params[f])
    np.testing.assert_array_equal(fam.templates[:, :, mid][f], shipped.templates[f])
    # Members have the asked duration: T_k = T_0 (1 + r_k).
    t0 = shipped.events[..., 2]
    asked = t0[..., None] * (1.0 + fam.relative_step_time)
    assert np.nanmax(np.abs(np.where(fam.feasible, fam.step_time - asked, np.nan))) < 1e-9
    # Most cells hold most of their family (doc/gait_family.md gives the measured extent).
    members = fam.feasible.sum(axis=2)[f]
    assert np.mean(members >= 5) > 0.5
