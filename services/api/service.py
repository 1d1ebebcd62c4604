"""The api's process shell: ``railstep api`` / ``python -m services.api``.

Opens a ZenohBus, declares ``railstep/alive/api``, serves ``create_app`` with uvicorn and
exits 0 on SIGINT/SIGTERM. uvicorn takes the signals over while it serves (it finishes the
requests in flight, at most ``GRACEFUL_SHUTDOWN_S``), then hands them back to the
ServiceProcess handlers, which only note the stop.
"""

import argparse
import math
import sys

import uvicorn

from schemas import KeyExprError, check_service_name
from services.api.app import create_app
from services.api.settings import (
    DEFAULT_EXPECTED_SERVICES,
    DEFAULT_MAX_BODY_BYTES,
    DEFAULT_WORKSPACE_RADIUS_M,
    SERVICE_NAME,
    ApiSettings,
)
from services.common.errors import BusError
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments

DESCRIPTION = "REST control endpoint: POST /target, POST /stop, GET /state, GET /health"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
# Requests still running when a stop is asked get this long (s) before their connection is cut.
GRACEFUL_SHUTDOWN_S = 1.0


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port


def _radius(text: str) -> float:
    try:
        radius = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of metres") from None
    if not (math.isfinite(radius) and radius > 0):
        raise argparse.ArgumentTypeError(f"workspace radius must be positive, got {text}")
    return radius


def _service(text: str) -> str:
    try:
        return check_service_name(text)
    except KeyExprError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The api's flags, zenoh's included."""
    parser.add_argument("--host", default=DEFAULT_HOST, help=f"default {DEFAULT_HOST}")
    parser.add_argument("--port", type=_port, default=DEFAULT_PORT, help=f"default {DEFAULT_PORT}")
    parser.add_argument(
        "--workspace-radius",
        type=_radius,
        default=DEFAULT_WORKSPACE_RADIUS_M,
        metavar="M",
        help="targets farther than this from the world origin are refused (422); "
        f"default {DEFAULT_WORKSPACE_RADIUS_M:g} m",
    )
    parser.add_argument(
        "--expect",
        nargs="*",
        type=_service,
        default=list(DEFAULT_EXPECTED_SERVICES),
        metavar="SERVICE",
        help="services /health requires alive; default: " + " ".join(DEFAULT_EXPECTED_SERVICES),
    )
    parser.add_argument("--verbose", action="store_true", help="debug logging")
    add_zenoh_arguments(parser)


def settings_from_args(args: argparse.Namespace) -> ApiSettings:
    """ApiSettings from the flags of ``add_arguments``."""
    return ApiSettings(
        workspace_radius_m=args.workspace_radius,
        expected_services=tuple(dict.fromkeys(args.expect)),
        max_body_bytes=DEFAULT_MAX_BODY_BYTES,
    )


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM; 0 then, 1 if the bus or the port cannot be opened."""
    settings = settings_from_args(args)
    try:
        with ServiceProcess(SERVICE_NAME, args) as process:
            if not process.running:  # a signal came while the bus was opening
                return 0
            if args.host not in LOOPBACK_HOSTS:
                process.log.warning(
                    "serving on %s without authentication: anyone who reaches it can steer "
                    "the robot",
                    args.host,
                )
            config = uvicorn.Config(
                create_app(process.bus, settings),
                host=args.host,
                port=args.port,
                lifespan="on",
                log_level="debug" if args.verbose else "info",
                access_log=args.verbose,  # a monitor polling /state must not flood the log
                timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
            )
            server = uvicorn.Server(config)
            try:
                server.run()
            except SystemExit:  # how uvicorn reports a port it cannot bind
                process.log.error("cannot serve on %s:%s", args.host, args.port)
                return 1
            return 0 if server.started else 1
    except BusError as error:
        print(f"railstep api: {error}", file=sys.stderr)
        return 1
