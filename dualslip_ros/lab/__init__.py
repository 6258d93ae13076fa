"""Walks recorded in a gait lab (force plates or an instrumented treadmill, motion capture) as the
estimator's streams, without ROS.

* :mod:`.recording` - :class:`~.recording.LabRecording` (a file's walk in the lab's axes and SI units),
  :class:`~.recording.LabWalk` (the same in the interface's world frame, with what was done to it),
  :class:`~.recording.ImportOptions` and the axis names;
* :mod:`.formats` - the readers keyed by file suffix (``.c3d``, ``.csv``) and :func:`~.formats.load_walk`;
* :mod:`.c3d_walk` - C3D files (markers, force platforms) through ``ezc3d``;
* :mod:`.plates` - force platforms: channels to force and centre of pressure in lab axes, and the feet a
  plate carries;
* :mod:`.csv_walk` - the documented CSV columns (``doc/your_walks.md``);
* :mod:`.checks` - the checks every reader runs (time, gaps, NaN, units against the values' magnitude);
* :mod:`.kinematics` - the CoM from markers, its velocity by a zero-lag low-pass and a central difference;
* :mod:`.frames` - gravity, body mass, the walking direction, the rotation into the world frame and a
  treadmill's belt.

May import :mod:`dualslip_ros.model`, :mod:`dualslip_ros.library`, :mod:`dualslip_ros.estimator`,
:mod:`dualslip_ros.bags` and :mod:`dualslip_ros.errors`; never rclpy, :mod:`dualslip_ros.node` or
:mod:`dualslip_ros.tools`. ``ezc3d`` (extra ``lab``) is imported only when a C3D file is read.
"""
