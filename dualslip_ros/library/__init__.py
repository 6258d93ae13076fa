"""The gait library: a grid over speed and slope of periodic gaits with their template trajectories.

* :mod:`.gait_library` - the ``.npz`` file format, :class:`~.gait_library.GaitLibrary`, loading and checks;
* :mod:`.build` - building a library with the full optimiser, resumable from checkpoints.

May import: numpy, scipy, :mod:`dualslip_ros.model`, :mod:`dualslip_ros.errors`. Never rclpy.
"""
