"""The gait family of a cell: the periodic gaits of other step durations at the same speed and slope.

At one speed ``v`` and slope ``theta`` the constraints of Table 1 and Eqs 14-16 leave a set of
zero-cost periodic gaits, not one gait (doc/gait_family.md measures it: three-dimensional at every
sampled cell). The library samples it along the step duration ``t_END``, the coordinate a walker
chooses (cadence), at ``T_k = T_0 (1 + r_k)``, with ``T_0`` the step duration of the cell's default
gait and ``r`` the relative grid (default -36 .. +12 %, :func:`relative_step_time_grid`; member ``nf // 2``
is the default gait, ``r = 0``).

Each member is the full optimiser's gait with ``t_END = T_k`` as an added equality, continued
outwards from the default gait: member ``k +- 1`` seeds member ``k`` (warm start). Where a step fails
it is halved, down to ``min_increment`` (after a success it doubles again, up to the next member);
past that the family's feasible range ends for this continuation and the members beyond are
infeasible (NaN). The other two dimensions of the family are left to the warm start,
which selects the member nearest the seed, as the slope continuation does for the default gaits.
On the long side that stop is the edge of the branch itself (mid-stance inequality, a fold, a leg in
tension), to within one grid step, at 137 of 140 sampled cells: a steepest ascent of ``t_END`` in all
three dimensions gets no further (:func:`.family_measure.longest_step`, doc/gait_family.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dualslip_ros.errors import GaitNotFound, LibraryError, ParameterError
from dualslip_ros.library.template_features import feature_count
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, simulate_step
from dualslip_ros.model.optimiser import OptimiserSettings, solve_gait

DEFAULT_FAMILY_STEPS = 9
DEFAULT_FAMILY_RANGE = 0.12  # the long side of the grid, a fraction of T_0
# The short side reaches three times further: the family does (-18 .. -40 %, doc/gait_family.md), and so do
# the gaits of an independent implementation of the model (14-35 % shorter steps, doc/stiffness.md).
DEFAULT_FAMILY_SHORT = 0.36
# Family members are held to this residual (the default gaits are polished to it too).
FAMILY_RESIDUAL_TOLERANCE = 1e-9
# SLSQP iterations after the predictor: a member next to its seed takes 1-30; a solve that needs more
# has left the family's feasible range and wanders (seconds each), so the continuation halves instead.
FAMILY_MAX_ITERATIONS = 30


@dataclass(frozen=True)
class GaitFamily:
    """The family of every cell, sampled in step duration (arrays of doc/library_format.md).

    ``relative_step_time`` (nf,): the grid ``r_k``, ``T_k = T_0 (1 + r_k)``; ``step_time`` (ns, nt, nf)
    in s (NaN where infeasible); ``params`` (ns, nt, nf, 11); ``feasible`` (ns, nt, nf);
    ``events`` (ns, nt, nf, 3) ``(t_td, t_lo, t_end)``; ``step_length`` (ns, nt, nf) in m;
    ``templates`` (ns, nt, nf, nc, n) float32, channels and phase samples as the library's templates.
    Optional (:mod:`.family_tangents`): ``tangents`` (ns, nt, nf, 2, n_features) float32, the step
    features' derivatives along the family's two other directions, and ``tangent_setup`` (4,), the
    features' ``(bins, threshold_on_bw, threshold_off_bw)`` and the difference step they were taken with.
    """

    relative_step_time: np.ndarray
    step_time: np.ndarray
    params: np.ndarray
    feasible: np.ndarray
    events: np.ndarray
    step_length: np.ndarray
    templates: np.ndarray
    tangents: np.ndarray | None = None
    tangent_setup: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Members per cell, ``nf``."""
        return int(np.asarray(self.relative_step_time).size)

    @property
    def default_member(self) -> int:
        """Index of the default gait in the member axis (``r = 0``)."""
        return self.size // 2


FAMILY_ARRAYS: tuple[str, ...] = (
    "relative_step_time",
    "step_time",
    "params",
    "feasible",
    "events",
    "step_length",
    "templates",
)
"""Field names of :class:`GaitFamily` every family has; in the file each is prefixed ``family_``."""
OPTIONAL_FAMILY_ARRAYS: tuple[str, ...] = ("tangents", "tangent_setup")
"""Fields a family may have (both or neither), prefixed ``family_`` in the file."""


def relative_step_time_grid(
    steps: int = DEFAULT_FAMILY_STEPS,
    half_range: float = DEFAULT_FAMILY_RANGE,
    short_range: float | None = DEFAULT_FAMILY_SHORT,
) -> np.ndarray:
    """The family's grid ``r_k``: ``(steps - 1) / 2`` members on each side of the default gait (``r = 0``,
    the middle one), evenly spaced out to ``-short_range`` (None: ``half_range``) and ``+half_range``; the
    default grid is -36, -27, -18, -9, 0, +3, +6, +9, +12 %.

    The sides may differ because the family reaches much further to shorter steps (-18 .. -40 %) than to
    longer ones (doc/gait_family.md); ``steps`` is odd so that the default gait is a member."""
    short = half_range if short_range is None else short_range
    if not isinstance(steps, int) or steps < 1 or steps % 2 == 0:
        raise ParameterError(
            f"family steps must be an odd number >= 1 (the middle one is the default gait), got {steps!r}"
        )
    for value in (half_range, short):
        if not (math.isfinite(value) and 0.0 < value < 0.5):
            raise ParameterError(
                f"family range must be in (0, 50) % of the step duration, got {100 * value:g} %"
            )
    if steps == 1:
        return np.zeros(1)
    side = (steps - 1) // 2
    return np.concatenate([np.linspace(-short, 0.0, side + 1), np.linspace(0.0, half_range, side + 1)[1:]])


def family_settings(settings: OptimiserSettings) -> OptimiserSettings:
    """The optimiser settings of family members: predictor-led, residuals held to 1e-9."""
    return replace(
        settings,
        predictor_only=True,
        max_iterations=min(settings.max_iterations, FAMILY_MAX_ITERATIONS),
        residual_tolerance=min(settings.residual_tolerance, FAMILY_RESIDUAL_TOLERANCE),
    )


def family_sweep(
    model: DualSlipModel,
    speed: float,
    slope: float,
    default: np.ndarray,
    relative: np.ndarray,
    settings: OptimiserSettings,
    min_increment: float = 0.01,
) -> np.ndarray:
    """Members ``(nf, 11)`` of the family at ``(speed, slope)`` (rad) from the default gait's parameters.

    Member ``nf // 2`` is ``default`` itself; the others are continued outwards in
    ``r`` (see the module docstring). NaN rows are members beyond the family's feasible range.
    """
    relative = np.asarray(relative, dtype=float)
    nf = relative.size
    out = np.full((nf, 11), np.nan)
    mid = nf // 2
    out[mid] = default
    t0 = simulate_step(model, default, slope).t_end
    s = family_settings(settings)
    for direction in (1, -1):
        current = GaitParameters.from_array(default)
        r = 0.0
        k = mid + direction
        while 0 <= k < nf:
            target = float(relative[k])
            increment = abs(target - r)
            while True:
                trial = r + direction * increment
                reached = abs(trial - target) < 1e-12
                if reached:
                    trial = target
                try:
                    sol = solve_gait(model, speed, slope, current, s, step_time=t0 * (1.0 + trial))
                except GaitNotFound:
                    increment *= 0.5
                    if increment < min_increment:
                        break
                    continue
                current, r = sol.params, trial
                if reached:
                    out[k] = sol.params.as_array()
                    break
                # After a halved step, grow it again gently: a jump back to the full remaining gap
                # would fail and halve below min_increment where the last step size succeeded.
                increment = min(2.0 * increment, abs(target - r))
            if not np.isfinite(out[k, 0]):
                break
            k += direction
    return out


# ---- file arrays and checks ---------------------------------------------------------------------
def family_to_arrays(family: GaitFamily) -> dict[str, np.ndarray]:
    """The ``family_*`` arrays of a library file (templates float32)."""
    out: dict[str, np.ndarray] = {}
    for name in FAMILY_ARRAYS:
        a = np.asarray(getattr(family, name))
        if name == "templates":
            a = a.astype(np.float32)
        elif name == "feasible":
            a = a.astype(bool)
        else:
            a = a.astype(np.float64)
        out[f"family_{name}"] = a
    if family.tangents is not None and family.tangent_setup is not None:
        out["family_tangents"] = np.asarray(family.tangents, dtype=np.float32)
        out["family_tangent_setup"] = np.asarray(family.tangent_setup, dtype=np.float64)
    return out


def family_from_arrays(arrays: dict[str, np.ndarray]) -> GaitFamily | None:
    """The family in a file's arrays, ``None`` when it has none; :class:`LibraryError` naming missing ones."""
    present = [n for n in FAMILY_ARRAYS if f"family_{n}" in arrays]
    if not present:
        return None
    missing = [f"family_{n}" for n in FAMILY_ARRAYS if n not in present]
    if missing:
        raise LibraryError(f"missing arrays {', '.join(missing)}")
    optional = [n for n in OPTIONAL_FAMILY_ARRAYS if f"family_{n}" in arrays]
    if optional and len(optional) != len(OPTIONAL_FAMILY_ARRAYS):
        missing = [f"family_{n}" for n in OPTIONAL_FAMILY_ARRAYS if n not in optional]
        raise LibraryError(f"missing arrays {', '.join(missing)} (family_{optional[0]} needs them)")
    names = (*FAMILY_ARRAYS, *optional)
    return GaitFamily(**{n: np.asarray(arrays[f"family_{n}"]) for n in names})


def family_problem(family: GaitFamily, ns: int, nt: int, nc: int, n: int) -> str | None:
    """What breaks doc/library_format.md in ``family`` of an (ns, nt) library, or ``None``."""
    r = np.asarray(family.relative_step_time)
    if r.ndim != 1 or r.size % 2 == 0 or not np.all(np.isfinite(r)) or np.any(np.diff(r) <= 0):
        return "family_relative_step_time must be an increasing 1-D array of odd length"
    nf = r.size
    if r[nf // 2] != 0.0:
        return "family_relative_step_time must be 0 in the middle (the default gait)"
    shapes = {
        "step_time": (ns, nt, nf),
        "params": (ns, nt, nf, 11),
        "feasible": (ns, nt, nf),
        "events": (ns, nt, nf, 3),
        "step_length": (ns, nt, nf),
        "templates": (ns, nt, nf, nc, n),
    }
    for name, shape in shapes.items():
        a = np.asarray(getattr(family, name))
        if a.shape != shape:
            return f"family_{name} has shape {a.shape}, expected {shape}"
    f = np.asarray(family.feasible)
    if f.dtype != np.bool_:
        return f"family_feasible must be bool, got {f.dtype}"
    for name in ("step_time", "params", "events", "step_length"):
        a = np.asarray(getattr(family, name), dtype=float).reshape(ns, nt, nf, -1)
        if not np.all(np.isfinite(a[f])):
            return f"family_{name} has NaN/inf in a feasible member"
    ev = np.asarray(family.events)[f]
    if np.any(ev[:, 0] <= 0) or np.any(np.diff(ev, axis=1) <= 0):
        return "family_events are not 0 < t_td < t_lo < t_end in every feasible member"
    if np.any(np.abs(ev[:, 2] - np.asarray(family.step_time)[f]) > 1e-9):
        return "family_step_time differs from t_end of family_events"
    if np.any(np.asarray(family.step_length)[f] <= 0):
        return "family_step_length must be positive in feasible members"
    if family.tangents is not None:
        setup = np.asarray(family.tangent_setup, dtype=float).reshape(-1)
        if setup.size != 4 or not np.all(np.isfinite(setup)) or setup[0] < 1 or setup[0] != int(setup[0]):
            return "family_tangent_setup must be (bins >= 1, threshold_on_bw, threshold_off_bw, step)"
        nfeat = feature_count(int(setup[0]))
        tan = np.asarray(family.tangents)
        if tan.shape != (ns, nt, nf, 2, nfeat):
            return f"family_tangents has shape {tan.shape}, expected {(ns, nt, nf, 2, nfeat)}"
    return None
