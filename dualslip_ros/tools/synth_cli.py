"""``synth_walk``: write a synthetic walk of the dual-SLIP model as a rosbag2 MCAP bag.

Examples::

    synth_walk --speed 1.3 --slope 5 --steps 20 --output walk.mcap
    synth_walk --scenario slope-step --speed 1.3 --slope 6 --steps 16 --grf-noise 0.02 --output step.mcap

Topics (see the interface): ``/com`` (nav_msgs/Odometry), ``/grf/left``, ``/grf/right``
(geometry_msgs/WrenchStamped) at the sample rate, and the ground truth: ``/truth/intent``
(geometry_msgs/TwistWithCovarianceStamped, linear = v (cos theta, 0, sin theta)) at every step start
and at 50 Hz, ``/truth/actuation`` (sensor_msgs/JointState, joints ``left_leg``, ``right_leg``: position
= the walker's free length in m, velocity = its rate in m/s, effort = the axial leg force in N, NaN for a
leg in swing) at every sample, dropped or not. The bag's ``dualslip_ros`` metadata records the generator,
its version, the command, the model, the wearer, the noise settings and the seed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dualslip_ros import __version__
from dualslip_ros.bags.walk_synthesis import (
    SCENARIOS,
    SensorModel,
    SynthesisedWalk,
    WalkActuation,
    scenario,
    similar_wearer,
    synthesise,
)
from dualslip_ros.errors import DualSlipError, ParameterError, user_message
from dualslip_ros.library.gait_library import GaitLibrary, load_library

TRUTH_RATE_HZ = 50.0


def _messages() -> tuple[Any, Any, Any, Any]:
    # Imported here so that --help works without a ROS environment.
    from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    return Odometry, WrenchStamped, TwistWithCovarianceStamped, JointState


def _stamp(msg: Any, t: float) -> None:
    ns = round(float(t) * 1e9)
    msg.header.stamp.sec = ns // 1_000_000_000
    msg.header.stamp.nanosec = ns % 1_000_000_000


def write_walk(
    walk: SynthesisedWalk, path: Path, frame: str, sensor: SensorModel, metadata: dict[str, str]
) -> int:
    """Write ``walk`` to ``path``; returns the number of messages."""
    from dualslip_ros.bags.rosbag_io import BagWriter

    odometry, wrench, twist, joint_state = _messages()
    var_v = sensor.com_velocity_noise**2
    var_p = sensor.com_position_noise**2
    truth_times = set(np.round(walk.step_start, 9))
    next_truth = walk.t[0]
    with BagWriter(path, metadata) as bag:
        for i, t in enumerate(walk.t):
            ns = round(float(t) * 1e9)
            if t >= next_truth or round(t, 9) in truth_times:
                msg = twist()
                _stamp(msg, t)
                msg.header.frame_id = frame
                v, th = float(walk.truth_speed[i]), float(walk.truth_slope[i])
                msg.twist.twist.linear.x = v * math.cos(th)
                msg.twist.twist.linear.z = v * math.sin(th)
                bag.write("/truth/intent", msg, ns)
                next_truth = t + 1.0 / TRUTH_RATE_HZ - 1e-9
            if walk.actuation is not None:
                bag.write(
                    "/truth/actuation", _truth_actuation(joint_state(), walk.actuation, i, t, frame), ns
                )
            if walk.com_valid[i]:
                msg = odometry()
                _stamp(msg, t)
                msg.header.frame_id = frame
                msg.child_frame_id = frame
                p, v = walk.com_position[i], walk.com_velocity[i]
                msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = map(float, p)
                msg.pose.pose.orientation.w = 1.0
                msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z = map(float, v)
                cov_p = [0.0] * 36
                cov_v = [0.0] * 36
                for k in range(3):
                    cov_p[7 * k] = var_p
                    cov_v[7 * k] = var_v
                msg.pose.covariance = cov_p
                msg.twist.covariance = cov_v
                bag.write("/com", msg, ns)
            for topic, force, ok in (
                ("/grf/left", walk.grf_left[i], walk.left_valid[i]),
                ("/grf/right", walk.grf_right[i], walk.right_valid[i]),
            ):
                if ok:
                    msg = wrench()
                    _stamp(msg, t)
                    msg.header.frame_id = frame
                    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, force)
                    bag.write(topic, msg, ns)
        return bag.message_count


def _truth_actuation(msg: Any, actuation: WalkActuation, i: int, t: float, frame: str) -> Any:
    """``/truth/actuation`` at sample ``i``: the walker's free lengths, rates and axial forces, joints named
    as the node's ``actuation``."""
    from dualslip_ros.node.conversions import JOINT_NAMES  # with the ROS side, as _messages

    _stamp(msg, t)
    msg.header.frame_id = frame
    msg.name = list(JOINT_NAMES)
    msg.position = [float(v) for v in actuation.free_length[i]]
    msg.velocity = [float(v) for v in actuation.free_length_rate[i]]
    msg.effort = [float(v) for v in actuation.axial_force[i]]
    return msg


def provenance(
    args: argparse.Namespace, library: GaitLibrary, walk: SynthesisedWalk, argv: list[str]
) -> dict[str, str]:
    """The bag's metadata: how it was made, so nobody mistakes it for a measured walk."""
    return {
        "synthetic": "true",
        "generator": "dualslip_ros synth_walk",
        "generator_version": __version__,
        "command": " ".join(["synth_walk", *argv]),
        "model": "actuated planar dual-SLIP (periodic gaits solved at each condition)",
        "library": library.source if args.library else f"embedded default (package {__version__})",
        "library_model": json.dumps(
            {
                "mass": library.mass,
                "stiffness": library.stiffness,
                "gravity": library.gravity,
                "nominal_length": library.nominal_length,
            }
        ),
        "wearer": json.dumps(
            {
                "body_mass": walk.wearer.body_mass,
                "leg_length": walk.wearer.leg_length,
                "leg_stiffness": walk.stiffness,
            }
        ),
        "scenario": args.scenario,
        "conditions": json.dumps([[c.speed, math.degrees(c.slope)] for c in walk.conditions]),
        "rate_hz": str(args.rate),
        "noise": json.dumps(
            {
                "grf_noise_body_weight": args.grf_noise,
                "com_velocity_noise_mps": args.com_noise,
                "com_position_noise_m": args.com_position_noise,
                "com_drift_mps": list(args.com_drift),
                "drop_fraction": args.drop,
            }
        ),
        "seed": str(args.seed),
        "frame_id": args.frame,
    }


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not VX,VZ") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"{text!r}: VX and VZ must be finite")
    return a, b


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="synth_walk", description=__doc__.splitlines()[0])
    p.add_argument("--output", required=True, type=Path, help="bag to write (.mcap)")
    p.add_argument(
        "--scenario",
        choices=SCENARIOS,
        default="constant",
        help="constant; slope-step (level, then --slope); speed-ramp (1.1 m/s to --speed over 10 steps); "
        "level-incline-level; decline (at -|slope|)",
    )
    p.add_argument(
        "--speed", type=float, default=1.3, help="walking speed along the ground, m/s (default 1.3)"
    )
    p.add_argument("--slope", type=float, default=0.0, help="ground slope, deg, positive uphill (default 0)")
    p.add_argument("--steps", type=int, default=20, help="number of steps (default 20)")
    p.add_argument("--rate", type=float, default=200.0, help="sample rate of every stream, Hz (default 200)")
    p.add_argument("--grf-noise", type=float, default=0.0, help="GRF white noise, fraction of body weight")
    p.add_argument("--com-noise", type=float, default=0.0, help="CoM velocity white noise, m/s")
    p.add_argument("--com-position-noise", type=float, default=0.0, help="CoM position white noise, m")
    p.add_argument(
        "--com-drift", type=_pair, default=(0.0, 0.0), help="slow drift of the CoM position, VX,VZ m/s"
    )
    p.add_argument("--drop", type=float, default=0.0, help="fraction of samples dropped, per stream")
    p.add_argument("--body-mass", type=float, default=80.0, help="wearer body mass, kg (default 80)")
    p.add_argument("--leg-length", type=float, default=1.0, help="wearer leg length, m (default 1.0)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the noise (default 0)")
    p.add_argument("--frame", default="odom", help="frame_id of every message (default odom)")
    p.add_argument("--library", default="", help="gait library (default: the embedded one)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    args = parser.parse_args(argv)
    if not 0.3 <= args.speed <= 3.0:
        parser.error(f"--speed {args.speed} is outside 0.3-3.0 m/s")
    if not -30.0 <= args.slope <= 30.0:
        parser.error(f"--slope {args.slope} is outside -30..30 deg")
    if not 2 <= args.steps <= 10000:
        parser.error(f"--steps {args.steps} is outside 2-10000")
    if args.output.suffix != ".mcap":
        parser.error(f"--output {args.output}: the bag is an .mcap file")
    if not 20.0 <= args.body_mass <= 250.0:
        parser.error(f"--body-mass: body mass {args.body_mass} kg is outside 20-250 kg")
    if not 0.4 <= args.leg_length <= 1.5:
        parser.error(f"--leg-length: leg length {args.leg_length} m is outside 0.4-1.5 m (the node's range)")
    if args.seed < 0:
        parser.error(f"--seed {args.seed} must be a non-negative integer")
    if not args.frame.strip():
        parser.error("--frame must not be empty")
    try:
        sensor = SensorModel(
            rate_hz=args.rate,
            grf_noise=args.grf_noise,
            com_velocity_noise=args.com_noise,
            com_position_noise=args.com_position_noise,
            com_drift=args.com_drift,
            drop_fraction=args.drop,
            seed=args.seed,
        )
        library = load_library(args.library or None)
        wearer = similar_wearer(library, body_mass=args.body_mass, leg_length=args.leg_length)
        walk = synthesise(
            library, scenario(args.scenario, args.speed, args.slope, args.steps), sensor, wearer
        )
        count = write_walk(walk, args.output, args.frame, sensor, provenance(args, library, walk, argv))
    except ParameterError as exc:  # a malformed or out-of-range argument: a usage error
        print(user_message("synth_walk", exc), file=sys.stderr)
        return 2
    except DualSlipError as exc:  # a bad library file, no gait at the condition, a bag not written
        print(user_message("synth_walk", exc), file=sys.stderr)
        return 1
    duration = walk.t[-1] - walk.t[0]
    print(f"wrote {args.output}: {len(walk.conditions)} steps, {duration:.1f} s, {count} messages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
