"""``import_walk``: a walk recorded in a gait lab (C3D or CSV) to a rosbag2 MCAP bag of the interface.

Examples::

    import_walk trial01.c3d --output trial01.mcap --body-mass 72 --plate left=1,right=2
    import_walk treadmill.c3d --output tm.mcap --belt-speed 1.25 --forward +y
    import_walk walk.csv --output walk.mcap

The bag holds ``/com`` (nav_msgs/Odometry) and ``/grf/left``, ``/grf/right`` (geometry_msgs/WrenchStamped)
in the world frame ``odom`` (x forward in the walking direction, z up), the GRF as the force on the body,
and a ``dualslip_ros`` metadata record saying where the walk came from (file, format, SHA-256) and what
was done to it (units, rotation, gravity, body mass, belt, plates, samples). What is read and checked:
``doc/your_walks.md``. Bad input ends with one line naming the file and the channel, column or row, exit
status 2, and no bag.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dualslip_ros import __version__
from dualslip_ros.errors import DualSlipError, ParameterError, RecordingError, user_message
from dualslip_ros.lab.formats import READERS, load_walk
from dualslip_ros.lab.recording import PLATE_FEET, ImportOptions, LabWalk

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def parse_plates(text: str) -> tuple[tuple[int, str], ...]:
    """``left=1,right=2`` / ``both=1`` / ``left=1+3,right=2+4`` to ``((1, "left"), (2, "right"), ...)``."""
    out: list[tuple[int, str]] = []
    for part in text.split(","):
        feet, _, numbers = part.partition("=")
        feet = feet.strip().lower()
        if feet not in PLATE_FEET or not numbers.strip():
            raise argparse.ArgumentTypeError(
                f"{text!r}: write left=N,right=M or both=N (plates numbered from 1)"
            )
        for number in numbers.split("+"):
            try:
                n = int(number)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{text!r}: {number!r} is not a plate number") from None
            if n < 1 or any(n == m for m, _ in out):
                raise argparse.ArgumentTypeError(f"{text!r}: plate {n} is not a new plate number from 1 on")
            out.append((n, feet))
    return tuple(out)


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError("give at least one marker name")
    return names


def add_lab_arguments(p: argparse.ArgumentParser) -> None:
    """The options of reading a lab walk (shared by ``import_walk`` and ``estimate``)."""
    d = ImportOptions()
    g = p.add_argument_group("lab walks (C3D, CSV; doc/your_walks.md)")
    g.add_argument(
        "--body-mass",
        type=float,
        default=None,
        metavar="KG",
        help="the walker's mass; checked against the mean vertical GRF (5 %%); default: that mean / 9.81",
    )
    g.add_argument(
        "--plate",
        type=parse_plates,
        default=(),
        metavar="SPEC",
        help="which foot each force platform carries: left=1,right=2 (or left=1+3,right=2+4), both=1 for a "
        "plate both feet use; default: every plate either foot, told apart by the foot markers",
    )
    g.add_argument(
        "--left-foot", type=_names, default=d.left_foot, metavar="M1,M2", help="left foot markers (LHEE,LTOE)"
    )
    g.add_argument(
        "--right-foot",
        type=_names,
        default=d.right_foot,
        metavar="M1,M2",
        help="right foot markers (RHEE,RTOE)",
    )
    g.add_argument(
        "--com-markers",
        type=_names,
        default=d.com_markers,
        metavar="M1,...",
        help="markers whose centroid is the CoM (LASI,RASI,LPSI,RPSI)",
    )
    g.add_argument(
        "--com-point", default=None, metavar="NAME", help="a point of the C3D file that is the CoM"
    )
    g.add_argument(
        "--com-velocity-point",
        default=None,
        metavar="NAME",
        help="a point of the C3D file holding the CoM velocity (point units per second); default: the CoM's "
        "smoothed derivative",
    )
    g.add_argument(
        "--up", default=None, metavar="AXIS", help="the lab's vertical axis (default: the file's, else +z)"
    )
    g.add_argument(
        "--forward",
        default=None,
        metavar="AXIS",
        help="the walking direction (default: the CoM's mean velocity)",
    )
    g.add_argument(
        "--belt-speed", type=float, default=0.0, metavar="M_PER_S", help="a treadmill's belt speed"
    )
    g.add_argument(
        "--belt-channel", default=None, metavar="NAME", help="an analog channel with the belt speed"
    )
    g.add_argument(
        "--max-gap", type=float, default=d.max_gap, metavar="S", help="longest interval between samples"
    )
    g.add_argument(
        "--max-fill",
        type=float,
        default=d.max_fill,
        metavar="S",
        help="longest NaN run interpolated in the CoM",
    )
    g.add_argument(
        "--cutoff", type=float, default=d.cutoff_hz, metavar="HZ", help="CoM low-pass cut-off (6 Hz)"
    )
    g.add_argument(
        "--contact-speed",
        type=float,
        default=d.contact_speed,
        metavar="M_PER_S",
        help="a foot bears load only while slower than this (1 m/s)",
    )


def lab_options(args: argparse.Namespace) -> ImportOptions:
    """:class:`ImportOptions` from :func:`add_lab_arguments`' arguments (ParameterError if out of range)."""
    return ImportOptions(
        body_mass=args.body_mass,
        plates=args.plate,
        left_foot=args.left_foot,
        right_foot=args.right_foot,
        com_markers=args.com_markers,
        com_point=args.com_point,
        com_velocity_point=args.com_velocity_point,
        up=args.up,
        forward=args.forward,
        belt_speed=args.belt_speed,
        belt_channel=args.belt_channel,
        max_gap=args.max_gap,
        max_fill=args.max_fill,
        cutoff_hz=args.cutoff,
        contact_speed=args.contact_speed,
    )


def bag_metadata(walk: LabWalk, argv: list[str]) -> dict[str, str]:
    """The bag's ``dualslip_ros`` record: the walk's provenance and how the bag was made."""
    return {
        **walk.provenance,
        "generator": "dualslip_ros import_walk",
        "generator_version": __version__,
        "command": " ".join(["import_walk", *argv]),
        "frame_id": "odom",
    }


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="import_walk", description=__doc__.splitlines()[0])
    p.add_argument("walk", type=Path, help=f"the lab walk ({', '.join(READERS)})")
    p.add_argument("--output", required=True, type=Path, help="bag to write (.mcap)")
    add_lab_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    args = parser.parse_args(argv)
    if args.output.suffix != ".mcap":
        parser.error(f"--output {args.output}: the bag is an .mcap file")
    try:
        walk = load_walk(args.walk, lab_options(args))
        from dualslip_ros.tools.trials.walk_bag import write_lab_bag  # rclpy: only once the walk is good

        count = write_lab_bag(args.output, walk, bag_metadata(walk, argv))
    except (RecordingError, ParameterError) as exc:
        print(user_message("import_walk", exc), file=sys.stderr)
        return EXIT_USAGE
    except DualSlipError as exc:  # the bag could not be written
        print(user_message("import_walk", exc), file=sys.stderr)
        return EXIT_FAILED
    print(
        f"wrote {args.output}: {walk.duration:.1f} s, {count} messages, body mass {walk.body_mass:.1f} kg "
        f"({walk.body_mass_source}), forward {walk.provenance['forward_axis']}"
    )
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
