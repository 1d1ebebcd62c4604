"""Reading railstep's MCAP recordings back, finished or cut short by a crash, and what such a
file holds: message encoding ``json``, schema encoding ``jsonschema``, times in ns.

``iter_recording`` decodes the railstep channels against the contract; ``iter_raw_records``
hands over any channel's payloads as recorded (log tools, replay). A finished file is read
through its index in log-time order, a cut one linearly up to its last complete chunk.
"""

import fcntl
import logging
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, NamedTuple

import zstandard
from mcap.exceptions import McapError
from mcap.reader import FOOTER_SIZE, NonSeekingReader, SeekingReader
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage

from schemas.errors import MessageError
from schemas.messages import SCHEMA_NAMESPACE, Message
from schemas.registry import decode
from services.common.errors import RecordingError

logger = logging.getLogger("railstep.mcap")

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
MCAP_MAGIC = b"\x89MCAP0\r\n"

# What reading a file cut short by a crash can raise at the point where it was cut.
TRUNCATION_ERRORS = (
    McapError,
    EOFError,
    ValueError,
    RuntimeError,
    struct.error,
    zstandard.ZstdError,
)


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
    """Whether the file was finished (has its summary); False for one cut short by a crash.

    A finished file ends with the MCAP magic, right after its footer. The last bytes of a cut
    one can parse as a footer by chance, its summary offset anywhere (seeking there failed
    with EINVAL), so the magic is checked first and a summary that cannot be read is none.
    """
    with _open_recording(path) as stream:
        size = os.fstat(stream.fileno()).st_size
        if size < 2 * len(MCAP_MAGIC) + FOOTER_SIZE:
            return False
        stream.seek(size - len(MCAP_MAGIC))
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            return False
        stream.seek(0)
        try:
            return SeekingReader(stream).get_summary() is not None
        except (*TRUNCATION_ERRORS, OSError):
            return False


def iter_recording(
    path: str | Path, *, keys: Iterable[str] | None = None
) -> Iterator[RecordedMessage]:
    """Yield (key, message, log_time_ns, publish_time_ns) for each recorded message.

    A finished file is read through its index, in log-time order. A file cut short by a crash
    is read linearly, in write order, up to its last complete record (a warning is logged).
    Channels whose schema is not a railstep one (the recorder's ``foxglove.*`` channels) are
    skipped.
    """
    count = 0

    def truncated(_records: int, error: BaseException) -> None:
        logger.warning("%s is truncated after %d messages: %r", path, count, error)

    for raw in iter_raw_records(path, topics=keys, on_truncated=truncated):
        if raw.schema_name.startswith(SCHEMA_NAMESPACE + "."):
            yield _decoded(raw.topic, raw.data, raw.log_time_ns, raw.publish_time_ns)
            count += 1


def read_recording(path: str | Path, *, keys: Iterable[str] | None = None) -> list[RecordedMessage]:
    """All of ``iter_recording`` as a list."""
    return list(iter_recording(path, keys=keys))


# -- raw access, for the log tools and replay: any channel, payloads as recorded -------------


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
        except TRUNCATION_ERRORS as error:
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
