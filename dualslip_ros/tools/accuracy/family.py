"""Gaits of the evaluation set: other members of the gait family, and walkers unlike the model.

At one (speed, slope) the periodic gaits of zero cost (Eq 16) form a family; the library holds one
member per grid point (the one its warm-started continuation reaches from the walk-ratio passive
seed). The evaluation's gaits are other members, solved with :mod:`dualslip_ros.model.baseline` (scipy's
``solve_ivp`` + SLSQP, not the fast path's integrator nor its optimiser) and never seeded by the
library's parameters:

1. a passive level gait of step time ``(1 + delta) T_lib(v, 0)``
   (:func:`~dualslip_ros.model.baseline.passive_seed`), where ``T_lib`` is the library gait's step duration
   at that condition (only its timing is read); where that passive gait does not exist (a leg would
   pull), the nearest of step times 2.5, 5, 7.5, 10 % shorter or longer that does;
2. the level gait with the equality ``t_END = (1 + delta) T_lib(v, 0)``, continued in four equal
   increments of the step time from the passive seed's (the step time is the family's coordinate);
3. continued in slope by this module's own increments (1 deg, halved on failure), each with the
   equality ``t_END = (1 + delta) T_lib(v, theta)``.

``delta`` is 5-12 % for the family walks. Model-mismatch gaits use the same recipe in a model of
another leg stiffness or with leg damping, with ``delta = 0`` (only the walker differs) or, where that
has no solution, the step time free (the paper's six equalities from the passive seed). The solved
parameters are shipped in ``dualslip_ros/data/eval_gaits.csv``; a spec missing there is solved
again (seconds to a minute each). :func:`solve_all` rewrites that file; :func:`solve_missing` appends the
specs it lacks, its rows left byte for byte.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from dualslip_ros.bags.step_gaits import StepGait
from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model import baseline
from dualslip_ros.model.dual_slip import PARAM_NAMES, DualSlipModel, GaitParameters
from dualslip_ros.model.optimiser import OptimiserSettings
from dualslip_ros.model.similarity import Similarity

SLOPE_INCREMENT_DEG = 1.0
MIN_INCREMENT_DEG = 0.125
PASSIVE_OFFSETS = (
    0.0,
    -0.025,
    0.025,
    -0.05,
    0.05,
    -0.075,
    0.075,
    -0.1,
    0.1,
)  # relative to the target step time
STEP_TIME_INCREMENTS = 4
SETTINGS = OptimiserSettings(max_iterations=60)


@dataclass(frozen=True)
class GaitSpec:
    """A gait of the evaluation: condition, step-time offset from the library's and the walker's model."""

    speed: float  # m/s along the ground
    slope_deg: float
    delta: float | None  # relative step-time offset from the library gait's; None: step time free
    stiffness_factor: float = 1.0  # the walker's leg stiffness over the library model's
    damping: float = 0.0  # N s/m, leg damping the library's model does not have

    @property
    def key(self) -> str:
        d = "free" if self.delta is None else f"{self.delta:+.4f}"
        return (
            f"v{self.speed:.4f}_th{self.slope_deg:+.4f}_d{d}_k{self.stiffness_factor:.4f}_c{self.damping:.2f}"
        )

    def model(self, library: GaitLibrary) -> DualSlipModel:
        return DualSlipModel(
            library.mass, library.stiffness * self.stiffness_factor, library.gravity, library.nominal_length
        )

    def library_step_time(self, library: GaitLibrary, slope_deg: float) -> float:
        return float(library.interpolate_events(self.speed, math.radians(slope_deg))[2])

    def step_time(self, library: GaitLibrary, slope_deg: float) -> float | None:
        """The step-time equality's target (s), None where the step time is free."""
        if self.delta is None:
            return None
        return self.library_step_time(library, slope_deg) * (1.0 + self.delta)


def _shipped_path() -> Path:
    return Path(str(resources.files("dualslip_ros") / "data" / "eval_gaits.csv"))


CSV_HEADER = (
    "key",
    "speed",
    "slope_deg",
    "delta",
    "stiffness_factor",
    "damping",
    "step_time",
    "library_step_time",
    *PARAM_NAMES,
)


def load_shipped(path: Path | None = None) -> dict[str, list[float]]:
    """The shipped solved gaits' parameters by :attr:`GaitSpec.key` (empty when the file is absent)."""
    path = path or _shipped_path()
    if not path.is_file():
        return {}
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return {r["key"]: [float(r[name]) for name in PARAM_NAMES] for r in rows}


def solve_spec(library: GaitLibrary, spec: GaitSpec, log: Callable[[str], None] | None = None) -> np.ndarray:
    """The gait of ``spec`` by the recipe in the module docstring; raises GaitNotFound."""
    model = spec.model(library)
    level_time = spec.library_step_time(library, 0.0) * (1.0 + (spec.delta or 0.0))
    seed, offset = None, 0.0
    for offset in PASSIVE_OFFSETS:  # a passive gait of the target step time may not exist (a leg would pull)
        try:
            seed = baseline.passive_seed(model, spec.speed, level_time * (1.0 + offset))
            break
        except GaitNotFound:
            continue
    if seed is None:
        raise GaitNotFound(f"{spec.key}: no passive seed within +-10 % of the target step time")
    params = seed
    if spec.delta is None:
        params, _ = baseline.solve_gait(model, spec.speed, 0.0, params, SETTINGS, damping=spec.damping)
    else:
        # continued in step time (the family's coordinate here) from the passive gait's to the target
        for share in np.linspace(1.0, 0.0, STEP_TIME_INCREMENTS + 1) if offset else (0.0,):
            params, _ = baseline.solve_gait(
                model,
                spec.speed,
                0.0,
                params,
                SETTINGS,
                step_time=level_time * (1.0 + share * offset),
                damping=spec.damping,
            )
    theta, target = 0.0, spec.slope_deg
    increment = SLOPE_INCREMENT_DEG
    while abs(target - theta) > 1e-9:
        trial = theta + math.copysign(min(increment, abs(target - theta)), target - theta)
        try:
            params, _ = baseline.solve_gait(
                model,
                spec.speed,
                math.radians(trial),
                params,
                SETTINGS,
                step_time=spec.step_time(library, trial),
                damping=spec.damping,
            )
        except GaitNotFound:
            increment *= 0.5
            if increment < MIN_INCREMENT_DEG:
                raise GaitNotFound(f"{spec.key}: continuation stopped at {theta:+.3f} deg") from None
            continue
        theta = trial
        if log:
            log(f"{spec.key}: {theta:+.3f} deg")
    return params.as_array()


def _solved_row(library: GaitLibrary, spec: GaitSpec, log: Callable[[str], None]) -> list[object] | None:
    """The CSV row of ``spec`` solved now (None, logged, where it has no solution)."""
    try:
        p = solve_spec(library, spec)
    except GaitNotFound as exc:
        log(f"{spec.key}: FAILED {exc}")
        return None
    st = baseline.simulate(spec.model(library), p, math.radians(spec.slope_deg), spec.damping)
    lib_time = spec.library_step_time(library, spec.slope_deg)
    log(f"{spec.key}: step time {st.t_end:.4f} s, library's {lib_time:.4f} s")
    return [
        spec.key,
        spec.speed,
        spec.slope_deg,
        "" if spec.delta is None else spec.delta,
        spec.stiffness_factor,
        spec.damping,
        repr(st.t_end),
        repr(lib_time),
        *map(repr, map(float, p)),
    ]


def solve_all(
    library: GaitLibrary, specs: list[GaitSpec], path: Path, log: Callable[[str], None] = print
) -> int:
    """Solve ``specs`` and write them to ``path`` (the shipped CSV); returns how many failed."""
    rows = [row for spec in specs if (row := _solved_row(library, spec, log)) is not None]
    with path.open("w", newline="") as fh:
        fh.write(
            "# Gaits of the accuracy evaluation, solved by dualslip_ros.tools.accuracy.family with the "
            "scipy\n# baseline, never seeded by the library; regenerate: "
            "python -m dualslip_ros.tools.accuracy.cli --solve-gaits FILE\n"
        )
        writer = csv.writer(fh)
        writer.writerow(CSV_HEADER)
        writer.writerows(rows)
    return len(specs) - len(rows)


def solve_missing(
    library: GaitLibrary, specs: list[GaitSpec], path: Path, log: Callable[[str], None] = print
) -> int:
    """Solve the ``specs`` that ``path`` (an existing gaits CSV) lacks and append them, its rows left as
    they are (what ``solve_all`` would write for them); returns how many failed."""
    if not path.is_file():
        raise ParameterError(f"{path}: no gaits file to add to (write one with --solve-gaits)")
    have = load_shipped(path)
    missing = [spec for spec in specs if spec.key not in have]
    rows = [row for spec in missing if (row := _solved_row(library, spec, log)) is not None]
    with path.open("a", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return len(missing) - len(rows)


def spec_params(library: GaitLibrary, spec: GaitSpec, shipped: dict[str, list[float]]) -> np.ndarray:
    """The shipped parameters of ``spec``, else solved now."""
    if spec.key in shipped:
        return np.asarray(shipped[spec.key], dtype=float)
    return solve_spec(library, spec)


def baseline_step(
    library: GaitLibrary, spec: GaitSpec, params: np.ndarray, sim: Similarity | None = None
) -> StepGait:
    """The step of ``params`` sampled with the baseline integrator (for ``walk_synthesis.stitch``), carried
    over by ``sim`` to a dynamically similar walker of another mass and leg length (None: the library's)."""
    model = spec.model(library)
    slope = math.radians(spec.slope_deg)
    st = baseline.simulate(model, params, slope, spec.damping, dense=True)
    gait = GaitParameters.from_array(params)
    sim = sim or Similarity(1.0, 1.0, 1.0, 1.0)

    def sample(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        pos, vel, fa, fb = baseline.sample_dense(
            model, params, st, np.asarray(local) / sim.time, spec.damping
        )
        return pos * sim.length, vel * sim.speed, fa * sim.force, fb * sim.force

    return StepGait(
        start=(gait.x_i * sim.length, gait.y_i * sim.length),
        end=(float(st.state_end[0]) * sim.length, float(st.state_end[1]) * sim.length),
        step_length=st.d * sim.length,
        duration=st.t_end * sim.time,
        sample=sample,
    )
