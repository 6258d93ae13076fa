"""A lab recording into the interface's world frame: gravity, body mass, walking direction, treadmill belt.

In order (:func:`to_world`):

1. **Sign of the GRF.** The force on the body points up; a file whose summed force points down on average
   along the stated vertical holds the action on the plates, and every force is negated.
2. **Gravity.** Over a walk the body's momentum hardly changes, so the mean total GRF is ``m g`` up
   (``m |g| = |mean F|``, on level ground and on slopes alike). Its direction must lie within
   ``axis_tolerance_deg`` of the file's stated vertical axis; the stated axis is then taken exactly (lab
   axes are levelled; the mean's direction carries the walk's small net accelerations).
3. **Body mass.** ``|mean F| / g`` (g = 9.81 m/s^2), or the told ``body_mass``, which must agree with it
   within ``mass_tolerance``. Outside 20-250 kg the forces are in other units than N (body weights: a mean
   vertical force of 1).
4. **Units of the CoM** (:func:`~.checks.check_length_units`) and its height above the plates
   (0.3-2.0 m where the plates give their surface).
5. **CoM velocity**: the file's, or its smoothed derivative (:mod:`.kinematics`).
6. **Walking direction** (world ``x``): the told ``forward`` axis, else the horizontal part of the CoM's
   mean velocity; one within ``snap_deg`` of a horizontal lab axis is that axis exactly. World ``z`` is up,
   ``y = z x x`` (to the left); ``R = [x; y; z]`` (rows) takes lab vectors to world ones.
7. **Treadmill**: the belt's speed ``b(t)`` (m/s, the belt's surface moving backwards under a walker
   facing forward) is added to the CoM's forward velocity and its integral ``int_0^t b`` (trapezoids) to
   its forward position: the world frame is the ground's, as if the walker walked over it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dualslip_ros.errors import RecordingError
from dualslip_ros.lab.checks import check_length_units
from dualslip_ros.lab.kinematics import smoothed_velocity
from dualslip_ros.lab.recording import AXES, ImportOptions, LabRecording, LabWalk, axis_name, axis_vector

GRAVITY = 9.81  # m/s^2, the library's and the estimator's
MASS_RANGE = (20.0, 250.0)  # kg, the node's body_mass range
HEIGHT_RANGE = (0.3, 2.0)  # m, the CoM above the plates' surface
MIN_WALKING_SPEED = 0.1  # m/s: a slower mean CoM velocity gives no walking direction


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def to_world(rec: LabRecording, options: ImportOptions, sha256: str) -> LabWalk:
    """``rec`` in the world frame (module docstring), with its provenance."""
    src = rec.source
    notes = list(rec.notes)
    up = rec.up
    left, right = rec.grf_left, rec.grf_right
    total = left + right
    if float(np.mean(total @ up)) < 0.0:
        left, right, total = -left, -right, -total
        notes.append("GRF negated: the file holds the force on the plates; the body's is its opposite")
    mean = total.mean(axis=0)
    angle = _angle_deg(mean, up)
    if angle > options.axis_tolerance_deg:
        raise RecordingError(
            src,
            "GRF",
            f"the mean GRF points {angle:.1f} deg from the stated vertical {axis_name(up)} (limit "
            f"{options.axis_tolerance_deg:g} deg): give the lab's vertical axis with --up",
        )
    notes.append(
        f"gravity from the forces: the mean GRF {np.linalg.norm(mean):.1f} N, {angle:.2f} deg from "
        f"{axis_name(up)}; {axis_name(up)} taken as up"
    )
    mass_forces = float(np.linalg.norm(mean)) / GRAVITY
    if not MASS_RANGE[0] <= mass_forces <= MASS_RANGE[1]:
        raise RecordingError(
            src,
            "GRF",
            f"the mean vertical GRF {np.linalg.norm(mean):.4g} is {mass_forces:.3g} kg x g, not a walker "
            f"({MASS_RANGE[0]:g}-{MASS_RANGE[1]:g} kg): the forces must be in N (body weights are refused)",
        )
    if options.body_mass is not None:
        ratio = mass_forces / options.body_mass
        if abs(ratio - 1.0) > options.mass_tolerance:
            raise RecordingError(
                src,
                "GRF",
                f"the mean vertical GRF is {ratio:.3f} x the weight of --body-mass {options.body_mass:g} kg "
                f"({mass_forces:.1f} kg; limit {options.mass_tolerance:.0%}): forces in other units, or "
                "plates that miss contacts (each contact of the walk must be on a plate)",
            )
        body_mass, mass_source = options.body_mass, f"told (the forces say {mass_forces:.2f} kg)"
    else:
        body_mass, mass_source = mass_forces, "the mean vertical GRF / 9.81 m/s^2"
    height = rec.com_position @ up
    unit = rec.details.get("point_units") or rec.details.get("com_units", "m")
    check_length_units(src, "CoM", rec.com_time, height, unit)
    if rec.floor is not None:
        above = float(np.mean(height)) - rec.floor
        if not HEIGHT_RANGE[0] <= above <= HEIGHT_RANGE[1]:
            raise RecordingError(
                src,
                "CoM",
                f"the CoM is {above:.3g} m above the force plates' surface (a walker's: 0.5-1.3 m)",
            )
    if rec.com_velocity is not None:
        velocity = rec.com_velocity
    else:
        velocity = smoothed_velocity(src, rec.com_time, rec.com_position, options.cutoff_hz)
        notes.append(
            f"CoM velocity: zero-lag 4th-order Butterworth low-pass at {options.cutoff_hz:g} Hz, "
            "central difference"
        )
    belt = _belt(rec, options)
    forward = _forward(rec, options, velocity, up, belt)
    rotation = np.vstack((forward, np.cross(up, forward), up))
    position_w = rec.com_position @ rotation.T
    velocity_w = velocity @ rotation.T
    if belt is not None:
        velocity_w[:, 0] += belt
        dt = np.diff(rec.com_time)
        position_w[:, 0] += np.concatenate(([0.0], np.cumsum(0.5 * (belt[1:] + belt[:-1]) * dt)))
        notes.append(
            f"treadmill belt ({float(np.mean(belt)):.3f} m/s mean) added to the CoM's forward velocity "
            "and position"
        )
    notes.append(
        f"lab axes rotated into the world frame (x forward {axis_name(forward)}, z up {axis_name(up)})"
    )
    provenance = {
        "synthetic": "false",
        "source": Path(src).name,
        "source_path": str(Path(src).resolve()),
        "source_format": rec.format,
        "source_sha256": sha256,
        "rotation_world_from_lab": json.dumps(rotation.tolist()),
        "forward_axis": axis_name(forward),
        "up_axis": axis_name(up),
        "body_mass_kg": repr(body_mass),
        "body_mass_source": mass_source,
        "belt_speed_mps": "none" if belt is None else f"{float(np.mean(belt)):.6g}",
        "com_samples": str(rec.com_time.size),
        "grf_samples": str(rec.grf_time.size),
        "steps": json.dumps(notes),
        **{f"source_{k}": v for k, v in rec.details.items()},
    }
    return LabWalk(
        source=Path(src),
        format=rec.format,
        sha256=sha256,
        com_time=rec.com_time,
        com_position=position_w,
        com_velocity=velocity_w,
        grf_time=rec.grf_time,
        grf_left=left @ rotation.T,
        grf_right=right @ rotation.T,
        rotation=rotation,
        body_mass=body_mass,
        body_mass_source=mass_source,
        provenance=provenance,
    )


def _belt(rec: LabRecording, options: ImportOptions) -> np.ndarray | None:
    """The belt's speed (m/s) at the CoM's stamps, or None overground."""
    if rec.belt is not None and options.belt_speed:
        raise RecordingError(
            rec.source, "--belt-speed", "the belt's speed is both given and read from a channel"
        )
    if rec.belt is not None:
        return np.asarray(rec.belt, dtype=np.float64)
    if options.belt_speed:
        return np.full(rec.com_time.size, float(options.belt_speed))
    return None


def _forward(
    rec: LabRecording, options: ImportOptions, velocity: np.ndarray, up: np.ndarray, belt: np.ndarray | None
) -> np.ndarray:
    """The walking direction in lab axes, a horizontal unit vector (module docstring, 6)."""
    told = options.forward or rec.forward
    if told is not None:
        forward = axis_vector(told)
        if abs(float(forward @ up)) > 1e-12:
            raise RecordingError(rec.source, "--forward", f"{told} is not horizontal (up is {axis_name(up)})")
        return forward
    if belt is not None:
        raise RecordingError(
            rec.source,
            "--forward",
            "a treadmill walk's direction cannot come from the CoM (it stays in place): give it",
        )
    mean = velocity.mean(axis=0)
    horizontal = mean - (mean @ up) * up
    speed = float(np.linalg.norm(horizontal))
    if speed < MIN_WALKING_SPEED:
        raise RecordingError(
            rec.source,
            "CoM",
            f"the CoM's mean horizontal velocity is {speed:.3f} m/s: no walking direction (a treadmill? give "
            "--belt-speed and --forward)",
        )
    heading = horizontal / speed
    for k in AXES.values():
        for sign in (1.0, -1.0):
            axis = np.zeros(3)
            axis[k] = sign
            if abs(float(axis @ up)) < 1e-12 and _angle_deg(heading, axis) <= options.snap_deg:
                return axis
    return heading
