"""A build's tasks on a Dask cluster: ``build_library --scheduler tcp://host:port``.

The build is the same as on the local pool (:func:`.build.run_tasks`): the same tasks (:mod:`.tasks`,
pure functions of their arguments), submitted through Dask distributed's ``concurrent.futures``
executor (``Client.get_executor``) to the workers of a running ``dask scheduler``. Results come back
to this process, which alone writes the checkpoints and the library: workers need the package
installed (the same version) but no shared disk.

A worker lost in the middle of a task: the scheduler runs the task again on another worker (it also
recomputes results that died with their worker before this process fetched them); a task that keeps
killing workers ends, after the scheduler's ``allowed-failures``, as ``KilledWorker``, and is
submitted again here (up to :data:`.build.MAX_RESUBMISSIONS` times). Nothing already returned is lost, and
a killed client resumes from its checkpoints like a local build.

Dask is an optional dependency (``pip install 'dualslip_ros[cluster]'``); without it ``--scheduler``
says how to install it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from concurrent.futures import CancelledError
from pathlib import Path
from types import ModuleType

from dualslip_ros import __version__
from dualslip_ros.errors import DualSlipError, ParameterError
from dualslip_ros.library.build import Progress, run_tasks
from dualslip_ros.library.spec import BuildSpec
from dualslip_ros.model.continuation import LevelGait

INSTALL_HINT = "pip install 'dualslip_ros[cluster]'   (or: pip install distributed)"


def distributed_module() -> ModuleType:
    """``distributed``, or :class:`ParameterError` saying how to install it."""
    try:
        return importlib.import_module("distributed")
    except ImportError:
        raise ParameterError(
            f"--scheduler needs Dask distributed, which is not installed: {INSTALL_HINT}"
        ) from None


def _worker_version() -> str:
    # Imported on the worker: a worker without the package fails here, with a clear message below.
    return str(importlib.import_module("dualslip_ros").__version__)


def dask_runner(
    address: str,
    progress: Callable[[Progress], None] | None = None,
    log: Callable[[str], None] = print,
    connect_timeout: float = 10.0,
) -> Callable[[BuildSpec, Path, list[LevelGait]], None]:
    """A ``runner`` for :func:`.build.build_library` that runs the tasks on the scheduler at ``address``."""
    distributed = distributed_module()

    def run(spec: BuildSpec, directory: Path, levels: list[LevelGait]) -> None:
        try:
            client = distributed.Client(address, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise DualSlipError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        try:
            try:
                versions = client.run(_worker_version)
            except ImportError as exc:
                raise DualSlipError(
                    f"a Dask worker cannot import dualslip_ros ({exc}): install the package on every worker"
                ) from None
            other = {w: v for w, v in versions.items() if v != __version__}
            if other:
                raise DualSlipError(
                    f"Dask workers run another dualslip_ros than this client ({__version__}): {other}"
                )
            threads = client.nthreads()
            log(f"Dask scheduler {address}: {len(threads)} workers, {sum(threads.values())} threads")

            def workers() -> int:
                return max(1, sum(client.nthreads().values()))

            def retry(exc: BaseException) -> bool:
                if isinstance(exc, (distributed.KilledWorker, CancelledError)):
                    log(f"a Dask task was lost with its worker ({type(exc).__name__}): submitted again")
                    return True
                return False

            with client.get_executor(pure=False) as executor:
                run_tasks(spec, directory, levels, executor, workers, progress, retry)
        finally:
            client.close()

    return run
