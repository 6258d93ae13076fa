"""A study of ``estimate``: many trials, here, in a local process pool or on a Dask cluster, to one table.

Every trial is :func:`~.trial.run_trial` on its file's bytes, so the three ways give the same
rows: ``jobs`` 1 runs them in this process, ``jobs`` N in N spawned processes
(``concurrent.futures.ProcessPoolExecutor``), ``scheduler`` on the workers of a running ``dask
scheduler`` (Dask distributed, as ``build_library --scheduler`` does: :mod:`dualslip_ros.library.cluster`;
the workers need the package installed, no shared disk). A trial that fails has its error in its row and
the others still run. Results are written here: per trial ``<name>_steps.csv``, with ``per_sample``
``<name>_samples.csv``, and ``<name>.png``; for the study ``study.csv`` and ``study.md``. Every file is
written to a temporary file in the output directory and renamed, so none is ever half-written.
"""

from __future__ import annotations

import multiprocessing
import os
import secrets
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from pathlib import Path

from dualslip_ros.errors import DualSlipError, RecordingError
from dualslip_ros.library.cluster import distributed_module
from dualslip_ros.tools.trials.trial import SUFFIXES, SUMMARY_COLUMNS, TrialOptions, TrialResult, run_trial


def discover(inputs: Sequence[Path]) -> list[tuple[str, Path]]:
    """``(name, path)`` of every walk: files as given, folders searched recursively for .mcap, .c3d and
    .csv files, in path order; a name is the path below its folder, ``/`` as ``__``."""
    found: list[tuple[str, Path]] = []
    for item in inputs:
        if item.is_dir():
            files = sorted(p for p in item.rglob("*") if p.is_file() and p.suffix.lower() in SUFFIXES)
            found += [(p.relative_to(item).as_posix().replace("/", "__"), p) for p in files]
        elif item.is_file():
            found.append((item.name, item))
        else:
            raise RecordingError(item, "file", "no such file or folder")
    if not found:
        raise RecordingError(", ".join(map(str, inputs)), "input", f"no walks ({', '.join(SUFFIXES)} files)")
    names = [n for n, _ in found]
    if len(set(names)) != len(names):
        raise RecordingError(", ".join(map(str, inputs)), "input", "two walks of the same name: give folders")
    return found


def run_study(
    walks: Sequence[tuple[str, Path]],
    options: TrialOptions,
    jobs: int = 1,
    scheduler: str | None = None,
    on_result: Callable[[TrialResult], None] = lambda r: None,
) -> list[TrialResult]:
    """Every walk's :class:`TrialResult`, in the order of ``walks`` (module docstring)."""
    args = [(name, path.read_bytes(), path.suffix.lower()) for name, path in walks]
    if scheduler is not None:
        return _on_dask(args, options, scheduler, on_result)
    if jobs <= 1:
        results = []
        for name, data, suffix in args:
            results.append(run_trial(name, data, suffix, options))
            on_result(results[-1])
        return results
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        return _collect(pool, args, options, on_result)


def _collect(
    executor: Executor,
    args: Sequence[tuple[str, bytes, str]],
    options: TrialOptions,
    on_result: Callable[[TrialResult], None],
) -> list[TrialResult]:
    futures: dict[Future[TrialResult], int] = {
        executor.submit(run_trial, name, data, suffix, options): k
        for k, (name, data, suffix) in enumerate(args)
    }
    results: list[TrialResult | None] = [None] * len(args)
    for future in as_completed(futures):
        results[futures[future]] = future.result()
        on_result(future.result())
    return [r for r in results if r is not None]


def _on_dask(
    args: Sequence[tuple[str, bytes, str]],
    options: TrialOptions,
    address: str,
    on_result: Callable[[TrialResult], None],
) -> list[TrialResult]:
    distributed = distributed_module()
    try:
        client = distributed.Client(address, timeout=10.0, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DualSlipError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        with client.get_executor(pure=False) as executor:
            return _collect(executor, args, options, on_result)
    finally:
        client.close()


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file in its directory, renamed at the end."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        with open(tmp, "xb") as handle:
            handle.write(raw)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_trial(result: TrialResult, directory: Path) -> list[Path]:
    """A trial's tables and plot in ``directory`` (nothing for a trial that failed)."""
    if result.summary["status"] != "ok":
        return []
    stem = Path(result.name).stem if result.name.lower().endswith(SUFFIXES) else result.name
    out = [write_atomic(directory / f"{stem}_steps.csv", result.steps_csv)]
    if result.samples_csv is not None:
        out.append(write_atomic(directory / f"{stem}_samples.csv", result.samples_csv))
    if result.png is not None:
        out.append(write_atomic(directory / f"{stem}.png", result.png))
    return out


def study_csv(results: Iterable[TrialResult]) -> str:
    """The study table as CSV, one row per trial (:data:`~.trial.SUMMARY_COLUMNS`)."""
    lines = [",".join(SUMMARY_COLUMNS)]
    for r in results:
        lines.append(",".join(_cell(r.summary[c]) for c in SUMMARY_COLUMNS))
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return f'"{text.replace(chr(34), chr(39))}"' if ("," in text or '"' in text) else text


def study_markdown(results: Sequence[TrialResult]) -> str:
    """The study table as Markdown, with a line of totals."""
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    for r in results:
        lines.append("| " + " | ".join(r.summary[c].replace("|", "/") for c in SUMMARY_COLUMNS) + " |")
    ok = sum(r.summary["status"] == "ok" for r in results)
    lines.append("")
    lines.append(f"{len(results)} trials: {ok} estimated, {len(results) - ok} failed.")
    return "\n".join(lines) + "\n"
