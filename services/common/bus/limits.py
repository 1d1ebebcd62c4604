"""The sizes and waits every bus shares: payload cap (bytes), queue depth (samples), joins (s)."""

from services.common.zenoh_config import MAX_MESSAGE_BYTES

# The largest railstep message is a few kB (a JointState); anything past this is an attack or a
# bug, and parsing it would stall the delivery thread. Every session and the router cap the
# messages they receive at the same size (zenoh_config.MAX_MESSAGE_BYTES).
MAX_PAYLOAD_BYTES = MAX_MESSAGE_BYTES

# Samples a ``subscribe_payloads`` subscriber may hold before zenoh's receive path waits for it
# (congestion control then applies upstream): ~15 s of a whole stack's traffic at 5x.
PAYLOAD_QUEUE_SAMPLES = 1 << 16

# How long closing a latest_only/batches subscription waits for its thread to finish the
# callback in hand (s); callbacks are short, so this is only reached by a callback stuck.
PUMP_JOIN_S = 5.0
