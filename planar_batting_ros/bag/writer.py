"""A rosbag2 bag directory with one MCAP file, written as ``ros2 bag record -s mcap`` writes it.

The MCAP file (``<bag>/<bag name>_0.mcap``) has profile ``ros2``; one schema per type (encoding
``ros2msg``, text from :mod:`planar_batting_ros.bag.schema`); one channel per topic (message
encoding ``cdr``, metadata ``offered_qos_profiles`` and ``topic_type_hash``); messages in
chunks compressed with zstd (or lz4, or none), with message indexes, a summary and statistics,
and rosbag2's ``rosbag2`` metadata record (the ``metadata.yaml`` text) at the end. ``finish()``
also writes ``metadata.yaml`` next to it (:mod:`planar_batting_ros.bag.metadata`).

Payloads are written as given: they must be exact CDR, e.g. the bytes of an rclpy subscription
made with ``raw=True``. (``rclpy.serialization.serialize_message`` leaves uninitialised padding
past the end of a message, which rosbags rejects with "CDR message size mismatch".)

Times are integer nanoseconds that the caller takes from its ROS clock (sim time in simulation);
nothing here reads a clock.

Crash safety. The MCAP writer writes nothing while a chunk fills; each chunk goes to the file in
a single write when it is full (``chunk_size`` bytes, before compression), straight to the
operating system (no user-space buffer). If the recording process dies (SIGKILL) the file
holds every complete chunk, and :mod:`planar_batting_ros.bag.reader` reads their messages; what
was in the unfinished chunk is lost, and ``metadata.yaml`` is missing.
"""

from __future__ import annotations

from pathlib import Path

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from planar_batting_ros.bag.errors import BagError
from planar_batting_ros.bag.metadata import BagSummary, TopicRecord, write_metadata
from planar_batting_ros.bag.qos import QosProfile, profiles_as_yaml
from planar_batting_ros.bag.schema import TypeSchema, type_schema

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
DEFAULT_CHUNK_SIZE = 1024 * 1024  # [bytes] before compression; rosbag2's mcap default is 768 KiB
LIBRARY = "planar_batting_ros bag writer (mcap-python)"


class _DirectFile:
    """A write-only file whose every write reaches the operating system at once.

    Handed to the MCAP writer instead of a buffered file, so that a complete chunk is in the
    file as soon as the writer has written it, whatever happens to this process afterwards.
    (The writer wraps a raw ``io.FileIO`` in a buffer; this object is neither.)
    """

    def __init__(self, path: Path):
        self._file = open(path, "xb", buffering=0)
        self._position = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view.nbytes:
            written = self._file.write(view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        """Nothing is held back; present because file-like users call it."""

    def close(self) -> None:
        self._file.close()


class BagWriter:
    """Write a bag directory; a context manager whose :meth:`finish` is idempotent.

    Parameters
    ----------
    directory : path
        The bag directory; it must not exist yet, or be empty (as ``ros2 bag record -o``).
    chunk_size : int
        Uncompressed bytes per chunk; a chunk is written to the file when it is full, so at most
        this much is lost if the process is killed.
    compression : {'zstd', 'lz4', 'none'}
        Compression of each chunk.
    prefixes : list of Path, optional
        Ament prefixes to find the interface files in (default ``AMENT_PREFIX_PATH``).

    Examples
    --------
    >>> with BagWriter(tmp / "run") as bag:                       # doctest: +SKIP
    ...     bag.add_topic("/chatter", "std_msgs/msg/String")
    ...     bag.write("/chatter", cdr_bytes, log_time_ns=clock_ns)
    """

    def __init__(self, directory, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", prefixes: list[Path] | None = None):
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {sorted(COMPRESSIONS)}, "
                           f"got {compression!r}")
        if not isinstance(chunk_size, int) or chunk_size < 1:
            raise BagError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        self.directory = Path(directory)
        if self.directory.exists() and (not self.directory.is_dir()
                                        or any(self.directory.iterdir())):
            raise BagError(f"bag directory {self.directory} already exists and is not empty")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self.mcap_path = self.directory / f"{self.directory.name}_0.mcap"
            self._file = _DirectFile(self.mcap_path)
        except OSError as error:
            raise BagError(f"cannot create bag {self.directory}: {error.strerror}") from error
        self._prefixes = prefixes
        self._mcap = McapWriter(self._file, chunk_size=chunk_size,
                                compression=COMPRESSIONS[compression])
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, TopicRecord] = {}
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self.summary: BagSummary | None = None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.finish()

    @property
    def finished(self) -> bool:
        return self.summary is not None

    @property
    def topics(self) -> dict[str, TopicRecord]:
        """``{topic: TopicRecord}`` so far, with the messages written to each."""
        return self._topics

    def add_topic(self, name: str, type_name: str, offered_qos: list[QosProfile] = (),
                  schema: TypeSchema | None = None) -> None:
        """Add a channel for ``name`` (once; adding it again changes nothing).

        ``schema`` defaults to the installed definition of ``type_name``
        (:func:`~planar_batting_ros.bag.schema.type_schema`).
        """
        self._check_open()
        if name in self._channels:
            return
        schema = schema or type_schema(type_name, self._prefixes)
        if schema.type_name not in self._schemas:
            self._schemas[schema.type_name] = self._mcap.register_schema(
                schema.type_name, schema.encoding, schema.text.encode())
        metadata = {"offered_qos_profiles": profiles_as_yaml(list(offered_qos)),
                    "topic_type_hash": schema.type_hash}
        self._channels[name] = self._mcap.register_channel(
            name, "cdr", self._schemas[schema.type_name], metadata)
        self._topics[name] = TopicRecord(name, schema.type_name, list(offered_qos),
                                         schema.type_hash)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Add one message of ``topic`` (added before) at ``log_time_ns`` of the ROS clock.

        ``publish_time_ns`` defaults to the log time.
        """
        self._check_open()
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f"topic {topic!r} was not added to the bag")
        if not isinstance(log_time_ns, int) or log_time_ns < 0:
            raise BagError(f"log time must be integer nanoseconds >= 0, got {log_time_ns!r}")
        record = self._topics[topic]
        self._mcap.add_message(channel, log_time=log_time_ns, data=bytes(data),
                               publish_time=log_time_ns if publish_time_ns is None
                               else publish_time_ns,
                               sequence=record.message_count)
        record.message_count += 1
        self._first_ns = log_time_ns if self._first_ns is None else min(self._first_ns,
                                                                         log_time_ns)
        self._last_ns = log_time_ns if self._last_ns is None else max(self._last_ns,
                                                                      log_time_ns)

    def finish(self) -> BagSummary:
        """Close the MCAP file and write ``metadata.yaml``; later calls return the same summary."""
        if self.summary is not None:
            return self.summary
        summary = BagSummary(files=[self.mcap_path.name], topics=list(self._topics.values()),
                             starting_time_ns=self._first_ns or 0,
                             duration_ns=(self._last_ns - self._first_ns
                                          if self._first_ns is not None else 0))
        try:
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": summary.to_yaml()})
            self._mcap.finish()
            self._file.close()
            write_metadata(self.directory, summary)
        except OSError as error:
            raise BagError(f"cannot finish bag {self.directory}: {error.strerror}") from error
        self.summary = summary
        return summary

    def _check_open(self) -> None:
        if self.summary is not None:
            raise BagError(f"bag {self.directory} is finished; nothing more can be written")

