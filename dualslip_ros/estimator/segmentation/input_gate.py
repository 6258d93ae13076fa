"""The estimator's input gate: every sample is checked before anything learns from it.

A sample is refused (counted, with the reason kept as the last problem) when it is not finite, beyond the
plausible (``max_force_bw`` body weights, a normal force pulling into the ground by more than
``max_pull_bw``, ``max_velocity``, ``max_position``), when a CoM position is further than
``max_position_jump`` from where the previous sample and the mean of the two velocities put it (odometry is
continuous, REP 105: a lone jump is a glitch, two samples that agree with each other are a restarted
source), or when its stamp is not after the stream's previous one. A stamp more than ``backwards_reset``
before the previous one is a looped or restarted source (the estimator resets); a stream silent for more
than ``gap_reset`` restarts the step segmentation. A stream is stale when silent for ``stale_timeout``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import Enum

from dualslip_ros.estimator.config import EstimatorConfig

STREAMS: tuple[str, str, str] = (
    "com",
    "grf/left",
    "grf/right",
)  # the inputs, in the order the node counts them
ComSample = tuple[float, float, float, float, float]  # (t, px, pz, vx, vz), world frame


class ProblemLog:
    """The last problem met by any part of the estimator (for diagnostics), and how many samples were
    refused."""

    def __init__(self) -> None:
        self.last = ""
        self.rejected = 0

    def note(self, text: str) -> None:
        self.last = text

    def reject(self, text: str) -> None:
        self.rejected += 1
        self.last = text


class Stamp(Enum):
    """What a stamp means for its stream: accept it, refuse it, or accept it after a reset / a restart."""

    OK = "ok"
    REJECT = "reject"
    RESET = "reset"
    GAP = "gap"


class InputGate:
    """Validation, stamp order and staleness of the three input streams (see the module docstring)."""

    def __init__(self, config: EstimatorConfig, weight: float, log: ProblemLog) -> None:
        self._cfg = config
        self._weight = weight
        self._log = log
        self.clear()

    def clear(self) -> None:
        self.last: dict[str, float | None] = dict.fromkeys(STREAMS)
        self.first: float | None = None
        self.latest = -math.inf
        self._com_ref: ComSample | None = None  # last accepted com sample
        self._com_jump: ComSample | None = None  # last com sample refused as a jump

    # ---- samples -----------------------------------------------------------------------------
    def grf(
        self, stamp: float, side: str, force: Sequence[float], cos: float, sin: float
    ) -> tuple[float, float, float, float] | None:
        """``(t, fx, fz, f_n)`` of a plausible GRF sample (``f_n`` normal to the ground ``(cos, sin)``),
        else None."""
        t = float(stamp)
        if len(force) != 3:
            self._log.reject(f"grf/{side}: force needs 3 components, got {len(force)}")
            return None
        fx, fz = float(force[0]), float(force[2])
        cfg = self._cfg
        limit = cfg.max_force_bw * self._weight
        if not (math.isfinite(t) and math.isfinite(fx) and math.isfinite(fz)):
            self._log.reject(f"grf/{side}: non-finite sample")
            return None
        if abs(fx) > limit or abs(fz) > limit:
            self._log.reject(
                f"grf/{side}: force ({fx:.0f}, {fz:.0f}) N beyond {cfg.max_force_bw:g} body weights"
            )
            return None
        f_n = -fx * sin + fz * cos
        if f_n < -cfg.max_pull_bw * self._weight:
            self._log.reject(
                f"grf/{side}: normal force {f_n:.0f} N pulls into the ground "
                f"(below -{cfg.max_pull_bw:g} body weights)"
            )
            return None
        return t, fx, fz, f_n

    def com(self, stamp: float, position: Sequence[float], velocity: Sequence[float]) -> ComSample | None:
        """``(t, px, pz, vx, vz)`` of a plausible CoM sample, else None (stamp order is :meth:`stamp`'s)."""
        cfg = self._cfg
        t = float(stamp)
        if len(position) != 3 or len(velocity) != 3:
            self._log.reject("com: position and velocity need 3 components")
            return None
        px, pz = float(position[0]), float(position[2])
        vx, vz = float(velocity[0]), float(velocity[2])
        if not all(math.isfinite(v) for v in (t, px, pz, vx, vz)):
            self._log.reject("com: non-finite sample")
            return None
        if abs(vx) > cfg.max_velocity or abs(vz) > cfg.max_velocity:
            self._log.reject(f"com: velocity ({vx:.2f}, {vz:.2f}) m/s beyond {cfg.max_velocity:g} m/s")
            return None
        if abs(px) > cfg.max_position or abs(pz) > cfg.max_position:
            self._log.reject("com: position beyond the plausible range")
            return None
        sample = (t, px, pz, vx, vz)
        jump = self._position_error(self._com_ref, sample)
        if jump is not None and jump > cfg.max_position_jump:
            again = self._position_error(self._com_jump, sample)
            if again is None or again > cfg.max_position_jump:
                self._com_jump = sample
                self._log.reject(
                    f"com: position ({px:.2f}, {pz:.2f}) m is {jump:.2f} m from where the "
                    f"previous sample and the velocities put it (limit {cfg.max_position_jump:g} m)"
                )
                return None
        return sample

    def com_accepted(self, sample: ComSample) -> None:
        """``sample`` passed :meth:`stamp` too: it is the reference of the next position check."""
        self._com_ref, self._com_jump = sample, None

    def _position_error(self, ref: ComSample | None, sample: ComSample) -> float | None:
        """Distance (m) of ``sample``'s position from ``ref``'s moved on by the mean velocity; None if the two
        are not comparable (no reference, stamps not increasing, or further apart than gap_reset)."""
        if ref is None:
            return None
        dt = sample[0] - ref[0]
        if not 0.0 < dt <= self._cfg.gap_reset:
            return None  # stamp order and long gaps are judged by stamp()
        ex = sample[1] - ref[1] - 0.5 * (sample[3] + ref[3]) * dt
        ez = sample[2] - ref[2] - 0.5 * (sample[4] + ref[4]) * dt
        return math.hypot(ex, ez)

    # ---- stamps ------------------------------------------------------------------------------
    def stamp(self, stream: str, t: float) -> tuple[Stamp, str]:
        """What ``t`` means for ``stream`` and why; nothing is recorded (see :meth:`record`)."""
        last = self.last[stream]
        if last is None:
            return Stamp.OK, ""
        if t <= last:
            if last - t > self._cfg.backwards_reset:
                return (
                    Stamp.RESET,
                    f"stamps of {stream} jumped back {last - t:.3f} s (a looped or restarted source)",
                )
            self._log.reject(
                f"{stream}: stamp {t:.6f} not after the previous {last:.6f} (out of order or duplicate)"
            )
            return Stamp.REJECT, ""
        if t - last > self._cfg.gap_reset:
            return Stamp.GAP, f"{stream} was silent for {t - last:.3f} s"
        return Stamp.OK, ""

    def record(self, stream: str, t: float) -> bool:
        """Record an accepted stamp; True if it is the first sample since the last clear."""
        self.last[stream] = t
        first = self.first is None
        if first:
            self.first = t
        self.latest = max(self.latest, t)
        return first

    def stale_streams(self, now: float) -> tuple[str, ...]:
        """Streams silent for more than ``stale_timeout`` at ``now`` (never-seen ones count from the
        first sample)."""
        try:
            now = float(now)
        except (TypeError, ValueError):
            return STREAMS
        if self.first is None or not math.isfinite(now):
            return STREAMS if self.first is not None else ()
        out = []
        for s in STREAMS:
            last = self.last[s]
            ref = self.first if last is None else last
            if now - ref > self._cfg.stale_timeout:
                out.append(s)
        return tuple(out)
