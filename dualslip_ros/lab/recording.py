"""What a lab file's reader returns, what the frames make of it, and the options of both.

A reader (:mod:`.c3d_walk`, :mod:`.csv_walk`) returns a :class:`LabRecording`: the CoM and each foot's
GRF in the lab's own axes, already in SI units (m, m/s, N, s), with the vertical axis the file states.
:func:`dualslip_ros.lab.frames.to_world` turns it into a :class:`LabWalk` in the interface's world frame
(x forward horizontal in the walking direction, z up, y to the left; REP 103) with the force **on the
body**, and says in ``provenance`` what was done (units, rotation, gravity, belt, plates, samples).

Axes are named ``+x``, ``-y``, ``+z`` ... (case and the ``+`` optional): unit vectors of the lab's axes.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dualslip_ros.errors import ParameterError

AXES = {"x": 0, "y": 1, "z": 2}
PLATE_FEET = ("left", "right", "both")  # what one force platform carries (--plate left=1,right=2 / both=1)


def axis_vector(text: str) -> np.ndarray:
    """The unit vector of an axis name such as ``+z``, ``-Y``, ``x``; ParameterError otherwise."""
    name = text.strip().lower()
    sign = -1.0 if name.startswith("-") else 1.0
    name = name.lstrip("+-")
    if name not in AXES:
        raise ParameterError(f"axis {text!r}: name one of +x, -x, +y, -y, +z, -z")
    out = np.zeros(3)
    out[AXES[name]] = sign
    return out


def axis_name(vector: np.ndarray) -> str:
    """``+x`` ... for a unit axis vector, else the vector's components."""
    for name, k in AXES.items():
        for sign in (1.0, -1.0):
            if vector[k] == sign and np.count_nonzero(vector) == 1:
                return f"{'+' if sign > 0 else '-'}{name}"
    return "(" + ", ".join(f"{v:.6f}" for v in vector) + ")"


@dataclass(frozen=True)
class ImportOptions:
    """How to read a lab walk; every field has the command line's default.

    * ``body_mass`` (kg): the walker's mass; None: the mean vertical GRF over g. Told, it must agree
      with the forces within ``mass_tolerance`` (0.05: 5 %), which is how forces in body weights and
      plates that miss contacts are caught.
    * ``plates``: ``(plate number (1-based), "left" | "right" | "both")``; empty: every plate may carry
      either foot, told apart by the foot markers (``doc/your_walks.md``, "Which foot").
    * ``left_foot``, ``right_foot``: the markers whose mean is a foot's contact point.
    * ``com_markers``: the markers whose centroid is the CoM (the pelvis markers by default);
      ``com_point``: a point of the file that is the CoM instead (e.g. ``CentreOfMass``);
      ``com_velocity_point``: a point holding the CoM velocity (units: the points' unit per second);
      without it the velocity is the CoM's smoothed derivative (:mod:`.kinematics`, ``cutoff_hz``).
    * ``up``, ``forward``: lab axes (``+z``, ``+y``); None: the file's stated vertical (C3D
      ``POINT:Y_SCREEN``, the CSV header), else ``+z``; the walking direction from the CoM's mean
      velocity.
    * ``belt_speed`` (m/s) or ``belt_channel`` (an analog channel in m/s): a treadmill's belt, added to
      the CoM's forward velocity and integrated into its position.
    * ``max_gap`` (s): a longer interval between two samples is an error; ``max_fill`` (s): runs of NaN
      in a marker trajectory up to this long are interpolated (longer ones, and any NaN in a force, are
      errors).
    * ``contact_speed`` (m/s): a foot can bear load only while its contact point moves slower than this
      (relative to the belt).
    * ``axis_tolerance_deg``: the forces' mean direction may differ this much from the stated vertical
      (it is then the stated axis exactly); ``snap_deg``: a walking direction within this of a lab axis
      is that axis exactly.
    """

    body_mass: float | None = None
    plates: tuple[tuple[int, str], ...] = ()
    left_foot: tuple[str, ...] = ("LHEE", "LTOE")
    right_foot: tuple[str, ...] = ("RHEE", "RTOE")
    com_markers: tuple[str, ...] = ("LASI", "RASI", "LPSI", "RPSI")
    com_point: str | None = None
    com_velocity_point: str | None = None
    up: str | None = None
    forward: str | None = None
    belt_speed: float = 0.0
    belt_channel: str | None = None
    max_gap: float = 0.1
    max_fill: float = 0.05
    cutoff_hz: float = 6.0
    contact_speed: float = 1.0
    axis_tolerance_deg: float = 5.0
    snap_deg: float = 3.0
    mass_tolerance: float = 0.05

    def __post_init__(self) -> None:
        if self.body_mass is not None and not 20.0 <= self.body_mass <= 250.0:
            raise ParameterError(f"body mass {self.body_mass:g} kg is outside 20-250 kg")
        for number, feet in self.plates:
            if number < 1 or feet not in PLATE_FEET:
                raise ParameterError(
                    f"plate {number}={feet}: plates are numbered from 1 and carry left, right or both"
                )
        for name in ("max_gap", "max_fill", "cutoff_hz", "contact_speed", "axis_tolerance_deg", "snap_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"{name} must be a positive number, got {value}")
        if not math.isfinite(self.belt_speed) or abs(self.belt_speed) > 10.0:
            raise ParameterError(f"belt speed {self.belt_speed} m/s is outside -10..10 m/s")
        if not 0.0 < self.mass_tolerance < 1.0:
            raise ParameterError(f"mass_tolerance must lie in (0, 1), got {self.mass_tolerance}")
        for text in (self.up, self.forward):
            if text is not None:
                axis_vector(text)


@dataclass(frozen=True)
class LabRecording:
    """A walk as a file holds it: lab axes, SI units (m, m/s, N, s), forces as the file gives their sign.

    ``com_velocity`` is None when the file holds none (the frames then derive it); ``belt`` a treadmill
    belt's speed where the file records it; ``up`` the file's stated vertical axis; ``floor`` the
    plates' surface height along ``up`` (m) where plates give it; ``notes`` what the reader did, one line
    each; ``details`` facts for the bag's metadata (rates, plates, units as read).
    """

    source: Path
    format: str
    com_time: np.ndarray  # (n,) s
    com_position: np.ndarray  # (n, 3) m, lab axes
    com_velocity: np.ndarray | None  # (n, 3) m/s
    grf_time: np.ndarray  # (m,) s
    grf_left: np.ndarray  # (m, 3) N, lab axes
    grf_right: np.ndarray
    belt: np.ndarray | None = None  # (n,) m/s at com_time: a treadmill belt's speed read from the file
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    forward: str | None = None  # the walking axis the file states (a CSV header's forward=+y), if any
    floor: float | None = None
    notes: tuple[str, ...] = ()
    details: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class LabWalk:
    """A lab walk in the world frame of the interface (odom: x forward horizontal, y left, z up).

    ``rotation`` (3x3): world = rotation @ lab; ``grf_*`` the force on the body through that foot (N);
    ``body_mass`` (kg) and how it was found; ``provenance``: the bag
    metadata that says where the walk came from and what was done to it (str -> str).
    """

    source: Path
    format: str
    sha256: str
    com_time: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray
    grf_time: np.ndarray
    grf_left: np.ndarray
    grf_right: np.ndarray
    rotation: np.ndarray
    body_mass: float
    body_mass_source: str
    provenance: dict[str, str]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample of any stream."""
        first = min(self.com_time[0], self.grf_time[0])
        last = max(self.com_time[-1], self.grf_time[-1])
        return float(last - first)


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex), for the bag's record of its source."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
