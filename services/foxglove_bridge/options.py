"""The bridge's flags that ``railstep up`` shares, importable without the Foxglove SDK."""

from __future__ import annotations

import argparse

FOXGLOVE_PORT = 8765  # Foxglove's own default for its WebSocket connections
FOXGLOVE_HOST = "127.0.0.1"


def foxglove_port(text: str) -> int:
    """A TCP port number in 0..65535 (argparse type); what 0 means is the caller's."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port
