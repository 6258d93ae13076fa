"""Building the offline gait library: the paper's continuation at every speed of a grid.

Work is split by speed (one process per speed), after the level gaits, which are found in ascending
speed order because a speed without a valid passive gait is seeded by its neighbour's level gait.
Every solved grid gait is checkpointed at once (one small file per speed, written atomically), so an
interrupted build resumes where it stopped and loses no computed gait; the continuation is
deterministic, so a resumed build gives the same numbers as an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from dualslip_ros import __version__
from dualslip_ros.errors import DualSlipError
from dualslip_ros.library.gait_library import GaitLibrary, atomic_write_npz, save_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.continuation import LevelGait, SweepPoint, level_gaits, sweep_direction
from dualslip_ros.model.dual_slip import PARAM_NAMES, DualSlipModel, GaitParameters, simulate_step, trajectory
from dualslip_ros.model.optimiser import GaitSolution, OptimiserSettings

TEMPLATE_CHANNELS = (
    "t", "x", "y", "xdot", "ydot",
    "force_a_x", "force_a_y", "force_b_x", "force_b_y",
    "free_length_a", "free_length_b", "length_a", "length_b",
)
TEMPLATE_PHASE_SAMPLES = (40, 30, 40)
CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class BuildSpec:
    """Everything that determines a library's numbers (its hash names the checkpoints)."""

    speeds: tuple[float, ...]
    slopes_deg: tuple[float, ...]
    model: DualSlipModel = field(default_factory=DualSlipModel)
    settings: OptimiserSettings = field(default_factory=OptimiserSettings)
    min_increment_deg: float = 0.25 / 16

    def __post_init__(self) -> None:
        if not self.speeds or not self.slopes_deg:
            raise ValueError("a build needs at least one speed and one slope")
        if list(self.speeds) != sorted(set(self.speeds)) or list(self.slopes_deg) != sorted(set(self.slopes_deg)):
            raise ValueError("speeds and slopes must be strictly increasing")

    def as_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.as_json().encode()).hexdigest()[:16]

    @property
    def sweep_slopes(self) -> np.ndarray:
        """Grid slopes plus 0, where every continuation starts (rad)."""
        return np.radians(np.array(sorted(set(self.slopes_deg) | {0.0})))


@dataclass(frozen=True)
class Progress:
    done: int
    failed: int
    total: int
    elapsed: float

    @property
    def remaining_seconds(self) -> float:
        finished = self.done + self.failed
        if finished == 0:
            return math.nan
        return self.elapsed / finished * (self.total - finished)


@dataclass
class _SpeedCheckpoint:
    """Grid gaits solved so far at one speed (indices into ``BuildSpec.sweep_slopes``)."""

    path: Path
    digest: str
    n_slopes: int
    params: np.ndarray = field(init=False)
    solved: np.ndarray = field(init=False)
    done: np.ndarray = field(init=False)  # direction finished: [down, up]
    limits: np.ndarray = field(init=False)  # last feasible slope (rad): [down, up]

    def __post_init__(self) -> None:
        self.params = np.full((self.n_slopes, 11), np.nan)
        self.solved = np.zeros(self.n_slopes, dtype=bool)
        self.done = np.zeros(2, dtype=bool)
        self.limits = np.full(2, np.nan)
        if self.path.exists():
            try:
                with np.load(self.path, allow_pickle=False) as z:
                    if int(z["version"]) == CHECKPOINT_VERSION and str(z["digest"]) == self.digest:
                        self.params, self.solved = z["params"], z["solved"]
                        self.done, self.limits = z["done"], z["limits"]
            except (OSError, ValueError, KeyError):
                pass  # an unreadable checkpoint is recomputed, never trusted

    def save(self) -> None:
        atomic_write_npz(self.path, {
            "version": np.array(CHECKPOINT_VERSION), "digest": np.array(self.digest),
            "params": self.params, "solved": self.solved, "done": self.done, "limits": self.limits,
        })

    def record(self, index: int, sol: GaitSolution) -> None:
        self.params[index] = sol.params.as_array()
        self.solved[index] = True
        self.save()


def _checkpoint_path(directory: Path, speed: float) -> Path:
    return directory / f"speed_{speed:.4f}.npz"


def _sweep_speed(spec: BuildSpec, level: LevelGait, directory: Path) -> None:
    """Both continuation directions at one speed, resuming from its checkpoint (runs in a worker)."""
    slopes = spec.sweep_slopes
    ck = _SpeedCheckpoint(_checkpoint_path(directory, level.speed), spec.digest, len(slopes))
    zero = int(np.argmin(np.abs(slopes)))
    if level.params is None:
        ck.done[:] = True
        ck.save()
        return
    if not ck.solved[zero]:
        ck.params[zero] = level.params.as_array()
        ck.solved[zero] = True
        ck.save()
    for side, direction in ((1, 1), (0, -1)):
        if ck.done[side]:
            continue
        solved = np.flatnonzero(ck.solved)
        last = int(solved.max() if direction > 0 else solved.min())
        start = SweepPoint(last, GaitParameters.from_array(ck.params[last]))
        limit = sweep_direction(
            spec.model, level.speed, start, slopes, direction, spec.settings, spec.min_increment_deg, ck.record
        )
        ck.limits[side] = limit
        ck.done[side] = True
        ck.save()


def _count(spec: BuildSpec, directory: Path, wanted: np.ndarray) -> tuple[int, int]:
    done = failed = 0
    for speed in spec.speeds:
        ck = _SpeedCheckpoint(_checkpoint_path(directory, speed), spec.digest, len(spec.sweep_slopes))
        n_solved = int(np.count_nonzero(ck.solved[wanted]))
        done += n_solved
        if ck.done.all():
            failed += len(wanted) - n_solved
    return done, failed


def build_library(
    spec: BuildSpec,
    output: Path,
    jobs: int = 1,
    checkpoint_dir: Path | None = None,
    log: Callable[[str], None] = print,
    progress: Callable[[Progress], None] | None = None,
) -> GaitLibrary:
    """Build, save atomically to ``output`` and return the library of ``spec``."""
    output = Path(output)
    directory = checkpoint_dir or output.with_name(output.name + f".{spec.digest}.ckpt")
    directory.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    sweep = spec.sweep_slopes
    wanted = np.array([int(np.argmin(np.abs(sweep - math.radians(s)))) for s in spec.slopes_deg])
    total = len(spec.speeds) * len(wanted)
    levels = level_gaits(spec.model, np.array(spec.speeds), spec.settings, log)

    def report() -> None:
        if progress is not None:
            done, failed = _count(spec, directory, wanted)
            progress(Progress(done, failed, total, time.monotonic() - started))

    if jobs <= 1:
        for level in levels:
            _sweep_speed(spec, level, directory)
            report()
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("fork")) as pool:
            futures = [pool.submit(_sweep_speed, spec, level, directory) for level in levels]
            while not all(f.done() for f in futures):
                report()
                time.sleep(0.5)
            for f in futures:
                f.result()
    report()
    library = assemble(spec, directory, levels, wanted, time.monotonic() - started)
    save_library(library, output)
    return library


def assemble(
    spec: BuildSpec, directory: Path, levels: list[LevelGait], wanted: np.ndarray, wall_time: float
) -> GaitLibrary:
    """Turn the checkpoints into a library: re-simulate each gait for its events and templates."""
    model = spec.model
    ns, nt = len(spec.speeds), len(wanted)
    sweep = spec.sweep_slopes
    params = np.full((ns, nt, 11), np.nan)
    feasible = np.zeros((ns, nt), dtype=bool)
    reason = np.full((ns, nt), "", dtype="<U160")
    events = np.full((ns, nt, 3), np.nan)
    step_length = np.full((ns, nt), np.nan)
    cost = np.full((ns, nt), np.nan)
    tie = np.full((ns, nt), np.nan)
    res_eq = np.full((ns, nt, 6), np.nan)
    res_ineq = np.full((ns, nt, 3), np.nan)
    margin = np.full((ns, nt), np.nan)
    limits = np.full((ns, 2), np.nan)
    n_samples = int(sum(TEMPLATE_PHASE_SAMPLES))
    templates = np.full((ns, nt, len(TEMPLATE_CHANNELS), n_samples), np.nan, dtype=np.float32)
    for i, speed in enumerate(spec.speeds):
        ck = _SpeedCheckpoint(_checkpoint_path(directory, speed), spec.digest, len(sweep))
        if not ck.done.all():
            raise DualSlipError(f"checkpoint for speed {speed:.3f} m/s is incomplete in {directory}")
        limits[i] = ck.limits
        for j, k in enumerate(wanted):
            if not ck.solved[k]:
                if levels[i].params is None:
                    reason[i, j] = levels[i].note[:160]
                else:
                    lim = ck.limits[0] if sweep[k] < 0 else ck.limits[1]
                    reason[i, j] = f"beyond the continuation limit of {math.degrees(lim):+.3f} deg at this speed"
                continue
            p = ck.params[k]
            slope = float(sweep[k])
            out = np.empty(K.N_EVAL)
            K.evaluate(p, model.consts(slope), float(speed), model.step_size, model.t_max, out)
            step = simulate_step(model, p, slope)
            traj = trajectory(model, p, slope, step, TEMPLATE_PHASE_SAMPLES)
            params[i, j] = p
            feasible[i, j] = True
            events[i, j] = (step.t_td, step.t_lo, step.t_end)
            step_length[i, j] = step.step_length
            cost[i, j] = out[0]
            res_eq[i, j] = out[1:7]
            res_ineq[i, j] = out[7:10]
            margin[i, j] = step.min_normal_grf_margin
            templates[i, j] = np.vstack([
                traj.t, traj.position.T, traj.velocity.T, traj.force_a.T, traj.force_b.T,
                traj.free_length_a, traj.free_length_b, traj.length_a, traj.length_b,
            ])
        # The tie-break value depends on each gait's seed; record the effort measure, which does not.
        gl = model.gravity * model.nominal_length
        tie[i] = (params[i, :, 8] ** 2 + params[i, :, 9] ** 2) / gl + (params[i, :, 3] / model.nominal_length - 1) ** 2
    settings = json.loads(spec.as_json())
    settings["wall_time_s"] = round(wall_time, 2)
    settings["level_gaits"] = [lv.note for lv in levels]
    return GaitLibrary(
        format_version=1,
        package_version=__version__,
        build_settings=json.dumps(settings, sort_keys=True),
        mass=model.mass,
        stiffness=model.stiffness,
        gravity=model.gravity,
        nominal_length=model.nominal_length,
        speeds=np.array(spec.speeds, dtype=float),
        slopes=np.radians(np.array(spec.slopes_deg, dtype=float)),
        param_names=PARAM_NAMES,
        params=params,
        feasible=feasible,
        reason=reason,
        events=events,
        step_length=step_length,
        cost=cost,
        tie_break_value=tie,
        residual_eq=res_eq,
        residual_ineq=res_ineq,
        min_grf_margin=margin,
        slope_limits=limits,
        template_phase_samples=np.array(TEMPLATE_PHASE_SAMPLES, dtype=np.int64),
        template_channels=TEMPLATE_CHANNELS,
        templates=templates,
    )
