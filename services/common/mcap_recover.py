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
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from services.common.errors import RecordingError
from services.common.mcap_read import (
    TRUNCATION_ERRORS,
    check_mcap_file,
    is_being_written,
    is_complete,
)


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
    copier = _Copier(out, source)
    stopped_by = None
    try:
        with open(source, "rb") as stream:
            reader = StreamReader(stream, validate_crcs=True)
            try:
                for record in reader.records:
                    if copier.copy(record):
                        break  # the summary that follows is rebuilt by the writer
            except TRUNCATION_ERRORS as error:
                stopped_by = f"{type(error).__name__}: {error}".rstrip(": ")
        copier.finish()
        out.close()
        os.replace(partial, destination)
    except BaseException:
        out.close()
        partial.unlink(missing_ok=True)
        raise
    return RecoverResult(
        copier.messages,
        len(copier.channel_ids),
        len(copier.schema_ids),
        copier.reached_end,
        stopped_by,
    )


class _Copier:
    """Writes the records of ``source``, read in file order, to a new MCAP file on ``out``,
    renumbering schemas and channels; messages whose channel was lost are left out."""

    def __init__(self, out: BinaryIO, source: Path) -> None:
        self._out, self._source = out, source
        self.writer: Writer | None = None
        self.schema_ids: dict[int, int] = {}  # source id -> written id
        self.channel_ids: dict[int, int] = {}
        self.messages = 0
        self.reached_end = False

    def copy(self, record: object) -> bool:
        """Copy one record; True at the end of the data section (nothing more to copy)."""
        if isinstance(record, Header):
            self.writer = Writer(self._out, compression=CompressionType.ZSTD)
            self.writer.start(profile=record.profile, library=record.library)
            return False
        writer = self.writer
        if writer is None:
            raise RecordingError(f"{self._source}: no MCAP header")
        if isinstance(record, Schema):
            if record.id not in self.schema_ids:
                self.schema_ids[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
        elif isinstance(record, Channel):
            if record.id not in self.channel_ids:
                self.channel_ids[record.id] = writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    self.schema_ids.get(record.schema_id, 0),
                    dict(record.metadata),
                )
        elif isinstance(record, Message):
            self._copy_message(writer, record)
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
        elif isinstance(record, DataEnd | Footer):
            self.reached_end = True
            return True
        return False

    def _copy_message(self, writer: Writer, record: Message) -> None:
        channel = self.channel_ids.get(record.channel_id)
        if channel is None:
            return  # its channel record was lost with the cut
        writer.add_message(
            channel, record.log_time, record.data, record.publish_time, record.sequence
        )
        self.messages += 1

    def finish(self) -> None:
        """Write the summary and footer (a file with no header read becomes an empty MCAP)."""
        if self.writer is None:
            self.writer = Writer(self._out, compression=CompressionType.ZSTD)
            self.writer.start()
        self.writer.finish()


def _verified_message_count(path: Path) -> int:
    """The message count of a finished file's summary; RecordingError if it has none."""
    with open(path, "rb") as stream:
        try:
            summary = SeekingReader(stream, validate_crcs=True).get_summary()
        except TRUNCATION_ERRORS as error:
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
