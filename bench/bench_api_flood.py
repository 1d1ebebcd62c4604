"""The api's memory after a connection flood past its file limit, by kind of flood and by
Python's small-object allocator, side by side in one run (the load average printed with it).

Each case starts a ``railstep api``, floods it with two processes of ``--connections`` each
(21,000 by default, over the api's 20,000 open files) and prints its RSS before, at the peak
and 8 s after, and /stop's answer times (``tests.test_security_flood.flood_api``). Kinds:
half-open + slowloris (an unfinished request line: the doorway holds both as bare sockets)
and a slow body (a complete head, then one byte of a 20-byte body: an HTTP protocol and a
request each). Allocators: pymalloc (Python's default) and ``PYTHONMALLOC=malloc`` (every
object from the C allocator, whose free pages ``malloc_trim`` hands back).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from tests.test_security_flood import FLOODS, flood_api

SLOW_BODY = (
    "POST /target HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
    "Content-Length: 20\r\n\r\n{"
)
KINDS = {"half-open + slowloris": FLOODS, "slow body": (SLOW_BODY, SLOW_BODY)}
ALLOCATORS = {"pymalloc": {}, "PYTHONMALLOC=malloc": {"PYTHONMALLOC": "malloc"}}


def main(argv: list[str] | None = None) -> None:
    """Flood an api once per kind and allocator; print a line of figures for each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connections", type=int, default=10_500, help="per flooding process")
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}; 2 x {args.connections} connections each")
    with tempfile.TemporaryDirectory() as tmp:
        for kind, floods in KINDS.items():
            for allocator, env in ALLOCATORS.items():
                flood = flood_api(Path(tmp) / "api.log", args.connections, floods, env=env)
                print(f"  {kind:22} {allocator:20} {flood.summary()}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
