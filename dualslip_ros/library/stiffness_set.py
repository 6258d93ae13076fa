"""Gait libraries of one model at several leg stiffnesses: the library's stiffness axis.

The gaits of the actuated dual-SLIP depend on the wearer through one number, the dimensionless leg
stiffness ``k~ = k L / (m g)`` (dynamic similarity: mass, leg length and gravity only scale them). A
:class:`StiffnessSet` holds one :class:`~.gait_library.GaitLibrary` per ``k~`` (a *slice*), sorted by
it; the estimator matches a step against each and finds the wearer's ``k~`` from which fits best
(:mod:`dualslip_ros.estimator.fusion.measures.stiffness_fit`).

The embedded set (``load_stiffness_set(None)``) is the default library (``data/gait_library.npz``, the
*primary*: the paper's 80 kg, 20 kN/m, 1 m model, ``k~ = 25.5``) and the slices in
``data/stiffness/*.npz``, each built by ``build_library --stiffness`` on a coarser grid and stored compact
(float16 templates). Fits are compared between slices on one grid, so every slice shares the slices'
grid, and the primary's grid contains it: :meth:`StiffnessSet.comparable` is each library on that grid
(the primary subsampled, its cells exactly as built).
"""

from __future__ import annotations

import math
import os
import pathlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields, replace

import numpy as np

from dualslip_ros.errors import LibraryError
from dualslip_ros.library.family import GaitFamily
from dualslip_ros.library.gait_library import GaitLibrary, default_library_path, load_library

SLICE_DIRECTORY = "stiffness"  # beside the default library, in the package's data
MIN_SEPARATION = 0.02  # relative k~ between two slices; closer ones are one slice twice
_GRID_TOLERANCE = 1e-9  # a grid value of a slice equals the primary's within this (m/s, rad)


@dataclass(frozen=True)
class StiffnessSet:
    """Libraries of one model at several dimensionless stiffnesses (see the module docstring).

    ``libraries`` are sorted by ``k~``; ``primary`` indexes the one that is matched at full resolution
    where the wearer's ``k~`` is nearest it (the default library); ``source`` names where they came from.
    """

    libraries: tuple[GaitLibrary, ...]
    primary: int
    source: str

    def __post_init__(self) -> None:
        if not self.libraries:
            raise LibraryError(f"{self.source}: a stiffness set needs at least one library")
        k = self.stiffness
        if np.any(np.diff(k) < 0.0):
            raise LibraryError(f"{self.source}: the libraries are not sorted by k L/(m g)")
        close = np.diff(np.log(k)) < MIN_SEPARATION
        if np.any(close):
            i = int(np.argmax(close))
            raise LibraryError(
                f"{self.source}: {self.libraries[i].source} and {self.libraries[i + 1].source} have nearly "
                f"the same k L/(m g) ({k[i]:.2f}, {k[i + 1]:.2f})"
            )
        if not 0 <= self.primary < len(self.libraries):
            raise LibraryError(f"{self.source}: primary index {self.primary} out of range")
        first = self.libraries[0]
        for lib in self.libraries[1:]:  # one model but its stiffness: one similarity to the wearer
            if (lib.mass, lib.nominal_length, lib.gravity) != (
                first.mass,
                first.nominal_length,
                first.gravity,
            ):
                raise LibraryError(
                    f"{self.source}: {lib.source} has another mass, leg length or gravity than "
                    f"{first.source} (a stiffness set holds one model at several leg stiffnesses)"
                )
            if _members(lib) != _members(first):  # the member coordinate of a fit must mean one step time
                raise LibraryError(
                    f"{self.source}: {lib.source} samples the gait family at relative step times "
                    f"{_members(lib)}, {first.source} at {_members(first)} (a stiffness set shares one "
                    "member grid)"
                )

    @property
    def stiffness(self) -> np.ndarray:
        """``k~ = k L / (m g)`` of every library, ascending."""
        return np.array([lib.dimensionless_stiffness for lib in self.libraries])

    @property
    def size(self) -> int:
        return len(self.libraries)

    @property
    def range(self) -> tuple[float, float]:
        """Lowest and highest ``k~`` of the set."""
        k = self.stiffness
        return float(k[0]), float(k[-1])

    @property
    def primary_library(self) -> GaitLibrary:
        return self.libraries[self.primary]

    def nearest(self, stiffness: float) -> int:
        """Index of the library whose ``k~`` is nearest ``stiffness`` (in ratio: log k~)."""
        return int(np.argmin(np.abs(np.log(self.stiffness) - math.log(max(stiffness, 1e-9)))))

    def describe(self) -> str:
        """One line for logs: the slices' k~ and the primary's description."""
        ks = ", ".join(f"{k:.1f}" for k in self.stiffness)
        return f"{self.size} stiffness slices k L/(m g) = {ks}; primary: {self.primary_library.describe()}"

    def comparable(self) -> tuple[GaitLibrary, ...]:
        """Every library on the slices' common grid (the primary subsampled to it where it is finer), so
        that fits against them compare (:mod:`dualslip_ros.estimator.fusion.measures.stiffness_fit`); a set of
        one is itself."""
        if self.size == 1:
            return self.libraries
        others = [lib for i, lib in enumerate(self.libraries) if i != self.primary]
        ref = others[0]
        for lib in others[1:]:
            if not (_same(lib.speeds, ref.speeds) and _same(lib.slopes, ref.slopes)):
                raise LibraryError(
                    f"{self.source}: the slices {ref.source} and {lib.source} are on different speed and "
                    "slope grids (fits against them would not compare)"
                )
        out = list(self.libraries)
        out[self.primary] = subsample(self.primary_library, ref.speeds, ref.slopes)
        return tuple(out)


def _members(lib: GaitLibrary) -> tuple[float, ...]:
    """``lib``'s family grid in % (rounded: equal grids built from one recipe), ``()`` without a family."""
    if lib.family is None:
        return ()
    return tuple(round(100.0 * float(r), 6) for r in lib.family.relative_step_time)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= _GRID_TOLERANCE))


def _indices(grid: np.ndarray, wanted: np.ndarray, what: str, source: str) -> np.ndarray:
    idx = np.searchsorted(grid, wanted - _GRID_TOLERANCE)
    idx = np.clip(idx, 0, grid.size - 1)
    if not np.all(np.abs(grid[idx] - wanted) <= _GRID_TOLERANCE):
        raise LibraryError(f"{source}: its {what} grid does not contain the stiffness slices' grid")
    return idx


def subsample(lib: GaitLibrary, speeds: np.ndarray, slopes: np.ndarray) -> GaitLibrary:
    """``lib`` restricted to the grid ``speeds`` x ``slopes`` (each value one of ``lib``'s): its cells as
    they are, the slope limits kept (they are the continuation's, not the grid's)."""
    ii = _indices(lib.speeds, np.asarray(speeds), "speed", lib.source)
    jj = _indices(lib.slopes, np.asarray(slopes), "slope", lib.source)
    cells = np.ix_(ii, jj)
    kw: dict[str, object] = {}
    for f in fields(GaitLibrary):
        v = getattr(lib, f.name)
        if f.name == "speeds":
            kw[f.name] = lib.speeds[ii]
        elif f.name == "slopes":
            kw[f.name] = lib.slopes[jj]
        elif f.name == "slope_limits":
            kw[f.name] = lib.slope_limits[ii]
        elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == lib.shape:
            kw[f.name] = v[cells]
    if lib.family is not None:
        fam = lib.family
        sub: dict[str, object] = {}
        for f in fields(GaitFamily):
            v = getattr(fam, f.name)
            if isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == lib.shape:
                sub[f.name] = v[cells]
        kw["family"] = replace(fam, **sub)  # type: ignore[arg-type]
    return replace(lib, **kw)  # type: ignore[arg-type]


def as_stiffness_set(library: GaitLibrary | StiffnessSet) -> StiffnessSet:
    """``library`` as a stiffness set: a single library is a set of one (its stiffness then not fitted)."""
    if isinstance(library, StiffnessSet):
        return library
    return StiffnessSet((library,), 0, library.source)


def load_stiffness_set(path: str | os.PathLike[str] | None = None) -> StiffnessSet:
    """The libraries at ``path``: ``None`` or ``""`` the embedded set (the default library and its slices),
    a library file a set of that one (the wearer's stiffness is then the library's, not fitted), a
    directory every ``*.npz`` in it (the primary: ``gait_library.npz`` if there, else the middle one).
    Raises :class:`LibraryError` (one line) for a missing path or a library that does not load."""
    if path is None or str(path) == "":
        primary = default_library_path()
        files = [primary, *sorted((primary.parent / SLICE_DIRECTORY).glob("*.npz"))]
        source = "the embedded stiffness set"
    else:
        p = pathlib.Path(path)
        if p.is_dir():
            files = sorted(p.glob("*.npz"))
            if not files:
                raise LibraryError(f"{p}: a directory without any gait library (*.npz)")
            named = [f for f in files if f.name == "gait_library.npz"]
            primary = named[0] if named else files[len(files) // 2]
            source = str(p)
        else:
            files, primary, source = [p], p, str(p)
    # zlib's inflate and the float16 widening release the GIL: the files load side by side, one per core
    # (the default library on one, its four slices, as large together, on the other)
    with ThreadPoolExecutor(max_workers=max(1, min(len(files), os.cpu_count() or 1))) as pool:
        libs = list(pool.map(load_library, files))
    order = sorted(range(len(libs)), key=lambda i: libs[i].dimensionless_stiffness)
    return StiffnessSet(tuple(libs[i] for i in order), order.index(files.index(primary)), source)
