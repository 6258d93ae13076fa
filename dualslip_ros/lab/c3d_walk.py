"""C3D walks: markers and force platforms to a :class:`~.recording.LabRecording`, through ``ezc3d``.

What is read (every name is a C3D parameter):

* **Time**: point frame ``i`` at ``(first + i) / POINT:RATE`` s, with ``first`` the file's first frame
  minus one (frame 1 at 0 s); analog sample ``j`` at ``first / POINT:RATE + j / ANALOG:RATE`` (the analog
  rate is usually a multiple of the point rate). The GRF keep the analog rate and the CoM the point rate:
  the estimator takes each stream at its own.
* **Units**: lengths by ``POINT:UNITS`` (mm, cm, m) into m, for the points and for ``FORCE_PLATFORM``'s
  CORNERS and ORIGIN. Analog values come from ``ezc3d`` already as ``(raw - ANALOG:OFFSET) * ANALOG:SCALE *
  ANALOG:GEN_SCALE``; a force channel's ``ANALOG:UNITS`` must be N (or kN), a moment's N mm or N m (none
  given: N and N times the point unit, as ``ezc3d`` assumes).
* **The CoM**: the point ``com_point`` if named, else the centroid of ``com_markers`` (default the pelvis
  markers LASI, RASI, LPSI, RPSI); its velocity from the point ``com_velocity_point`` (in the points'
  unit per second) if named, else derived later (:mod:`.kinematics`).
* **The GRF**: ``FORCE_PLATFORM`` types 2 and 4 (:mod:`.plates`), each plate carried to the feet as
  ``plates`` says or, for a plate that may carry both, by the foot markers (their mean per foot);
  summed over the plates per foot, at the analog rate.
* **Vertical axis**: ``POINT:Y_SCREEN`` (e.g. ``+Z``: what the file's viewer shows upwards), else ``+z``;
  ``up`` overrides it.
* **A treadmill's belt**: ``belt_channel``, an analog channel in m/s or mm/s.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from dualslip_ros.errors import ParameterError, RecordingError
from dualslip_ros.lab.checks import fill_nan, require_finite
from dualslip_ros.lab.kinematics import centroid
from dualslip_ros.lab.plates import Plate, carry, still
from dualslip_ros.lab.recording import ImportOptions, LabRecording, axis_vector

INSTALL_HINT = "pip install 'dualslip_ros[lab]'   (or: pip install ezc3d)"
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
FORCE_UNITS = {"n": 1.0, "kn": 1e3}
MOMENT_UNITS = {"nmm": 1e-3, "n.mm": 1e-3, "n*mm": 1e-3, "nm": 1.0, "n.m": 1.0, "n*m": 1.0}
SUPPORTED_TYPES = (2, 4)


def ezc3d_module(source: object) -> ModuleType:
    """``ezc3d``, or a RecordingError that says how to install it."""
    try:
        return importlib.import_module("ezc3d")
    except ImportError:
        raise RecordingError(
            source, "C3D", f"reading C3D files needs ezc3d, which is not installed: {INSTALL_HINT}"
        ) from None


def _unit(text: str) -> str:
    return text.strip().lower().replace(" ", "").replace("·", ".")


class _File:
    """The parts of an ``ezc3d.c3d`` this reader uses, with errors that name the parameter."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.c3d: Any = ezc3d_module(path).c3d(str(path))
        except RecordingError:
            raise
        except Exception as exc:  # noqa: BLE001 - ezc3d raises RuntimeError and others for a bad file
            raise RecordingError(
                path, "file", f"not a readable C3D file ({type(exc).__name__}: {exc})"
            ) from None
        self.params = self.c3d["parameters"]

    def param(self, group: str, name: str) -> Any:
        try:
            return self.params[group][name]["value"]
        except KeyError:
            raise RecordingError(self.path, f"{group}:{name}", "parameter missing") from None

    def has(self, group: str, name: str) -> bool:
        return group in self.params and name in self.params[group]

    def labels(self, group: str) -> list[str]:
        out = [str(s).strip() for s in self.param(group, "LABELS")]
        k = 2
        while self.has(group, f"LABELS{k}"):
            out += [str(s).strip() for s in self.param(group, f"LABELS{k}")]
            k += 1
        return out


def read_c3d(path: Path, options: ImportOptions) -> LabRecording:
    """The walk of the C3D file ``path`` (module docstring); RecordingError naming what is wrong."""
    f = _File(path)
    notes: list[str] = []
    rate = float(np.ravel(f.param("POINT", "RATE"))[0])
    if not rate > 0.0:
        raise RecordingError(path, "POINT:RATE", f"point rate {rate} Hz")
    units = [str(u).strip() for u in f.param("POINT", "UNITS")] if f.has("POINT", "UNITS") else []
    unit = units[0] if units else ""
    if _unit(unit) not in LENGTH_UNITS:
        raise RecordingError(path, "POINT:UNITS", f"unit {unit!r}: mm, cm or m expected")
    scale = LENGTH_UNITS[_unit(unit)]
    if scale != 1.0:
        notes.append(f"points and plate geometry converted from {unit} to m")
    labels = f.labels("POINT")
    data = np.asarray(f.c3d["data"]["points"], dtype=np.float64)[:3] * scale  # (3, points, frames)
    first = int(f.c3d["header"]["points"]["first_frame"])
    t = (first + np.arange(data.shape[2])) / rate

    def point(name: str) -> np.ndarray:
        if name not in labels:
            raise RecordingError(path, f"POINT {name}", f"marker missing (the file has {_some(labels)})")
        return np.asarray(data[:, labels.index(name), :].T)

    if options.com_point:
        com = point(options.com_point)
        com_name = f"point {options.com_point}"
    else:
        missing = [m for m in options.com_markers if m not in labels]
        if missing:
            raise RecordingError(
                path,
                f"POINT {', '.join(missing)}",
                f"CoM markers missing (the file has {_some(labels)}); name the markers with --com-markers "
                "or a CoM point with --com-point",
            )
        com = centroid(np.stack([point(m) for m in options.com_markers], axis=1))
        com_name = f"centroid of {', '.join(options.com_markers)}"
    notes.append(f"CoM: {com_name}")
    columns: list[np.ndarray] = [com]
    names = [f"CoM ({com_name}) {a}" for a in "xyz"]
    if options.com_velocity_point:
        columns.append(point(options.com_velocity_point))
        names += [f"CoM velocity (point {options.com_velocity_point}) {a}" for a in "xyz"]
        notes.append(f"CoM velocity: point {options.com_velocity_point} ({unit}/s)")
    filled, keep, count = fill_nan(path, tuple(names), t, np.hstack(columns), options.max_fill)
    if count:
        notes.append(f"{count} NaN values in the CoM interpolated (runs up to {options.max_fill:g} s)")
    if keep.stop - keep.start < len(t):
        notes.append(f"{len(t) - (keep.stop - keep.start)} point frames without a CoM at the ends dropped")
    up = axis_vector(options.up) if options.up else _screen_up(f)
    forward = axis_vector(options.forward) if options.forward else None
    grf_t, left, right, belt_a, plate_notes, floor = _forces(
        f, options, t, first, rate, point, com, up, forward
    )
    notes += plate_notes
    t_com = t[keep]
    belt = None if belt_a is None else np.interp(t_com, grf_t, belt_a)
    return LabRecording(
        source=path,
        format="c3d",
        com_time=t_com,
        com_position=filled[keep, :3],
        com_velocity=filled[keep, 3:6] if options.com_velocity_point else None,
        grf_time=grf_t,
        grf_left=left,
        grf_right=right,
        belt=belt,
        up=up,
        floor=floor,
        notes=tuple(notes),
        details={"point_rate_hz": f"{rate:g}", "point_units": unit, "first_frame": str(first + 1)},
    )


def _screen_up(f: _File) -> np.ndarray:
    if f.has("POINT", "Y_SCREEN"):
        values = f.param("POINT", "Y_SCREEN")
        text = str(values[0]).strip() if len(values) else ""
        if text:
            try:
                return axis_vector(text)
            except ParameterError:  # an unreadable Y_SCREEN is as good as none
                pass
    return axis_vector("+z")


def _some(labels: list[str], n: int = 12) -> str:
    shown = ", ".join(labels[:n])
    return shown + (f" and {len(labels) - n} more" if len(labels) > n else "") if labels else "no points"


def _plates(f: _File, scale: float, n_analog: int) -> list[Plate]:
    path = f.path
    if "FORCE_PLATFORM" not in f.params:
        raise RecordingError(path, "FORCE_PLATFORM", "no force platform group: the file holds no GRF")
    used = int(np.ravel(f.param("FORCE_PLATFORM", "USED"))[0])
    if used < 1:
        raise RecordingError(path, "FORCE_PLATFORM:USED", "0 force platforms: the file holds no GRF")
    types = np.ravel(f.param("FORCE_PLATFORM", "TYPE")).astype(int)
    channels = np.asarray(f.param("FORCE_PLATFORM", "CHANNEL")).astype(int).reshape(-1, used, order="F")
    corners = np.asarray(f.param("FORCE_PLATFORM", "CORNERS"), dtype=float).reshape(3, 4, used, order="F")
    origins = np.asarray(f.param("FORCE_PLATFORM", "ORIGIN"), dtype=float).reshape(3, used, order="F")
    cal = f.param("FORCE_PLATFORM", "CAL_MATRIX") if f.has("FORCE_PLATFORM", "CAL_MATRIX") else None
    plates = []
    for p in range(used):
        kind = int(types[p]) if p < types.size else 0
        where = f"FORCE_PLATFORM {p + 1}"
        if kind not in SUPPORTED_TYPES:
            raise RecordingError(path, f"{where}: TYPE", f"type {kind}; types {SUPPORTED_TYPES} are read")
        chans = channels[:6, p] - 1
        if channels.shape[0] < 6 or (chans < 0).any() or (chans >= n_analog).any():
            raise RecordingError(
                path,
                f"{where}: CHANNEL",
                f"channels {channels[:6, p].tolist()} outside the {n_analog} analog channels",
            )
        matrix = None
        if kind == 4:
            values = np.asarray(cal, dtype=float) if cal is not None else np.zeros(0)
            if values.size < 36 * (p + 1):
                raise RecordingError(path, f"{where}: CAL_MATRIX", "missing (type 4 needs it)")
            matrix = values.reshape(6, 6, -1, order="F")[:, :, p].T
        plates.append(
            Plate(
                p + 1,
                kind,
                tuple(int(c) for c in chans),
                corners[:, :, p].T * scale,
                origins[:, p] * scale,
                matrix,
            )
        )
    return plates


def _forces(
    f: _File,
    options: ImportOptions,
    t: np.ndarray,
    first: int,
    rate: float,
    point: Any,
    com: np.ndarray,
    up: np.ndarray,
    forward: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, list[str], float]:
    """GRF per foot at the analog rate (lab axes, as the plates measure), the belt's speed (m/s at the
    analog stamps, or None), notes and the plates' surface height along ``up``; ``com`` the CoM at the
    point stamps ``t`` (NaN where a marker is missing)."""
    path = f.path
    analogs = np.asarray(f.c3d["data"]["analogs"], dtype=np.float64)[0]  # (channels, samples)
    a_labels = f.labels("ANALOG") if analogs.shape[0] else []
    a_units = [str(u).strip() for u in f.param("ANALOG", "UNITS")] if f.has("ANALOG", "UNITS") else []
    a_rate = float(np.ravel(f.param("ANALOG", "RATE"))[0]) if analogs.shape[0] else 0.0
    point_unit = str(f.param("POINT", "UNITS")[0]).strip()
    scale = LENGTH_UNITS[_unit(point_unit)]
    plates = _plates(f, scale, analogs.shape[0])
    if not a_rate > 0.0:
        raise RecordingError(path, "ANALOG:RATE", f"analog rate {a_rate} Hz")
    ta = first / rate + np.arange(analogs.shape[1]) / a_rate
    notes = [f"GRF at the analog rate {a_rate:g} Hz, CoM at the point rate {rate:g} Hz"]
    told = dict(options.plates)
    unknown = sorted(set(told) - {plate.number for plate in plates})
    if unknown:
        raise RecordingError(
            path,
            f"FORCE_PLATFORM {', '.join(map(str, unknown))}",
            f"--plate names it, but the file has {len(plates)} force platform(s)",
        )
    feet: dict[str, np.ndarray] | None = None
    stills: dict[str, np.ndarray] = {}
    ok = np.isfinite(com).all(axis=1)
    com_a = np.column_stack([np.interp(ta, t[ok], c[ok]) for c in com.T])
    totals = {"left": np.zeros((ta.size, 3)), "right": np.zeros((ta.size, 3))}
    for plate in plates:
        raw = np.empty((ta.size, 6))
        for k, ch in enumerate(plate.channels):
            label = a_labels[ch] if ch < len(a_labels) else f"channel {ch + 1}"
            unit = a_units[ch] if ch < len(a_units) else ""
            factor = _channel_factor(
                path, f"ANALOG {label} (FORCE_PLATFORM {plate.number})", unit, k, point_unit
            )
            require_finite(path, f"ANALOG {label} (FORCE_PLATFORM {plate.number})", analogs[ch])
            raw[:, k] = analogs[ch] * factor
        force, cop = plate.wrench(raw)
        carries = told.get(plate.number, "both" if not told else "")
        if carries in ("left", "right"):
            totals[carries] += force
            notes.append(f"FORCE_PLATFORM {plate.number} (type {plate.type}): {carries} foot")
            continue
        if not carries:
            notes.append(f"FORCE_PLATFORM {plate.number}: not in --plate, not used")
            continue
        if feet is None:
            feet, stills = _feet(f, options, t, ta, point, forward)
        shares = carry(plate, force, cop, feet, stills, com_a, up)
        for side in totals:
            totals[side] += shares[side]
        notes.append(
            f"FORCE_PLATFORM {plate.number} (type {plate.type}): both feet, told apart by the markers "
            f"{', '.join(options.left_foot)} / {', '.join(options.right_foot)} and the centre of pressure"
        )
    floor = float(np.mean([p.corners @ up for p in plates]))
    belt = None
    if options.belt_channel:
        if options.belt_channel not in a_labels:
            raise RecordingError(
                path,
                f"ANALOG {options.belt_channel}",
                f"belt channel missing (the file has {_some(a_labels)})",
            )
        ch = a_labels.index(options.belt_channel)
        unit = _unit(a_units[ch]) if ch < len(a_units) else ""
        speed_factor = {"m/s": 1.0, "mm/s": 1e-3}.get(unit)
        if speed_factor is None:
            raise RecordingError(
                path, f"ANALOG {options.belt_channel}", f"unit {unit!r}: m/s or mm/s expected"
            )
        require_finite(path, f"ANALOG {options.belt_channel}", analogs[ch])
        belt = analogs[ch] * speed_factor
        notes.append(f"belt speed read from ANALOG {options.belt_channel}")
    return ta, totals["left"], totals["right"], belt, notes, floor


def _channel_factor(path: Path, where: str, unit: str, k: int, point_unit: str) -> float:
    """The factor to N (channels 0-2) or N m (3-5) of a plate channel in ``unit``."""
    text = _unit(unit)
    if k < 3:
        if not text:
            return 1.0
        if text not in FORCE_UNITS:
            raise RecordingError(
                path, where, f"force unit {unit!r}: N expected (forces in body weights are refused)"
            )
        return FORCE_UNITS[text]
    if not text:
        return LENGTH_UNITS[_unit(point_unit)]
    if text not in MOMENT_UNITS:
        raise RecordingError(path, where, f"moment unit {unit!r}: N mm or N m expected")
    return MOMENT_UNITS[text]


def _feet(
    f: _File, options: ImportOptions, t: np.ndarray, ta: np.ndarray, point: Any, forward: np.ndarray | None
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Each foot's contact point (mean of its markers) and stillness at the analog stamps."""
    path = f.path
    feet, stills = {}, {}
    belt = np.zeros(3)
    if options.belt_speed:
        if forward is None:
            raise RecordingError(
                path, "--forward", "a treadmill walk's direction cannot come from the CoM: give it"
            )
        belt = -options.belt_speed * forward  # the belt's surface moves backwards under a forward walker
    for side, markers in (("left", options.left_foot), ("right", options.right_foot)):
        labels = f.labels("POINT")
        missing = [m for m in markers if m not in labels]
        if missing or not markers:
            raise RecordingError(
                path,
                f"POINT {', '.join(missing or ['(none)'])}",
                f"{side} foot markers missing: a force platform that may carry both feet needs them to tell "
                "the feet apart; give --plate left=N,right=M (one plate per foot) or name the markers with "
                "--foot-markers",
            )
        mean = centroid(np.stack([point(m) for m in markers], axis=1))
        names = tuple(f"{side} foot (mean of {', '.join(markers)}) {a}" for a in "xyz")
        mean, keep, _ = fill_nan(path, names, t, mean, options.max_fill)
        tk = t[keep]
        moving = still(tk, mean[keep], belt, options.contact_speed)
        feet[side] = np.column_stack([np.interp(ta, tk, c) for c in mean[keep].T])
        idx = np.clip(
            np.rint((ta - tk[0]) * (len(tk) - 1) / max(tk[-1] - tk[0], 1e-12)).astype(int), 0, len(tk) - 1
        )
        stills[side] = moving[idx] & (ta >= tk[0]) & (ta <= tk[-1])
    return feet, stills
