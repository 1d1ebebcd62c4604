"""``railstep log recover``: rewrite a file cut short by a crash into a valid, indexed one.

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
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from operator_cli.log_tools.reading import LogToolError
from services.common.mcap_log import check_mcap_file

_CUT_SHORT = (McapError, EOFError, ValueError, RuntimeError, struct.error, zstandard.ZstdError)


@dataclass(frozen=True)
class RecoverResult:
    messages: int
    channels: int
    schemas: int
    complete_input: bool  # the input reached its footer (nothing was cut)
    stopped_by: str | None  # why reading stopped early, for a cut file


def recover(source: str | Path, destination: str | Path) -> RecoverResult:
    """Copy everything readable of ``source`` into a finished MCAP file at ``destination``."""
    source, destination = Path(source), Path(destination)
    check_mcap_file(source)
    if destination.resolve() == source.resolve():
        raise LogToolError(f"{destination}: the output must not be the input file")
    partial = destination.with_name(destination.name + ".partial")
    try:
        out = open(partial, "wb")  # noqa: SIM115 - closed below, renamed on success
    except OSError as error:
        raise LogToolError(f"cannot write {destination}: {error.strerror or error}") from None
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
                        raise LogToolError(f"{source}: no MCAP header")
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
