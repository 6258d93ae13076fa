"""dualslip_ros: walking-intent estimation with the actuated planar dual-SLIP model of slope walking.

Layers, each importing only the ones above it in this list (``test/test_layers.py`` checks it):

* :mod:`.model` - the model (Eqs 1-13), its compiled integrator, the optimiser (Table 1, Eqs 14-16), the
  continuation over slope, the scipy baseline and the model's dynamic similarity (the wearer's scaling).
  No ROS.
* :mod:`.library` - the gait library: file format, the :class:`~.library.gait_library.GaitLibrary`
  object, its grid interpolation and its gaits as family members, the build and its checkpoints. No ROS.
* :mod:`.estimator` - gait events, template matching, the intent filter and the actuation lookup. No ROS.
* :mod:`.bags` - rosbag2 MCAP reader and writer, replay, record, walk synthesis.
* :mod:`.lab` - walks recorded in a gait lab (C3D, CSV) as the estimator's streams in the world frame. No
  ROS.
* :mod:`.node` - ``intent_node``, the thin rclpy shell around the estimator.
* :mod:`.tools` - demo, benchmarks, report and the command-line entry points.

:mod:`.errors` holds every error the package raises on purpose; any layer may import it.
"""

__version__ = "0.1.0"
