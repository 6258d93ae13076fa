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
"""

from __future__ import annotations

import importlib
import importlib.util
import io
import json
import os
import re
import secrets
import struct
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
from rclpy.serialization import deserialize_message, serialize_message

from dualslip_ros.errors import BagDamaged, BagError

MCAP_MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
DEFAULT_METADATA_NAME = "dualslip_ros"
ROSBAG2_METADATA_NAME = "rosbag2"
ROSBAG2_METADATA_VERSION = 9  # Jazzy: QoS policies serialised as strings
DEFINITION_DELIMITER = "=" * 80
INFINITE_DURATION_NS = 2**63 - 1  # RMW_DURATION_INFINITE, as rosbag2 records it
MAX_TIME_NS = 2**64 - 1

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F
_RECORD_PREFIX = 9  # opcode (1) + length (8)
_MESSAGE_OVERHEAD = _RECORD_PREFIX + 22
_PRIMITIVES = frozenset(
    ["bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32"]
    + ["int64", "uint64", "string", "wstring"]
)
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


# --------------------------------------------------------------------------------------------- types
def split_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (``pkg``, ``Type``); anything else is a :class:`BagError`."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(3)


def type_name_of(msg: Any) -> str:
    """The ROS 2 type name ``pkg/msg/Type`` of an rclpy message instance (or class)."""
    cls = msg if isinstance(msg, type) else type(msg)
    if not hasattr(cls, "_TYPE_SUPPORT") or not hasattr(cls, "get_fields_and_field_types"):
        raise BagError(f"{cls.__qualname__} is not an rclpy message class")
    package = cls.__module__.split(".")[0]
    return f"{package}/msg/{cls.__name__}"


def message_class(type_name: str) -> type:
    """Import the rclpy message class for ``pkg/msg/Type`` (any installed interface package)."""
    package, name = split_type_name(type_name)
    try:
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {type_name!r} is not installed ({exc})") from None
    return cls


def _interface_file(package: str, name: str, suffix: str) -> Path | None:
    """Find ``share/<package>/msg/<name><suffix>``: first through the ament index (``AMENT_PREFIX_PATH``,
    how rosbag2 finds it on a ROS install), then next to the installed Python package
    (``<prefix>/lib/pythonX.Y/site-packages/<package>`` -> ``<prefix>/share/<package>``), which is how a
    venv with the ROS wheels lays it out and works on a ROS install without a sourced environment too."""
    candidates: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

            candidates.append(Path(get_package_share_directory(package)))
        except (ImportError, PackageNotFoundError, OSError, ValueError):
            pass
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        for parent in Path(spec.origin).resolve().parents:
            candidates.append(parent / "share" / package)
    for share in candidates:
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def _msg_dependencies(text: str, package: str) -> set[str]:
    """Non-primitive field types of a .msg text, as ``pkg/Type`` (a bare ``Type`` is in ``package``)."""
    deps: set[str] = set()
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        base = re.split(r"[\[<]", tokens[0], maxsplit=1)[0]  # strip array and bounded-string suffixes
        if base in _PRIMITIVES or not base:
            continue
        deps.add(base if "/" in base else f"{package}/{base}")
    return deps


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name``, laid out as rosbag2 does (module docstring)."""
    seen: set[tuple[str, str]] = set()

    def text_of(dep_name: str, depth: int) -> str:
        if depth > 50:
            raise BagError(f"message definition of {type_name} recurses too deeply")
        package, name = split_type_name(dep_name)
        path = _interface_file(package, name, ".msg")
        if path is None:
            raise BagError(
                f"no .msg file for {dep_name} (looked in AMENT_PREFIX_PATH and next to the installed "
                f"{package} Python package)"
            )
        text = path.read_text(encoding="utf-8")
        result = text
        for dep in sorted(_msg_dependencies(text, package)):
            key = split_type_name(dep)
            if key not in seen:
                seen.add(key)
                result += f"\n{DEFINITION_DELIMITER}\nMSG: {dep}\n" + text_of(dep, depth + 1)
        return result

    return text_of(type_name, 0)


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash from the installed ``<Type>.json`` type description, or '' if none is found."""
    package, name = split_type_name(type_name)
    path = _interface_file(package, name, ".json")
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
        full = f"{package}/msg/{name}"
        return next(h["hash_string"] for h in hashes if h["type_name"] == full)
    except (ValueError, KeyError, StopIteration, TypeError):
        return ""


# ----------------------------------------------------------------------------------------------- QoS
@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (durations in ns; policies by their rmw names)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for this profile."""

        def duration(ns: int) -> dict[str, int]:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": duration(self.deadline_ns),
            "lifespan": duration(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": duration(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


def qos_profiles_yaml(profiles: Iterable[QosProfile]) -> str:
    """The ``offered_qos_profiles`` channel-metadata text (a YAML sequence, as rosbag2's YAML::Dump)."""
    return yaml.safe_dump([p.to_dict() for p in profiles], sort_keys=False, default_flow_style=False)


def parse_qos_profiles(text: str) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` text (any rosbag2 version) into plain dicts; '' or bad YAML -> []."""
    try:
        loaded = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        return []
    return [p for p in loaded if isinstance(p, dict)] if isinstance(loaded, list) else []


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
        channel_id = self._mcap.register_channel(topic, MESSAGE_ENCODING, self._schemas[type_name], channel_meta)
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
                raise BagError(f"{label} of a message on {topic} must be an int of ns in [0, 2^64), got {value!r}")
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


# ------------------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class SerializedBagMessage:
    """One message as stored: CDR bytes plus its topic, type and times."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes = field(repr=False)


@dataclass(frozen=True)
class BagMessage:
    """One message of a bag, deserialised into its rclpy class."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    msg: Any


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: its type, message count and the QoS its publishers offered."""

    name: str
    type_name: str
    message_count: int
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()


@dataclass(frozen=True)
class BagInfo:
    """What :func:`bag_info` reports. ``damage`` is None for an intact bag, else what is wrong (and
    counts/times then cover the readable part only)."""

    path: Path
    profile: str
    library: str
    topics: Mapping[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    metadata: Mapping[str, Mapping[str, str]]
    damage: str | None = None

    @property
    def duration_ns(self) -> int:
        """End minus start log time (0 for an empty bag)."""
        return self.end_ns - self.start_ns


class _Damage(Exception):
    """Internal: the record walk hit damage at ``offset``."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


@dataclass
class _Walk:
    """State of one record walk: the schemas/channels seen so far and where we are."""

    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    header: Header | None = None
    complete: bool = False  # saw DataEnd and the closing magic


def _walk(walk: _Walk) -> Iterator[SerializedBagMessage]:
    """Yield the messages of ``walk.path`` in file order, updating ``walk``; raise :class:`_Damage`."""
    try:
        stream = open(walk.path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise BagError(f"cannot open bag {walk.path}: {exc.strerror or exc}") from None
    with stream:
        size = os.fstat(stream.fileno()).st_size
        magic = stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(magic):
                raise _Damage(len(magic), "the file ends inside the MCAP magic (nothing was written)")
            raise BagError(f"{walk.path} is not an MCAP file (bad magic {magic!r})")
        offset = len(MCAP_MAGIC)
        in_summary = False  # after DataEnd: only schemas/channels matter (they name empty topics too)
        cut_summary = "all messages were read, but the summary/footer after DataEnd is cut off"
        while True:
            prefix = stream.read(_RECORD_PREFIX)
            if len(prefix) < _RECORD_PREFIX:
                if in_summary:
                    raise _Damage(offset, cut_summary)
                if not prefix:
                    raise _Damage(offset, "the file ends without a DataEnd record and footer (truncated)")
                raise _Damage(offset, "the file ends inside a record header (truncated)")
            opcode, length = struct.unpack("<BQ", prefix)
            remaining = size - offset - _RECORD_PREFIX
            if length > remaining:
                raise _Damage(
                    offset,
                    cut_summary if in_summary else f"record (opcode 0x{opcode:02x}) claims {length} bytes but "
                    f"only {remaining} remain (truncated or corrupt)",
                )
            payload = stream.read(length)
            if opcode == _OP_FOOTER:
                if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise _Damage(offset + _RECORD_PREFIX + length, "the closing MCAP magic is missing")
                walk.complete = True
                return
            if opcode == _OP_DATA_END:
                in_summary = True
            elif not in_summary or opcode in (_OP_SCHEMA, _OP_CHANNEL):
                try:
                    yield from _record(walk, opcode, payload, offset)
                except _Damage:
                    raise
                except Exception as exc:  # noqa: BLE001 - any parse failure of the bytes is a corrupt record
                    raise _Damage(
                        offset, f"corrupt record (opcode 0x{opcode:02x}): {type(exc).__name__}: {exc}"
                    ) from None
            offset += _RECORD_PREFIX + length


def _record(walk: _Walk, opcode: int, payload: bytes, offset: int) -> Iterator[SerializedBagMessage]:
    """Interpret one top-level record."""
    data = ReadDataStream(io.BytesIO(payload))
    if opcode == _OP_HEADER:
        walk.header = Header.read(data)
    elif opcode == _OP_SCHEMA:
        _add_schema(walk, Schema.read(data))
    elif opcode == _OP_CHANNEL:
        _add_channel(walk, Channel.read(data))
    elif opcode == _OP_METADATA:
        record = Metadata.read(data)
        walk.metadata[record.name] = dict(record.metadata)
    elif opcode == _OP_MESSAGE:
        yield _message(walk, Message.read(data, len(payload)), offset)
    elif opcode == _OP_CHUNK:
        chunk = Chunk.read(data)
        if chunk.compression not in ("", "zstd", "lz4"):
            raise BagError(f"{walk.path}: chunk at offset {offset} uses unsupported compression {chunk.compression!r}")
        # Parse the whole chunk before yielding anything from it: its CRC vouches for all or none.
        messages = []
        for inner in breakup_chunk(chunk, validate_crc=True):
            if isinstance(inner, Schema):
                _add_schema(walk, inner)
            elif isinstance(inner, Channel):
                _add_channel(walk, inner)
            elif isinstance(inner, Message):
                messages.append(_message(walk, inner, offset))
        yield from messages
    # Indexes, statistics, attachments and unknown opcodes carry no messages.


def _add_schema(walk: _Walk, schema: Schema) -> None:
    if schema.id != 0:
        walk.schemas[schema.id] = schema


def _add_channel(walk: _Walk, channel: Channel) -> None:
    walk.channels[channel.id] = channel


def _message(walk: _Walk, message: Message, offset: int) -> SerializedBagMessage:
    channel = walk.channels.get(message.channel_id)
    if channel is None:
        raise _Damage(offset, f"message on unknown channel id {message.channel_id}")
    schema = walk.schemas.get(channel.schema_id)
    if schema is None:
        raise _Damage(offset, f"channel {channel.topic} refers to unknown schema id {channel.schema_id}")
    if channel.message_encoding != MESSAGE_ENCODING:
        raise BagError(f"{walk.path}: topic {channel.topic} uses message encoding {channel.message_encoding!r}, not cdr")
    return SerializedBagMessage(channel.topic, schema.name, message.log_time, message.publish_time, message.data)


def _damaged(path: Path, damage: _Damage, messages_read: int) -> BagDamaged:
    return BagDamaged(
        f"bag {path} is damaged at byte offset {damage.offset}: {damage.reason}; "
        f"{messages_read} messages before the damage were read",
        messages_read=messages_read,
    )


def read_serialized(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[SerializedBagMessage]:
    """Yield the stored (CDR) messages of a bag in file order, optionally only on ``topics``.

    Raises :class:`BagDamaged` after the last readable message of a damaged bag (``messages_read`` counts
    the messages yielded), :class:`BagError` for a file that is not a ros2 MCAP bag.
    """
    wanted = None if topics is None else set(topics)
    walk = _Walk(Path(path))
    count = 0
    try:
        for item in _walk(walk):
            if wanted is None or item.topic in wanted:
                count += 1
                yield item
    except _Damage as damage:
        raise _damaged(walk.path, damage, count) from None


def read_bag(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Yield the messages of a bag in file order, deserialised into rclpy messages whose classes are
    imported from the schema name (``pkg/msg/Type``); damage as in :func:`read_serialized`."""
    classes: dict[str, type] = {}
    count = 0
    raw = read_serialized(path, topics)
    try:
        for item in raw:
            cls = classes.get(item.type_name)
            if cls is None:
                cls = classes[item.type_name] = message_class(item.type_name)
            try:
                msg = deserialize_message(item.data, cls)
            except Exception as exc:  # noqa: BLE001 - the CDR bytes do not decode as this type
                raise BagDamaged(
                    f"bag {path}: message {count + 1} on {item.topic} (log time {item.log_time_ns} ns) "
                    f"does not decode as {item.type_name}: {exc}; {count} messages before it were read",
                    messages_read=count,
                ) from None
            count += 1
            yield BagMessage(item.topic, item.type_name, item.log_time_ns, item.publish_time_ns, msg)
    except BagDamaged as exc:
        if exc.messages_read != count:  # a filtered count from read_serialized equals ours; keep ours
            exc.messages_read = count
        raise


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Topics, types, counts, time span and metadata records of a bag, from a full record walk (so it is
    exact even when the summary is missing); a damaged bag is described, not raised, via ``damage``."""
    walk = _Walk(Path(path))
    counts: dict[str, int] = {}
    start, end = None, 0
    damage: str | None = None
    try:
        for item in _walk(walk):
            counts[item.topic] = counts.get(item.topic, 0) + 1
            start = item.log_time_ns if start is None else min(start, item.log_time_ns)
            end = max(end, item.log_time_ns)
    except _Damage as exc:
        damage = f"damaged at byte offset {exc.offset}: {exc.reason}"
    topics: dict[str, TopicInfo] = {}
    for channel in walk.channels.values():
        schema = walk.schemas.get(channel.schema_id)
        topics[channel.topic] = TopicInfo(
            channel.topic,
            schema.name if schema else "",
            counts.get(channel.topic, 0),
            tuple(parse_qos_profiles(channel.metadata.get("offered_qos_profiles", ""))),
        )
    header = walk.header or Header("", "")
    return BagInfo(
        path=walk.path,
        profile=header.profile,
        library=header.library,
        topics=topics,
        message_count=sum(counts.values()),
        start_ns=start or 0,
        end_ns=end if start is not None else 0,
        metadata=walk.metadata,
        damage=damage,
    )
