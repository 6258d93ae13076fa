"""Building the offline gait library: the paper's continuation at every speed, then every cell's family.

The level gaits come first, in ascending speed order in this process (a speed without a valid
passive gait is seeded by its neighbour's level gait). The rest is split into tasks
(:mod:`.tasks`): chunks of each speed's slope continuation, one chain per direction, and the
families of a few cells at a time, submitted as soon as the cells' default gaits are known. The
tasks run on an executor: this process (``jobs=1``), a local process pool (``jobs > 1``) or any
``concurrent.futures.Executor``-like object (:mod:`.cluster` runs them on Dask).

Results come back to this process, which records them in per-speed checkpoints (written
atomically, at most every ``CHECKPOINT_INTERVAL`` s and at the end), so an interrupted build resumes
where it stopped and loses at most the last interval's results; every task is deterministic, so a
resumed build gives the same numbers as an uninterrupted one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from dualslip_ros.errors import GaitNotFound, ParameterError
from dualslip_ros.library.assemble import assemble
from dualslip_ros.library.checkpoint import SpeedCheckpoint, checkpoint_path
from dualslip_ros.library.gait_library import GaitLibrary, save_library
from dualslip_ros.library.spec import BuildSpec
from dualslip_ros.library.tasks import (
    FamilyChunk,
    SweepChunk,
    family_chunk,
    single_threaded_blas,
    sweep_chunk,
)
from dualslip_ros.model.continuation import level_gaits

__all__ = ["BuildSpec", "InlineExecutor", "Progress", "build_library", "run_tasks"]

CHECKPOINT_INTERVAL = 0.5  # s between checkpoint writes
SWEEP_CHUNK = 8  # grid gaits per continuation task
FAMILY_CELLS = 1  # cells per family task: nf - 1 gaits, finer than a (speed, member) task of nt gaits
MAX_RESUBMISSIONS = 3  # per task whose worker was lost (see run_tasks' retry)


@dataclass(frozen=True)
class Progress:
    """Gaits (default gaits and family members) found and known infeasible, of ``total``."""

    done: int
    failed: int
    total: int
    elapsed: float
    workers: int = 0  # tasks the executor runs at once (the cluster's threads on Dask)
    running: int = 0  # tasks submitted and not yet returned

    @property
    def remaining_seconds(self) -> float:
        finished = self.done + self.failed
        if finished == 0:
            return math.nan
        return self.elapsed / finished * (self.total - finished)


class InlineExecutor(Executor):
    """Runs each task at submission, in this process (``jobs=1``)."""

    workers = 1

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as a pool would
            future.set_exception(exc)
        return future


TaskRetry = Callable[[BaseException], bool]


class _Driver:
    """Submits the tasks of a build, records their results and reports progress."""

    def __init__(
        self,
        spec: BuildSpec,
        directory: Path,
        levels: list,
        executor: Executor,
        workers: Callable[[], int],
        progress: Callable[[Progress], None] | None,
        retry: TaskRetry,
    ) -> None:
        self.spec, self.executor, self.workers, self.progress, self.retry = (
            spec,
            executor,
            workers,
            progress,
            retry,
        )
        self.wanted = spec.wanted
        self.is_wanted = np.zeros(len(spec.sweep_slopes), dtype=bool)
        self.is_wanted[self.wanted] = True
        nf = spec.family_size
        self.cks = [
            SpeedCheckpoint(checkpoint_path(directory, s), spec.digest, len(spec.sweep_slopes), nf)
            for s in spec.speeds
        ]
        self.levels = levels
        self.pending: dict[Future[Any], tuple[Callable[..., Any], tuple[Any, ...], int]] = {}
        self.family_queue: list[tuple[int, tuple[int, ...]]] = []
        self.family_waiting: list[list[int]] = [[] for _ in spec.speeds]
        self.started = time.monotonic()
        self.last_save = self.started
        self.total = len(spec.speeds) * len(self.wanted) * nf

    # ---- submission ----------------------------------------------------------------------------
    def _submit(self, fn: Callable[..., Any], *args: Any, attempt: int = 0) -> None:
        self.pending[self.executor.submit(fn, *args)] = (fn, args, attempt)

    def _submit_sweep(self, i: int, side: int) -> None:
        ck = self.cks[i]
        solved = np.flatnonzero(ck.solved)
        last = int(solved.max() if side == 1 else solved.min())
        self._submit(sweep_chunk, self.spec, i, side, last, ck.params[last].copy(), SWEEP_CHUNK)

    def _queue_family(self, i: int, indices: list[int], flush: bool) -> None:
        waiting = self.family_waiting[i]
        waiting.extend(k for k in indices if self.is_wanted[k] and not self.cks[i].family_done[k])
        while len(waiting) >= FAMILY_CELLS or (flush and waiting):
            group, waiting[:] = tuple(waiting[:FAMILY_CELLS]), waiting[FAMILY_CELLS:]
            self.family_queue.append((i, group))

    def _feed_families(self) -> None:
        # Continuations are the critical path: keep only a few family tasks queued behind them.
        limit = 2 * max(1, self.workers())
        in_flight = sum(1 for fn, _, _ in self.pending.values() if fn is family_chunk)
        while self.family_queue and in_flight < limit:
            i, group = self.family_queue.pop(0)
            ck = self.cks[i]
            self._submit(family_chunk, self.spec, i, group, ck.params[list(group)].copy())
            in_flight += 1

    def start(self) -> None:
        zero = int(np.argmin(np.abs(self.spec.sweep_slopes)))
        for i, (ck, level) in enumerate(zip(self.cks, self.levels)):
            if level.params is None:
                if not ck.done.all():
                    ck.done[:] = True
                    ck.dirty = True
                continue
            if not ck.solved[zero]:
                ck.params[zero] = level.params.as_array()
                ck.solved[zero] = True
                ck.dirty = True
            for side in (1, 0):
                if not ck.done[side]:
                    self._submit_sweep(i, side)
            self._queue_family(i, list(np.flatnonzero(ck.solved)), flush=bool(ck.done.all()))
        self._feed_families()

    # ---- results -------------------------------------------------------------------------------
    def _record(self, result: SweepChunk | FamilyChunk) -> None:
        ck = self.cks[result.speed_index]
        ck.dirty = True
        if isinstance(result, SweepChunk):
            for k, p in result.gaits:
                ck.params[k] = p
                ck.solved[k] = True
            if result.finished:
                ck.done[result.side] = True
                ck.limits[result.side] = result.limit
            else:
                self._submit_sweep(result.speed_index, result.side)
            self._queue_family(result.speed_index, [k for k, _ in result.gaits], flush=bool(ck.done.all()))
        else:
            for n, k in enumerate(result.slope_indices):
                ck.family_params[k] = result.members[n]
                ck.family_done[k] = True

    def save(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self.last_save >= CHECKPOINT_INTERVAL:
            for ck in self.cks:
                if ck.dirty:
                    ck.save()
            self.last_save = now

    def report(self) -> None:
        if self.progress is None:
            return
        done = failed = 0
        nf = self.spec.family_size
        for ck in self.cks:
            cells = self.wanted
            solved = ck.solved[cells]
            fam = ck.family_done[cells]
            found = np.isfinite(ck.family_params[cells, :, 0]).sum(axis=1)
            done += int(np.count_nonzero(solved & ~fam)) + int(found[fam].sum())
            failed += int(((nf - found) * fam).sum())
            if ck.done.all():
                failed += int(np.count_nonzero(~solved)) * nf
        self.progress(
            Progress(
                done, failed, self.total, time.monotonic() - self.started, self.workers(), len(self.pending)
            )
        )

    def run(self) -> None:
        try:
            self.start()
            while self.pending:
                finished, _ = wait(
                    list(self.pending), timeout=CHECKPOINT_INTERVAL, return_when=FIRST_COMPLETED
                )
                for future in finished:
                    fn, args, attempt = self.pending.pop(future)
                    try:
                        result = future.result()
                    except Exception as exc:
                        if attempt >= MAX_RESUBMISSIONS or not self.retry(exc):
                            raise
                        self._submit(fn, *args, attempt=attempt + 1)  # a lost worker's task, again elsewhere
                        continue
                    self._record(result)
                self._feed_families()
                self.save()
                self.report()
        finally:
            self.save(force=True)
        self.report()


def _never_retry(exc: BaseException) -> bool:
    return False


def run_tasks(
    spec: BuildSpec,
    directory: Path,
    levels: list,
    executor: Executor,
    workers: Callable[[], int],
    progress: Callable[[Progress], None] | None = None,
    retry: TaskRetry = _never_retry,
) -> None:
    """Run every task of ``spec`` not yet in the checkpoints under ``directory`` on ``executor``.

    ``workers()`` says how many tasks the executor runs at once; ``retry(exc)`` whether a task that
    raised ``exc`` is to be submitted again (a lost worker) rather than end the build.
    """
    _Driver(spec, directory, levels, executor, workers, progress, retry).run()


def build_library(
    spec: BuildSpec,
    output: Path,
    jobs: int = 1,
    checkpoint_dir: Path | None = None,
    log: Callable[[str], None] = print,
    progress: Callable[[Progress], None] | None = None,
    runner: Callable[[BuildSpec, Path, list], None] | None = None,
) -> GaitLibrary:
    """Build, save atomically to ``output`` and return the library of ``spec``.

    The tasks run in this process (``jobs=1``), on a local pool of ``jobs`` processes, or with
    ``runner(spec, directory, levels)`` (e.g. :func:`dualslip_ros.library.cluster.dask_runner`).
    """
    if not 1 <= jobs <= 64:
        raise ParameterError(f"jobs must be between 1 and 64, got {jobs}")
    output = Path(output)
    directory = checkpoint_dir or output.with_name(output.name + f".{spec.digest}.ckpt")
    directory.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    with single_threaded_blas():  # as the tasks: the same numbers in any process
        levels = level_gaits(spec.model, np.array(spec.speeds), spec.settings, log)
    if runner is not None:
        runner(spec, directory, levels)
    elif jobs == 1:
        run_tasks(spec, directory, levels, InlineExecutor(), lambda: 1, progress)
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("fork")) as pool:
            run_tasks(spec, directory, levels, pool, lambda: jobs, progress)
    library = assemble(spec, directory, levels, time.monotonic() - started)
    if not library.feasible.any():
        raise GaitNotFound(no_gait_message(spec))
    save_library(library, output)
    return library


def no_gait_message(spec: BuildSpec) -> str:
    """Why a build found nothing, for its user: the wearer as the one number the gaits depend on (the
    dimensionless stiffness ``k L / (m g)``, dynamic similarity) and the region that was searched."""
    m = spec.model
    k_dimless = m.stiffness * m.nominal_length / (m.mass * m.gravity)
    return (
        f"no feasible gait for dimensionless leg stiffness k L / (m g) = {k_dimless:.1f} "
        f"(k = {m.stiffness:g} N/m, m = {m.mass:g} kg, L = {m.nominal_length:g} m) over speeds "
        f"{min(spec.speeds):g}-{max(spec.speeds):g} m/s and slopes {min(spec.slopes_deg):g}.."
        f"{max(spec.slopes_deg):g} deg; walking gaits of this model were found for k L / (m g) 8-55 at "
        "1.0-1.6 m/s and -10..10 deg (doc/stiffness.md)"
    )
