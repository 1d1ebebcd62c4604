"""Rewrite an MCAP file cut short by a crash into a valid, indexed one.

Used by ``railstep log recover`` and by the recorder, which recovers at start any unfinished
file a killed recorder left in its log directory (``recover_in_place``).

Reads linearly (records in file order, CRCs checked) up to the last complete chunk and writes
every schema, channel, message (log and publish times, sequence), metadata and attachment to a
new file with a summary and index. The output is written beside its destination and renamed
into place at the end, so a failed recovery never leaves half a file under the asked name.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from services.common.errors import RecordingError
from services.common.mcap_log import check_mcap_file, is_being_written, is_complete

_CUT_SHORT = (McapError, EOFError, ValueError, RuntimeError, struct.error, zstandard.ZstdError)


@dataclass(frozen=True)
class RecoverResult:
    """What a recovery copied: message, channel and schema counts; whether the input reached
    its footer (nothing was cut) and, for a cut file, why reading stopped."""

    messages: int
    channels: int
    schemas: int
    complete_input: bool
    stopped_by: str | None


def recover(source: str | Path, destination: str | Path) -> RecoverResult:
    """Copy everything readable of ``source`` into a finished MCAP file at ``destination``."""
    source, destination = Path(source), Path(destination)
    check_mcap_file(source)
    if destination.resolve() == source.resolve():
        raise RecordingError(f"{destination}: the output must not be the input file")
    partial = destination.with_name(destination.name + ".partial")
    try:
        out = open(partial, "wb")  # noqa: SIM115 - closed below, renamed on success
    except OSError as error:
        raise RecordingError(f"cannot write {destination}: {error.strerror or error}") from None
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    messages = 0
    reached_end = False
    stopped_by = None
    writer: Writer | None = None
    try:
        with open(source, "rb") as stream:
            reader = StreamReader(stream, validate_crcs=True)
            try:
                for record in reader.records:
                    if isinstance(record, Header):
                        writer = Writer(out, compression=CompressionType.ZSTD)
                        writer.start(profile=record.profile, library=record.library)
                        continue
                    if writer is None:
                        raise RecordingError(f"{source}: no MCAP header")
                    if isinstance(record, Schema):
                        if record.id not in schema_ids:
                            schema_ids[record.id] = writer.register_schema(
                                record.name, record.encoding, record.data
                            )
                    elif isinstance(record, Channel):
                        if record.id not in channel_ids:
                            channel_ids[record.id] = writer.register_channel(
                                record.topic,
                                record.message_encoding,
                                schema_ids.get(record.schema_id, 0),
                                dict(record.metadata),
                            )
                    elif isinstance(record, Message):
                        channel = channel_ids.get(record.channel_id)
                        if channel is None:
                            continue  # its channel record was lost with the cut
                        writer.add_message(
                            channel,
                            record.log_time,
                            record.data,
                            record.publish_time,
                            record.sequence,
                        )
                        messages += 1
                    elif isinstance(record, Metadata):
                        writer.add_metadata(record.name, dict(record.metadata))
                    elif isinstance(record, Attachment):
                        writer.add_attachment(
                            record.create_time, record.log_time, record.name,
                            record.media_type, record.data,
                        )  # fmt: skip
                    elif isinstance(record, DataEnd | Footer):
                        reached_end = True
                        break  # the summary that follows is rebuilt by the writer
            except _CUT_SHORT as error:
                stopped_by = f"{type(error).__name__}: {error}".rstrip(": ")
        if writer is None:
            writer = Writer(out, compression=CompressionType.ZSTD)
            writer.start()
        writer.finish()
        out.close()
        os.replace(partial, destination)
    except BaseException:
        out.close()
        partial.unlink(missing_ok=True)
        raise
    return RecoverResult(messages, len(channel_ids), len(schema_ids), reached_end, stopped_by)


def _verified_message_count(path: Path) -> int:
    """The message count of a finished file's summary; RecordingError if it has none."""
    with open(path, "rb") as stream:
        try:
            summary = SeekingReader(stream, validate_crcs=True).get_summary()
        except _CUT_SHORT as error:
            raise RecordingError(
                f"{path}: the recovered copy does not read back: {error}"
            ) from error
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: the recovered copy has no summary")
    return summary.statistics.message_count


def recover_in_place(path: str | Path) -> RecoverResult:
    """Make the cut file ``path`` whole where it is: recover into a copy beside it, check that
    the copy reads back through its index with every recovered message, then replace the
    original with it. The original is untouched unless the copy checks out."""
    path = Path(path)
    if is_being_written(path):
        raise RecordingError(f"{path}: is being recorded by a running recorder")
    copy = path.with_name(path.name + ".recovered")
    result = recover(path, copy)
    try:
        indexed = _verified_message_count(copy)
        if indexed != result.messages:
            raise RecordingError(
                f"{copy}: holds {indexed} messages by its index, {result.messages} were copied"
            )
        os.replace(copy, path)
    finally:
        copy.unlink(missing_ok=True)
    return result


def unfinished_recordings(log_dir: str | Path) -> list[Path]:
    """The MCAP files in ``log_dir`` that a recorder left unfinished (no summary) and that no
    running recorder is writing, oldest name first."""
    found = []
    for path in sorted(Path(log_dir).glob("*.mcap")):
        if path.is_file() and not is_being_written(path) and not is_complete(path):
            found.append(path)
    return found
