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


class BagRecordDamage(BagError):
    """Raised inside the bag reader's record walk at the first damaged byte ``offset``.

    The public readers turn it into :class:`BagDamaged` (file name, offset and messages read).
    """

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


class ParameterError(DualSlipError, ValueError):
    """A user-supplied parameter, setting or CLI argument is out of range or malformed.

    Also a :class:`ValueError`, so callers that catch ``ValueError`` for bad arguments keep working.
    """


class CdrError(DualSlipError, ValueError):
    """A serialised message the node's CDR decoder does not read (unknown encapsulation, truncated).

    The node then falls back to rclpy's own deserialisation.
    """


class DemoFailure(DualSlipError):
    """The demo could not run to an estimate (node did not start, replay failed, nothing arrived)."""
