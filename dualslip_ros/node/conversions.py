"""Conversions between the estimator's numpy/dataclass results and the node's ROS messages.

Conventions (doc/node.md, ../shared/interface.md): world frame with ``x`` forward and ``z`` up;
the intended velocity is ``(v cos theta, 0, v sin theta)`` with ``v`` the paper's average speed along the
ground ``xdot_avg`` and ``theta`` the slope (positive uphill). Leg free lengths follow the paper's linear
actuation: ``l_A = l_MS + beta_A t`` (Eq 4) from mid-stance to lift-off and ``l_B = l_TD + beta_B (t - t_TD)``
(Eq 9) from touchdown to mid-stance, continuous at the events (Eqs 14, 15).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from dualslip_ros.errors import CdrError, ParameterError
from dualslip_ros.estimator.actuation.reference import FreeLengthSchedule, free_length_bounds, step_schedule
from dualslip_ros.model.similarity import Similarity

if TYPE_CHECKING:  # types only: the estimator and library modules stay free of rclpy and vice versa
    from dualslip_ros.estimator.intent_estimator import ActuationReference, IntentEstimate, WearerScaling
    from dualslip_ros.library.gait_library import GaitLibrary

JOINT_NAMES: tuple[str, str] = ("left_leg", "right_leg")
UNESTIMATED_VARIANCE = 1.0e6
"""Variance put on the rows of the twist the estimator does not estimate (y, and all angular rates)."""


def stamp_seconds(stamp: Time) -> float:
    """A header stamp as float seconds (what the estimator takes)."""
    return stamp.sec + stamp.nanosec * 1e-9


# ------------------------------------------------------------------------------------------ raw CDR input
# The node subscribes with ``raw=True`` and reads the few fields it needs straight from the serialised
# message: rclpy's own conversion builds some 15 Python objects per Odometry, a quarter of the node's CPU at
# 3 x 1 kHz. Layout (plain CDR, XCDR1, as rmw_fastrtps/cyclonedds write these types): a 4-byte
# encapsulation header (0x00 0x01 little endian, 0x00 0x00 big endian), then the payload, in which every
# primitive is aligned to its size relative to the payload start. A string is a uint32 length that counts
# its terminating NUL, then the bytes. Any other encapsulation (XCDR2, ...) or a malformed buffer raises
# CdrError; the node then falls back to rclpy's deserialisation.
CDR_HEADER = 4
_TIME = {"<": struct.Struct("<iI"), ">": struct.Struct(">iI")}
_U32 = {"<": struct.Struct("<I"), ">": struct.Struct(">I")}
_VEC3 = {"<": struct.Struct("<3d"), ">": struct.Struct(">3d")}
_PAIR = struct.Struct("<2d")
_ODOM_TWIST_LINEAR = 24 + 32 + 36 * 8  # pose.pose.position .. twist.twist.linear (bytes, all doubles)
_ODOM_DOUBLES = (
    3 + 4 + 36 + 3 + 3 + 36
)  # pose: position, orientation, covariance; twist: linear, angular, cov
_WRENCH_DOUBLES = 6


def _endian(data: bytes) -> str:
    if len(data) < CDR_HEADER or data[0] != 0:
        raise CdrError("not a plain CDR encapsulation")
    if data[1] == 1:
        return "<"
    if data[1] == 0:
        return ">"
    raise CdrError(f"CDR encapsulation 0x{data[0]:02x}{data[1]:02x} not supported")


def _cdr_string(data: bytes, offset: int, endian: str) -> tuple[bytes, int]:
    """``(bytes without the NUL, payload offset after it)`` of the string at payload ``offset``."""
    offset = (offset + 3) & ~3
    (length,) = _U32[endian].unpack_from(data, CDR_HEADER + offset)
    start = CDR_HEADER + offset + 4
    end = start + length
    if length == 0 or end > len(data) or data[end - 1] != 0:
        raise CdrError("malformed CDR string")
    return data[start : end - 1], offset + 4 + length


def decode_odometry(
    data: bytes,
) -> tuple[int, int, bytes, bytes, tuple[float, float, float], tuple[float, float, float]]:
    """``(sec, nanosec, frame_id, child_frame_id, position, linear velocity)`` of a serialised Odometry.

    The frame ids are the raw UTF-8 bytes (compare with ``str.encode()``). Raises CdrError (or
    struct.error on a truncated buffer) for anything it cannot read exactly.
    """
    endian = _endian(data)
    sec, nanosec = _TIME[endian].unpack_from(data, CDR_HEADER)
    frame, offset = _cdr_string(data, 8, endian)
    child, offset = _cdr_string(data, offset, endian)
    offset = (offset + 7) & ~7
    if len(data) < CDR_HEADER + offset + 8 * _ODOM_DOUBLES:
        raise CdrError("truncated Odometry")
    vec = _VEC3[endian]
    position = vec.unpack_from(data, CDR_HEADER + offset)
    velocity = vec.unpack_from(data, CDR_HEADER + offset + _ODOM_TWIST_LINEAR)
    return sec, nanosec, frame, child, position, velocity


def decode_wrench_stamped(data: bytes) -> tuple[int, int, bytes, tuple[float, float, float]]:
    """``(sec, nanosec, frame_id, force)`` of a serialised WrenchStamped (see :func:`decode_odometry`)."""
    endian = _endian(data)
    sec, nanosec = _TIME[endian].unpack_from(data, CDR_HEADER)
    frame, offset = _cdr_string(data, 8, endian)
    offset = (offset + 7) & ~7
    if len(data) < CDR_HEADER + offset + 8 * _WRENCH_DOUBLES:
        raise CdrError("truncated WrenchStamped")
    return sec, nanosec, frame, _VEC3[endian].unpack_from(data, CDR_HEADER + offset)


def odometry_fields(
    msg: Odometry,
) -> tuple[int, int, bytes, bytes, tuple[float, float, float], tuple[float, float, float]]:
    """What the node reads of an Odometry object, as :func:`decode_odometry` returns it."""
    h, p, v = msg.header, msg.pose.pose.position, msg.twist.twist.linear
    return (
        h.stamp.sec,
        h.stamp.nanosec,
        h.frame_id.encode(),
        msg.child_frame_id.encode(),
        (p.x, p.y, p.z),
        (v.x, v.y, v.z),
    )


def wrench_fields(msg: WrenchStamped) -> tuple[int, int, bytes, tuple[float, float, float]]:
    """What the node reads of a WrenchStamped object, as :func:`decode_wrench_stamped` returns it."""
    h, f = msg.header, msg.wrench.force
    return h.stamp.sec, h.stamp.nanosec, h.frame_id.encode(), (f.x, f.y, f.z)


def stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of any serialised message that starts with a ``std_msgs/Header``."""
    sec, nanosec = _TIME[_endian(data)].unpack_from(data, CDR_HEADER)
    return sec * 1_000_000_000 + nanosec


def set_stamp(buffer: bytearray, sec: int, nanosec: int) -> None:
    """Write the header stamp of a serialised little-endian message that starts with a Header, in place."""
    _TIME["<"].pack_into(buffer, CDR_HEADER, sec, nanosec)


def intent_covariance(speed: float, slope: float, covariance: np.ndarray) -> np.ndarray:
    """Row-major 6x6 twist covariance from the estimator's 2x2 covariance over (speed, slope).

    The twist is ``(vx, vz) = (v cos theta, v sin theta)``; to first order its covariance is
    ``J C J^T`` with ``J = [[cos theta, -v sin theta], [sin theta, v cos theta]]``. It fills the (x, z) block
    (indices 0 and 2); ``y`` and the angular rows get :data:`UNESTIMATED_VARIANCE` and no correlation.
    """
    c, s = math.cos(slope), math.sin(slope)
    jac = np.array([[c, -speed * s], [s, speed * c]])
    block = jac @ np.asarray(covariance, dtype=np.float64).reshape(2, 2) @ jac.T
    block = 0.5 * (block + block.T)  # exact symmetry for consumers that check it
    out = np.diag(np.full(6, UNESTIMATED_VARIANCE))
    out[0, 0], out[0, 2], out[2, 0], out[2, 2] = block[0, 0], block[0, 1], block[1, 0], block[1, 1]
    return out.reshape(36)


def intent_message(estimate: IntentEstimate, frame_id: str, stamp: Time) -> TwistWithCovarianceStamped:
    """The ``intent`` message of an estimate, stamped with the input sample that completed it."""
    msg = TwistWithCovarianceStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.twist.twist.linear.x = estimate.speed * math.cos(estimate.slope)
    msg.twist.twist.linear.z = estimate.speed * math.sin(estimate.slope)
    msg.twist.covariance = intent_covariance(estimate.speed, estimate.slope, estimate.covariance)
    return msg


class ActuationEncoder:
    """Serialises the ``actuation`` JointState to CDR directly (little endian, what rclpy publishes raw).

    The message is the same every time except its stamp and six doubles, so the bytes are laid out once
    (header with ``frame_id``, the joint names, three 2-element double sequences) and each sample only
    packs those into place: a third of the cost of rclpy converting a JointState object, at every
    ``com`` sample. Alignment as in :func:`decode_odometry`; padding bytes are zero.
    """

    def __init__(self, frame_id: str = "", names: Sequence[str] = JOINT_NAMES) -> None:
        if len(names) != 2:
            raise ParameterError(f"actuation has two joints, got {len(names)} names")
        payload = bytearray(8)  # header.stamp (sec, nanosec), packed per message

        def align(n: int) -> None:
            payload.extend(bytes(-len(payload) % n))

        def string(text: str) -> None:
            data = text.encode() + b"\x00"
            align(4)
            payload.extend(_U32["<"].pack(len(data)) + data)

        string(frame_id)
        align(4)
        payload.extend(_U32["<"].pack(len(names)))
        for name in names:
            string(name)
        offsets = []
        for _ in range(3):  # position, velocity, effort
            align(4)
            payload.extend(_U32["<"].pack(2))
            align(8)
            offsets.append(CDR_HEADER + len(payload))
            payload.extend(bytes(16))
        self._buffer = bytearray(b"\x00\x01\x00\x00") + payload
        self._position, self._velocity, self._effort = offsets

    def encode(self, sec: int, nanosec: int, reference: ActuationReference) -> bytes:
        """The serialised message of ``reference`` stamped ``sec``/``nanosec``."""
        buf, left, right = self._buffer, reference.left, reference.right
        _TIME["<"].pack_into(buf, CDR_HEADER, sec, nanosec)
        _PAIR.pack_into(buf, self._position, left.free_length, right.free_length)
        _PAIR.pack_into(buf, self._velocity, left.free_length_rate, right.free_length_rate)
        _PAIR.pack_into(buf, self._effort, left.axial_force, right.axial_force)
        return bytes(buf)


@dataclass(frozen=True)
class ActuationGuard:
    """Last check before an actuation reference reaches the exoskeleton: finite and within range.

    ``low``/``high`` are the library's free lengths (every feasible cell's parameters and templates) scaled
    to the wearer by ``leg_length / nominal_length``, widened by ``margin`` for rounding.
    """

    low: float
    high: float
    margin: float = 1e-3

    def problem(self, reference: ActuationReference) -> str | None:
        """Why ``reference`` must not be published, or None if it may."""
        lo, hi, isfinite = self.low - self.margin, self.high + self.margin, math.isfinite
        left, right = reference.left, reference.right
        if (  # the common case, checked without building anything (every com sample once locked)
            isfinite(left.free_length)
            and isfinite(left.free_length_rate)
            and isfinite(left.axial_force)
            and isfinite(right.free_length)
            and isfinite(right.free_length_rate)
            and isfinite(right.axial_force)
            and lo <= left.free_length <= hi
            and lo <= right.free_length <= hi
        ):
            return None
        for side, leg in (("left", reference.left), ("right", reference.right)):
            values = (leg.free_length, leg.free_length_rate, leg.axial_force)
            if not all(math.isfinite(v) for v in values):
                return f"non-finite actuation on the {side} leg {values}"
            if not self.low - self.margin <= leg.free_length <= self.high + self.margin:
                return (
                    f"{side} free length {leg.free_length:.4f} m outside the library's range "
                    f"[{self.low:.4f}, {self.high:.4f}] m"
                )
        return None


def actuation_guard(libraries: GaitLibrary | Sequence[GaitLibrary], wearer: WearerScaling) -> ActuationGuard:
    """The :class:`ActuationGuard` of ``libraries`` (the stiffness slices) for ``wearer``: the free-length
    range of every feasible gait of their families
    (:func:`~dualslip_ros.estimator.actuation.reference.free_length_bounds`), scaled with leg length. An
    empty range (no feasible gait) refuses everything."""
    if not isinstance(libraries, Sequence):
        libraries = (libraries,)
    lib = libraries[0]
    scale = Similarity.between(wearer, lib.mass, lib.nominal_length, lib.gravity).length
    bounds = [free_length_bounds(library) for library in libraries]
    low, high = min(b[0] for b in bounds), max(b[1] for b in bounds)
    return ActuationGuard(low=low * scale, high=high * scale)


def _duration(seconds: float) -> Duration:
    whole = math.floor(seconds)
    return Duration(sec=int(whole), nanosec=min(round((seconds - whole) * 1e9), 999_999_999))


def step_preview(
    library: GaitLibrary, wearer: WearerScaling, speed: float, slope: float, member: float | None = None
) -> FreeLengthSchedule | None:
    """The next step's free-length schedule (Eqs 4, 9, 14, 15: ``0, t_TD, t_LO, t_END`` from mid-stance of
    the stance leg A; rows of lengths/rates per time, columns leg A, leg B) of the library's gait at
    (speed, slope) and family member, in wearer units, or None
    (:func:`~dualslip_ros.estimator.actuation.reference.step_schedule`)."""
    return step_schedule(library, wearer, speed, slope, member)


def preview_message(preview: FreeLengthSchedule, stance_side: str, stamp: Time) -> JointTrajectory:
    """``actuation/preview``: the schedule with joints ordered (left_leg, right_leg)."""
    msg = JointTrajectory()
    msg.header.stamp = stamp
    msg.joint_names = list(JOINT_NAMES)
    order = (0, 1) if stance_side == "left" else (1, 0)  # column of leg A / B for left, right
    for t, lengths, rates in zip(preview.times, preview.lengths, preview.rates):
        point = JointTrajectoryPoint()
        point.positions = [float(lengths[order[0]]), float(lengths[order[1]])]
        point.velocities = [float(rates[order[0]]), float(rates[order[1]])]
        point.time_from_start = _duration(t)
        msg.points.append(point)
    return msg


def diagnostic_array(
    stamp: Time,
    name: str,
    level: bytes,
    message: str,
    values: Sequence[tuple[str, str]],
    hardware_id: str = "",
) -> DiagnosticArray:
    """A one-status DiagnosticArray (level is one of DiagnosticStatus.OK/WARN/ERROR/STALE)."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=k, value=v) for k, v in values]
    out = DiagnosticArray()
    out.header.stamp = stamp
    out.status = [status]
    return out
