"""A build's checkpoints: per speed, the grid gaits and family members solved so far.

One small ``.npz`` per speed, written atomically by the process that drives the build (never by a
worker, so that workers need no shared disk). An unreadable checkpoint, or one of another build
(its digest differs), is recomputed, never trusted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dualslip_ros.library.gait_library import atomic_write_npz

CHECKPOINT_VERSION = 2


@dataclass
class SpeedCheckpoint:
    """Grid gaits (indices into ``BuildSpec.sweep_slopes``) and their families at one speed."""

    path: Path
    digest: str
    n_slopes: int
    n_members: int
    params: np.ndarray = field(init=False)
    solved: np.ndarray = field(init=False)
    done: np.ndarray = field(init=False)  # continuation direction finished: [down, up]
    limits: np.ndarray = field(init=False)  # last feasible slope (rad): [down, up]
    family_params: np.ndarray = field(init=False)  # (n_slopes, n_members, 11), NaN: not a member
    family_done: np.ndarray = field(init=False)  # (n_slopes,) the cell's family sweep finished
    dirty: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self.params = np.full((self.n_slopes, 11), np.nan)
        self.solved = np.zeros(self.n_slopes, dtype=bool)
        self.done = np.zeros(2, dtype=bool)
        self.limits = np.full(2, np.nan)
        self.family_params = np.full((self.n_slopes, self.n_members, 11), np.nan)
        self.family_done = np.zeros(self.n_slopes, dtype=bool)
        if self.path.exists():
            try:
                with np.load(self.path, allow_pickle=False) as z:
                    if int(z["version"]) == CHECKPOINT_VERSION and str(z["digest"]) == self.digest:
                        names = ("params", "solved", "done", "limits", "family_params", "family_done")
                        loaded = {n: z[n] for n in names}
                        if loaded["family_params"].shape == self.family_params.shape:
                            for name, value in loaded.items():
                                setattr(self, name, value)
            except (OSError, ValueError, KeyError):
                pass

    def save(self) -> None:
        atomic_write_npz(
            self.path,
            {
                "version": np.array(CHECKPOINT_VERSION),
                "digest": np.array(self.digest),
                "params": self.params,
                "solved": self.solved,
                "done": self.done,
                "limits": self.limits,
                "family_params": self.family_params,
                "family_done": self.family_done,
            },
        )
        self.dirty = False


def checkpoint_path(directory: Path, speed: float) -> Path:
    return directory / f"speed_{speed:.4f}.npz"
