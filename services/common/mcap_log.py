"""Recording railstep messages to MCAP, crash-safe, and reading them back.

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
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Literal, NamedTuple

import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage
from mcap.writer import CompressionType, Writer

from schemas.errors import MessageError
from schemas.messages import SCHEMA_NAMESPACE, Message
from schemas.rates import MCAP_FLUSH_PERIOD_S
from schemas.registry import check_key_for, decode, encode, json_schema, schema_name
from services.common.closing import Closing
from services.common.errors import RecordingError
from services.common.mcap_chunk_index_spill import spill_chunk_indexes

logger = logging.getLogger("railstep.mcap")

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
LIBRARY = "railstep"
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes; the timer usually closes chunks well before

# What reading a file cut short by a crash can raise at the point where it was cut.
_TRUNCATION_ERRORS = (
    McapError,
    EOFError,
    ValueError,
    RuntimeError,
    struct.error,
    zstandard.ZstdError,
)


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


class RecordedMessage(NamedTuple):
    """One message read back from a recording."""

    key: str
    message: Message
    log_time_ns: int
    publish_time_ns: int


def _decoded(topic: str, data: bytes, log_time: int, publish_time: int) -> RecordedMessage:
    try:
        message = decode(topic, data)
    except MessageError as error:
        raise RecordingError(f"recorded message does not fit the contract: {error}") from error
    return RecordedMessage(topic, message, log_time, publish_time)


def _is_railstep(schema: Schema | None) -> bool:
    return schema is not None and schema.name.startswith(SCHEMA_NAMESPACE + ".")


def _open_recording(path: str | Path) -> IO[bytes]:
    try:
        return open(path, "rb")  # noqa: SIM115 (the callers close it)
    except OSError as error:
        raise RecordingError(f"cannot read {path}: {error}") from error


def is_being_written(path: str | Path) -> bool:
    """Whether a live McapLogWriter (in any process) holds ``path`` open for writing."""
    with _open_recording(path) as stream:
        try:
            fcntl.flock(stream.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(stream.fileno(), fcntl.LOCK_UN)
        return False


def is_complete(path: str | Path) -> bool:
    """Whether the file was finished (has its summary); False for one cut short by a crash."""
    with _open_recording(path) as stream:
        try:
            return SeekingReader(stream).get_summary() is not None
        except _TRUNCATION_ERRORS:
            return False


def iter_recording(
    path: str | Path, *, keys: Iterable[str] | None = None
) -> Iterator[RecordedMessage]:
    """Yield (key, message, log_time_ns, publish_time_ns) for each recorded message.

    A finished file is read through its index, in log-time order. A file cut short by a crash
    is read linearly, in write order, up to its last complete record. Channels whose schema is
    not a railstep one (the recorder's ``foxglove.*`` channels) are skipped.
    """
    topics = None if keys is None else list(keys)
    if is_complete(path):
        with _open_recording(path) as stream:
            for schema, channel, record in SeekingReader(stream).iter_messages(topics=topics):
                if not _is_railstep(schema):
                    continue
                yield _decoded(channel.topic, record.data, record.log_time, record.publish_time)
        return
    count = 0
    with _open_recording(path) as stream:
        records = NonSeekingReader(stream).iter_messages(topics=topics, log_time_order=False)
        try:
            for schema, channel, record in records:
                if not _is_railstep(schema):
                    continue
                yield _decoded(channel.topic, record.data, record.log_time, record.publish_time)
                count += 1
        except _TRUNCATION_ERRORS as error:
            logger.warning("%s is truncated after %d messages: %r", path, count, error)


def read_recording(path: str | Path, *, keys: Iterable[str] | None = None) -> list[RecordedMessage]:
    """All of ``iter_recording`` as a list."""
    return list(iter_recording(path, keys=keys))


# -- raw access, for the log tools and replay: any channel, payloads as recorded -------------

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RawRecord(NamedTuple):
    """One recorded message as bytes, with its channel's topic, schema name and message
    encoding; times in ns (log = receive time, publish = the sender's stamp)."""

    topic: str
    schema_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    message_encoding: str = MESSAGE_ENCODING


def check_mcap_file(path: str | Path) -> None:
    """RecordingError with one clear line unless ``path`` is a readable file starting as MCAP
    (or a start of one: a file cut before its first flush holds no message but is no error)."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
    except IsADirectoryError:
        raise RecordingError(f"{path}: is a directory, not an MCAP file") from None
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except OSError as error:
        raise RecordingError(f"cannot read {path}: {error.strerror or error}") from None
    # Shorter than the magic but a start of it: a recording cut before its first flush.
    if head != MCAP_MAGIC[: len(head)]:
        raise RecordingError(f"{path}: not an MCAP file (no MCAP magic at its start)")


def iter_raw_records(
    path: str | Path,
    *,
    topics: Iterable[str] | None = None,
    on_truncated: Callable[[int, BaseException], None] | None = None,
) -> Iterator[RawRecord]:
    """Yield every message of ``path`` (optionally only ``topics``) as a RawRecord.

    A finished file is read through its index in log-time order; a file cut short by a crash
    linearly in write order up to its last complete chunk, then ``on_truncated(count, error)``
    is called (default: a warning is logged) and the iteration ends without raising.
    """
    check_mcap_file(path)
    wanted = None if topics is None else list(topics)
    if is_complete(path):
        with _open_recording(path) as stream:
            for parts in SeekingReader(stream).iter_messages(topics=wanted):
                yield _raw_record(*parts)
        return
    count = 0
    with _open_recording(path) as stream:
        records = NonSeekingReader(stream).iter_messages(topics=wanted, log_time_order=False)
        try:
            for parts in records:
                yield _raw_record(*parts)
                count += 1
        except _TRUNCATION_ERRORS as error:
            if on_truncated is None:
                logger.warning("%s is truncated after %d messages: %r", path, count, error)
            else:
                on_truncated(count, error)


def _raw_record(schema: Schema | None, channel: Channel, record: McapMessage) -> RawRecord:
    """One message as the mcap readers yield it (schema, channel, record), as a RawRecord."""
    return RawRecord(
        channel.topic,
        schema.name if schema is not None else "",
        record.data,
        record.log_time,
        record.publish_time,
        channel.message_encoding,
    )
