"""Writing a rosbag2 MCAP bag (:class:`BagWriter`), chunk by chunk, as ``ros2 bag record`` does on Jazzy.

Layout in :mod:`~dualslip_ros.bags.bag_format`; schemas from :mod:`~dualslip_ros.bags.message_types`,
channel QoS from :mod:`~dualslip_ros.bags.qos`.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

from dualslip_ros.bags.bag_format import (
    DEFAULT_METADATA_NAME,
    MAX_TIME_NS,
    MESSAGE_ENCODING,
    PROFILE,
    ROSBAG2_METADATA_NAME,
    ROSBAG2_METADATA_VERSION,
    SCHEMA_ENCODING,
)
from dualslip_ros.bags.message_types import (
    message_definition,
    split_type_name,
    type_hash,
    type_name_of,
)
from dualslip_ros.bags.qos import QosProfile, qos_profiles_yaml
from dualslip_ros.errors import BagError

_MESSAGE_OVERHEAD = 9 + 22  # bytes of a Message record besides its data: opcode, length, fields
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


# ------------------------------------------------------------------------------------------- writing
class BagWriter:
    """Write a rosbag2 MCAP bag (module docstring); use as a context manager.

    ``write(topic, msg, stamp_ns)`` serialises an rclpy message and stores it with log and publish time
    ``stamp_ns``; a topic's schema and channel are registered on its first message. Chunks are closed
    (and the file flushed to the OS) every ``chunk_size`` bytes of message data and on :meth:`flush`, so a
    killed writer loses at most the chunk in progress. With ``atomic`` (the default) the bag is written
    to a hidden temporary file beside ``path`` and renamed over it only when :meth:`close` succeeds, so an
    existing bag is never half-overwritten and a failed run leaves nothing behind.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, str] | None = None,
        *,
        metadata_name: str = DEFAULT_METADATA_NAME,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        atomic: bool = True,
        overwrite: bool = True,
        qos: QosProfile = QosProfile(),
    ) -> None:
        self.path = Path(path)
        if chunk_size < 1:
            raise BagError(f"chunk_size must be a positive number of bytes, got {chunk_size}")
        if compression not in _COMPRESSION:
            raise BagError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        meta = dict(metadata or {})
        bad = [k for k, v in meta.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise BagError(f"bag metadata keys and values must be strings; offending keys: {bad!r}")
        if self.path.exists() and not overwrite:
            raise BagError(f"{self.path} exists; refusing to overwrite it")
        if not self.path.parent.is_dir():
            raise BagError(f"directory {self.path.parent} does not exist")
        self._metadata = meta
        self._chunk_size = chunk_size
        self._qos = qos
        self._atomic = atomic
        # The temporary name is unique per process and call; 'xb' keeps the umask's file permissions.
        self._file_path = (
            self.path.with_name(f".{self.path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
            if atomic
            else self.path
        )
        try:
            self._stream: BinaryIO = open(self._file_path, "xb" if atomic else "wb")  # noqa: SIM115
        except OSError as exc:
            raise BagError(f"cannot create bag {self._file_path}: {exc.strerror or exc}") from None
        # Our own chunking (flush() on size) so each chunk reaches the OS as soon as it is complete.
        self._mcap = Writer(self._stream, chunk_size=2**62, compression=_COMPRESSION[compression])
        self._mcap.start(profile=PROFILE, library="dualslip_ros.bags.rosbag_io (mcap-python)")
        if meta:
            self._mcap.add_metadata(metadata_name, meta)
        self._stream.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, type name)
        self._topic_qos: dict[str, list[dict[str, Any]]] = {}
        self._counts: dict[str, int] = {}
        self._pending_bytes = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    # -- registration
    def add_topic(
        self,
        topic: str,
        type_name: str,
        qos_profiles: Iterable[QosProfile] | None = None,
        topic_type_hash: str | None = None,
    ) -> None:
        """Register ``topic`` with ``type_name`` (``pkg/msg/Type``) explicitly, e.g. with the QoS profiles
        its publishers offered; :meth:`write` does this implicitly with the writer's default QoS."""
        self._check_open()
        if not topic.startswith("/") or any(c.isspace() for c in topic):
            raise BagError(f"topic {topic!r} must be an absolute ROS name like /com")
        package, name = split_type_name(type_name)
        type_name = f"{package}/msg/{name}"
        if topic in self._channels:
            if self._channels[topic][1] != type_name:
                raise BagError(
                    f"topic {topic} already has type {self._channels[topic][1]}, cannot add {type_name}"
                )
            return
        if type_name not in self._schemas:
            definition = message_definition(type_name)
            self._schemas[type_name] = self._mcap.register_schema(
                type_name, SCHEMA_ENCODING, definition.encode("utf-8")
            )
        profiles = list(qos_profiles) if qos_profiles is not None else [self._qos]
        channel_meta = {"offered_qos_profiles": qos_profiles_yaml(profiles)}
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        if digest:
            channel_meta["topic_type_hash"] = digest
        channel_id = self._mcap.register_channel(
            topic, MESSAGE_ENCODING, self._schemas[type_name], channel_meta
        )
        self._channels[topic] = (channel_id, type_name)
        self._topic_qos[topic] = [p.to_dict() for p in profiles]
        self._counts[topic] = 0

    # -- messages
    def write(self, topic: str, msg: Any, stamp_ns: int, publish_time_ns: int | None = None) -> None:
        """Store rclpy message ``msg`` on ``topic`` with log time ``stamp_ns`` (ns since the epoch of the
        walk's clock; publish time defaults to the same)."""
        type_name = type_name_of(msg)
        if topic not in self._channels:
            self.add_topic(topic, type_name)
        elif self._channels[topic][1] != type_name:
            raise BagError(f"topic {topic} has type {self._channels[topic][1]}, got a {type_name}")
        self.write_serialized(topic, serialize_message(msg), stamp_ns, publish_time_ns)

    def write_serialized(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Store already CDR-serialised ``data`` on a registered topic (see :meth:`add_topic`)."""
        self._check_open()
        if topic not in self._channels:
            raise BagError(f"topic {topic} is not registered; call add_topic first")
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        for label, value in (("stamp", log_time_ns), ("publish time", publish)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_TIME_NS:
                raise BagError(
                    f"{label} of a message on {topic} must be an int of ns in [0, 2^64), got {value!r}"
                )
        self._mcap.add_message(self._channels[topic][0], log_time_ns, bytes(data), publish)
        self._counts[topic] += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        self._pending_bytes += len(data) + _MESSAGE_OVERHEAD
        if self._pending_bytes >= self._chunk_size:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress (if it has messages) and hand everything written to the OS."""
        self._check_open()
        self._mcap.flush()
        self._pending_bytes = 0

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    # -- finalisation
    def close(self) -> None:
        """Write the last chunk, the ``rosbag2`` metadata record, summary and footer; then (atomic mode)
        rename the finished file to ``path``. Closing twice is harmless."""
        if self._closed:
            return
        self._closed = True
        try:
            try:
                self._mcap.add_metadata(ROSBAG2_METADATA_NAME, {"serialized_metadata": self._rosbag2_yaml()})
                self._mcap.finish()
                self._stream.flush()
                os.fsync(self._stream.fileno())
            finally:
                self._stream.close()
            if self._atomic:
                os.replace(self._file_path, self.path)
        except OSError as exc:
            if self._atomic:
                self._file_path.unlink(missing_ok=True)
            raise BagError(f"could not finish bag {self.path}: {exc.strerror or exc}") from None

    def abort(self) -> None:
        """Give up: close the file and, in atomic mode, delete the temporary file."""
        if self._closed:
            return
        self._closed = True
        self._stream.close()
        if self._atomic:
            self._file_path.unlink(missing_ok=True)

    def __enter__(self) -> BagWriter:  # noqa: PYI034 - Python 3.10 has no typing.Self
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag writer for {self.path} is already closed")

    def _rosbag2_yaml(self) -> str:
        """The rosbag2 ``metadata.yaml`` (version 9) that Jazzy embeds in its MCAP files."""
        start = self._start_ns or 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        count = self.message_count
        info = {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": type_name,
                        "serialization_format": MESSAGE_ENCODING,
                        "offered_qos_profiles": self._topic_qos[topic],
                        "type_description_hash": type_hash(type_name),
                    },
                    "message_count": self._counts[topic],
                }
                for topic, (_, type_name) in self._channels.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(self._metadata),
            "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
        }
        return yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
