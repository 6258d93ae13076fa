"""The gait library file, format 2 (doc/library_format.md): its constants and its checks.

:func:`check_library` raises a one-line :class:`~dualslip_ros.errors.LibraryError` where a library in memory
breaks the format (format 1 or 2): scalars, grid, parameter names, template channels, the arrays' shapes,
NaN in feasible cells, event order, template time channels, and the gait family
(:func:`~dualslip_ros.library.family.family_problem`). :mod:`.gait_library` reads and writes the files.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import numpy as np

from dualslip_ros.errors import LibraryError
from dualslip_ros.library.family import family_problem
from dualslip_ros.model.dual_slip import PARAM_NAMES

if TYPE_CHECKING:
    from dualslip_ros.library.gait_library import GaitLibrary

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
ALWAYS_DEFINED: tuple[str, ...] = REQUIRED_CHANNELS[:9]
FLOAT_SCALARS = ("mass", "stiffness", "gravity", "nominal_length")
STRING_SCALARS = ("package_version", "build_settings")
NAME_TUPLES = ("param_names", "template_channels")


def check_library(lib: GaitLibrary) -> None:
    """Raise :class:`LibraryError` (one line) if ``lib`` breaks doc/library_format.md (format 1 or 2)."""
    src = lib.source

    def fail(problem: str) -> None:
        raise LibraryError(f"{src}: {problem}")

    if lib.format_version not in READABLE_VERSIONS:
        fail(f"format_version {lib.format_version} is not supported (this reader reads 1 and 2)")
    if lib.format_version == 1 and lib.family is not None:
        fail("a format 1 library has no family")
    for scalar in FLOAT_SCALARS:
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
    defined = [lib.template_channels.index(c) for c in ALWAYS_DEFINED]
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
