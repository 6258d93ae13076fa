"""rosbag2-compatible MCAP bags, written and read in pure Python (the ``mcap`` package + rclpy's CDR).

A bag written here is what ``ros2 bag record`` on Jazzy writes with the MCAP storage plugin:

* MCAP header profile ``ros2``; one schema per message type, name ``pkg/msg/Type``, encoding ``ros2msg``,
  data = the *complete* message definition: the type's ``.msg`` text, then for every type it depends on
  (recursively, each once, dependencies of a type in sorted order) a line of 80 ``=``, a line
  ``MSG: pkg/Type`` and that type's ``.msg`` text -- the rosbag2 ``LocalMessageDefinitionSource`` layout;
* one channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles`` (the YAML that
  rosbag2 >= Jazzy writes, policy names as strings) and ``topic_type_hash`` when the type hash is known;
* chunked data (zstd by default) with message indexes, summary and footer, so seeking readers work;
* a metadata record ``rosbag2`` with ``serialized_metadata`` (the bag's ``metadata.yaml``, version 9), and
  the caller's provenance metadata record (default name ``dualslip_ros``), written first so that even a
  truncated file says how it was made.

The reader walks the file record by record (never trusting the summary), so a bag whose last chunk is cut
off or which has a corrupt record still yields every message before the damage, then raises
:class:`~dualslip_ros.errors.BagDamaged` naming the file and byte offset.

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
