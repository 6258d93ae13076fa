"""Lab files written from model walks, as a gait lab would record them: the test data of ``import_walk``.

A :class:`~dualslip_ros.bags.walk_synthesis.SynthesisedWalk` (world frame: x forward, y left, z up; m, N)
goes into lab axes: x lateral (to the right), y forward, z up, ``lab = LAB_FROM_WORLD @ world``, and into
a lab's units: millimetres for positions, N and N mm for the plates.

The model's feet are points. Where each foot stands is found from the forces: during a stance the leg
force points from the fixed foot to the CoM, so the foot is the least-squares intersection of the force
lines ``c_i + s u_i`` of its samples. Between two stances a foot moves in a straight line, lifted by up
to 5 cm, at its stride's average speed; before its first and after its last stance it moves at the walk's
speed. Foot markers HEE and TOE lie 0.1 m behind and ahead of the foot, 0.1 m to its side (left foot to
the left); the pelvis markers lie symmetrically about the CoM, so their centroid is the CoM.

Force platforms (C3D type 2): a plate's axes are X = -lab x, Y = lab y, Z = -lab z (down into the plate,
as AMTI plates are), its ORIGIN (0, 0, 40 mm) (the transducer 40 mm below the surface), and its six
channels Fx Fy Fz (N) and Mx My Mz (N mm) are the force ON the plate (the body's GRF negated) and its
moment about the transducer, ``M_o = sum_feet (a - o_T) x F`` with ``a`` the foot and ``o_T`` the
transducer's position, in plate axes. ``ANALOG:SCALE`` is 0.5 for the forces and 2.0 for the moments.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk

LAB_FROM_WORLD = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
PLATE_AXES = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # columns: plate X, Y, Z in lab
ORIGIN_MM = np.array([0.0, 0.0, 40.0])
FOOT_SIDE_M = 0.1  # the feet's markers this far to each side of the walk's line
PELVIS = {  # offsets (lab, m) of the pelvis markers from the CoM; they sum to zero
    "LASI": (-0.12, 0.10, 0.03),
    "RASI": (0.12, 0.10, 0.03),
    "LPSI": (-0.05, -0.10, -0.03),
    "RPSI": (0.05, -0.10, -0.03),
}


def lab(vectors: np.ndarray) -> np.ndarray:
    """World vectors (n, 3) in lab axes."""
    return np.asarray(vectors) @ LAB_FROM_WORLD.T


def footholds(walk: SynthesisedWalk) -> dict[str, np.ndarray]:
    """Each foot's position (n, 3) in the world at every sample (module docstring)."""
    out = {}
    com = walk.com_position
    t = walk.t
    for side, force, offset in (
        ("left", walk.grf_left, FOOT_SIDE_M),
        ("right", walk.grf_right, -FOOT_SIDE_M),
    ):
        stance = np.linalg.norm(force, axis=1) > 1e-9
        edges = np.diff(np.concatenate(([0], stance.astype(int), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        holds = []
        for a, b in zip(starts, ends):
            u = force[a:b] / np.linalg.norm(force[a:b], axis=1)[:, None]
            m = np.zeros((3, 3))
            r = np.zeros(3)
            for ui, ci in zip(u, com[a:b]):
                p = np.eye(3) - np.outer(ui, ui)
                m += p
                r += p @ ci
            foot = np.linalg.lstsq(m, r, rcond=None)[0]
            foot[1] = offset
            holds.append((a, b, foot))
        pos = np.empty((len(t), 3))
        speed = float(np.mean(walk.truth_speed))
        for k, (a, b, foot) in enumerate(holds):
            pos[a:b] = foot
            if k + 1 < len(holds):
                a2, _, nxt = holds[k + 1]
                s = (t[b:a2] - t[b - 1]) / (t[a2] - t[b - 1])
                pos[b:a2] = foot + s[:, None] * (nxt - foot)
                pos[b:a2, 2] += 0.05 * np.sin(math.pi * s)
        a0, _, first = holds[0]
        pos[:a0] = first + np.outer(t[:a0] - t[a0], [speed, 0.0, 0.0])
        pos[:a0, 2] += 0.05
        _, b1, last = holds[-1]
        pos[b1:] = last + np.outer(t[b1:] - t[b1 - 1], [speed, 0.0, 0.0])
        pos[b1:, 2] += 0.05
        out[side] = pos
    return out


def belt_shift(walk: SynthesisedWalk, belt: float) -> np.ndarray:
    """(n, 3) lab displacement of everything on a treadmill at ``belt`` m/s: back along lab y."""
    out = np.zeros((len(walk.t), 3))
    out[:, 1] = -belt * (walk.t - walk.t[0])
    return out


def markers(
    walk: SynthesisedWalk, feet: dict[str, np.ndarray] | None, belt: float = 0.0
) -> dict[str, np.ndarray]:
    """Lab positions (n, 3) m of the pelvis markers and, with ``feet`` (world), the foot markers."""
    shift = belt_shift(walk, belt)
    com = lab(walk.com_position) + shift
    out = {name: com + np.array(offset) for name, offset in PELVIS.items()}
    for side, foot in (feet or {}).items():
        f = lab(foot) + shift
        prefix = side[0].upper()
        out[f"{prefix}HEE"] = f - np.array([0.0, 0.1, 0.0])
        out[f"{prefix}TOE"] = f + np.array([0.0, 0.1, 0.0])
    return out


def plate_corners_mm(x_range: tuple[float, float], y_range: tuple[float, float]) -> np.ndarray:
    """(4, 3) corners in mm, numbered so that X = c1 - c2 = -lab x and Z = X x (c1 - c4) = -lab z."""
    (x0, x1), (y0, y1) = x_range, y_range
    return 1000.0 * np.array([[x0, y1, 0.0], [x1, y1, 0.0], [x1, y0, 0.0], [x0, y0, 0.0]])


def plate_channels(forces: list[np.ndarray], points: list[np.ndarray], corners_mm: np.ndarray) -> np.ndarray:
    """(n, 6) Fx Fy Fz (N) Mx My Mz (N mm) in plate axes of the bodies' GRF ``forces`` (lab, N) applied at
    ``points`` (lab, m), as the plate measures them (module docstring)."""
    centre = corners_mm.mean(axis=0) / 1000.0
    transducer = centre + PLATE_AXES @ (ORIGIN_MM / 1000.0)  # the ORIGIN vector runs from the centre to it
    on_plate = [-f for f in forces]
    total = sum(on_plate)
    moment = sum(np.cross(p - transducer, f) for p, f in zip(points, on_plate))
    return np.hstack((total @ PLATE_AXES, 1000.0 * (moment @ PLATE_AXES)))


def write_c3d(
    walk: SynthesisedWalk,
    path: Path,
    plates: str = "per-foot",
    com: str = "point",
    velocity: bool = True,
    analog_ratio: int = 1,
    belt: float = 0.0,
    foot_markers: bool = True,
) -> Path:
    """The walk as a C3D file: ``plates`` ``per-foot`` (plate 1 under the left foot's side, 2 under the
    right's) or ``shared`` (one plate under both); ``com`` ``point`` (a point CentreOfMass) or ``markers``
    (the pelvis markers only); ``velocity``: the point CentreOfMassVelocity (mm/s); ``belt``: on a treadmill
    at that speed (m/s); ``foot_markers``: LHEE, LTOE, RHEE, RTOE (a walk with noisy forces has no
    footholds to find: without them each force acts below the CoM). The analog rate is ``analog_ratio`` x
    the point rate: the GRF are the walk's own samples, the points every ``analog_ratio``-th sample."""
    import ezc3d

    walk = whole_frames(walk, analog_ratio)
    rate = 1.0 / float(np.median(np.diff(walk.t)))
    first = round(walk.t[0] * rate / analog_ratio)
    every = slice(None, None, analog_ratio)
    feet = footholds(walk) if foot_markers else None
    shift = belt_shift(walk, belt)
    points = markers(walk, feet, belt)
    com_lab = lab(walk.com_position) + shift
    if com == "point":
        points["CentreOfMass"] = com_lab
    if velocity:
        points["CentreOfMassVelocity"] = lab(walk.com_velocity) - np.array([0.0, belt, 0.0])
    names = list(points)
    data = np.ones((4, len(names), len(walk.t[every])))
    for k, name in enumerate(names):
        data[:3, k, :] = 1000.0 * points[name][every].T
    below = com_lab * np.array([1.0, 1.0, 0.0])
    at = {s: (lab(feet[s]) + shift if feet is not None else below) for s in ("left", "right")}
    grf = {"left": lab(walk.grf_left), "right": lab(walk.grf_right)}
    length = (float(com_lab[:, 1].min()) - 1.5, float(com_lab[:, 1].max()) + 1.5)
    if plates == "per-foot":
        layout = [
            (plate_corners_mm((-0.6, 0.0), length), ["left"]),
            (plate_corners_mm((0.0, 0.6), length), ["right"]),
        ]
    else:
        layout = [(plate_corners_mm((-0.6, 0.6), length), ["left", "right"])]
    channels = [
        plate_channels([grf[s] for s in sides], [at[s] for s in sides], corners) for corners, sides in layout
    ]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate / analog_ratio]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    c["data"]["points"] = data
    c["header"]["points"]["first_frame"] = first
    labels, units, scales = [], [], []
    for p in range(len(layout)):
        labels += [f"{q}{p + 1}" for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]
        units += ["N"] * 3 + ["Nmm"] * 3
        scales += [0.5] * 3 + [2.0] * 3
    c["parameters"]["ANALOG"]["RATE"]["value"] = [rate]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["ANALOG"]["UNITS"]["value"] = units
    c["parameters"]["ANALOG"]["SCALE"]["value"] = scales
    c["data"]["analogs"] = np.hstack(channels).T[None, :, :]
    n = len(layout)
    set_int_parameter(c, "FORCE_PLATFORM", "USED", [n])
    set_int_parameter(c, "FORCE_PLATFORM", "TYPE", [2] * n)
    set_int_parameter(c, "FORCE_PLATFORM", "CHANNEL", np.arange(1, 6 * n + 1).reshape(n, 6).T)
    c.add_parameter("FORCE_PLATFORM", "CORNERS", np.stack([corners.T for corners, _ in layout], axis=2))
    c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.tile(ORIGIN_MM[:, None], (1, n)))
    c.write(str(path))
    return path


def whole_frames(walk: SynthesisedWalk, ratio: int) -> SynthesisedWalk:
    """``walk`` cut to a whole number of point frames of ``ratio`` analog samples each."""
    n = len(walk.t) // ratio * ratio
    per_sample = ("t", "com_position", "com_velocity", "grf_left", "grf_right", "com_valid", "left_valid")
    per_sample += ("right_valid", "truth_speed", "truth_slope")
    return replace(walk, **{name: getattr(walk, name)[:n] for name in per_sample})


def set_int_parameter(c: object, group: str, name: str, values: np.ndarray | list[int]) -> None:
    """An INT parameter of the shape of ``values``, as motion-capture systems write USED, TYPE and CHANNEL."""
    import ezc3d

    array = np.asarray(values, dtype=int)
    param = ezc3d.ezc3d.Parameter(name)
    param.set(ezc3d.ezc3d.VecInt([int(v) for v in array.ravel(order="F")]), list(array.shape))
    c["parameters"].add_parameter(group, param)  # type: ignore[index]


def write_csv(walk: SynthesisedWalk, path: Path, velocity: bool = True, belt: float = 0.0) -> Path:
    """The walk as the documented CSV in lab axes: CoM in mm, velocity in mm/s, GRF in N; ``belt``: as on a
    treadmill at that speed (m/s), the CoM's forward position and velocity less the belt's, with a belt
    column."""
    com = lab(walk.com_position)
    vel = lab(walk.com_velocity)
    if belt:
        com[:, 1] -= belt * (walk.t - walk.t[0])
        vel[:, 1] -= belt
    columns = {"time[s]": walk.t}
    for k, a in enumerate("xyz"):
        columns[f"com_{a}[mm]"] = 1000.0 * com[:, k]
    if velocity:
        for k, a in enumerate("xyz"):
            columns[f"com_v{a}[mm/s]"] = 1000.0 * vel[:, k]
    for side, force in (("left", lab(walk.grf_left)), ("right", lab(walk.grf_right))):
        for k, a in enumerate("xyz"):
            columns[f"grf_{side}_{a}[N]"] = force[:, k]
    if belt:
        columns["belt[m/s]"] = np.full(len(walk.t), belt)
    lines = ["# a model walk in lab axes: up=+z forward=+y", ",".join(columns)]
    values = np.column_stack(list(columns.values()))
    lines += [",".join(repr(float(v)) for v in row) for row in values]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def walk_of_bag(path: Path) -> SynthesisedWalk:
    """A bag whose three inputs share their stamps (every shipped bag but the one with dropouts) as a
    :class:`SynthesisedWalk`, to be written as a lab file."""
    from dualslip_ros.model.similarity import WearerScaling
    from dualslip_ros.tools.trials.walk_bag import read_bag_walk

    bag = read_bag_walk(path)
    s = bag.streams
    assert np.array_equal(s.com_time, s.left_time) and np.array_equal(s.com_time, s.right_time), path
    n = len(s.com_time)
    speed = bag.truth.speed[0] if bag.truth is not None else 1.3
    ones = np.ones(n, dtype=bool)
    return SynthesisedWalk(
        t=s.com_time,
        com_position=s.com_position,
        com_velocity=s.com_velocity,
        grf_left=s.left_force,
        grf_right=s.right_force,
        com_valid=ones,
        left_valid=ones,
        right_valid=ones,
        truth_speed=np.full(n, speed),
        truth_slope=np.zeros(n),
        step_start=np.zeros(0),
        conditions=(),
        wearer=WearerScaling(),
        stiffness=20000.0,
    )
