"""The gait library: periodic gaits of the actuated dual-SLIP on a (speed, slope) grid (format 2).

The file layout is doc/library_format.md. Format 2 adds the gait family of every cell
(:class:`~dualslip_ros.library.family.GaitFamily`, :attr:`GaitLibrary.family`); a format 1 file
still loads, with ``family = None``. This module reads, checks and writes it, and answers the
questions the estimator asks of it: which cells are feasible, what the slope limits are at a
speed, and what the gait looks like at a continuous ``(speed, slope)`` between grid points.

Interpolation is bilinear over the four surrounding grid cells (:mod:`.grid`),
``g(v, theta) = sum_c w_c g_c`` with ``w_c = (1 - |u_c|)(1 - |s_c|)`` and ``u, s`` the fractional
grid coordinates, renormalised over the corners that are feasible. Between neighbouring periodic
gaits this is a first-order approximation of the periodic gait at the intermediate condition; it
is exact at the grid points and continuous everywhere inside the feasible region.
"""

from __future__ import annotations

import functools
import importlib.resources
import json
import math
import os
import pathlib
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field, fields

import numpy as np

from dualslip_ros.errors import LibraryError
from dualslip_ros.library import grid
from dualslip_ros.library.family import (
    FAMILY_ARRAYS,
    OPTIONAL_FAMILY_ARRAYS,
    GaitFamily,
    family_from_arrays,
    family_problem,
    family_to_arrays,
)
from dualslip_ros.model.dual_slip import PARAM_NAMES

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)  # format 1: no family
REQUIRED_CHANNELS: tuple[str, ...] = (
    "t",
    "x",
    "y",
    "xdot",
    "ydot",
    "force_a_x",
    "force_a_y",
    "force_b_x",
    "force_b_y",
    "free_length_a",
    "free_length_b",
    "length_a",
    "length_b",
)
# The arrays a compact file holds as float16 (3 significant digits: 0.5 N of a 1 kN force, 1 mm/s of a
# speed; doc/stiffness.md measures what that costs the match). Readers get float32.
COMPACT_ARRAYS: tuple[str, ...] = ("templates", "family_templates", "family_tangents")
# Channels that are defined over the whole step (free/actual lengths are NaN out of contact).
_ALWAYS_DEFINED: tuple[str, ...] = REQUIRED_CHANNELS[:9]
_SCALARS_FLOAT = ("mass", "stiffness", "gravity", "nominal_length")
_SCALARS_STR = ("package_version", "build_settings")
_TUPLES = ("param_names", "template_channels")


@dataclass(frozen=True)
class GaitLibrary:
    """A gait library in memory; fields are the arrays of doc/library_format.md, in the same order."""

    format_version: int
    package_version: str
    build_settings: str
    mass: float
    stiffness: float
    gravity: float
    nominal_length: float
    speeds: np.ndarray
    slopes: np.ndarray
    param_names: tuple[str, ...]
    params: np.ndarray
    feasible: np.ndarray
    reason: np.ndarray
    events: np.ndarray
    step_length: np.ndarray
    cost: np.ndarray
    tie_break_value: np.ndarray
    residual_eq: np.ndarray
    residual_ineq: np.ndarray
    min_grf_margin: np.ndarray
    slope_limits: np.ndarray
    template_phase_samples: np.ndarray
    template_channels: tuple[str, ...]
    templates: np.ndarray
    family: GaitFamily | None = None
    source: str = field(default="the library being built", compare=False)

    # ---- shape of the grid -------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return int(self.speeds.size), int(self.slopes.size)

    @property
    def feasible_count(self) -> int:
        return int(np.count_nonzero(self.feasible))

    @property
    def dimensionless_stiffness(self) -> float:
        """``k L0 / (m g)`` of the model the library was built with."""
        return self.stiffness * self.nominal_length / (self.mass * self.gravity)

    def channel(self, name: str) -> int:
        """Row index of template channel ``name`` (raises LibraryError if the library lacks it)."""
        try:
            return self.template_channels.index(name)
        except ValueError:
            raise LibraryError(f"{self.source}: no template channel {name!r}") from None

    def param(self, name: str) -> int:
        """Index of gait parameter ``name`` in ``params[..., :]``."""
        try:
            return self.param_names.index(name)
        except ValueError:
            raise LibraryError(f"{self.source}: no gait parameter {name!r}") from None

    def describe(self) -> str:
        """One line for logs: grid, feasible count and range, source."""
        ns, nt = self.shape
        if self.feasible_count:
            ii, jj = np.nonzero(self.feasible)
            rng = (
                f"speed {self.speeds[ii].min():.2f}-{self.speeds[ii].max():.2f} m/s, "
                f"slope {math.degrees(self.slopes[jj].min()):+.2f} to "
                f"{math.degrees(self.slopes[jj].max()):+.2f} deg"
            )
        else:
            rng = "no feasible gait"
        return (
            f"gait library v{self.format_version} ({self.package_version}): {ns} speeds x {nt} slopes, "
            f"{self.feasible_count} feasible ({rng}), m={self.mass:g} kg, k={self.stiffness:g} N/m, "
            f"L0={self.nominal_length:g} m, from {self.source}"
        )

    # ---- feasible region ---------------------------------------------------------------------
    @functools.cached_property  # a frozen library: computed once (the estimator asks every step)
    def speed_range(self) -> tuple[float, float]:
        """Lowest and highest speed (m/s) with at least one feasible gait."""
        rows = np.nonzero(self.feasible.any(axis=1))[0]
        if rows.size == 0:
            raise LibraryError(f"{self.source}: the library has no feasible gait")
        return float(self.speeds[rows[0]]), float(self.speeds[rows[-1]])

    def on_edge(self, speed: float, slope: float) -> bool:
        """Whether ``(speed, slope)`` (m/s, rad) lies on the edge of the feasible region: a walk may be beyond
        it, so a match there bounds the intent rather than measures it."""
        lo, hi = self.speed_range
        s_lo, s_hi = self.slope_range(speed)
        return min(speed - lo, hi - speed) < 1e-6 or min(slope - s_lo, s_hi - slope) < 1e-6

    def slope_range(self, speed: float) -> tuple[float, float]:
        """Feasible slope interval (rad) at ``speed``, linear between the speed rows' feasible extremes.

        Per row the interval is the lowest and highest feasible grid slope (the grid cells the
        estimator can match); ``speed`` is clamped to :attr:`speed_range`.
        """
        speeds, lo_row, hi_row = self._row_slope_extremes
        lo, hi = self.speed_range
        s = min(max(float(speed), lo), hi)
        return float(np.interp(s, speeds, lo_row)), float(np.interp(s, speeds, hi_row))

    @functools.cached_property
    def _row_slope_extremes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The speeds of the rows with a feasible gait and their lowest and highest feasible slope."""
        big = np.where(self.feasible, self.slopes[None, :], np.inf)
        small = np.where(self.feasible, self.slopes[None, :], -np.inf)
        lo, hi = big.min(axis=1), small.max(axis=1)
        none = ~self.feasible.any(axis=1)
        return self.speeds[~none], lo[~none], hi[~none]

    def clamp(self, speed: float, slope: float) -> tuple[float, float, bool]:
        """``(speed, slope)`` clamped into the feasible region and whether anything was clamped."""
        lo, hi = self.speed_range
        s = min(max(float(speed), lo), hi)
        lo, hi = self.slope_range(s)
        t = min(max(float(slope), lo), hi)
        return s, t, bool(s != speed or t != slope)

    # ---- interpolation between grid cells ----------------------------------------------------
    def neighbours(self, speed: float, slope: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feasible corner cells ``(i, j)`` around ``(speed, slope)`` and their bilinear weights.

        The point is clamped to the grid; weights are renormalised over the feasible corners. If
        no corner is feasible the nearest feasible cell is returned with weight 1 (:func:`.grid.corners`).
        """
        (ci, cj), w = grid.corners(
            (self.speeds, self.slopes), (speed, slope), self.feasible, f"{self.source}: the library"
        )
        return ci, cj, w

    def interpolate_params(self, speed: float, slope: float) -> np.ndarray:
        """Gait parameters (11,) at a continuous ``(speed, slope)``, bilinear between feasible cells."""
        ci, cj, w = self.neighbours(speed, slope)
        return np.tensordot(w, self.params[ci, cj], axes=1)

    def interpolate_events(self, speed: float, slope: float) -> np.ndarray:
        """``(t_td, t_lo, t_end)`` (s) at a continuous ``(speed, slope)``."""
        ci, cj, w = self.neighbours(speed, slope)
        return np.tensordot(w, self.events[ci, cj], axes=1)

    def interpolate_template(self, speed: float, slope: float) -> np.ndarray:
        """Template (nc, n) at a continuous ``(speed, slope)``; NaN where a leg is out of contact.

        Rows are interpolated sample by sample: the templates are uniform in time within each
        phase, so sample ``m`` of every cell is the same phase fraction.
        """
        ci, cj, w = self.neighbours(speed, slope)
        return np.tensordot(w, self.templates[ci, cj].astype(float), axes=1)


_KNOWN_ARRAYS = frozenset(
    [f.name for f in fields(GaitLibrary) if f.name not in ("source", "family")]
    + [f"family_{n}" for n in (*FAMILY_ARRAYS, *OPTIONAL_FAMILY_ARRAYS)]
)


# ---- reading, checking, writing ----------------------------------------------------------------
def default_library_path() -> pathlib.Path:
    """The embedded default library, ``dualslip_ros/data/gait_library.npz`` (via importlib.resources)."""
    return pathlib.Path(str(importlib.resources.files("dualslip_ros").joinpath("data", "gait_library.npz")))


def load_library(path: str | os.PathLike[str] | None = None) -> GaitLibrary:
    """Read and check a library file; ``None`` or ``""`` loads the embedded default library.

    Raises :class:`LibraryError` with one line ``"<path>: <problem>"`` for a missing, truncated or
    foreign file, another format version, missing or mis-shaped arrays, NaN in a feasible cell or
    an inconsistent grid.
    """
    p = default_library_path() if path is None or str(path) == "" else pathlib.Path(path)
    if not p.is_file():
        raise LibraryError(
            f"{p}: no such file" + (" (the default library is not installed)" if path in (None, "") else "")
        )
    arrays: dict[str, np.ndarray] = {}
    try:
        with np.load(p, allow_pickle=False) as npz:
            for name in npz.files:
                if name in _KNOWN_ARRAYS:  # others (a later format's additions) are not read
                    arrays[name] = npz[name]
                    if name in COMPACT_ARRAYS and arrays[name].dtype == np.float16:
                        arrays[name] = arrays[name].astype(np.float32)  # a compact file, computed in float32
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as exc:
        raise LibraryError(
            f"{p}: not a readable .npz archive (truncated or not a gait library): {exc}"
        ) from None
    return _from_arrays(arrays, str(p))


def _from_arrays(arrays: dict[str, np.ndarray], source: str) -> GaitLibrary:
    names = [f.name for f in fields(GaitLibrary) if f.name not in ("source", "family")]
    missing = [n for n in names if n not in arrays]
    if "format_version" in missing:
        raise LibraryError(f"{source}: not a gait library (no format_version array)")
    try:
        version = int(arrays["format_version"])
    except (TypeError, ValueError):
        raise LibraryError(f"{source}: format_version is not an integer") from None
    if version not in READABLE_VERSIONS:
        raise LibraryError(f"{source}: format_version {version} is not supported (this reader reads 1 and 2)")
    if missing:
        raise LibraryError(f"{source}: missing arrays {', '.join(missing)}")
    kw: dict[str, object] = {"format_version": version, "source": source}
    try:
        for n in _SCALARS_FLOAT:
            kw[n] = float(arrays[n])
        for n in _SCALARS_STR:
            kw[n] = str(arrays[n])
        for n in _TUPLES:
            kw[n] = tuple(str(s) for s in np.asarray(arrays[n]).reshape(-1))
    except (TypeError, ValueError) as exc:
        raise LibraryError(f"{source}: a scalar or name array has the wrong type ({exc})") from None
    for n in names:
        if n not in kw:
            kw[n] = np.asarray(arrays[n])
    try:
        kw["family"] = family_from_arrays(arrays) if version >= 2 else None
    except LibraryError as exc:
        raise LibraryError(f"{source}: {exc}") from None
    # kw holds each field read from the file, typed only as it was read: check_library validates it next.
    lib = GaitLibrary(**kw)  # type: ignore[arg-type]
    check_library(lib)
    return lib


def check_library(lib: GaitLibrary) -> None:
    """Raise :class:`LibraryError` (one line) if ``lib`` breaks doc/library_format.md (format 1 or 2)."""
    src = lib.source

    def fail(problem: str) -> None:
        raise LibraryError(f"{src}: {problem}")

    if lib.format_version not in READABLE_VERSIONS:
        fail(f"format_version {lib.format_version} is not supported (this reader reads 1 and 2)")
    if lib.format_version == 1 and lib.family is not None:
        fail("a format 1 library has no family")
    for scalar in _SCALARS_FLOAT:
        v = getattr(lib, scalar)
        if not (math.isfinite(v) and v > 0):
            fail(f"{scalar} must be a positive finite number, got {v!r}")
    try:
        json.loads(lib.build_settings)
    except ValueError:
        fail("build_settings is not JSON")
    sp, sl = np.asarray(lib.speeds), np.asarray(lib.slopes)
    if sp.ndim != 1 or sl.ndim != 1 or sp.size < 1 or sl.size < 1:
        fail(f"speeds and slopes must be non-empty 1-D arrays, got shapes {sp.shape} and {sl.shape}")
    if not (np.all(np.isfinite(sp)) and np.all(np.isfinite(sl))):
        fail("speeds or slopes contain NaN/inf")
    if np.any(np.diff(sp) <= 0):
        fail("speeds are not strictly increasing")
    if np.any(np.diff(sl) <= 0):
        fail("slopes are not strictly increasing")
    if sp.min() <= 0:
        fail("speeds must be positive")
    if np.abs(sl).max() >= math.pi / 2:
        fail("slopes must be in radians within (-90, 90) deg")
    if tuple(lib.param_names) != PARAM_NAMES:
        fail(f"param_names must be {', '.join(PARAM_NAMES)}")
    missing_ch = [c for c in REQUIRED_CHANNELS if c not in lib.template_channels]
    if missing_ch:
        fail(f"template_channels lack {', '.join(missing_ch)}")
    ns, nt = sp.size, sl.size
    nph = np.asarray(lib.template_phase_samples)
    if nph.shape != (3,) or not np.issubdtype(nph.dtype, np.integer) or np.any(nph < 2):
        fail(f"template_phase_samples must be 3 integers >= 2, got {nph!r}")
    nc, n = len(lib.template_channels), int(nph.sum())
    shapes = {
        "params": (ns, nt, len(PARAM_NAMES)),
        "feasible": (ns, nt),
        "reason": (ns, nt),
        "events": (ns, nt, 3),
        "step_length": (ns, nt),
        "cost": (ns, nt),
        "tie_break_value": (ns, nt),
        "residual_eq": (ns, nt, 6),
        "residual_ineq": (ns, nt, 3),
        "min_grf_margin": (ns, nt),
        "slope_limits": (ns, 2),
        "templates": (ns, nt, nc, n),
    }
    for name, shape in shapes.items():
        a = np.asarray(getattr(lib, name))
        if a.shape != shape:
            fail(f"{name} has shape {a.shape}, expected {shape}")
    if lib.feasible.dtype != np.bool_:
        fail(f"feasible must be bool, got {lib.feasible.dtype}")
    if lib.reason.dtype.kind != "U":
        fail(f"reason must be a unicode string array, got {lib.reason.dtype}")
    if not lib.feasible.any():
        fail("no feasible gait in the library")
    f = lib.feasible
    for name in ("params", "events", "step_length", "cost", "residual_eq", "residual_ineq", "min_grf_margin"):
        a = np.asarray(getattr(lib, name), dtype=float)
        if not np.all(np.isfinite(a[f])):
            i, j = np.argwhere((~np.isfinite(a.reshape(ns, nt, -1))).any(axis=2) & f)[0]
            fail(
                f"{name} has NaN/inf in feasible cell [{i}, {j}] "
                f"(speed {sp[i]:.3f} m/s, slope {math.degrees(sl[j]):+.3f} deg)"
            )
    ev = lib.events[f]
    if np.any(ev[:, 0] <= 0) or np.any(np.diff(ev, axis=1) <= 0):
        fail("events are not 0 < t_td < t_lo < t_end in every feasible cell")
    if np.any(lib.step_length[f] <= 0):
        fail("step_length must be positive in feasible cells")
    rows = lib.feasible.any(axis=1)
    if not np.all(np.isfinite(lib.slope_limits[rows])):
        fail("slope_limits has NaN at a speed with feasible gaits")
    if np.any(lib.slope_limits[rows, 0] > lib.slope_limits[rows, 1]):
        fail("slope_limits lower bound above upper bound")
    tmpl = lib.templates[f]
    defined = [lib.template_channels.index(c) for c in _ALWAYS_DEFINED]
    if not np.all(np.isfinite(tmpl[:, defined, :])):
        fail("templates have NaN/inf in an always-defined channel of a feasible cell")
    t = tmpl[:, lib.template_channels.index("t"), :]
    if np.any(np.diff(t, axis=1) < -1e-6) or np.any(np.abs(t[:, 0]) > 1e-6):
        fail("template time channel does not start at 0 and increase")
    ends = lib.events[f][:, 2]
    if np.any(np.abs(t[:, -1] - ends) > 1e-3 * np.maximum(ends, 1e-3)):
        fail("template time channel does not end at t_end of events")
    if lib.family is not None:
        problem = family_problem(lib.family, ns, nt, nc, n)
        if problem is not None:
            fail(problem)


def atomic_write_npz(path: pathlib.Path, arrays: dict[str, np.ndarray], compressed: bool = False) -> None:
    """Write an .npz so that ``path`` is either the old file or the complete new one: a temporary file
    in the same directory, fsync, os.replace, fsync of the directory. Mode 0644, like a plain write
    (mkstemp's 0600 would hide a library from the user running the node)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "wb") as fh:
            # numpy's stubs let **arrays bind to savez's keyword-only allow_pickle; the keys are array names.
            (np.savez_compressed if compressed else np.savez)(fh, **arrays)  # type: ignore[arg-type]
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_library(library: GaitLibrary, path: str | os.PathLike[str], compact: bool = False) -> None:
    """Check and write ``library`` atomically: temp file in the same directory, fsync, os.replace.

    ``compact``: the arrays of :data:`COMPACT_ARRAYS` stored as float16 (a stiffness slice's file:
    :mod:`.stiffness_set`), read back as float32."""
    check_library(library)
    dest = pathlib.Path(path)
    arrays: dict[str, np.ndarray] = {}
    for f in fields(GaitLibrary):
        if f.name == "source":
            continue
        if f.name == "family":
            if library.family is not None:
                arrays.update(family_to_arrays(library.family))
            continue
        v = getattr(library, f.name)
        if f.name == "format_version":
            arrays[f.name] = np.array(int(v), dtype=np.int64)
        elif f.name in _SCALARS_FLOAT:
            arrays[f.name] = np.array(float(v), dtype=np.float64)
        elif f.name in _SCALARS_STR:
            arrays[f.name] = np.array(str(v))
        elif f.name in _TUPLES:
            arrays[f.name] = np.array([str(s) for s in v])
        elif f.name == "templates":
            arrays[f.name] = np.asarray(v, dtype=np.float32)
        elif f.name == "template_phase_samples":
            arrays[f.name] = np.asarray(v, dtype=np.int64)
        elif f.name == "reason":
            arrays[f.name] = np.asarray(v).astype(str)
        else:
            arrays[f.name] = np.asarray(v)
    if compact:
        for name in COMPACT_ARRAYS:
            if name in arrays:
                arrays[name] = arrays[name].astype(np.float16)
    atomic_write_npz(dest, arrays, compressed=True)
