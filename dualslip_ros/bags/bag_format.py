"""The rosbag2 MCAP layout this package writes and reads, as constants (the writer and reader share them).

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
"""

from __future__ import annotations

MCAP_MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
DEFAULT_METADATA_NAME = "dualslip_ros"
ROSBAG2_METADATA_NAME = "rosbag2"
ROSBAG2_METADATA_VERSION = 9  # Jazzy: QoS policies serialised as strings
MAX_TIME_NS = 2**64 - 1
