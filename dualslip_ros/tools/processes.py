"""Child processes of the tools and tests: their environment, stopping them, the end of their logs.

The demo, the benchmark and the process tests all start ``intent_node``, ``replay`` or a feeder as child
processes on a DDS domain of their own; these three helpers are the one copy of how that is done.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PACKAGE_ROOT = Path(__file__).resolve().parents[2]
"""The directory that holds the ``dualslip_ros`` package (site-packages, or the checkout)."""


def child_env(domain_id: int | None = None, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """This process's environment for a child on ``domain_id``, which imports this same package.

    ``PYTHONPATH`` starts with :data:`PACKAGE_ROOT`, output is unbuffered and uncoloured (the logs are read
    back), and ``extra`` is added last.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env.update(extra or {})
    return env


def stop(process: subprocess.Popen[Any] | None, timeout: float = 5.0, sig: int = signal.SIGINT) -> int | None:
    """Send ``sig`` (SIGINT: a node's clean shutdown), then SIGKILL if it has not ended within ``timeout``.

    Never hangs; returns the exit status (None for no process).
    """
    if process is None:
        return None
    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            process.send_signal(sig)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout)
    return process.returncode


def tail(path: Path, lines: int = 8, indent: str = "    ") -> str:
    """The last ``lines`` lines of the log at ``path``, indented (empty if it cannot be read)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return ""
    return "\n".join(indent + line for line in text[-lines:])
