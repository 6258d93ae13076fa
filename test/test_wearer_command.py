"""The node's answer to a stiffness mismatch is a build_library command that builds the library's own grid
for the wearer's model: parsed by build_library's own parser, it asks for exactly that."""

from __future__ import annotations

import math
import re
import shlex

import numpy as np

from dualslip_ros.library.gait_library import load_library
from dualslip_ros.node.diagnostics import wearer_library_command
from dualslip_ros.tools.build_cli import _join_negative_ranges, _parser


def test_the_warning_names_a_command_that_rebuilds_the_grid_for_the_wearer() -> None:
    lib = load_library(None)
    text = wearer_library_command(lib, body_mass=62.5, leg_stiffness=31000.0, leg_length=0.88)
    command = re.search(r"`(build_library [^`]+)`", text)
    assert command is not None, text
    assert "-p library:=FILE.npz" in text
    argv = shlex.split(command.group(1))[1:]
    args = _parser().parse_args(_join_negative_ranges(argv))
    assert np.allclose(args.speeds, lib.speeds)
    assert np.allclose(np.radians(args.slopes), lib.slopes)
    assert (args.mass, args.stiffness, args.leg_length) == (62.5, 31000.0, 0.88)
    assert math.isclose(args.stiffness * args.leg_length / (args.mass * 9.81), 31000.0 * 0.88 / (62.5 * 9.81))
