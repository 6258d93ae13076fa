"""The lab formats as a table of readers keyed by file suffix, and a walk loaded from any of them.

Each reader takes a path and :class:`~.recording.ImportOptions` and returns a
:class:`~.recording.LabRecording` or raises :class:`~dualslip_ros.errors.RecordingError`;
:func:`load_walk` adds the frames (:func:`~.frames.to_world`). A new format is one more entry in
:data:`READERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dualslip_ros.errors import RecordingError
from dualslip_ros.lab.c3d_walk import read_c3d
from dualslip_ros.lab.csv_walk import read_csv
from dualslip_ros.lab.frames import to_world
from dualslip_ros.lab.recording import ImportOptions, LabRecording, LabWalk, file_sha256

Reader = Callable[[Path, ImportOptions], LabRecording]
READERS: dict[str, Reader] = {".c3d": read_c3d, ".csv": read_csv}


def reader_for(path: Path) -> Reader:
    """The reader of ``path``'s suffix (case-insensitive); RecordingError for another one."""
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise RecordingError(
            path, "format", f"suffix {path.suffix!r}: lab walks are {', '.join(READERS)} files"
        )
    return reader


def load_walk(path: Path, options: ImportOptions | None = None) -> LabWalk:
    """The lab walk in ``path`` in the world frame, with its provenance (RecordingError if it cannot be)."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, "file", "no such file")
    options = options or ImportOptions()
    recording = reader_for(path)(path, options)
    return to_world(recording, options, file_sha256(path))
