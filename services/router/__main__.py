"""`python -m services.router --listen tcp/127.0.0.1:7447 --dictionary FILE`: the router
`railstep up` starts. With ``--dictionary`` (its ``user:password`` file) every client must
authenticate and the access-control list of deploy/zenoh/router.json5 applies; without it the
bus is open to anyone who reaches the endpoint, and the router says so at start."""

from __future__ import annotations

import logging
import os
import sys
import threading
from pathlib import Path

from services.common.cli import command_parser
from services.common.errors import BusError, ZenohConfigError
from services.common.process import configure_logging
from services.common.signal_relay import SignalRelay
from services.common.zenoh_config import (
    DEFAULT_ROUTER_ENDPOINT,
    ROUTER_CONFIG,
    close_session,
    start_router,
)
from services.supervisor.spare import wait_if_spare

CLOSE_PATIENCE_S = 5.0  # wall s the router's zenoh session may take to close once stopped


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv``, route on the listen endpoint until SIGINT/SIGTERM; exit status (1 if it
    cannot listen)."""
    parser = command_parser("railstep-router", __doc__)
    parser.add_argument("--listen", default=DEFAULT_ROUTER_ENDPOINT, help="zenoh endpoint")
    parser.add_argument(
        "--dictionary",
        type=Path,
        default=None,
        help="user:password file: authentication and the ACL on (default: an open bus)",
    )
    args = parser.parse_args(argv)
    if not wait_if_spare("router"):  # `railstep up`'s warm spare of the router, no longer needed
        return 0
    log = configure_logging("router", args)
    stop = threading.Event()
    SignalRelay(lambda _signum: stop.set()).install()  # not stop.set in the handler: it hung
    if args.dictionary is not None and not args.dictionary.is_file():
        log.error("no credentials dictionary at %s", args.dictionary)
        return 2
    try:
        session = start_router(args.listen, dictionary=args.dictionary)
    except ZenohConfigError as error:
        log.error("cannot configure the router: %s", error)
        return 2
    except BusError as error:
        log.error("cannot start the router on %s: %s", args.listen, error)
        return 1
    try:
        log.info("routing on %s", args.listen)
        if args.dictionary is None:
            log.warning("OPEN BUS: no authentication, no ACL (--dictionary FILE secures it)")
        else:
            log.info("authentication and the ACL of %s on", ROUTER_CONFIG)
        while not stop.wait(0.1):
            pass
    finally:
        if not close_session(session, CLOSE_PATIENCE_S):
            # Asked to stop, it stops: the sockets go with the process.
            log.error("the zenoh session did not close within %g s: exiting without it",
                      CLOSE_PATIENCE_S)  # fmt: skip
            logging.shutdown()
            os._exit(0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
