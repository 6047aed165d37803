"""``tentacle bag repair``: make the bag of a killed recorder readable again (ROS-free).

A recorder killed by SIGKILL or a power loss leaves an MCAP file without its summary and footer,
and a ``metadata.yaml`` that lags behind. Everything up to the last flush (the recorder flushes a
chunk at least every ``flush_interval``, 0.5 s by default) is complete on disk, so repair reads
the data section record by record, keeps every complete chunk (schemas, channels, messages),
metadata record and attachment, stops at the first truncated or corrupt record, and writes a
new, finished MCAP with the ``rosbag2`` metadata record and a new ``metadata.yaml``. The damaged
original is kept beside it as ``<file>.broken`` unless ``keep_original=False``.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from tentacle_bag import rosbag2
from tentacle_bag.errors import BagError
from tentacle_bag.reader import BagReader, resolve_storage_files

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "": CompressionType.NONE}


@dataclass
class FileRepair:
    """What repair found in one storage file."""

    path: Path
    intact: bool
    messages: int = 0
    chunks: int = 0
    dropped_bytes: int = 0  #: bytes after the last complete record (lost)
    problem: str = ""
    backup: Path | None = None


@dataclass
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    bag: Path
    files: list[FileRepair] = field(default_factory=list)
    information: dict[str, Any] = field(default_factory=dict)

    def format(self) -> str:
        lines = [f"bag {self.bag}:"]
        for f in self.files:
            if f.intact:
                lines.append(f"  {f.path.name}: intact ({f.messages} messages); "
                             "metadata.yaml rewritten")
            else:
                lost = f", {f.dropped_bytes} bytes after it unreadable" if f.dropped_bytes else ""
                lines.append(
                    f"  {f.path.name}: rebuilt from {f.chunks} complete chunk(s), "
                    f"{f.messages} messages kept; stopped at: {f.problem or 'end of file'}{lost}")
                if f.backup is not None:
                    lines.append(f"  original kept as {f.backup.name}")
        return "\n".join(lines)


def _bytes_bar(total: int, desc: str) -> Any:
    """A tqdm bar over bytes on a terminal for files over 8 MiB; a silent stand-in otherwise."""
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="B", unit_scale=True, leave=False,
                disable=not (sys.stderr.isatty() and total > 8 * 2**20))


def _is_intact(path: Path) -> bool:
    try:
        with BagReader(path):
            return True
    except BagError:
        return False


def _salvage(src: Path, dst: Path) -> FileRepair:
    """Copy every complete record of ``src`` into a finished MCAP ``dst``."""
    rep = FileRepair(src, intact=False)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    header: Header | None = None
    items: list[Any] = []  # Message, Metadata, Attachment in file order
    compression = ""
    size = src.stat().st_size
    with open(src, "rb") as f, _bytes_bar(size, f"reading {src.name}") as bar:
        reader = StreamReader(f, skip_magic=False, emit_chunks=True,
                              record_size_limit=size + 1)
        good_until = 0
        try:
            for rec in reader.records:
                bar.update(f.tell() - bar.n)
                if isinstance(rec, Header):
                    header = rec
                elif isinstance(rec, Chunk):
                    compression = compression or rec.compression
                    inner = breakup_chunk(rec, validate_crc=True)
                    for r in inner:
                        if isinstance(r, Schema):
                            schemas[r.id] = r
                        elif isinstance(r, Channel):
                            channels[r.id] = r
                        elif isinstance(r, Message):
                            items.append(r)
                    rep.chunks += 1
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    items.append(rec)
                elif isinstance(rec, Metadata | Attachment):
                    items.append(rec)
                elif isinstance(rec, DataEnd | Footer):
                    break
                good_until = f.tell()
        except (McapError, struct.error, ValueError, EOFError, OSError) as exc:
            rep.problem = f"{type(exc).__name__}: {exc}".rstrip(": ")
        except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own error types
            rep.problem = f"{type(exc).__name__}: {exc}"
        rep.dropped_bytes = max(0, size - good_until)
    if header is None:
        raise BagError(f"{src}: no MCAP header; nothing to repair")

    with open(dst, "wb") as out:
        w = Writer(out, compression=_COMPRESSION.get(compression, CompressionType.ZSTD))
        w.start(profile=header.profile, library=header.library)
        schema_ids: dict[int, int] = {}
        for sid, s in sorted(schemas.items()):
            schema_ids[sid] = w.register_schema(s.name, s.encoding, s.data)
        channel_ids: dict[int, int] = {}
        for cid, c in sorted(channels.items()):
            channel_ids[cid] = w.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata))
        counts: dict[int, int] = {}
        times: list[int] = []
        for it in items:
            if isinstance(it, Message):
                new = channel_ids.get(it.channel_id)
                if new is None:
                    continue  # its channel record was in a lost chunk
                w.add_message(new, it.log_time, it.data, it.publish_time, it.sequence)
                counts[new] = counts.get(new, 0) + 1
                times.append(it.log_time)
                rep.messages += 1
            elif isinstance(it, Metadata):
                if it.name != "rosbag2":
                    w.add_metadata(it.name, dict(it.metadata))
            elif isinstance(it, Attachment):
                w.add_attachment(it.create_time, it.log_time, it.name, it.media_type, it.data)
        # the rosbag2 record for what survived
        topics = []
        for cid, c in sorted(channels.items()):
            if cid not in channel_ids:
                continue
            sch = schemas.get(c.schema_id)
            topics.append(rosbag2.TopicEntry(
                c.topic, sch.name if sch else "", counts.get(channel_ids[cid], 0),
                rosbag2.parse_qos_profiles(c.metadata.get("offered_qos_profiles", "")),
                c.metadata.get("topic_type_hash", ""), c.message_encoding))
        start = min(times) if times else 0
        end = max(times) if times else 0
        info = rosbag2.bag_information(
            topics, [rosbag2.FileEntry(src.name, start, end - start, rep.messages)],
            custom_data={"repaired_by": "tentacle bag repair"})
        w.add_metadata("rosbag2", {"serialized_metadata": rosbag2.dump_information(info)})
        w.finish()  # type: ignore[no-untyped-call]
    return rep


def repair_bag(path: str | Path, *, keep_original: bool = True) -> RepairReport:
    """Rebuild a readable bag (MCAP file(s) + ``metadata.yaml``) from what is on disk.

    An intact file is left as it is; ``metadata.yaml`` is always rewritten from the files.
    """
    bag_dir, files = resolve_storage_files(path)
    if bag_dir is None:
        bag_dir = files[0].parent
    report = RepairReport(Path(path))
    for f in files:
        if _is_intact(f):
            with BagReader(f) as r:
                report.files.append(FileRepair(f, intact=True, messages=r.message_count))
            continue
        tmp = f.with_name(f.name + ".repairing")
        rep = _salvage(f, tmp)
        if keep_original:
            backup = f.with_name(f.name + ".broken")
            f.replace(backup)
            rep.backup = backup
        tmp.replace(f)
        report.files.append(rep)
    # metadata.yaml from the (now finished) files
    topics: dict[str, rosbag2.TopicEntry] = {}
    entries = []
    for f in files:
        with BagReader(f) as r:
            entries.append(rosbag2.FileEntry(f.name, r.start_ns, r.end_ns - r.start_ns,
                                             r.message_count))
            for t in r.topics.values():
                e = topics.setdefault(t.name, rosbag2.TopicEntry(
                    t.name, t.type, 0, t.offered_qos_profiles, t.type_hash))
                e.message_count += t.count
    report.information = rosbag2.bag_information(list(topics.values()), entries)
    rosbag2.write_metadata_file(bag_dir, report.information)
    return report
