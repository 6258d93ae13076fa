"""Every exception the package raises on purpose, in one place.

Callers catch :class:`DualSlipError` to handle anything of ours; the subclasses say what went wrong, and
each class's ``advice`` what a user can do next: :func:`user_message` is the one line a command prints.
"""

from __future__ import annotations


class DualSlipError(Exception):
    """Base class of all dualslip_ros errors."""

    advice = "run the command with --help for its options"


class StepFailure(DualSlipError):
    """A simulated step did not complete in the order TD < LO < END (see :class:`StepStatus`)."""

    advice = "start from a gait the library or the optimiser found (a seed nearer a periodic gait)"


class GaitNotFound(DualSlipError):
    """The optimiser found no feasible periodic gait for the requested speed and slope."""

    advice = (
        "try other speeds and slopes (--speeds, --slopes), or a wearer whose k L / (m g) is nearer the "
        "default library's 25.5"
    )


class LibraryError(DualSlipError):
    """A gait library file is missing, damaged, of another format version, or inconsistent."""

    advice = (
        "give a library file written by build_library, or none (empty `library` parameter, no --library) "
        "for the library embedded in the package"
    )


class BagError(DualSlipError):
    """A rosbag2 MCAP file could not be read or written."""

    advice = (
        "check the path, and that the file is a rosbag2 MCAP bag (written by record, synth_walk or ros2 bag)"
    )


class BagDamaged(BagError):
    """A bag is truncated or has a corrupt record; messages before the damage were still readable."""

    advice = "the messages before the damage were used; record the walk again for the rest"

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

    advice = "correct that value (--help, or config/intent_node.yaml for the node, gives each range)"


class CdrError(DualSlipError, ValueError):
    """A serialised message the node's CDR decoder does not read (unknown encapsulation, truncated).

    The node then falls back to rclpy's own deserialisation.
    """

    advice = "publish the topic with a ROS 2 CDR serialiser (plain little- or big-endian CDR)"


class DemoFailure(DualSlipError):
    """The demo could not run to an estimate (node did not start, replay failed, nothing arrived)."""

    advice = "read the node's and the player's logs in the demo's output directory"


class RecordingError(DualSlipError):
    """A lab recording (C3D, CSV) that cannot become a walk: a missing channel, marker or column, units the
    values contradict (mm taken for m, forces in body weights), time not increasing, a gap, NaN, or feet that
    one force plate cannot tell apart.

    ``source`` is the file, ``where`` the channel, column, marker or row the problem is in; the message
    names both.
    """

    advice = (
        "correct the file, or tell import_walk/estimate what it holds (--help: units, axes, --plate, "
        "--foot-markers, --com-markers, --body-mass)"
    )

    def __init__(self, source: object, where: str, problem: str) -> None:
        super().__init__(f"{source}: {where}: {problem}")
        self.source = str(source)
        self.where = where
        self.problem = problem


OS_ADVICE = "check the path and its permissions"


def user_message(prog: str, exc: BaseException, advice: str | None = None) -> str:
    """The one line ``prog`` prints for ``exc``: what went wrong, then what to do next (``advice``, else the
    error class's, else :data:`OS_ADVICE` for a file system error)."""
    if advice is None:
        advice = getattr(exc, "advice", None) or (OS_ADVICE if isinstance(exc, OSError) else None)
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{prog}: {text}" + (f"; {advice}" if advice else "")
