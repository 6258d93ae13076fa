"""Reading a rosbag2 MCAP bag record by record, never trusting its summary, so damage loses nothing before it.

A bag whose last chunk is cut off or which has a corrupt record still yields every message before the
damage, then raises :class:`~dualslip_ros.errors.BagDamaged` naming the file and byte offset.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from rclpy.serialization import deserialize_message

from dualslip_ros.bags.bag_format import (
    MCAP_MAGIC,
    MESSAGE_ENCODING,
)
from dualslip_ros.bags.message_types import (
    message_class,
)
from dualslip_ros.bags.qos import parse_qos_profiles
from dualslip_ros.errors import BagDamaged, BagError, BagRecordDamage

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F
_RECORD_PREFIX = 9  # opcode (1) + length (8)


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
    """Yield the messages of ``walk.path`` in file order, updating ``walk``.

    Raises :class:`~dualslip_ros.errors.BagRecordDamage` at the first damaged record.
    """
    try:
        stream = open(walk.path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise BagError(f"cannot open bag {walk.path}: {exc.strerror or exc}") from None
    with stream:
        size = os.fstat(stream.fileno()).st_size
        magic = stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(magic):
                raise BagRecordDamage(len(magic), "the file ends inside the MCAP magic (nothing was written)")
            raise BagError(f"{walk.path} is not an MCAP file (bad magic {magic!r})")
        offset = len(MCAP_MAGIC)
        in_summary = False  # after DataEnd: only schemas/channels matter (they name empty topics too)
        cut_summary = "all messages were read, but the summary/footer after DataEnd is cut off"
        while True:
            prefix = stream.read(_RECORD_PREFIX)
            if len(prefix) < _RECORD_PREFIX:
                if in_summary:
                    raise BagRecordDamage(offset, cut_summary)
                if not prefix:
                    raise BagRecordDamage(
                        offset, "the file ends without a DataEnd record and footer (truncated)"
                    )
                raise BagRecordDamage(offset, "the file ends inside a record header (truncated)")
            opcode, length = struct.unpack("<BQ", prefix)
            remaining = size - offset - _RECORD_PREFIX
            if length > remaining:
                raise BagRecordDamage(
                    offset,
                    cut_summary
                    if in_summary
                    else f"record (opcode 0x{opcode:02x}) claims {length} bytes but "
                    f"only {remaining} remain (truncated or corrupt)",
                )
            payload = stream.read(length)
            if opcode == _OP_FOOTER:
                if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise BagRecordDamage(
                        offset + _RECORD_PREFIX + length, "the closing MCAP magic is missing"
                    )
                walk.complete = True
                return
            if opcode == _OP_DATA_END:
                in_summary = True
            elif not in_summary or opcode in (_OP_SCHEMA, _OP_CHANNEL):
                try:
                    yield from _record(walk, opcode, payload, offset)
                except BagRecordDamage:
                    raise
                except Exception as exc:  # noqa: BLE001 - any parse failure of the bytes is a corrupt record
                    raise BagRecordDamage(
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
            raise BagError(
                f"{walk.path}: chunk at offset {offset} uses unsupported compression {chunk.compression!r}"
            )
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
        raise BagRecordDamage(offset, f"message on unknown channel id {message.channel_id}")
    schema = walk.schemas.get(channel.schema_id)
    if schema is None:
        raise BagRecordDamage(
            offset, f"channel {channel.topic} refers to unknown schema id {channel.schema_id}"
        )
    if channel.message_encoding != MESSAGE_ENCODING:
        raise BagError(
            f"{walk.path}: topic {channel.topic} uses message encoding {channel.message_encoding!r}, not cdr"
        )
    return SerializedBagMessage(
        channel.topic, schema.name, message.log_time, message.publish_time, message.data
    )


def _damaged(path: Path, damage: BagRecordDamage, messages_read: int) -> BagDamaged:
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
    except BagRecordDamage as damage:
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
    except BagRecordDamage as exc:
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
