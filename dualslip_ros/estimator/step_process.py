"""The step path in a process of its own: :class:`~.fusion.step_fusion.StepFusion` answered over a pipe.

A worker *thread* takes the match off the sample callback, but not off the interpreter: CPython runs one
thread's Python at a time, so the samples arriving during a match wait for the interpreter, and the match
for them (``doc/node.md``, "Cost"). :class:`RemoteFusion` keeps the step path's state (the filter, the
templates' error, the assessment...) in a child process, started with ``spawn`` (a fork would copy the
parent's DDS threads' locks), and has the same methods as ``StepFusion``: each call sends its arguments
(the step's samples, a few tens of kB) and waits for the answer, the GIL released while it waits. The child
runs the same code on the same inputs in the same order, so the answers are the in-process ones.

One caller at a time: the estimator calls it from its worker thread, or with the worker idle.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from multiprocessing.connection import Connection
from typing import Any

from dualslip_ros.errors import StepFailure
from dualslip_ros.estimator.config import EstimatorConfig
from dualslip_ros.estimator.fusion.assessment import Verdict
from dualslip_ros.estimator.fusion.slice_banks import slice_banks
from dualslip_ros.estimator.fusion.step_fusion import StepFusion
from dualslip_ros.estimator.part_settings import bank_settings
from dualslip_ros.estimator.results import IntentEstimate
from dualslip_ros.library.stiffness_set import StiffnessSet
from dualslip_ros.model.similarity import WearerScaling

STOP_TIMEOUT_S = 5.0  # s: close() waits this long for the child before terminating it


def _serve(
    conn: Connection,
    stiffness_set: StiffnessSet,
    wearer: WearerScaling,
    config: EstimatorConfig,
    *,
    offset_free: bool,
    stiffness_far: bool,
) -> None:
    """The child: a StepFusion built as the estimator builds its own, serving calls until "stop" or EOF."""
    banks = slice_banks(stiffness_set, bank_settings(config, wearer, offset_free))
    fusion = StepFusion(stiffness_set, wearer, config, banks=banks, stiffness_far=stiffness_far)
    while True:
        try:
            op, args, kwargs = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if op == "stop":
            return
        try:
            value = None if op == "ready" else getattr(fusion, op)(*args, **kwargs)
            conn.send((True, value, fusion.steps_seen, fusion.member, fusion.stiffness_slice))
        except Exception as exc:  # noqa: BLE001 - the parent's safety net reports it
            failure = f"{type(exc).__name__}: {exc}"
            conn.send((False, failure, fusion.steps_seen, fusion.member, fusion.stiffness_slice))


class RemoteFusion:
    """``StepFusion``'s step methods, run in a child process (see the module docstring)."""

    def __init__(
        self,
        stiffness_set: StiffnessSet,
        wearer: WearerScaling,
        config: EstimatorConfig,
        *,
        offset_free: bool,
        stiffness_far: bool,
    ) -> None:
        """The step path of an estimator of ``stiffness_set``, ``wearer`` and ``config`` (``offset_free``
        templates; ``stiffness_far``: its told stiffness far from a single library's)."""
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve,
            args=(child, stiffness_set, wearer, config),
            kwargs={"offset_free": offset_free, "stiffness_far": stiffness_far},
            name="dualslip_step",
            daemon=True,
        )
        self._proc.start()
        child.close()
        self.steps_seen = 0
        self.member: float | None = None
        self.stiffness_slice = stiffness_set.primary
        self._call("ready")  # the child has built its templates: the first step does not wait for it

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def alive(self) -> bool:
        """Whether the child still runs (the estimator replaces a dead one by an in-process StepFusion)."""
        return self._proc.is_alive()

    def _call(self, op: str, *args: Any, **kwargs: Any) -> Any:
        try:
            self._conn.send((op, args, kwargs))
            ok, value, self.steps_seen, self.member, self.stiffness_slice = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise StepFailure(f"the step process has stopped ({type(exc).__name__})") from None
        if not ok:
            raise StepFailure(f"in the step process: {value}")
        return value

    def measure(self, *args: Any) -> tuple[Verdict, Any, dict[str, object]] | str:
        return self._call("measure", *args)

    def provisional(self, *args: Any) -> tuple[Verdict, dict[str, object]] | str:
        return self._call("provisional", *args)

    def non_walk(self, *args: Any) -> Verdict:
        return self._call("non_walk", *args)

    def publish(self, *args: Any, **extra: object) -> IntentEstimate:
        return self._call("publish", *args, **extra)

    def clear(self) -> None:
        self._call("clear")

    def close(self) -> None:
        """Stop the child (terminated if it does not stop within STOP_TIMEOUT_S)."""
        with contextlib.suppress(OSError):
            self._conn.send(("stop", (), {}))
        self._proc.join(STOP_TIMEOUT_S)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(1.0)
        self._conn.close()
