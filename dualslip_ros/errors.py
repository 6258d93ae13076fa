"""Every exception the package raises on purpose, in one place.

Callers catch :class:`DualSlipError` to handle anything of ours; the subclasses say what went wrong.
"""

from __future__ import annotations


class DualSlipError(Exception):
    """Base class of all dualslip_ros errors."""


class StepFailure(DualSlipError):
    """A simulated step did not complete in the order TD < LO < END (see :class:`StepStatus`)."""


class GaitNotFound(DualSlipError):
    """The optimiser found no feasible periodic gait for the requested speed and slope."""


class LibraryError(DualSlipError):
    """A gait library file is missing, damaged, of another format version, or inconsistent."""


class BagError(DualSlipError):
    """A rosbag2 MCAP file could not be read or written."""


class BagDamaged(BagError):
    """A bag is truncated or has a corrupt record; messages before the damage were still readable."""

    def __init__(self, message: str, messages_read: int = 0) -> None:
        super().__init__(message)
        self.messages_read = messages_read


class ParameterError(DualSlipError):
    """A user-supplied parameter or CLI argument is out of range or malformed."""
