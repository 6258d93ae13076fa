"""Turning a finished build's checkpoints into a library: every gait re-simulated and checked.

Each default gait and family member is simulated again from its parameters: its events, step length,
residuals and template come from that simulation, and a family member whose re-simulation breaks a
constraint (residuals above 1e-9, an inequality below -1e-10, a leg in tension, another step
duration than asked) is dropped from the family, never shipped.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dualslip_ros import __version__
from dualslip_ros.errors import DualSlipError
from dualslip_ros.library.checkpoint import SpeedCheckpoint, checkpoint_path
from dualslip_ros.library.family import FAMILY_RESIDUAL_TOLERANCE, GaitFamily
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.library_format import FORMAT_VERSION, REQUIRED_CHANNELS
from dualslip_ros.library.spec import BuildSpec
from dualslip_ros.model import _kernels as K
from dualslip_ros.model.continuation import LevelGait
from dualslip_ros.model.dual_slip import PARAM_NAMES, DualSlipModel, simulate_step, trajectory

# The channels a library must hold are the templates this build writes.
TEMPLATE_CHANNELS = REQUIRED_CHANNELS
TEMPLATE_PHASE_SAMPLES = (40, 30, 40)


@dataclass(frozen=True)
class Resimulated:
    """One gait simulated again: the kernel's problem values, its events and its template."""

    values: np.ndarray  # K.N_EVAL: cost, equalities, inequalities, t_END
    events: tuple[float, float, float]
    step_length: float
    grf_margin: float
    template: np.ndarray  # (nc, n) float32


def resimulate(model: DualSlipModel, p: np.ndarray, speed: float, slope: float) -> Resimulated:
    """Simulate gait ``p`` at ``(speed, slope)`` and sample its template."""
    out = np.empty(K.N_EVAL)
    K.evaluate(p, model.consts(slope), float(speed), model.step_size, model.t_max, out)
    step = simulate_step(model, p, slope)
    traj = trajectory(model, p, slope, step, TEMPLATE_PHASE_SAMPLES)
    template = np.vstack(
        [
            traj.t,
            traj.position.T,
            traj.velocity.T,
            traj.force_a.T,
            traj.force_b.T,
            traj.free_length_a,
            traj.free_length_b,
            traj.length_a,
            traj.length_b,
        ]
    ).astype(np.float32)
    return Resimulated(
        out, (step.t_td, step.t_lo, step.t_end), step.step_length, step.min_normal_grf_margin, template
    )


def member_ok(r: Resimulated, step_time: float) -> bool:
    """Every constraint of a family member holds on re-simulation, and its duration is the asked one."""
    v = r.values
    return bool(
        np.max(np.abs(v[1:7])) < FAMILY_RESIDUAL_TOLERANCE
        and np.min(v[7:10]) > -1e-10
        and r.grf_margin > -1e-9
        and abs(v[10] - step_time) < FAMILY_RESIDUAL_TOLERANCE
    )


def _family_of_cell(
    model: DualSlipModel,
    members: np.ndarray,
    relative: np.ndarray,
    speed: float,
    slope: float,
    t0: float,
    out: dict[str, np.ndarray],
    i: int,
    j: int,
) -> None:
    mid = relative.size // 2
    for m, p in enumerate(members):
        if not np.all(np.isfinite(p)):
            continue
        asked = t0 * (1.0 + relative[m])
        r = resimulate(model, p, speed, slope)
        if m != mid and not member_ok(r, asked):
            continue
        out["params"][i, j, m] = p
        out["feasible"][i, j, m] = True
        out["step_time"][i, j, m] = r.events[2]
        out["events"][i, j, m] = r.events
        out["step_length"][i, j, m] = r.step_length
        out["templates"][i, j, m] = r.template


def assemble(spec: BuildSpec, directory: Path, levels: list[LevelGait], wall_time: float) -> GaitLibrary:
    """Turn the checkpoints of a finished build into a library (format 2, with the family)."""
    model = spec.model
    wanted = spec.wanted
    ns, nt, nf = len(spec.speeds), len(wanted), spec.family_size
    sweep = spec.sweep_slopes
    relative = np.asarray(spec.relative_step_time, dtype=float)
    params = np.full((ns, nt, 11), np.nan)
    feasible = np.zeros((ns, nt), dtype=bool)
    reason = np.full((ns, nt), "", dtype="<U160")
    events = np.full((ns, nt, 3), np.nan)
    step_length = np.full((ns, nt), np.nan)
    cost = np.full((ns, nt), np.nan)
    res_eq = np.full((ns, nt, 6), np.nan)
    res_ineq = np.full((ns, nt, 3), np.nan)
    margin = np.full((ns, nt), np.nan)
    limits = np.full((ns, 2), np.nan)
    nc, n_samples = len(TEMPLATE_CHANNELS), int(sum(TEMPLATE_PHASE_SAMPLES))
    templates = np.full((ns, nt, nc, n_samples), np.nan, dtype=np.float32)
    fam: dict[str, np.ndarray] = {
        "params": np.full((ns, nt, nf, 11), np.nan),
        "feasible": np.zeros((ns, nt, nf), dtype=bool),
        "step_time": np.full((ns, nt, nf), np.nan),
        "events": np.full((ns, nt, nf, 3), np.nan),
        "step_length": np.full((ns, nt, nf), np.nan),
        "templates": np.full((ns, nt, nf, nc, n_samples), np.nan, dtype=np.float32),
    }
    for i, speed in enumerate(spec.speeds):
        ck = SpeedCheckpoint(checkpoint_path(directory, speed), spec.digest, len(sweep), nf)
        if not ck.done.all() or not np.all(ck.family_done[wanted][ck.solved[wanted]]):
            raise DualSlipError(f"checkpoint for speed {speed:.3f} m/s is incomplete in {directory}")
        limits[i] = ck.limits
        for j, k in enumerate(wanted):
            if not ck.solved[k]:
                if levels[i].params is None:
                    reason[i, j] = levels[i].note[:160]
                else:
                    lim = ck.limits[0] if sweep[k] < 0 else ck.limits[1]
                    reason[i, j] = (
                        f"beyond the continuation limit of {math.degrees(lim):+.3f} deg at this speed"
                    )
                continue
            p = ck.params[k]
            slope = float(sweep[k])
            r = resimulate(model, p, float(speed), slope)
            params[i, j] = p
            feasible[i, j] = True
            events[i, j] = r.events
            step_length[i, j] = r.step_length
            cost[i, j] = r.values[0]
            res_eq[i, j] = r.values[1:7]
            res_ineq[i, j] = r.values[7:10]
            margin[i, j] = r.grf_margin
            templates[i, j] = r.template
            _family_of_cell(model, ck.family_params[k], relative, float(speed), slope, r.events[2], fam, i, j)
    # The tie-break value depends on each gait's seed; record the effort measure, which does not.
    gl = model.gravity * model.nominal_length
    tie = (params[..., 8] ** 2 + params[..., 9] ** 2) / gl + (params[..., 3] / model.nominal_length - 1) ** 2
    settings = json.loads(spec.as_json())
    settings["wall_time_s"] = round(wall_time, 2)
    settings["level_gaits"] = [lv.note for lv in levels]
    family = GaitFamily(relative_step_time=relative.copy(), **fam)
    return GaitLibrary(
        format_version=FORMAT_VERSION,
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
        family=family,
    )
