"""Recorded walks: rosbag2 MCAP files and the tools that write, read, play and record them.

* :mod:`.rosbag_io` - rosbag2 MCAP writer and reader (profile ``ros2``, CDR, ``ros2msg`` schemas);
* :mod:`.replay` - ``replay``, what ``ros2 bag play`` does, for MCAP files;
* :mod:`.record` - ``record``, what ``ros2 bag record`` does;
* :mod:`.walk_synthesis` - synthetic walks of the model's periodic gaits, with the walker's true actuation;
* :mod:`.step_gaits` - one step of a gait sampled at any time: a solved gait or the library's template;
* :mod:`.bag_format`, :mod:`.message_types`, :mod:`.qos`, :mod:`.bag_writer`, :mod:`.bag_reader` - the
  layout, types, QoS profiles, writer and reader behind :mod:`.rosbag_io`.

May import every layer but :mod:`dualslip_ros.node` and :mod:`dualslip_ros.tools`; rclpy only in
``replay`` and ``record``.
"""
