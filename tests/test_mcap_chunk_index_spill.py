"""The recorder's chunk indexes live on disk, and the files it writes do not change for it."""

import io

from mcap.reader import make_reader
from mcap.writer import Writer

from schemas import JOINT_COMMAND_KEY, MILESTONE_KEY, ROBOT_STATE_KEY
from services.common.mcap_chunk_index_spill import SpilledChunkIndexes, spill_chunk_indexes
from services.common.mcap_log import McapLogWriter, read_recording
from tests.test_mcap import run

CHUNKS = 300
TOPICS = (ROBOT_STATE_KEY, JOINT_COMMAND_KEY, MILESTONE_KEY)


def write_chunks(stream: io.BytesIO, *, spill_to=None) -> Writer:
    """CHUNKS chunks of one message per topic, each closed by a flush as the timer does."""
    writer = Writer(stream)
    if spill_to is not None:
        assert spill_chunk_indexes(writer, spill_to) is not None
    writer.start(profile="", library="test")
    schema = writer.register_schema(name="s", encoding="jsonschema", data=b"{}")
    channels = [writer.register_channel(t, "json", schema) for t in TOPICS]
    for chunk in range(CHUNKS):
        for offset, channel in enumerate(channels):
            stamp = 1_000_000 * chunk + offset
            writer.add_message(channel_id=channel, log_time=stamp, publish_time=stamp, data=b"{}")
        writer.flush()
    writer.finish()
    return writer


def test_a_spilled_writer_writes_the_same_bytes_as_one_that_keeps_its_indexes(tmp_path):
    kept, spilled = io.BytesIO(), io.BytesIO()
    write_chunks(kept)
    write_chunks(spilled, spill_to=tmp_path)
    assert spilled.getvalue() == kept.getvalue()
    summary = make_reader(io.BytesIO(spilled.getvalue())).get_summary()
    assert len(summary.chunk_indexes) == CHUNKS
    assert all(len(index.message_index_offsets) == len(TOPICS) for index in summary.chunk_indexes)


def test_the_recorders_writer_keeps_no_chunk_index_in_memory(tmp_path):
    """Fails if a new mcap version moves the private list the spill replaces."""
    path = tmp_path / "run.mcap"
    written = run(120)
    with McapLogWriter(path) as writer:
        spilled = writer._writer._Writer__chunk_indices
        assert isinstance(spilled, SpilledChunkIndexes)
        for key, message, log_time in written:
            writer.write(key, message, log_time_ns=log_time)
            if log_time % 50_000_000 == 0:  # every 10 ticks, as the timer would
                writer.flush()
        assert len(spilled) > 10
    assert [(r.key, r.message) for r in read_recording(path)] == [(k, m) for k, m, _ in written]
    assert list(tmp_path.iterdir()) == [path]  # the spill file is unlinked, never left behind


def test_a_writer_that_already_has_chunks_is_left_as_it_is(tmp_path):
    writer = Writer(io.BytesIO())
    writer.start()
    channel = writer.register_channel("railstep/x", "json", 0)
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"{}")
    writer.flush()
    assert spill_chunk_indexes(writer, tmp_path) is None
    writer.finish()
