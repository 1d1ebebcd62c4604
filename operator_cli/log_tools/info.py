"""``railstep log info``: duration, topics with counts and rates, schemas, closed cleanly."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from mcap.reader import SeekingReader

from operator_cli.log_tools.reading import Reading


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    schema_name: str
    message_encoding: str
    count: int
    rate_hz: float | None  # count over the file's duration; None for a zero-length file


@dataclass(frozen=True)
class RecordingInfo:
    path: Path
    closed_cleanly: bool
    message_count: int
    start_ns: int | None  # log time of the first message (receive time, wall clock)
    end_ns: int | None
    topics: tuple[TopicInfo, ...]
    size_bytes: int

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


def _rate(count: int, duration_s: float) -> float | None:
    return count / duration_s if duration_s > 0 else None


def recording_info(path: str | Path) -> RecordingInfo:
    """What ``path`` holds: from the summary of a finished file, by a linear pass otherwise."""
    reading = Reading(Path(path))
    size = reading.path.stat().st_size
    if reading.complete:
        with open(reading.path, "rb") as stream:
            summary = SeekingReader(stream).get_summary()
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
        )
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    start = end = None
    for record in reading.records():
        counts[record.topic] = counts.get(record.topic, 0) + 1
        schemas.setdefault(record.topic, record.schema_name)
        start = record.log_time_ns if start is None else min(start, record.log_time_ns)
        end = record.log_time_ns if end is None else max(end, record.log_time_ns)
    duration = 0.0 if start is None or end is None else (end - start) / 1e9
    topics = tuple(
        TopicInfo(topic, schemas[topic], "json", counts[topic], _rate(counts[topic], duration))
        for topic in sorted(counts)
    )
    return RecordingInfo(reading.path, False, sum(counts.values()), start, end, topics, size)


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def format_info(info: RecordingInfo) -> str:
    """The report ``railstep log info`` prints."""
    closed = (
        "yes (summary and index present)"
        if info.closed_cleanly
        else "NO: cut short (no summary); `railstep log recover` rewrites it whole"
    )
    lines = [
        f"file:           {info.path}",
        f"size:           {info.size_bytes} bytes",
        f"closed cleanly: {closed}",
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
