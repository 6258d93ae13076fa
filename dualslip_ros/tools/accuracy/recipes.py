"""The evaluation set's recipes: which walks it holds and how each is made (see ``doc/accuracy.md``).

Every walk is a :class:`Recipe`: its name, kind, split, the sentence the doc gives, the gaits it is stitched
from (:class:`Segment`: a :class:`~.family.GaitSpec` held for some steps), the fault applied to the clean
walk, its rate, noise, dropouts and seed, and the walker's body. :func:`recipes` lists them in a fixed
order; :mod:`.evaluation_set` builds the walks from them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.tools.accuracy import faults
from dualslip_ros.tools.accuracy.family import GaitSpec

KINDS = ("family", "mismatch", "sensor", "human", "transition", "wearer")
SPLITS = ("train", "test")
RATE_HZ = 500.0
GRF_NOISE_BW = 0.01
CRITICAL_DAMPING_SHARE = 0.04  # leg damping as a share of 2 sqrt(k m)
VERTICAL_BIAS = 0.025  # m/s: the vertical CoM velocity offset of the sensor_vz_bias walks (an IMU's)
ODOMETRY_ERROR = 0.04  # the horizontal CoM scale error of the sensor_odometry walks


@dataclass(frozen=True)
class Segment:
    """``steps`` steps of the gait ``spec``."""

    spec: GaitSpec
    steps: int


@dataclass(frozen=True)
class Recipe:
    """How one walk of the set is made (module docstring)."""

    name: str
    kind: str
    split: str
    how_made: str
    segments: tuple[Segment, ...] = ()
    fault: Callable[[SynthesisedWalk], SynthesisedWalk] | None = None
    rate_hz: float = RATE_HZ
    grf_noise_bw: float = GRF_NOISE_BW
    drop_fraction: float = 0.0
    human: str = ""
    seed: int = 0
    com_vertical_offset: float = 0.0  # m/s, the vertical CoM velocity offset ``fault`` adds
    com_scale_error: float = 0.0  # the horizontal CoM velocity's relative error ``fault`` makes
    body_mass: float = 80.0  # kg, the walker's (the library's model: 80)
    leg_length: float = 1.0  # m


def _const(v: float, th: float, delta: float | None, steps: int = 20, **kw: float) -> tuple[Segment, ...]:
    return (Segment(GaitSpec(v, th, delta, **kw), steps),)


def _damping(library: GaitLibrary) -> float:
    return round(CRITICAL_DAMPING_SHARE * 2.0 * math.sqrt(library.stiffness * library.mass), 2)


def _base_a() -> tuple[Segment, ...]:
    return _const(1.27, 3.6, -0.08)  # off grid, train


def _base_b() -> tuple[Segment, ...]:
    return _const(1.42, -5.3, 0.06)  # off grid, test


# Training gaits spread over the library's range, for measuring the templates' model error (``calibration``):
# a Latin hypercube of 16 (speed, slope) in 1.05-1.55 m/s x -8..+8 deg (numpy default_rng(2026)), step-time
# offsets of 5-9 % alternating in sign, redrawn until no point is within 0.06 m/s and 1.5 deg of a test
# walk's constant condition. Three of the longer steps at 1.07-1.15 m/s had no solution; they take the
# offset's opposite sign.
SPREAD = (
    (1.53, -7.5, -0.05),
    (1.39, -1.3, 0.08),
    (1.47, -0.6, -0.07),
    (1.50, 5.3, 0.06),
    (1.23, 1.7, -0.08),
    (1.14, 2.2, -0.07),  # +7 % has no solution
    (1.11, -5.7, -0.08),
    (1.15, 7.5, -0.09),  # +9 % has no solution
    (1.32, -3.2, -0.06),
    (1.07, 3.6, -0.06),  # +6 % has no solution
    (1.25, -6.8, -0.08),
    (1.44, 0.9, 0.08),
    (1.29, 4.4, -0.06),
    (1.18, -4.9, 0.06),
    (1.38, 6.7, -0.07),
    (1.36, -2.2, 0.09),
)
SPREAD_STEPS = 16


def _spread() -> tuple[Recipe, ...]:
    return tuple(
        Recipe(
            f"family_spread_{v:.2f}_{th:+.1f}deg",
            "family",
            "train",
            f"spread over the range: {v:.2f} m/s {th:+.1f} deg, step time {100 * d:+.0f} %, "
            f"{SPREAD_STEPS} steps",
            _const(v, th, d, SPREAD_STEPS),
            seed=60 + i,
        )
        for i, (v, th, d) in enumerate(SPREAD)
    )


# Walks with one change of intent: (name, split, speed before, slope before, speed after, slope after,
# step-time offset), 10 steps before the change and 12 after. Speeds and non-zero slopes are off the
# library's grid (0.05 m/s, 0.25 deg); offsets 6-8 %, alternating in sign, shorter at low speed (a longer
# step there has no solution, see SPREAD). Every test condition is at least 0.06 m/s or 1.5 deg from every
# training condition of the set (and the training ones from the test walks'), the test speed ramp's
# excepted: its level steps at 1.20-1.50 m/s leave no room for a level training walk, as for SPREAD. So the
# level test walks are at 1.12-1.13 m/s, and the test speed step is on a -2.6 deg decline (a level one
# would come within 0.06 m/s of a level training gait).
TRANSITIONS = (
    ("transition_slope_0to+4.7_1.38", "train", 1.38, 0.0, 1.38, 4.7, 0.07),
    ("transition_slope_-6.3to0_1.21", "train", 1.21, -6.3, 1.21, 0.0, 0.06),
    ("transition_slope_+6.2to-6.1_1.23", "train", 1.23, 6.2, 1.23, -6.1, -0.07),
    ("transition_speed_1.19to1.46_0deg", "train", 1.19, 0.0, 1.46, 0.0, -0.06),
    ("transition_slope_0to-3.1_1.12", "test", 1.12, 0.0, 1.12, -3.1, -0.08),
    ("transition_slope_+5.6to0_1.13", "test", 1.13, 5.6, 1.13, 0.0, -0.07),
    ("transition_slope_-6.6to+6.9_1.46", "test", 1.46, -6.6, 1.46, 6.9, 0.06),
    ("transition_speed_1.16to1.46_-2.6deg", "test", 1.16, -2.6, 1.46, -2.6, -0.06),
)
TRANSITION_STEPS = (10, 12)  # steps before and after the change


def _transitions() -> tuple[Recipe, ...]:
    before, after = TRANSITION_STEPS
    return tuple(
        Recipe(
            name,
            "transition",
            split,
            f"{before} steps at {v0:.2f} m/s {th0:+.1f} deg, then {after} at {v1:.2f} m/s {th1:+.1f} deg, "
            f"step time {100 * d:+.0f} %",
            (Segment(GaitSpec(v0, th0, d), before), Segment(GaitSpec(v1, th1, d), after)),
            seed=80 + i,
        )
        for i, (name, split, v0, th0, v1, th1, d) in enumerate(TRANSITIONS)
    )


def recipes(library: GaitLibrary) -> tuple[Recipe, ...]:
    """Every walk's recipe (the set is fixed; the library enters only through its model and timing)."""
    c = _damping(library)
    ramp = tuple(
        Segment(GaitSpec(round(1.2 + 0.05 * i, 4), 0.0, 0.07), 1) for i in range(1, 6)
    )  # 1.25 ... 1.45 m/s
    fam = (
        Recipe(
            "family_level_1.30",
            "family",
            "train",
            "on grid, 1.30 m/s level, step time +8 %",
            _const(1.30, 0.0, 0.08),
            seed=11,
        ),
        Recipe(
            "family_incline_1.10_6deg",
            "family",
            "test",
            "on grid, 1.10 m/s +6 deg, step time -7 %",
            _const(1.10, 6.0, -0.07),
            seed=12,
        ),
        Recipe(
            "family_offgrid_1.27_3.6deg",
            "family",
            "train",
            "off grid, 1.27 m/s +3.6 deg, step time -8 %",
            _base_a(),
            seed=13,
        ),
        Recipe(
            "family_offgrid_1.42_-5.3deg",
            "family",
            "test",
            "off grid, 1.42 m/s -5.3 deg, step time +6 %",
            _base_b(),
            seed=14,
        ),
        Recipe(
            "family_slope_step_0to6_1.30",
            "family",
            "test",
            "1.30 m/s, 10 steps level then 14 at +6 deg, step time -8 %",
            (Segment(GaitSpec(1.30, 0.0, -0.08), 10), Segment(GaitSpec(1.30, 6.0, -0.08), 14)),
            seed=15,
        ),
        Recipe(
            "family_slope_step_0to-5_1.20",
            "family",
            "train",
            "1.20 m/s, 10 steps level then 14 at -5 deg, step time +7 %",
            (Segment(GaitSpec(1.20, 0.0, 0.07), 10), Segment(GaitSpec(1.20, -5.0, 0.07), 14)),
            seed=16,
        ),
        Recipe(
            "family_speed_ramp_1.2to1.5",
            "family",
            "test",
            "level, 8 steps at 1.20 m/s, a ramp of 5 steps, 10 steps at 1.50 m/s, step time +7 %",
            (Segment(GaitSpec(1.20, 0.0, 0.07), 8), *ramp, Segment(GaitSpec(1.50, 0.0, 0.07), 10)),
            seed=17,
        ),
    )
    mis = (
        Recipe(
            "mismatch_stiffness+25",
            "mismatch",
            "train",
            "leg stiffness 25 kN/m (+25 %), wearer told 20 kN/m; 1.25 m/s +4 deg, step time free",
            _const(1.25, 4.0, None, stiffness_factor=1.25),
            seed=21,
        ),
        Recipe(
            "mismatch_stiffness-25",
            "mismatch",
            "test",
            "leg stiffness 15 kN/m (-25 %), wearer told 20 kN/m; 1.22 m/s -3.3 deg, library step time",
            _const(1.22, -3.3, 0.0, stiffness_factor=0.75),
            seed=22,
        ),
        Recipe(
            "mismatch_damping",
            "mismatch",
            "test",
            f"leg damping {c:.0f} N s/m (4 % of critical); 1.33 m/s +2.2 deg, library step time",
            _const(1.33, 2.2, 0.0, damping=c),
            seed=23,
        ),
        Recipe(
            "mismatch_heel_strike_a",
            "mismatch",
            "train",
            "the off-grid 1.27 m/s +3.6 deg walk with a 0.5 BW, 25 ms half-sine at every touchdown",
            _base_a(),
            fault=lambda w: faults.heel_strikes(w, 0.5, 0.025),
            seed=24,
        ),
        Recipe(
            "mismatch_heel_strike_b",
            "mismatch",
            "test",
            "the off-grid 1.42 m/s -5.3 deg walk with a 0.5 BW, 25 ms half-sine at every touchdown",
            _base_b(),
            fault=lambda w: faults.heel_strikes(w, 0.5, 0.025),
            seed=25,
        ),
    )
    sens: list[Recipe] = []
    for split, base, label, seed in (("train", _base_a, "a", 30), ("test", _base_b, "b", 40)):
        where = "1.27 m/s +3.6 deg" if label == "a" else "1.42 m/s -5.3 deg"
        sens += [
            Recipe(
                f"sensor_vz_bias_{label}",
                "sensor",
                split,
                f"{where}; CoM vertical velocity +{VERTICAL_BIAS} m/s, height drifting with it",
                base(),
                fault=lambda w: faults.vertical_velocity_bias(w, VERTICAL_BIAS),
                seed=seed + 1,
                com_vertical_offset=VERTICAL_BIAS,
            ),
            Recipe(
                f"sensor_odometry_{label}",
                "sensor",
                split,
                f"{where}; horizontal CoM x and vx scaled by {1.0 + ODOMETRY_ERROR:g}",
                base(),
                fault=lambda w: faults.odometry_scale(w, 1.0 + ODOMETRY_ERROR),
                seed=seed + 2,
                com_scale_error=ODOMETRY_ERROR,
            ),
            Recipe(
                f"sensor_100hz_dropouts_{label}",
                "sensor",
                split,
                f"{where}; every stream at 100 Hz, 15 % of each stream's samples lost",
                base(),
                rate_hz=100.0,
                drop_fraction=0.15,
                seed=seed + 3,
            ),
            Recipe(
                f"sensor_grf_noise_{label}",
                "sensor",
                split,
                f"{where}; GRF noise 5 % BW",
                base(),
                grf_noise_bw=0.05,
                seed=seed + 4,
            ),
            Recipe(
                f"sensor_grf_lag_{label}",
                "sensor",
                split,
                f"{where}; first-order 10 ms lag on both GRF",
                base(),
                fault=lambda w: faults.grf_lag(w, 0.010),
                seed=seed + 5,
            ),
        ]
    hum = (
        Recipe(
            "human_incline",
            "human",
            "train",
            "GT24 incline mean cycle (+5/+10 deg pooled), 12 strides of 1.1 s, 78.5 kg, 0.92 m leg",
            human="incline",
            seed=51,
        ),
        Recipe(
            "human_decline",
            "human",
            "test",
            "GT24 decline mean cycle (-5/-10 deg pooled), 12 strides of 1.1 s, 78.5 kg, 0.92 m leg",
            human="decline",
            seed=52,
        ),
    )
    return (*fam, *_spread(), *mis, *sens, *hum, *_transitions(), *_wearers(library))


# Walkers of other bodies and legs: (name, split, k L / (m g), mass kg, leg length m, speed m/s, slope deg,
# step-time offset from the library's). Their stiffness spans where people's walking stiffness lies
# (about 15-35), one in each split on either side of the library's 25.5 and one near it in train.
WEARERS = (
    ("wearer_k16.6", "train", 16.6, 80.0, 1.00, 1.10, 3.0, -0.05),
    ("wearer_k22_95kg", "train", 22.0, 95.0, 1.05, 1.35, 4.0, 0.04),
    ("wearer_k28_70kg", "train", 28.0, 70.0, 0.95, 1.25, -3.0, -0.06),
    ("wearer_k21.7", "test", 21.7, 80.0, 1.00, 1.30, 2.2, 0.0),
    ("wearer_k20_55kg", "test", 20.0, 55.0, 0.85, 1.05, -4.0, 0.05),
    ("wearer_k30_65kg", "test", 30.0, 65.0, 0.90, 1.20, 2.0, -0.04),
    ("wearer_k32_90kg", "test", 32.0, 90.0, 1.00, 1.40, -5.0, -0.03),
)
WEARER_STEPS = 20


def _wearers(library: GaitLibrary) -> tuple[Recipe, ...]:
    k_lib = library.dimensionless_stiffness
    return tuple(
        Recipe(
            name,
            "wearer",
            split,
            f"k L/(m g) = {k:g} ({k * mass * library.gravity / length / 1000:.1f} kN/m), {mass:g} kg, "
            f"{length:g} m leg, told mass and leg length only; {v:.2f} m/s {th:+.1f} deg, step time "
            f"{100 * d:+.0f} %, {WEARER_STEPS} steps",
            _const(v, th, d, WEARER_STEPS, stiffness_factor=round(k / k_lib, 4)),
            seed=90 + i,
            body_mass=mass,
            leg_length=length,
        )
        for i, (name, split, k, mass, length, v, th, d) in enumerate(WEARERS)
    )


def all_specs(library: GaitLibrary) -> list[GaitSpec]:
    """The distinct gaits of the set (what ``--solve-gaits`` solves and ships)."""
    out: dict[str, GaitSpec] = {}
    for r in recipes(library):
        for seg in r.segments:
            out.setdefault(seg.spec.key, seg.spec)
    return list(out.values())
