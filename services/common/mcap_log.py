"""Recording railstep messages to MCAP, crash-safe (reading them back: ``mcap_read``,
whose names this module re-exports).

One channel per key expression (topic = the key), message encoding ``json``, schema encoding
``jsonschema`` with each model's JSON Schema from ``schemas`` (schema name
``railstep.<Model>``). ``log_time`` is when the recorder got the message, ``publish_time`` the
message's own stamp ``t``; both in ns.

Why a flush timer: mcap's Writer keeps the open chunk in memory until it reaches
``chunk_size`` (1 MiB) and writes the summary only in ``finish()``, so a writer killed with
-9 leaves a file with no complete chunk: nothing readable. ``Writer.flush()`` (mcap >= 1.3)
closes the chunk in progress and writes it out; calling it every ``flush_period_s / 2``
keeps every message older than that on disk, in complete chunks a linear reader can read.
So many chunks make many chunk indexes; ``mcap_chunk_index_spill`` keeps them out of memory.
"""

import fcntl
import json
import logging
import os
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from itertools import chain
from pathlib import Path
from typing import IO, Literal, NamedTuple

import mcap.writer
import zstandard
from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex, Statistics
from mcap.writer import CompressionType, Writer

from schemas.errors import MessageError
from schemas.messages import Message
from schemas.rates import MCAP_FLUSH_PERIOD_S
from schemas.registry import check_key_for, encode, json_schema, model_for_key, schema_name
from services.common.closing import Closing
from services.common.errors import RecordingError
from services.common.mcap_chunk_index_spill import spill_chunk_indexes
from services.common.mcap_read import (
    MCAP_MAGIC,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    TRUNCATION_ERRORS,
    RawRecord,
    RecordedMessage,
    check_mcap_file,
    is_being_written,
    is_complete,
    iter_raw_records,
    iter_recording,
    read_recording,
)

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "ChunkAppender",
    "EncodedMessage",
    "LIBRARY",
    "MCAP_MAGIC",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "TRUNCATION_ERRORS",
    "Attachment",
    "Compression",
    "McapLogWriter",
    "RawRecord",
    "RecordedMessage",
    "check_mcap_file",
    "is_being_written",
    "is_complete",
    "iter_raw_records",
    "iter_recording",
    "read_recording",
    "seconds_to_ns",
]

logger = logging.getLogger("railstep.mcap")

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
LIBRARY = "railstep"
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes; the timer usually closes chunks well before


ZSTD_LEVEL = 1
"""zstd level of the chunks. mcap compresses at zstandard's default, 3; on a recording's
JSON, level 1 took 2.4x less CPU for a 5% *smaller* chunk (0.25 s of a 5x stack, 320 kB:
3.7 ms -> 1.5 ms, 129 -> 123 kB)."""


class _ZstdAtLevel:
    """The ``zstandard`` module as mcap's writer uses it (``zstandard.compress(data)``), but
    compressing at ZSTD_LEVEL. A compressor per chunk: one is not safe across threads, and
    writers in different threads close chunks at once."""

    def compress(self, data: bytes) -> bytes:
        """``data`` as one zstd frame (content size in its header, as zstandard.compress)."""
        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(data)

    def __getattr__(self, name: str) -> object:
        return getattr(zstandard, name)


if getattr(mcap.writer, "zstandard", None) is zstandard:
    mcap.writer.zstandard = _ZstdAtLevel()  # the one name mcap's writer compresses by
else:
    logger.info("this mcap's writer compresses otherwise: its own zstd level is kept")


class EncodedMessage(NamedTuple):
    """A message already encoded as JSON, to write: canonical key, its model, the JSON, log and
    publish time (ns). A plain tuple of these fields does as well (cheaper to make)."""

    key: str
    model: type[Message]
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


_NO_TIME = 1 << 64  # later than any log time (ns, uint64)
# A Message record's header: opcode, record length, channel id, sequence, log and publish time.
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS_SIZE = _MESSAGE_HEADER.size - 9  # the record length counts what follows it


class _MessageIndex(MessageIndex):
    """mcap's MessageIndex, written with one pack for all its entries (not two per entry):
    the same bytes."""

    def write(self, stream: RecordBuilder) -> None:
        """This index as an MCAP MessageIndex record on ``stream``."""
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(struct.pack(f"<{2 * len(self.records)}Q", *chain.from_iterable(self.records)))
        stream.finish_record()


class ChunkAppender:
    """Adds messages to an mcap ``Writer``'s open chunk as ``Writer.add_message`` does, byte for
    byte, at a third of its cost: one packed header per message, no record object.

    Why: at 1,000 ticks/s the recorder writes 3,000 messages a second; mcap's add_message
    builds a record dataclass and five small writes and seeks per message (~15 us).
    It reaches into mcap's private chunk builder and statistics (``Writer.__chunk_builder``,
    ``__statistics``, ``__chunk_size``, ``__maybe_finalize_chunk``), so it checks it finds them
    (``available``; else messages go through ``add_message``) and
    ``tests/test_mcap.py`` checks the files are the same as add_message writes.
    """

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._builder = getattr(writer, "_Writer__chunk_builder", None)
        self._statistics = getattr(writer, "_Writer__statistics", None)
        self._chunk_size = getattr(writer, "_Writer__chunk_size", None)
        self._maybe_finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
        self.available = (
            isinstance(self._builder, ChunkBuilder)
            and isinstance(self._statistics, Statistics)
            and isinstance(self._chunk_size, int)
            and callable(self._maybe_finalize)
            and hasattr(self._builder.record_writer, "_buffer")
        )
        if not self.available:
            logger.info("this mcap's writer is not the one known: messages go one by one")

    def add(self, messages: Iterable[tuple[int, int, int, int, bytes]]) -> None:
        """Add each (channel id, sequence, log time, publish time, data) in order."""
        if not self.available:
            for channel_id, sequence, log_time, publish_time, data in messages:
                self._writer.add_message(channel_id, log_time, data, publish_time, sequence)
            return
        builder, statistics = self._builder, self._statistics
        counts = statistics.channel_message_counts
        indices = builder.message_indices
        buffer = builder.record_writer._buffer
        pack, header_size, chunk_size = _MESSAGE_HEADER.pack, _MESSAGE_HEADER.size, self._chunk_size
        message_id, fields_size = Opcode.MESSAGE, _MESSAGE_FIELDS_SIZE
        offset = buffer.tell()
        parts: list[bytes] = []  # written to the chunk in one go
        add_part = parts.append
        indexed: dict[int, Callable] = {}  # channel id: its index's records.append
        added, first, last = 0, _NO_TIME, -1  # the open chunk's, kept here until it closes
        for channel_id, sequence, log_time, publish_time, data in messages:
            if log_time < first:
                first = log_time
            if log_time > last:
                last = log_time
            counts[channel_id] = counts.get(channel_id, 0) + 1
            index_record = indexed.get(channel_id)
            if index_record is None:
                index = indices.get(channel_id)
                if not index:
                    index = indices[channel_id] = _MessageIndex(channel_id=channel_id, records=[])
                index_record = indexed[channel_id] = index.records.append
            index_record((log_time, offset))
            size = len(data)
            add_part(pack(message_id, size + fields_size, channel_id, sequence, log_time,
                          publish_time))  # fmt: skip
            add_part(data)
            added += 1
            offset += header_size + size
            if offset > chunk_size:  # mcap's rule: a chunk past its size closes
                buffer.write(b"".join(parts))
                parts.clear()
                self._close_chunk(added, first, last)
                added, first, last = 0, _NO_TIME, -1
                indexed.clear()  # the next chunk's indexes are new
                buffer = builder.record_writer._buffer  # a new chunk: a new buffer
                offset = buffer.tell()
        if added:
            buffer.write(b"".join(parts))
            self._note(added, first, last)

    def _note(self, added: int, first: int, last: int) -> None:
        """Count ``added`` messages logged from ``first`` to ``last`` (ns) in the open chunk and
        the file's statistics, as add_message does message by message."""
        builder, statistics = self._builder, self._statistics
        if builder.num_messages == 0 or first < builder.message_start_time:
            builder.message_start_time = first
        builder.message_end_time = max(builder.message_end_time, last)
        builder.num_messages += added
        if statistics.message_count == 0 or first < statistics.message_start_time:
            statistics.message_start_time = first
        statistics.message_end_time = max(statistics.message_end_time, last)
        statistics.message_count += added

    def _close_chunk(self, added: int, first: int, last: int) -> None:
        self._note(added, first, last)
        self._maybe_finalize()


class Attachment(NamedTuple):
    """A file stored in a recording: its name, media type and bytes."""

    name: str
    media_type: str
    data: bytes


def seconds_to_ns(seconds: float) -> int:
    """A stamp in seconds as integer nanoseconds."""
    return round(seconds * 1e9)


class McapLogWriter(Closing):
    """Writes railstep messages to an MCAP file; thread-safe; close() finishes the file.

    Every message is on disk (in the OS, not fsynced unless ``fsync``) within
    ``flush_period_s`` of being written. While it is open the writer holds an exclusive
    ``flock`` on the file, so readers can tell a file being recorded from one a crash cut short
    (``is_being_written``); the kernel drops the lock when the process dies, even by kill -9.
    ``metadata`` maps record names to string maps (MCAP metadata records); ``attachments`` are
    stored once at the start.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: Compression = "zstd",
        flush_period_s: float = MCAP_FLUSH_PERIOD_S,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        attachments: Sequence[Attachment] = (),
        fsync: bool = False,
    ) -> None:
        if compression not in _COMPRESSION:
            raise RecordingError(f"compression {compression!r}: use one of {list(_COMPRESSION)}")
        if not flush_period_s > 0:
            raise RecordingError(f"flush period must be positive, got {flush_period_s}")
        self.path = Path(path)
        self._fsync = fsync
        self._lock = threading.Lock()
        try:
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as error:
            raise RecordingError(f"cannot create {self.path}: {error}") from error
        fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # a new file: never held
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._chunk_indexes = spill_chunk_indexes(self._writer, self.path.parent)
        self._appender = ChunkAppender(self._writer)
        self._checked: set[tuple[str, type[Message]]] = set()  # (key, model) pairs that match
        self._writer.start(profile="", library=LIBRARY)
        for name, values in (metadata or {}).items():
            self._writer.add_metadata(name, dict(values))
        created_ns = time.time_ns()
        for attachment in attachments:
            self._writer.add_attachment(
                created_ns, created_ns, attachment.name, attachment.media_type, attachment.data
            )
        self._schema_ids: dict[type[Message], int] = {}
        self._channel_ids: dict[str, int] = {}
        self._foreign_schema_ids: dict[str, int] = {}
        self._written = 0
        self._flushed = 0
        self._closed = False
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_periodically,
            args=(flush_period_s / 2,),
            name=f"mcap-flush-{self.path.name}",
            daemon=True,  # never holds up interpreter exit; close() stops it cleanly
        )
        self._flusher.start()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._written

    @property
    def flushed_message_count(self) -> int:
        """Messages known to be in complete chunks on disk."""
        return self._flushed

    def write(self, key: str, message: Message, *, log_time_ns: int | None = None) -> None:
        """Record ``message`` received on ``key`` at ``log_time_ns`` (default: now, wall)."""
        check_key_for(key, message)
        payload = encode(message)
        log_time = time.time_ns() if log_time_ns is None else log_time_ns
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: writer is closed")
            channel_id = self._channel_for(key, type(message))
            self._writer.add_message(
                channel_id=channel_id,
                log_time=log_time,
                publish_time=seconds_to_ns(message.t),
                data=payload,
                sequence=self._written,
            )
            self._written += 1

    def write_many(self, items: Iterable[tuple[str, Message, int]]) -> None:
        """Record each (key, message, log time in ns) in order, under one lock: a block's
        ticks. Each (key, model) pair is checked once, each message encoded outside the lock."""
        checked: set[tuple[str, type[Message]]] = set()
        encoded = []
        for key, message, log_time in items:
            if (key, type(message)) not in checked:
                check_key_for(key, message)
                checked.add((key, type(message)))
            encoded.append((key, type(message), encode(message), log_time, message.t))
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: writer is closed")
            for key, model, payload, log_time, t in encoded:
                self._writer.add_message(
                    channel_id=self._channel_for(key, model),
                    log_time=log_time,
                    publish_time=seconds_to_ns(t),
                    data=payload,
                    sequence=self._written,
                )
                self._written += 1

    def write_encoded(self, messages: Iterable[EncodedMessage]) -> None:
        """Record each message already encoded (a block's ticks), in order, under one lock.

        The caller vouches that each payload is the JSON of a valid ``model`` message (e.g. a
        slice of a validated block, ``services.recorder.block_json``); each (key, model) pair
        is checked once a file."""
        messages = list(messages)
        for key, model, *_ in messages:
            if (key, model) not in self._checked:
                if model_for_key(key) is not model:
                    raise MessageError(
                        f"{key}: expects {model_for_key(key).__name__}, got {model.__name__}"
                    )
                self._checked.add((key, model))
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: writer is closed")
            first = self._written
            # channels first: registering one writes into the open chunk
            ids, channel_for = self._channel_ids, self._channel_for
            channels = [ids.get(key) or channel_for(key, model) for key, model, *_ in messages]
            self._appender.add(
                (channel, first + k, log_time, publish_time, payload)
                for k, (channel, (_, _, payload, log_time, publish_time)) in enumerate(
                    zip(channels, messages, strict=True)
                )
            )
            self._written += len(messages)

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the OS so far (complete chunks; the open chunk is in memory)."""
        with self._lock:
            return self.path.stat().st_size if self._closed else self._file.tell()

    def write_json(
        self,
        topic: str,
        schema_name: str,
        schema: Mapping[str, object],
        payload: bytes,
        *,
        log_time_ns: int,
        publish_time_ns: int,
    ) -> None:
        """Record a JSON ``payload`` on ``topic`` under a schema of its own (jsonschema).

        For channels that are not railstep messages, e.g. Foxglove's ``foxglove.SceneUpdate``:
        the schema is registered once per name, the payload written as given (not validated).
        """
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: writer is closed")
            channel_id = self._channel_ids.get(topic)
            if channel_id is None:
                schema_id = self._foreign_schema_ids.get(schema_name)
                if schema_id is None:
                    schema_id = self._writer.register_schema(
                        name=schema_name,
                        encoding=SCHEMA_ENCODING,
                        data=json.dumps(schema, separators=(",", ":")).encode(),
                    )
                    self._foreign_schema_ids[schema_name] = schema_id
                channel_id = self._writer.register_channel(
                    topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
                )
                self._channel_ids[topic] = channel_id
            self._writer.add_message(
                channel_id=channel_id,
                log_time=log_time_ns,
                publish_time=publish_time_ns,
                data=payload,
                sequence=self._written,
            )
            self._written += 1

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS now."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def close(self) -> None:
        """Stop the flush timer and finish the file (summary, index, footer). Idempotent."""
        self._stop.set()
        if self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            except OSError as error:
                raise RecordingError(f"cannot finish {self.path}: {error}") from error
            finally:
                self._file.close()
                if self._chunk_indexes is not None:
                    self._chunk_indexes.close()
            self._flushed = self._written

    def _channel_for(self, key: str, model: type[Message]) -> int:
        channel_id = self._channel_ids.get(key)
        if channel_id is None:
            schema_id = self._schema_ids.get(model)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=schema_name(model),
                    encoding=SCHEMA_ENCODING,
                    data=json.dumps(json_schema(model), separators=(",", ":")).encode(),
                )
                self._schema_ids[model] = schema_id
            channel_id = self._writer.register_channel(
                topic=key, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
            )
            self._channel_ids[key] = channel_id
        return channel_id

    def _flush_locked(self) -> None:
        if self._flushed == self._written:
            return
        try:
            self._writer.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        except OSError as error:
            raise RecordingError(f"cannot flush {self.path}: {error}") from error
        self._flushed = self._written

    def _flush_periodically(self, interval_s: float) -> None:
        while not self._stop.wait(interval_s):
            try:
                self.flush()
            except RecordingError:
                logger.exception("periodic flush failed; stopping the flush timer")
                return
