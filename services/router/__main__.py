"""`python -m services.router --listen tcp/127.0.0.1:7447`: the router `railstep up` starts."""

from __future__ import annotations

import signal
import sys
import threading

from services.common.cli import command_parser
from services.common.errors import BusError
from services.common.process import configure_logging
from services.common.zenoh_config import DEFAULT_ROUTER_ENDPOINT, start_router


def main(argv: list[str] | None = None) -> int:
    parser = command_parser("railstep-router", __doc__)
    parser.add_argument("--listen", default=DEFAULT_ROUTER_ENDPOINT, help="zenoh endpoint")
    args = parser.parse_args(argv)
    log = configure_logging("router", args)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        with start_router(args.listen):
            log.info("routing on %s", args.listen)
            while not stop.wait(0.1):
                pass
    except BusError as error:
        log.error("cannot start the router on %s: %s", args.listen, error)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
