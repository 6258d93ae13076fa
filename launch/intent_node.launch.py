"""Start ``intent_node`` with a parameters file: ``ros2 launch dualslip_ros intent_node.launch.py``.

Arguments (``name:=value``, listed by ``ros2 launch dualslip_ros intent_node.launch.py --show-args``):

* ``params_file``: the node's parameters (default: the installed ``config/intent_node.yaml``, every
  parameter at its default; copy it and edit the copy);
* ``namespace``: the node's namespace (its relative topics ``com``, ``intent``, ... follow it);
* ``use_sim_time``: ``true`` to follow ``/clock`` (a bag played with ``--clock``);
* ``com_topic``, ``grf_left_topic``, ``grf_right_topic``: where the three inputs come from, e.g.
  ``com_topic:=/mocap/com`` (default: the node's own names, resolved in the namespace).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "dualslip_ros"

# Launch argument -> the node's input topic it remaps.
INPUT_TOPICS = {"com_topic": "com", "grf_left_topic": "grf/left", "grf_right_topic": "grf/right"}


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument(
            "params_file",
            # A substitution, so the share directory is looked up when the launch runs.
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "intent_node.yaml"]),
            description="parameters file of intent_node (ROS 2 params-file layout)",
        ),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of intent_node"),
        DeclareLaunchArgument(
            "use_sim_time", default_value="false", description="follow /clock instead of the wall clock"
        ),
        *(
            DeclareLaunchArgument(argument, default_value=topic, description=f"topic of the {topic} input")
            for argument, topic in INPUT_TOPICS.items()
        ),
    ]
    node = Node(
        package=PACKAGE,
        executable="intent_node",
        name="intent_node",
        namespace=LaunchConfiguration("namespace"),
        # The dict comes after the file, so use_sim_time:=... wins over a value in the file.
        parameters=[
            LaunchConfiguration("params_file"),
            {"use_sim_time": LaunchConfiguration("use_sim_time")},
        ],
        remappings=[(topic, LaunchConfiguration(argument)) for argument, topic in INPUT_TOPICS.items()],
        output="screen",
    )
    return LaunchDescription([*arguments, node])
