"""Read a bag (a rosbag2 directory, or one MCAP file), every complete message even of a damaged one.

A recording that was killed ends inside a chunk and has no summary, footer or
``metadata.yaml``; a file can also be cut short by a full disk or a copy, or have bytes
overwritten. The MCAP libraries refuse such files or stop at the first fault. This reader walks
the file record by record, checking each record's length against what is left and each chunk's
CRC, and yields every message of every intact chunk, in file order; what it had to skip is
collected in :attr:`BagReader.damage`, one line for the user, e.g.::

    run_0.mcap: truncated at byte 81920 (a chunk record at byte 77001 needs 9120 bytes,
    4910 remain); no footer: the recording did not finish; 412 complete messages read

Topics (type, offered QoS, type hash, count) come from ``metadata.yaml`` when there is one,
otherwise from the channel records met while reading the whole file.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import breakup_chunk

from planar_batting_ros.bag.errors import BagError
from planar_batting_ros.bag.metadata import METADATA_FILE, TopicRecord, read_metadata
from planar_batting_ros.bag.qos import profiles_from

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = struct.Struct("<BQ")  # opcode, length of the body [bytes]
# What a damaged record can raise while being parsed or decompressed.
PARSE_ERRORS = (McapError, ValueError, struct.error, RuntimeError, zstandard.ZstdError,
                UnicodeDecodeError)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: exact CDR bytes and the recorder's clock, in nanoseconds."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class _FileDamage:
    """What one pass over one file had to skip."""

    problems: list[str] = field(default_factory=list)
    messages_read: int = 0


class BagReader:
    """A bag to read: a rosbag2 directory (``metadata.yaml`` + ``.mcap``) or one ``.mcap`` file.

    Parameters
    ----------
    path : path
        The bag directory, or an MCAP file. A directory without ``metadata.yaml`` (a recording
        that was killed) is read through its ``.mcap`` files, in name order.

    Raises
    ------
    BagError
        If the path does not exist, holds no bag, or a file is not MCAP at all.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.summary = None
        if not self.path.exists():
            raise BagError(f"no such bag: {self.path}")
        if self.path.is_dir():
            if (self.path / METADATA_FILE).is_file():
                self.summary = read_metadata(self.path / METADATA_FILE)
                self.files = [self.path / Path(name).name for name in self.summary.files]
            else:
                self.files = sorted(self.path.glob("*.mcap"))
            if not self.files:
                raise BagError(f"{self.path} is not a bag: no metadata.yaml and no .mcap file")
        else:
            self.files = [self.path]
        for file in self.files:
            _check_magic(file)
        self._damage: dict[Path, _FileDamage] = {}
        self._scanned: dict[str, TopicRecord] | None = None

    @property
    def topics(self) -> dict[str, TopicRecord]:
        """``{topic: TopicRecord}``: from ``metadata.yaml``, else from a pass over the files."""
        if self.summary is not None:
            return {topic.name: topic for topic in self.summary.topics}
        if self._scanned is None:
            for _ in self.messages():
                pass
        return self._scanned

    @property
    def damage(self) -> str | None:
        """One line naming what the last pass skipped, or None if the bag read clean."""
        lines = [f"{path.name}: {'; '.join(d.problems)}; {d.messages_read} complete messages read"
                 for path, d in self._damage.items() if d.problems]
        return " | ".join(lines) or None

    def messages(self, topics=None) -> Iterator[BagMessage]:
        """Every complete message (of ``topics``, a collection of names, if given), in file order.

        A pass also records the damage it met (:attr:`damage`) and the topics it saw.
        """
        wanted = None if topics is None else set(topics)
        seen: dict[str, TopicRecord] = {}
        for file in self.files:
            damage = self._damage[file] = _FileDamage()
            for message in _file_messages(file, damage, seen):
                if wanted is None or message.topic in wanted:
                    yield message
        self._scanned = seen


def _check_magic(path: Path) -> None:
    try:
        with open(path, "rb") as stream:
            magic = stream.read(len(MAGIC))
    except OSError as error:
        raise BagError(f"cannot read {path}: {error.strerror}") from error
    if magic != MAGIC:
        raise BagError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")


def _records(path: Path, damage: _FileDamage) -> Iterator[tuple[int, int, bytes]]:
    """``(offset, opcode, body)`` of every whole record up to the footer or the first fault."""
    with open(path, "rb") as stream:
        size = path.stat().st_size
        offset = len(MAGIC)
        stream.seek(offset)
        while True:
            head = stream.read(RECORD_HEADER.size)
            if len(head) < RECORD_HEADER.size:
                if head:
                    damage.problems.append(f"truncated at byte {size} inside a record header")
                damage.problems.append("no footer: the recording did not finish")
                return
            opcode, length = RECORD_HEADER.unpack(head)
            remaining = size - offset - RECORD_HEADER.size
            if length > remaining:
                damage.problems.append(
                    f"truncated at byte {size} (a {_opcode_name(opcode)} record at byte "
                    f"{offset} needs {length} bytes, {remaining} remain)")
                damage.problems.append("no footer: the recording did not finish")
                return
            yield offset, opcode, stream.read(length)
            offset += RECORD_HEADER.size + length
            if opcode == Opcode.FOOTER:
                if stream.read(len(MAGIC)) != MAGIC:
                    damage.problems.append("the file does not end with the MCAP magic")
                return


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown (opcode {opcode:#x}, likely overwritten)"


def _file_messages(path: Path, damage: _FileDamage,
                   seen: dict[str, TopicRecord]) -> Iterator[BagMessage]:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    corrupt_chunks = 0
    for offset, opcode, body in _records(path, damage):
        if opcode == Opcode.CHUNK:
            try:
                inner = breakup_chunk(Chunk.read(ReadDataStream(BytesIO(body))),
                                      validate_crc=True)
            except PARSE_ERRORS:
                corrupt_chunks += 1
                continue
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.HEADER):
            try:
                inner = [_parse(opcode, body)]
            except PARSE_ERRORS:
                damage.problems.append(f"unreadable {_opcode_name(opcode)} record at byte "
                                       f"{offset}")
                continue
        else:
            continue
        for record in inner:
            message = _take(record, schemas, channels, seen)
            if message is not None:
                damage.messages_read += 1
                yield message
    if corrupt_chunks:
        damage.problems.append(f"{corrupt_chunks} corrupt chunk(s) skipped (CRC or "
                               "decompression failed)")


def _parse(opcode: int, body: bytes):
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.SCHEMA:
        return Schema.read(stream)
    if opcode == Opcode.CHANNEL:
        return Channel.read(stream)
    if opcode == Opcode.HEADER:
        return Header.read(stream)
    return Message.read(stream, len(body))


def _take(record, schemas: dict[int, Schema], channels: dict[int, Channel],
          seen: dict[str, TopicRecord]) -> BagMessage | None:
    """Remember a schema or channel; turn a message into a :class:`BagMessage`."""
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        channels[record.id] = record
        schema = schemas.get(record.schema_id)
        seen.setdefault(record.topic, TopicRecord(
            record.topic, schema.name if schema else "",
            profiles_from(record.metadata.get("offered_qos_profiles", "")),
            record.metadata.get("topic_type_hash", "")))
    elif isinstance(record, Message):
        channel = channels.get(record.channel_id)
        if channel is None:
            return None
        topic = seen[channel.topic]
        topic.message_count += 1
        return BagMessage(channel.topic, topic.type_name, record.log_time, record.publish_time,
                          bytes(record.data))
    return None
