"""``railstep log info``: what ``mcap info`` shows (library, compression, chunks, message
encodings, metadata, attachments), topics with counts and rates, and whether the file was
closed cleanly, is being recorded or was cut short."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from mcap.reader import SeekingReader
from mcap.records import Attachment, Chunk, Header, Metadata
from mcap.stream_reader import StreamReader

from operator_cli.log_tools.reading import Reading
from services.common.mcap_read import TRUNCATION_ERRORS, is_being_written


@dataclass(frozen=True)
class TopicInfo:
    """One channel: its topic, schema and message encoding, count and mean rate (Hz, None for
    a zero-length file)."""

    topic: str
    schema_name: str
    message_encoding: str
    count: int
    rate_hz: float | None


@dataclass(frozen=True)
class AttachmentInfo:
    """One attachment: name, media type and size (bytes)."""

    name: str
    media_type: str
    size_bytes: int


@dataclass(frozen=True)
class Layout:
    """The file's records other than messages: who wrote it, its chunks by compression, its
    metadata records (name -> string map) and attachments."""

    library: str = ""
    profile: str = ""
    chunks_by_compression: dict[str, int] = field(default_factory=dict)
    metadata: tuple[tuple[str, dict[str, str]], ...] = ()
    attachments: tuple[AttachmentInfo, ...] = ()


@dataclass(frozen=True)
class RecordingInfo:
    """What ``railstep log info`` reports of one file. Times are log times (receive time,
    wall clock, ns since the epoch); ``being_recorded`` means a live recorder holds it open."""

    path: Path
    closed_cleanly: bool
    message_count: int
    start_ns: int | None
    end_ns: int | None
    topics: tuple[TopicInfo, ...]
    size_bytes: int
    being_recorded: bool = False
    layout: Layout = Layout()

    @property
    def duration_s(self) -> float:
        """Log time from the first message to the last, s."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


def _rate(count: int, duration_s: float) -> float | None:
    return count / duration_s if duration_s > 0 else None


def _compression_name(compression: str) -> str:
    return compression or "none"


def _summary_layout(reader: SeekingReader) -> Layout:
    summary = reader.get_summary()
    assert summary is not None
    header = reader.get_header()
    chunks = Counter(_compression_name(index.compression) for index in summary.chunk_indexes)
    metadata = tuple((record.name, dict(record.metadata)) for record in reader.iter_metadata())
    attachments = tuple(
        AttachmentInfo(index.name, index.media_type, index.data_size)
        for index in summary.attachment_indexes
    )
    return Layout(header.library, header.profile, dict(chunks), metadata, attachments)


def _linear_layout(path: Path) -> Layout:
    """The layout of a file without a summary, by one pass over its top-level records (chunks
    are not decompressed), up to where it was cut."""
    library = profile = ""
    chunks: Counter[str] = Counter()
    metadata: list[tuple[str, dict[str, str]]] = []
    attachments: list[AttachmentInfo] = []
    with open(path, "rb") as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Header):
                    library, profile = record.library, record.profile
                elif isinstance(record, Chunk):
                    chunks[_compression_name(record.compression)] += 1
                elif isinstance(record, Metadata):
                    metadata.append((record.name, dict(record.metadata)))
                elif isinstance(record, Attachment):
                    attachments.append(
                        AttachmentInfo(record.name, record.media_type, len(record.data))
                    )
        except TRUNCATION_ERRORS:
            pass  # the cut: what came before it is all there is
    return Layout(library, profile, dict(chunks), tuple(metadata), tuple(attachments))


def recording_info(path: str | Path) -> RecordingInfo:
    """What ``path`` holds: from the summary of a finished file, by a linear pass otherwise."""
    reading = Reading(Path(path))
    if reading.complete:
        return _summary_info(reading)
    return _linear_info(reading)


def _summary_info(reading: Reading) -> RecordingInfo:
    """A finished file's RecordingInfo, from its summary (statistics, channels, schemas)."""
    size = reading.path.stat().st_size
    with open(reading.path, "rb") as stream:
        reader = SeekingReader(stream)
        summary = reader.get_summary()
        layout = _summary_layout(reader)
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    duration = (stats.message_end_time - stats.message_start_time) / 1e9
    topics = []
    for channel_id, channel in sorted(summary.channels.items(), key=lambda c: c[1].topic):
        schema = summary.schemas.get(channel.schema_id)
        count = stats.channel_message_counts.get(channel_id, 0)
        topics.append(
            TopicInfo(
                channel.topic,
                schema.name if schema else "",
                channel.message_encoding,
                count,
                _rate(count, duration),
            )
        )
    empty = stats.message_count == 0
    return RecordingInfo(
        reading.path,
        True,
        stats.message_count,
        None if empty else stats.message_start_time,
        None if empty else stats.message_end_time,
        tuple(topics),
        size,
        layout=layout,
    )


def _linear_info(reading: Reading) -> RecordingInfo:
    """An unfinished file's RecordingInfo, by reading every message up to its cut."""
    size = reading.path.stat().st_size
    being_recorded = is_being_written(reading.path)
    counts: dict[str, int] = {}
    encodings: dict[str, str] = {}
    schemas: dict[str, str] = {}
    start = end = None
    for record in reading.records():
        counts[record.topic] = counts.get(record.topic, 0) + 1
        schemas.setdefault(record.topic, record.schema_name)
        encodings.setdefault(record.topic, record.message_encoding)
        start = record.log_time_ns if start is None else min(start, record.log_time_ns)
        end = record.log_time_ns if end is None else max(end, record.log_time_ns)
    duration = 0.0 if start is None or end is None else (end - start) / 1e9
    topics = tuple(
        TopicInfo(
            topic, schemas[topic], encodings[topic], counts[topic], _rate(counts[topic], duration)
        )
        for topic in sorted(counts)
    )
    return RecordingInfo(
        reading.path,
        False,
        sum(counts.values()),
        start,
        end,
        topics,
        size,
        being_recorded=being_recorded,
        layout=_linear_layout(reading.path),
    )


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _status(info: RecordingInfo) -> str:
    if info.closed_cleanly:
        return "yes (summary and index present)"
    if info.being_recorded:
        return "no: being recorded (a running recorder holds it open; read up to its last flush)"
    return "NO: cut short (no summary); `railstep log recover` rewrites it whole"


def _layout_lines(info: RecordingInfo) -> list[str]:
    layout = info.layout
    chunks = sum(layout.chunks_by_compression.values())
    compression = ", ".join(
        f"{name}: {count}" for name, count in sorted(layout.chunks_by_compression.items())
    )
    encodings = sorted({topic.message_encoding for topic in info.topics})
    lines = [
        f"library:        {layout.library or '-'}",
        f"profile:        {layout.profile or '-'}",
        f"chunks:         {chunks}" + (f" ({compression})" if compression else ""),
        f"encodings:      {', '.join(encodings) or '-'}",
        f"metadata:       {len(layout.metadata)}",
    ]
    for name, values in layout.metadata:
        lines.append(f"  {name}:")
        lines.extend(f"    {key}: {value}" for key, value in sorted(values.items()))
    lines.append(f"attachments:    {len(layout.attachments)}")
    lines.extend(
        f"  {item.name}  {item.media_type}  {item.size_bytes} bytes" for item in layout.attachments
    )
    return lines


def format_info(info: RecordingInfo) -> str:
    """The report ``railstep log info`` prints."""
    lines = [
        f"file:           {info.path}",
        f"size:           {info.size_bytes} bytes",
        f"closed cleanly: {_status(info)}",
        *_layout_lines(info),
        f"start:          {_time(info.start_ns)} (log time = receive time, UTC)",
        f"end:            {_time(info.end_ns)}",
        f"duration:       {info.duration_s:.3f} s",
        f"messages:       {info.message_count}",
        "",
    ]
    width = max([len("topic"), *(len(t.topic) for t in info.topics)])
    schema_width = max([len("schema"), *(len(t.schema_name) for t in info.topics)])
    lines.append(f"{'topic':<{width}}  {'schema':<{schema_width}}  {'count':>8}  {'rate (Hz)':>9}")
    for topic in info.topics:
        rate = "-" if topic.rate_hz is None else f"{topic.rate_hz:.1f}"
        lines.append(
            f"{topic.topic:<{width}}  {topic.schema_name:<{schema_width}}  "
            f"{topic.count:>8}  {rate:>9}"
        )
    return "\n".join(lines)
