"""Reading rosbag2 MCAP bags (ROS-free): topics, messages, metadata records.

:class:`BagReader` opens a bag directory (its ``metadata.yaml`` names the storage files; without
one, every ``*.mcap`` in it) or a single ``.mcap`` file, and reads the MCAP summary for topics,
counts and times. A file without a summary (a recorder killed before it could finish) is refused
with a pointer to ``tentacle bag repair``.
"""
from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader, make_reader
from mcap.records import ChunkIndex

from tentacle_bag import rosbag2
from tentacle_bag.errors import BagError

_CHUNK_HEAD = struct.Struct("<QQQIi")  # start, end, uncompressed size, crc, compression len
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        import zstandard

        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    if compression == "":
        return data
    raise BagError(f"unsupported MCAP chunk compression {compression!r}")


def _chunk_messages(stream: IO[bytes], ci: ChunkIndex) -> list[tuple[int, int, int, bytes]]:
    """``(channel, log_time, publish_time, data)`` of one chunk, in file order.

    A direct parse of the chunk (the mcap library's generic reader costs ~5x more per message).
    """
    stream.seek(ci.chunk_start_offset)
    raw = stream.read(ci.chunk_length)
    opcode, _ = _RECORD_HEAD.unpack_from(raw, 0)
    if opcode != Opcode.CHUNK:
        raise BagError(f"no chunk at offset {ci.chunk_start_offset} (opcode {opcode})")
    pos = 9
    _, _, usize, _, clen = _CHUNK_HEAD.unpack_from(raw, pos)
    pos += _CHUNK_HEAD.size
    compression = raw[pos:pos + clen].decode()
    pos += clen
    (dlen,) = struct.unpack_from("<Q", raw, pos)
    pos += 8
    data = _decompress(compression, raw[pos:pos + dlen], usize)
    out = []
    p, end = 0, len(data)
    head, mhead = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    msg_op = int(Opcode.MESSAGE)
    while p < end:
        op, length = head(data, p)
        p += 9
        if op == msg_op:
            cid, _, lt, pt = mhead(data, p)
            out.append((cid, lt, pt, data[p + 22:p + length]))
        p += length
    return out


def _index_times(stream: IO[bytes], offset: int) -> list[int]:
    """Log times in the MessageIndex record at ``offset``."""
    stream.seek(offset)
    head = stream.read(9 + 6)
    if len(head) < 15 or head[0] != Opcode.MESSAGE_INDEX:
        return []
    (n,) = struct.unpack_from("<I", head, 11)
    body = stream.read(n)
    return [t for t, _ in struct.iter_unpack("<QQ", body)]


class RawMessage(NamedTuple):
    """One message as stored: serialized CDR ``data``, times in ns."""

    topic: str
    type: str
    log_time: int  #: when the recorder received it [ns since the epoch]
    publish_time: int  #: as stored (our recorder: = log_time)
    data: bytes


@dataclass
class TopicInfo:
    """A topic of a bag."""

    name: str
    type: str
    count: int = 0
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    channel_ids: list[tuple[int, int]] = field(default_factory=list)  #: (file index, channel)

    @property
    def qos_text(self) -> str:
        return rosbag2.describe_qos(self.offered_qos_profiles)


def resolve_storage_files(path: str | Path) -> tuple[Path | None, list[Path]]:
    """``(bag_dir or None, [mcap files])`` for a bag directory or an ``.mcap`` file."""
    p = Path(path)
    if p.is_file():
        return None, [p]
    if not p.is_dir():
        raise BagError(f"bag {str(p)!r}: no such file or directory")
    meta = p / rosbag2.METADATA_FILE
    files: list[Path] = []
    if meta.is_file():
        try:
            info = rosbag2.read_metadata_file(p)
            files = [p / f for f in info.get("relative_file_paths", [])]
        except (OSError, ValueError) as exc:
            raise BagError(f"bag {str(p)!r}: unreadable metadata.yaml ({exc})") from exc
        # rosbag2 of older distros stored paths with the bag directory in front
        files = [f if f.is_file() else p / f.name for f in files]
    if not files:
        files = sorted(p.glob("*.mcap"))
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise BagError(f"bag {str(p)!r}: storage file(s) {missing} listed but missing")
    if not files:
        raise BagError(f"bag {str(p)!r}: no .mcap storage file in it")
    return p, files


class BagReader:
    """An open bag. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.bag_dir, self.files = resolve_storage_files(path)
        self._streams: list[IO[bytes]] = []
        self._readers: list[SeekingReader] = []
        self._summaries: list[Any] = []
        self.topics: dict[str, TopicInfo] = {}
        self.schemas: list[tuple[str, str, bytes]] = []
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.message_count = 0
        self.compression: set[str] = set()
        try:
            for i, f in enumerate(self.files):
                stream = open(f, "rb")  # noqa: SIM115 - closed in close()
                self._streams.append(stream)
                self._open_one(i, f, stream)
        except BaseException:
            self.close()
            raise
        if self.message_count == 0:
            self.start_ns = self.end_ns = 0

    def _open_one(self, index: int, path: Path, stream: IO[bytes]) -> None:
        try:
            reader = make_reader(stream)
            summary = reader.get_summary()
        except (McapError, StopIteration, OSError, ValueError, EOFError) as exc:
            raise BagError(
                f"{path}: not a finished MCAP file ({type(exc).__name__}: {exc}); if the "
                f"recorder was killed, run: tentacle bag repair {self.path}"
            ) from exc
        if summary is None or summary.statistics is None:
            raise BagError(
                f"{path}: MCAP file has no summary; run: tentacle bag repair {self.path}")
        if not isinstance(reader, SeekingReader):  # pragma: no cover - files are seekable
            raise BagError(f"{path}: not seekable")
        self._readers.append(reader)
        self._summaries.append(summary)
        st = summary.statistics
        if st.message_count:
            self.start_ns = min(self.start_ns, st.message_start_time)
            self.end_ns = max(self.end_ns, st.message_end_time)
        self.message_count += st.message_count
        for ci in summary.chunk_indexes:
            self.compression.add(ci.compression or "none")
        seen_schemas = {name for name, _, _ in self.schemas}
        for sch in summary.schemas.values():
            if sch.name not in seen_schemas:
                self.schemas.append((sch.name, sch.encoding, bytes(sch.data)))
                seen_schemas.add(sch.name)
        for cid, ch in summary.channels.items():
            chs = summary.schemas.get(ch.schema_id)
            type_name = chs.name if chs is not None else ""
            info = self.topics.get(ch.topic)
            if info is None:
                info = TopicInfo(
                    ch.topic, type_name,
                    offered_qos_profiles=rosbag2.parse_qos_profiles(
                        ch.metadata.get("offered_qos_profiles", "")),
                    type_hash=ch.metadata.get("topic_type_hash", ""),
                )
                self.topics[ch.topic] = info
            info.count += st.channel_message_counts.get(cid, 0)
            info.channel_ids.append((index, cid))

    # --- content --------------------------------------------------------------------------------
    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def metadata(self, name: str | None = None) -> list[tuple[str, dict[str, str]]]:
        """MCAP metadata records ``(name, data)`` in file order (all, or those named ``name``)."""
        out = []
        for reader in self._readers:
            for rec in reader.iter_metadata():
                if name is None or rec.name == name:
                    out.append((rec.name, dict(rec.metadata)))
        return out

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        log_time_order: bool = True,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """Messages (of ``topics``, or all) in log-time order (per file), or in file order.

        Chunks are parsed directly when they do not overlap in time (a tentacle_record bag, and
        most others); otherwise the mcap library's reader merges them.
        """
        wanted = None if topics is None else list(topics)
        for stream, reader, summary in zip(self._streams, self._readers, self._summaries,
                                           strict=True):
            chunks = sorted(summary.chunk_indexes,
                            key=lambda c: (c.message_start_time, c.chunk_start_offset))
            overlap = any(b.message_start_time < a.message_end_time
                          for a, b in zip(chunks, chunks[1:], strict=False))
            if chunks and not (overlap and log_time_order):
                yield from self._fast(stream, summary, chunks, wanted, log_time_order,
                                      start_ns, end_ns)
                continue
            yield from self._slow(reader, wanted, log_time_order, start_ns, end_ns)

    def _fast(self, stream: IO[bytes], summary: Any, chunks: list[ChunkIndex],
              wanted: list[str] | None, log_time_order: bool, start_ns: int | None,
              end_ns: int | None) -> Iterator[RawMessage]:
        chans = {}
        for cid, ch in summary.channels.items():
            if wanted is None or ch.topic in wanted:
                sch = summary.schemas.get(ch.schema_id)
                chans[cid] = (ch.topic, sch.name if sch is not None else "")
        lo = -1 if start_ns is None else start_ns
        hi = 2**64 if end_ns is None else end_ns
        for ci in chunks:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            if wanted is not None and ci.message_index_offsets and not any(
                    c in chans for c in ci.message_index_offsets):
                continue
            msgs = _chunk_messages(stream, ci)
            if log_time_order and any(b[1] < a[1] for a, b in zip(msgs, msgs[1:], strict=False)):
                msgs.sort(key=lambda m: m[1])
            for cid, lt, pt, data in msgs:
                c = chans.get(cid)
                if c is not None and lo <= lt < hi:
                    yield RawMessage(c[0], c[1], lt, pt, data)

    def _slow(self, reader: SeekingReader, wanted: list[str] | None, log_time_order: bool,
              start_ns: int | None, end_ns: int | None) -> Iterator[RawMessage]:
        for schema, channel, msg in reader.iter_messages(
            topics=wanted, log_time_order=log_time_order, start_time=start_ns, end_time=end_ns,
        ):
            yield RawMessage(channel.topic, schema.name if schema else "", msg.log_time,
                             msg.publish_time, msg.data)

    def time_range(self, topic: str) -> tuple[int, int] | None:
        """(first, last) log time of ``topic`` [ns], from the message indexes (no message is
        read); None if the topic has no message."""
        first: int | None = None
        last: int | None = None
        for (fi, cid) in self.topics[topic].channel_ids:
            stream = self._streams[fi]
            chunks = [c for c in self._summaries[fi].chunk_indexes
                      if cid in c.message_index_offsets]
            if not chunks:
                continue
            lo = min(chunks, key=lambda c: c.message_start_time)
            hi = max(chunks, key=lambda c: c.message_end_time)
            for c, pick in ((lo, min), (hi, max)):
                stamps = _index_times(stream, c.message_index_offsets[cid])
                if not stamps:
                    continue
                v = pick(stamps)
                if pick is min:
                    first = v if first is None else min(first, v)
                else:
                    last = v if last is None else max(last, v)
        if first is None or last is None:
            return None
        return first, last

    @property
    def custom_data(self) -> dict[str, str]:
        """rosbag2 ``custom_data`` (from metadata.yaml, else the ``rosbag2`` record): our
        recorder puts ``lost:<topic>`` there, messages DDS reported lost before they reached it.
        """
        info: dict[str, Any] = {}
        if self.bag_dir is not None and (self.bag_dir / rosbag2.METADATA_FILE).is_file():
            try:
                info = rosbag2.read_metadata_file(self.bag_dir)
            except (OSError, ValueError):
                info = {}
        if not info:
            import yaml

            for _, rec in self.metadata("rosbag2"):
                try:
                    info = yaml.safe_load(rec.get("serialized_metadata", "")) or {}
                except yaml.YAMLError:
                    info = {}
        return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}

    def lost_upstream(self) -> dict[str, int]:
        """topic -> messages the recorder was told it lost (``lost:<topic>`` custom data)."""
        out = {}
        for k, v in self.custom_data.items():
            if k.startswith("lost:"):
                try:
                    out[k[5:]] = int(v)
                except ValueError:
                    pass
        return out

    def count(self, topics: Iterable[str] | None = None) -> int:
        """How many messages ``topics`` (or all) hold, from the summary."""
        if topics is None:
            return self.message_count
        return sum(self.topics[t].count for t in topics if t in self.topics)

    def decoder(self) -> Any:
        """A :class:`tentacle_bag.cdr.Decoder` for this bag's types."""
        from tentacle_bag.cdr import Decoder

        return Decoder(self.schemas)

    def json_metadata(self, name: str) -> list[dict[str, Any]]:
        """Records named ``name`` with their JSON values decoded (non-JSON stays a string)."""
        out = []
        for _, data in self.metadata(name):
            rec: dict[str, Any] = {}
            for k, v in data.items():
                try:
                    rec[k] = json.loads(v)
                except ValueError:
                    rec[k] = v
            out.append(rec)
        return out

    def close(self) -> None:
        for s in self._streams:
            s.close()
        self._streams.clear()
        self._readers.clear()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_bag(path: str | Path) -> BagReader:
    """Open a bag for reading (a directory or an ``.mcap`` file)."""
    return BagReader(path)
