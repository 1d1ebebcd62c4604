"""Keeping an MCAP writer's chunk indexes on disk instead of in memory.

Why: mcap's Writer appends one ``ChunkIndex`` per chunk to a private list and writes them all
into the summary at ``finish()``. Our flush timer closes a chunk every 0.25 s for crash safety,
and each index holds one offset per channel in the chunk (0.9 KB of Python objects for a chunk
of 8 channels), so an hour-long recording grows the recorder by some 12 MiB
(``bench/bench_recorder_memory.py``). Spilled to an unlinked temporary file next to the
recording, each index costs under 200 bytes of disk and no memory; the summary written at the
end is byte for byte the same.

The list is private to mcap (``Writer.__chunk_indices``, used only by ``append`` when a chunk
closes and by one loop in ``finish``), so ``spill_chunk_indexes`` checks that it finds it and
says so when it does not; ``tests/test_mcap_chunk_index_spill.py`` fails if a new mcap
version moves it.
"""

import logging
import struct
import tempfile
from collections.abc import Iterator
from importlib.metadata import version
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex
from mcap.writer import Writer

logger = logging.getLogger("railstep.mcap")

_PRIVATE_LIST = "_Writer__chunk_indices"
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length: every MCAP record starts so


class SpilledChunkIndexes:
    """An append-only list of ChunkIndex records kept in an unlinked temporary file."""

    def __init__(self, directory: str | Path) -> None:
        # In the recording's directory, not /tmp: /tmp may be a RAM-backed tmpfs.
        self._file = tempfile.TemporaryFile(  # noqa: SIM115 (closed in close())
            dir=directory, prefix=".railstep-chunk-index-"
        )
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        """Write ``index`` to the end of the file as an MCAP ChunkIndex record."""
        builder = RecordBuilder()
        index.write(builder)
        self._file.write(builder.end())
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[ChunkIndex]:
        self._file.flush()
        self._file.seek(0)
        try:
            for _ in range(self._count):
                opcode, length = _RECORD_HEADER.unpack(self._file.read(_RECORD_HEADER.size))
                if opcode != Opcode.CHUNK_INDEX:
                    raise ValueError(f"spilled chunk index file corrupt: opcode {opcode:#x}")
                yield ChunkIndex.read(ReadDataStream(BytesIO(self._file.read(length))))
        finally:
            self._file.seek(0, 2)

    def close(self) -> None:
        """Close (and so delete) the temporary file."""
        self._file.close()


def spill_chunk_indexes(writer: Writer, directory: str | Path) -> SpilledChunkIndexes | None:
    """Make ``writer`` keep its chunk indexes in a file in ``directory``; call before any
    message. None (the writer left as it is, indexes in memory) if this mcap version keeps
    them elsewhere."""
    current = getattr(writer, _PRIVATE_LIST, None)
    if not isinstance(current, list):
        logger.warning(
            "mcap %s keeps its chunk indexes elsewhere: they stay in memory", version("mcap")
        )
        return None
    if current:
        logger.warning("the writer has written chunks already: their indexes stay in memory")
        return None
    spilled = SpilledChunkIndexes(directory)
    setattr(writer, _PRIVATE_LIST, spilled)
    return spilled
