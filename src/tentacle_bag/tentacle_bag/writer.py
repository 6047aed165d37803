"""Writing a rosbag2 bag with MCAP storage (ROS-free).

:class:`BagWriter` owns one bag directory: ``<dir>/<name>_0.mcap`` (the mcap library's writer,
ros2 profile, zstd-compressed chunks by default) and ``<dir>/metadata.yaml``. Topics become MCAP
channels (``cdr`` encoding, channel metadata ``offered_qos_profiles`` and ``topic_type_hash``) on
``ros2msg`` schemas named ``pkg/msg/Type``; :meth:`BagWriter.close` adds the ``rosbag2`` metadata
record and the summary, then writes ``metadata.yaml``.

Crash safety: :meth:`BagWriter.flush` ends the chunk in progress, writes it and (by default)
fsyncs, so after a SIGKILL or a power loss everything up to the last flush is on disk, and
:func:`tentacle_bag.repair.repair_bag` makes it a readable bag again. The recorder flushes every
``flush_interval`` seconds (0.5 s by default).

Why the mcap library and not ``rosbags``' writer (bench/bench_record.py measures both): it lets
us end a chunk at any time (rosbags' MCAP writer cuts chunks only at 1 MiB, about 7 s of the
contract's topics at 1 kHz, so a crash could lose that much) and it writes arbitrary metadata
records (our ``tentacle_config``). rosbags writes faster per message (about 300k against 180k
messages/s here), but both are some 40x what 5 topics at 1 kHz need, and the recorder's CPU is
dominated by receiving, not writing.
"""
from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from tentacle_bag import rosbag2
from tentacle_bag.errors import BagError
from tentacle_bag.msgdefs import MessageDefinition

LIBRARY = "tentacle_bag"
COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
               "none": CompressionType.NONE}


@dataclass
class Topic:
    """A topic being written: its channel and running statistics."""

    name: str
    type: str
    channel_id: int
    offered_qos_profiles: list[dict[str, Any]]
    type_hash: str = ""
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class _Stats:
    count: int = 0
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    by_channel: dict[int, Topic] = field(default_factory=dict)


def storage_file_name(bag_dir: Path) -> str:
    """rosbag2's name for the first storage file of a bag: ``<dirname>_0.mcap``."""
    return f"{bag_dir.name}_0.mcap"


def prepare_bag_dir(path: str | Path) -> Path:
    """Create the bag directory; it must not exist or be empty (a bag is never overwritten)."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise BagError(f"output {str(p)!r} exists and is not a directory")
        if any(p.iterdir()):
            raise BagError(f"output {str(p)!r} exists and is not empty; not overwriting a bag")
    p.mkdir(parents=True, exist_ok=True)
    return p


class BagWriter:
    """One rosbag2 MCAP bag being written. Thread-safe: every method takes one lock.

    ``compression``: ``zstd`` (default), ``lz4`` or ``none`` (per MCAP chunk).
    ``chunk_size``: bytes after which a chunk is cut even between flushes.
    ``fsync``: :meth:`flush` also fsyncs (survives power loss, not only SIGKILL).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: str = "zstd",
        chunk_size: int = 4 * 1024 * 1024,
        fsync: bool = True,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        if compression not in COMPRESSION:
            raise BagError(f"compression {compression!r}: expected one of {sorted(COMPRESSION)}")
        self.path = prepare_bag_dir(path)
        self.file_name = storage_file_name(self.path)
        self.storage_path = self.path / self.file_name
        self._fsync = fsync
        self._lock = threading.RLock()
        self._stream: IO[bytes] = open(self.storage_path, "xb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=COMPRESSION[compression])
        self._writer.start(profile="ros2", library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, Topic] = {}
        self._stats = _Stats()
        self.custom_data = dict(custom_data or {})
        self.closed = False
        self.write_metadata_yaml()

    # --- topics and messages ------------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        definition: MessageDefinition,
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        *,
        type_hash: str | None = None,
    ) -> Topic:
        """Register a topic (a channel on the type's schema); returns its :class:`Topic`."""
        with self._lock:
            self._check_open()
            if name in self._topics:
                raise BagError(f"topic {name!r} is already in the bag")
            sid = self._schemas.get(definition.name)
            if sid is None:
                sid = self._writer.register_schema(
                    definition.name, definition.encoding, definition.text.encode())
                self._schemas[definition.name] = sid
            profiles = [dict(p) for p in offered_qos_profiles]
            th = definition.type_hash if type_hash is None else type_hash
            cid = self._writer.register_channel(
                topic=name,
                message_encoding="cdr",
                schema_id=sid,
                metadata={
                    "offered_qos_profiles": rosbag2.dump_qos_profiles(profiles),
                    "topic_type_hash": th,
                },
            )
            topic = Topic(name, definition.name, cid, profiles, th)
            self._topics[name] = topic
            self._stats.by_channel[cid] = topic
            return topic

    @property
    def topics(self) -> dict[str, Topic]:
        return dict(self._topics)

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Write one serialized (CDR) message."""
        with self._lock:
            self._write(channel_id, log_time_ns, data, publish_time_ns)

    def write_many(self, items: Iterable[tuple[int, int, bytes]]) -> int:
        """Write ``(channel_id, log_time_ns, data)`` items (publish time = log time)."""
        n = 0
        with self._lock:
            for cid, t, data in items:
                self._write(cid, t, data, None)
                n += 1
        return n

    def _write(self, cid: int, t: int, data: bytes, pt: int | None) -> None:
        if self.closed:
            raise BagError(f"{self.path}: bag is closed")
        topic = self._stats.by_channel.get(cid)
        if topic is None:
            raise BagError(f"{self.path}: unknown channel id {cid}")
        self._writer.add_message(cid, t, data, t if pt is None else pt)
        topic.count += 1
        if topic.first_ns is None:
            topic.first_ns = t
        topic.last_ns = t
        st = self._stats
        st.count += 1
        if t < st.start_ns:
            st.start_ns = t
        if t > st.end_ns:
            st.end_ns = t

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string -> string), e.g. ``tentacle_config``."""
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_json_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """A metadata record whose values are JSON-encoded (strings stay strings)."""
        self.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v)
                                 for k, v in data.items()})

    # --- durability -----------------------------------------------------------------------------
    def flush(self) -> None:
        """End the chunk in progress and write it out (fsync if enabled)."""
        with self._lock:
            if self.closed:
                return
            self._writer.flush()  # type: ignore[no-untyped-call]
            if self._fsync:
                os.fsync(self._stream.fileno())

    def information(self) -> dict[str, Any]:
        """The rosbag2 bag information for what has been written so far."""
        with self._lock:
            st = self._stats
            start = st.start_ns if st.count else 0
            files = [rosbag2.FileEntry(self.file_name, start,
                                       max(0, st.end_ns - start) if st.count else 0, st.count)]
            topics = [
                rosbag2.TopicEntry(t.name, t.type, t.count, t.offered_qos_profiles, t.type_hash)
                for t in self._topics.values()
            ]
            return rosbag2.bag_information(topics, files, custom_data=self.custom_data)

    def write_metadata_yaml(self) -> Path:
        """(Re)write ``metadata.yaml`` for what has been written so far."""
        return rosbag2.write_metadata_file(self.path, self.information())

    def close(self) -> dict[str, Any]:
        """Finish the MCAP (``rosbag2`` record, summary, footer) and write ``metadata.yaml``.

        Returns the bag information. Safe to call twice.
        """
        with self._lock:
            if self.closed:
                return self.information()
            info = self.information()
            self._writer.add_metadata(
                "rosbag2", {"serialized_metadata": rosbag2.dump_information(info)})
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._stream.flush()
            if self._fsync:
                os.fsync(self._stream.fileno())
            self._stream.close()
            self.closed = True
            rosbag2.write_metadata_file(self.path, info)
            return info

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"{self.path}: bag is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
