"""rosbag2-compatible MCAP bags, written and read in pure Python (the ``mcap`` package + rclpy's CDR).

The layout (what ``ros2 bag record`` on Jazzy writes with the MCAP storage plugin) and how damage is
reported are described in :mod:`.bag_format`.

This module is the bags' public interface; the work is done in :mod:`.bag_format` (the layout's constants),
:mod:`.message_types` (names, classes, definitions, hashes), :mod:`.qos`, :mod:`.bag_writer` and
:mod:`.bag_reader`.
"""

from __future__ import annotations

from dualslip_ros.bags.bag_format import (
    DEFAULT_METADATA_NAME,
    MCAP_MAGIC,
    MESSAGE_ENCODING,
    PROFILE,
    SCHEMA_ENCODING,
)
from dualslip_ros.bags.bag_reader import (
    BagInfo,
    BagMessage,
    SerializedBagMessage,
    TopicInfo,
    bag_info,
    read_bag,
    read_serialized,
)
from dualslip_ros.bags.bag_writer import BagWriter
from dualslip_ros.bags.message_types import (
    DEFINITION_DELIMITER,
    message_class,
    message_definition,
    split_type_name,
    type_hash,
    type_name_of,
)
from dualslip_ros.bags.qos import QosProfile, parse_qos_profiles, qos_profiles_yaml

__all__ = [
    "DEFAULT_METADATA_NAME",
    "DEFINITION_DELIMITER",
    "MCAP_MAGIC",
    "MESSAGE_ENCODING",
    "PROFILE",
    "SCHEMA_ENCODING",
    "BagInfo",
    "BagMessage",
    "BagWriter",
    "QosProfile",
    "SerializedBagMessage",
    "TopicInfo",
    "bag_info",
    "message_class",
    "message_definition",
    "parse_qos_profiles",
    "qos_profiles_yaml",
    "read_bag",
    "read_serialized",
    "split_type_name",
    "type_hash",
    "type_name_of",
]
