"""One walking step of a gait, sampled at any local time: the pieces :func:`~.walk_synthesis.stitch` joins.

A :class:`StepGait` is one periodic step in the ground frame of its slope (``x`` along the ground, ``y``
normal to it, foot A at the origin), in the walker's own units (m, s, N), from mid-stance of leg A to
mid-stance of leg B. Two sources here, both the library model's gaits carried over to a dynamically similar
walker by a :class:`~dualslip_ros.model.similarity.Similarity` (lengths x ``length``, times x ``time``,
speeds x ``speed``, forces x ``force``):

* :func:`solved_step`: a gait the optimiser solved at the exact condition, sampled from its dense
  trajectory phase by phase (forces jump at the events);
* :func:`template_step`: the library's template interpolated at a ``(speed, slope)`` between its grid cells
  (:meth:`~dualslip_ros.library.gait_library.GaitLibrary.interpolate_template`), no solving: the library's
  own gait, for consistency tests.

Both also give each leg's true actuation (:data:`LegSampler`): the free length of its spring ``l``, its rate
(the paper's ``beta_A`` for leg A in stance, Eq 4, ``beta_B`` for leg B, Eq 9) and the axial leg force, the
magnitude of the leg's force on the body (along the massless leg: ``k (l - L)`` with ``L`` its actual
length, a compression); NaN for a leg in swing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.model.dual_slip import DualSlipModel, StepResult, StepTrajectory, trajectory
from dualslip_ros.model.optimiser import GaitSolution
from dualslip_ros.model.similarity import Similarity

StepSampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
"""Local times (s, 0 = mid-stance A) to the CoM position (relative to foot A) and velocity and the forces of
legs A and B on the body, each (n, 2) in the ground frame."""

LegSampler = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""Local times (s) to the free length (m), its rate (m/s) and the axial force (N) of legs A and B, each
(n, 2) with columns (A, B), NaN for a leg in swing."""


@dataclass(frozen=True)
class StepGait:
    """One periodic step in the ground frame of its slope, in the walker's own units (m, s, N).

    ``start`` is the CoM at mid-stance A relative to foot A, ``end`` the CoM at mid-stance B relative
    to foot A, ``duration`` the step time and ``sample(local)`` returns at local times (s, 0 =
    mid-stance A) the CoM position (relative to foot A) and velocity and the forces of legs A and B
    on the body, each (n, 2). ``legs``, where the source knows it, samples the legs' true actuation
    (:data:`LegSampler`).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    step_length: float
    duration: float
    sample: StepSampler
    legs: LegSampler | None = None


def solved_step(model: DualSlipModel, sol: GaitSolution, sim: Similarity) -> StepGait:
    """The fast path's step of ``sol``, carried over to a dynamically similar walker by ``sim``."""
    step = sol.step
    n_phase = tuple(
        max(20, int(d / 4e-4)) for d in (step.t_td, step.t_lo - step.t_td, step.t_end - step.t_lo)
    )
    tr = trajectory(model, sol.params, sol.slope, step, n_phase)  # type: ignore[arg-type]
    rates = (sol.params.beta_a * sim.rate, sol.params.beta_b * sim.rate)

    def sample(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        pos, vel, fa, fb = _per_phase(tr, np.asarray(local) / sim.time, step, _motion(tr))
        return pos * sim.length, vel * sim.speed, fa * sim.force, fb * sim.force

    def legs(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = np.asarray(local) / sim.time
        (free,) = _per_phase(tr, tau, step, (np.stack([tr.free_length_a, tr.free_length_b], 1),))
        _, _, fa, fb = _per_phase(tr, tau, step, _motion(tr))
        return _leg_states(free, fa, fb, rates, sim)

    end = (step.state_end[0] * sim.length, step.state_end[1] * sim.length)
    return StepGait(
        start=(sol.params.x_i * sim.length, sol.params.y_i * sim.length),
        end=end,
        step_length=step.step_length * sim.length,
        duration=step.t_end * sim.time,
        sample=sample,
        legs=legs,
    )


def template_step(library: GaitLibrary, speed: float, slope: float, sim: Similarity) -> StepGait:
    """The library's own gait at ``(speed, slope)`` (the library model's m/s and rad) without solving: its
    template interpolated between the grid cells, each channel linear in time between the template's
    samples, carried over to a dynamically similar walker by ``sim``. The legs' rates are the interpolated
    gait parameters' ``beta_a``, ``beta_b``."""
    tm = np.asarray(library.interpolate_template(speed, slope), dtype=float)
    params = library.interpolate_params(speed, slope)
    ch = {c: tm[i] for i, c in enumerate(library.template_channels)}
    t = ch["t"]
    rates = (params[library.param("beta_a")] * sim.rate, params[library.param("beta_b")] * sim.rate)

    def planar(tau: np.ndarray, a: str, b: str) -> np.ndarray:
        return np.stack([np.interp(tau, t, ch[a]), np.interp(tau, t, ch[b])], axis=1)

    def sample(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        tau = np.asarray(local) / sim.time
        pos, vel = planar(tau, "x", "y"), planar(tau, "xdot", "ydot")
        fa, fb = planar(tau, "force_a_x", "force_a_y"), planar(tau, "force_b_x", "force_b_y")
        return pos * sim.length, vel * sim.speed, fa * sim.force, fb * sim.force

    def legs(local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = np.asarray(local) / sim.time
        free = np.stack([_in_stance(tau, t, ch["free_length_a"]), _in_stance(tau, t, ch["free_length_b"])], 1)
        fa, fb = planar(tau, "force_a_x", "force_a_y"), planar(tau, "force_b_x", "force_b_y")
        return _leg_states(free, fa, fb, rates, sim)

    x, y = ch["x"], ch["y"]
    return StepGait(
        start=(float(x[0]) * sim.length, float(y[0]) * sim.length),
        end=(float(x[-1]) * sim.length, float(y[-1]) * sim.length),
        step_length=float(x[-1] - x[0]) * sim.length,
        duration=float(t[-1]) * sim.time,
        sample=sample,
        legs=legs,
    )


def _leg_states(
    free: np.ndarray, fa: np.ndarray, fb: np.ndarray, rates: tuple[float, float], sim: Similarity
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free length, rate and axial force of legs A and B (columns) in the walker's units, NaN in swing,
    from their free lengths (model units, NaN in swing), their forces on the body (model units) and their
    rates (the walker's)."""
    stance = np.isfinite(free)
    rate = np.where(stance, np.asarray(rates)[None, :], np.nan)
    axial = np.where(
        stance, np.stack([np.hypot(fa[:, 0], fa[:, 1]), np.hypot(fb[:, 0], fb[:, 1])], 1), np.nan
    )
    return free * sim.length, rate, axial * sim.force


def _in_stance(tau: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (NaN out of contact) linear between its finite samples at ``tau``, NaN outside them."""
    ok = np.isfinite(values)
    if not ok.any():
        return np.full(tau.shape, np.nan)
    inside = (tau >= t[ok][0]) & (tau <= t[ok][-1])
    return np.where(inside, np.interp(tau, t[ok], values[ok]), np.nan)


def _motion(tr: StepTrajectory) -> tuple[np.ndarray, ...]:
    return tr.position, tr.velocity, tr.force_a, tr.force_b


def _per_phase(
    tr: StepTrajectory, local: np.ndarray, step: StepResult, sources: tuple[np.ndarray, ...]
) -> list[np.ndarray]:
    """Each of ``sources`` ((n, 2) over the trajectory) at local times, interpolated phase by phase
    (forces jump at events); zero outside every phase (none: the phases cover the step)."""
    bounds = (0.0, step.t_td, step.t_lo, step.t_end)
    outs = [np.zeros((len(local), 2)) for _ in sources]
    for phase in range(3):
        sel = (local >= bounds[phase]) & (
            (local < bounds[phase + 1]) if phase < 2 else np.ones_like(local, bool)
        )
        if not sel.any():
            continue
        rows = tr.phase == phase
        tp = tr.t[rows]
        for out, src in zip(outs, sources):
            for c in range(2):
                out[sel, c] = np.interp(local[sel], tp, src[rows, c])
    return outs
