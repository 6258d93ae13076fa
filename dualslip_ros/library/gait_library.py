"""The gait library: periodic gaits of the actuated dual-SLIP on a (speed, slope) grid (format 2).

The file layout is doc/library_format.md. Format 2 adds the gait family of every cell
(:class:`~dualslip_ros.library.family.GaitFamily`, :attr:`GaitLibrary.family`); a format 1 file
still loads, with ``family = None``. This module reads and writes it (checked against the format by
:func:`~dualslip_ros.library.library_format.check_library`), and answers the questions the estimator
asks of it: which cells are feasible, what the slope limits are at a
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
    family_to_arrays,
)
from dualslip_ros.library.library_format import (
    COMPACT_ARRAYS,
    FLOAT_SCALARS,
    NAME_TUPLES,
    READABLE_VERSIONS,
    STRING_SCALARS,
    check_library,
)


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
        for n in FLOAT_SCALARS:
            kw[n] = float(arrays[n])
        for n in STRING_SCALARS:
            kw[n] = str(arrays[n])
        for n in NAME_TUPLES:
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
        elif f.name in FLOAT_SCALARS:
            arrays[f.name] = np.array(float(v), dtype=np.float64)
        elif f.name in STRING_SCALARS:
            arrays[f.name] = np.array(str(v))
        elif f.name in NAME_TUPLES:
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
