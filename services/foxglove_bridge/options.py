"""The bridge's flags that ``railstep up`` shares, importable without the Foxglove SDK."""

from __future__ import annotations

from services.common.cli import port_number

FOXGLOVE_PORT = 8765  # Foxglove's own default for its WebSocket connections
FOXGLOVE_HOST = "127.0.0.1"
foxglove_port = port_number  # argparse type of --foxglove-port / --port
