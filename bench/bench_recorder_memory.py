"""Memory a recording holds for its chunk indexes: mcap's own list against our spill file.

The recorder closes a chunk every 0.25 s (the flush timer), so a chunk index a second is 4.
Each chunk here holds one message on each of 8 channels, as most chunks of a stack
recording do (robot and joint states, joint commands, Foxglove's robot, scene and tf
channels, ...). Both writers run in one process, one after the other; tracemalloc counts
what each still holds after CHUNKS chunks.
"""

from __future__ import annotations

import tempfile
import tracemalloc

from mcap.writer import Writer

from services.common.mcap_chunk_index_spill import spill_chunk_indexes

CHUNKS = 4000
CHANNELS = 8
CHUNKS_PER_S = 4
MIB = 1024 * 1024


def held_bytes_per_chunk(spill: bool) -> float:
    with tempfile.TemporaryDirectory() as directory, open(f"{directory}/b.mcap", "wb") as out:
        writer = Writer(out)
        if spill:
            spill_chunk_indexes(writer, directory)
        writer.start(profile="", library="bench")
        schema = writer.register_schema(name="s", encoding="jsonschema", data=b"{}")
        channels = [
            writer.register_channel(f"railstep/{c}", "json", schema) for c in range(CHANNELS)
        ]
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        for chunk in range(CHUNKS):
            for channel in channels:
                stamp = chunk * 250_000_000 + channel
                writer.add_message(
                    channel_id=channel, log_time=stamp, publish_time=stamp, data=b"{}"
                )
            writer.flush()
        held = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        writer.finish()
    return held / CHUNKS


def main() -> None:
    kept = held_bytes_per_chunk(spill=False)
    spilled = held_bytes_per_chunk(spill=True)
    hour = 3600 * CHUNKS_PER_S
    print(f"{CHUNKS} chunks of {CHANNELS} channels, one flush each")
    print(f"  mcap's list   {kept:7.0f} B/chunk  = {kept * hour / MIB:5.1f} MiB per hour")
    print(f"  spilled       {spilled:7.0f} B/chunk  = {spilled * hour / MIB:5.1f} MiB per hour")
    print(f"  the spill holds {100 * spilled / kept:.1f}% of what mcap's list holds")


if __name__ == "__main__":
    main()
