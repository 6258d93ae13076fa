"""CSV walks: the documented columns (``doc/your_walks.md``) to a :class:`~.recording.LabRecording`.

One row per sample, comma-separated, one header line naming each column with its unit in brackets;
lines before it that start with ``#`` may give the lab's axes as ``up=+z forward=+y``. Columns (any order,
others ignored):

* ``time`` [s or ms], strictly increasing;
* ``com_x``, ``com_y``, ``com_z`` [m, cm or mm]: the CoM in lab axes;
* optional ``com_vx``, ``com_vy``, ``com_vz`` [m/s, cm/s or mm/s]: its velocity (else derived);
* ``grf_left_x`` ... ``grf_right_z`` [N, kN, or BW with ``body_mass`` told]: each foot's GRF in lab axes;
* optional ``belt`` [m/s or mm/s]: a treadmill belt's speed.

Empty fields and ``nan`` are NaN: interpolated in the CoM (``max_fill``), an error in a force. Rows are
named by their line number in the file.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from dualslip_ros.errors import ParameterError, RecordingError
from dualslip_ros.lab.checks import check_time, fill_nan, require_finite
from dualslip_ros.lab.recording import ImportOptions, LabRecording, axis_vector

GRAVITY = 9.81
COM = ("com_x", "com_y", "com_z")
COM_VELOCITY = ("com_vx", "com_vy", "com_vz")
GRF = tuple(f"grf_{side}_{a}" for side in ("left", "right") for a in "xyz")
REQUIRED = ("time", *COM, *GRF)
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "speed": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "force": {"n": 1.0, "kn": 1e3},
}
_HEADER = re.compile(r"^\s*([A-Za-z0-9_]+)\s*\[([^\]]*)\]\s*$")


def _kind(name: str) -> str:
    if name == "time":
        return "time"
    if name in COM:
        return "length"
    if name in COM_VELOCITY or name == "belt":
        return "speed"
    return "force"


def read_csv(path: Path, options: ImportOptions) -> LabRecording:
    """The walk of the CSV file ``path`` (module docstring); RecordingError naming the column or row."""
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(path, "file", f"cannot read it ({exc})") from None
    axes: dict[str, str] = {}
    k = 0
    while k < len(lines) and (lines[k].startswith("#") or not lines[k].strip()):
        for token in lines[k].lstrip("#").split():
            key, _, value = token.partition("=")
            if key in ("up", "forward") and value:
                axes[key] = value
        k += 1
    if k == len(lines):
        raise RecordingError(path, "header", "no header line (time[s],com_x[m],...)")
    header_line = k + 1
    columns: dict[str, tuple[int, float, str]] = {}
    for index, cell in enumerate(lines[k].split(",")):
        match = _HEADER.match(cell)
        if match is None:
            raise RecordingError(
                path, f"header, column {index + 1} {cell.strip()!r}", "write it as name[unit], e.g. com_x[mm]"
            )
        name, unit = match.group(1).lower(), match.group(2).strip()
        kind = _kind(name)
        table = UNITS[kind]
        if kind == "force" and unit.lower() == "bw":
            if options.body_mass is None:
                raise RecordingError(
                    path, f"column {name}", "forces in body weights (BW) are converted only with --body-mass"
                )
            columns[name] = (index, options.body_mass * GRAVITY, unit)
            continue
        if unit.lower() not in table:
            raise RecordingError(path, f"column {name}", f"unit {unit!r}: one of {', '.join(table)} expected")
        columns[name] = (index, table[unit.lower()], unit)
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise RecordingError(
            path, f"column {', '.join(missing)}", f"missing (the header has {', '.join(columns)})"
        )
    rows = lines[k + 1 :]
    while rows and not rows[-1].strip():
        rows.pop()
    values = np.full((len(rows), len(lines[k].split(","))), np.nan)
    for r, line in enumerate(rows):
        cells = line.split(",")
        for c, cell in enumerate(cells[: values.shape[1]]):
            text = cell.strip()
            if not text:
                continue
            try:
                values[r, c] = float(text)
            except ValueError:
                raise RecordingError(
                    path, f"row {header_line + 1 + r}, column {c + 1}", f"{text!r} is not a number"
                ) from None

    def column(name: str) -> np.ndarray:
        index, factor, _ = columns[name]
        return np.asarray(values[:, index] * factor)

    t = column("time")
    check_time(path, "column time", t, options.max_gap, row="row", first=header_line + 1)
    notes = []
    converted = sorted({columns[n][2] for n in columns if columns[n][1] != 1.0})
    if converted:
        notes.append(f"units converted to SI from {', '.join(converted)}")
    forces = {}
    for side in ("left", "right"):
        names = [f"grf_{side}_{a}" for a in "xyz"]
        force = np.column_stack([column(n) for n in names])
        for n, col in zip(names, force.T):
            require_finite(path, f"column {n}", col)
        forces[side] = force
    com_names = COM + (COM_VELOCITY if all(c in columns for c in COM_VELOCITY) else ())
    com = np.column_stack([column(n) for n in com_names])
    filled, keep, count = fill_nan(path, tuple(f"column {n}" for n in com_names), t, com, options.max_fill)
    if count:
        notes.append(f"{count} NaN values in the CoM interpolated (runs up to {options.max_fill:g} s)")
    if keep.stop - keep.start < len(t):
        notes.append(
            f"{len(t) - (keep.stop - keep.start)} rows without a CoM at the ends dropped from the CoM"
        )
    belt = None
    if "belt" in columns:
        belt_all = column("belt")
        require_finite(path, "column belt", belt_all)
        belt = belt_all[keep]
    for key, value in axes.items():
        try:
            axis_vector(value)
        except ParameterError:
            raise RecordingError(
                path, f"header {key}={value}", "name an axis: +x, -x, +y, -y, +z or -z"
            ) from None
    up = axis_vector(options.up or axes.get("up", "+z"))
    return LabRecording(
        source=path,
        format="csv",
        com_time=t[keep],
        com_position=filled[keep, :3],
        com_velocity=filled[keep, 3:6] if len(com_names) == 6 else None,
        grf_time=t,
        grf_left=forces["left"],
        grf_right=forces["right"],
        belt=belt,
        up=up,
        notes=tuple(notes),
        forward=axes.get("forward"),
        details={"com_units": columns["com_x"][2], "rows": str(len(rows))},
    )
