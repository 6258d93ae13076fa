"""The evaluation set: fixed, seeded walks that no library gait made (see ``doc/accuracy.md``).

Five kinds, each with ``train`` walks (the estimator may be tuned on them) and ``test`` walks (it
must not be):

* ``family``: other members of the gait family at the same (speed, slope) (:mod:`.family`), on and off
  the library's grid, with slope steps and a speed ramp;
* ``mismatch``: a walker unlike the model: leg stiffness +-25 % of the wearer's parameter, leg damping,
  heel-strike transients;
* ``sensor``: a vertical CoM velocity bias, an odometry scale error, 100 Hz with dropouts, GRF noise
  5 % BW, a 10 ms GRF lag, each on a train and on a test walk;
* ``human``: measured human GRF on an incline (train) and a decline (test) (:mod:`.human`);
* ``transition``: one abrupt change of intent each (level to ramp, ramp to level, ramp to a ramp of the
  other sign, a speed step), gaits of the family as above (:data:`TRANSITIONS`);
* ``wearer``: walkers of other bodies and legs (:data:`WEARERS`: k L / (m g) 16.6-32, 55-95 kg,
  0.85-1.05 m), the estimator told their mass and leg length only.

Every walk except those with their own noise level is measured with GRF noise 1 % BW and CoM velocity
noise 0.01 m/s at 500 Hz: not the 2 % / 0.02 m/s the estimator assumes, so its coverage is not
calibrated by construction. The set is built from the shipped gait parameters (about 7 s here)
and kept in memory once built.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

from dualslip_ros.bags.walk_synthesis import (
    SensorModel,
    StepCondition,
    SynthesisedWalk,
    similar_wearer,
    stitch,
)
from dualslip_ros.errors import ParameterError
from dualslip_ros.library.gait_library import GaitLibrary, load_library
from dualslip_ros.model.similarity import Similarity
from dualslip_ros.tools.accuracy import faults
from dualslip_ros.tools.accuracy.family import baseline_step, load_shipped, spec_params
from dualslip_ros.tools.accuracy.human import MEAN_SUBJECT_MASS, human_walk
from dualslip_ros.tools.accuracy.recipes import SPLITS, Recipe, recipes

COM_NOISE = 0.01  # m/s: the CoM velocity noise of every walk


@dataclass(frozen=True)
class EvalWalk:
    """One walk of the evaluation set and how it was made (``how_made`` is the doc's sentence)."""

    name: str
    kind: str
    split: str
    how_made: str
    walk: SynthesisedWalk = field(repr=False)
    com_vertical_offset: float = 0.0  # m/s added to the CoM's vertical velocity by the walk's fault
    com_scale_error: float = 0.0  # relative error of the CoM's horizontal velocity by the walk's fault


def build(recipe: Recipe, library: GaitLibrary, shipped: dict[str, list[float]]) -> EvalWalk:
    """The walk of ``recipe``: gaits stitched, the fault applied, then noise and dropouts (seeded)."""
    if recipe.human:
        wearer = similar_wearer(library, MEAN_SUBJECT_MASS, 0.92)
        clean = human_walk(recipe.human, 12, recipe.rate_hz, wearer)
    else:
        wearer = similar_wearer(library, recipe.body_mass, recipe.leg_length)
        sim = Similarity.between(wearer, library.mass, library.nominal_length, library.gravity)
        steps, conds = [], []
        gaits = {}
        for seg in recipe.segments:
            if seg.spec.key not in gaits:
                gaits[seg.spec.key] = baseline_step(
                    library, seg.spec, spec_params(library, seg.spec, shipped), sim
                )
            steps += [gaits[seg.spec.key]] * seg.steps
            # the spec's speed is the library model's; the walker's is Froude-similar to it
            speed = seg.spec.speed * sim.speed
            conds += [StepCondition(speed, math.radians(seg.spec.slope_deg))] * seg.steps
        clean = stitch(steps, conds, SensorModel(rate_hz=recipe.rate_hz), wearer)
        # the walker's true stiffness in its own units (the wearer is told the library's k L / (m g))
        factor = {s.spec.stiffness_factor for s in recipe.segments}.pop()
        clean = replace(clean, stiffness=factor * wearer.leg_stiffness)
    if recipe.fault is not None:
        clean = recipe.fault(clean)
    walk = faults.measured(clean, recipe.grf_noise_bw, COM_NOISE, recipe.drop_fraction, recipe.seed)
    return EvalWalk(
        recipe.name,
        recipe.kind,
        recipe.split,
        recipe.how_made,
        walk,
        recipe.com_vertical_offset,
        recipe.com_scale_error,
    )


@functools.lru_cache(maxsize=4)
def _built(library_source: str) -> tuple[EvalWalk, ...]:
    library = load_library(library_source or None)
    shipped = load_shipped()
    return tuple(build(r, library, shipped) for r in recipes(library))


def evaluation_set(split: str | None = None, library_path: str = "") -> tuple[EvalWalk, ...]:
    """The evaluation walks of ``split`` ("train", "test" or None for all), in a fixed order."""
    if split is not None and split not in SPLITS:
        raise ParameterError(f"split {split!r}: choose from {', '.join(SPLITS)} or None")
    walks = _built(library_path)
    return tuple(w for w in walks if split is None or w.split == split)
