"""The Foxglove bridge: the live scene to Foxglove's WebSocket clients, their Teleop sticks
and pose goals back onto the bus (``railstep foxglove``)."""
