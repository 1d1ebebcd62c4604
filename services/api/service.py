"""The api's process shell: ``railstep api`` / ``python -m services.api``.

Opens a ZenohBus, declares ``railstep/alive/api``, serves ``create_app`` with uvicorn and
exits 0 on SIGINT/SIGTERM. uvicorn takes the signals over while it serves (it finishes the
requests in flight, at most ``GRACEFUL_SHUTDOWN_S``), then hands them back to the
ServiceProcess handlers, which only note the stop.
"""

import argparse
import sys

from schemas import WORKSPACE_RADIUS_M, KeyExprError, check_service_name
from services.api.app import create_app
from services.api.auth import (
    MIN_RECOMMENDED_TOKEN_CHARS,
    TOKEN_ENV,
    TokenError,
    check_token_policy,
    is_loopback_host,
    load_token,
)
from services.api.server import HttpLimits, api_server
from services.api.settings import (
    DEFAULT_EXPECTED_SERVICES,
    DEFAULT_MAX_BODY_BYTES,
    SERVICE_NAME,
    ApiSettings,
)
from services.common.cli import port_number, positive_number
from services.common.errors import BusError
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments

DESCRIPTION = (
    "REST control endpoint: POST /steer (and /ws/steer), POST /target, POST /stop, GET /state, "
    "GET /plan, GET /health"
)
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
# Requests still running when a stop is asked get this long (s) before their connection is cut.
GRACEFUL_SHUTDOWN_S = 1.0


def _service(text: str) -> str:
    try:
        return check_service_name(text)
    except KeyExprError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The api's flags, zenoh's included."""
    parser.add_argument("--host", default=DEFAULT_HOST, help=f"default {DEFAULT_HOST}")
    parser.add_argument(
        "--port", type=port_number, default=DEFAULT_PORT, help=f"default {DEFAULT_PORT}"
    )
    parser.add_argument(
        "--workspace-radius",
        type=positive_number,
        default=WORKSPACE_RADIUS_M,
        metavar="M",
        help="targets farther than this from the world origin are refused (422); "
        f"default {WORKSPACE_RADIUS_M:g} m",
    )
    parser.add_argument(
        "--expect",
        nargs="*",
        type=_service,
        default=list(DEFAULT_EXPECTED_SERVICES),
        metavar="SERVICE",
        help="services /health requires alive; default: " + " ".join(DEFAULT_EXPECTED_SERVICES),
    )
    parser.add_argument(
        "--token-file",
        metavar="PATH",
        default=None,
        help=f"bearer token for POST /target and /stop (first line); else ${TOKEN_ENV}. "
        "Required when --host is not loopback",
    )
    parser.add_argument(
        "--require-token",
        action="store_true",
        help="refuse to start without a token even on loopback",
    )
    parser.add_argument(
        "--trusted-proxy",
        action="append",
        default=[],
        metavar="ADDR",
        help="a reverse proxy whose X-Forwarded-For names the client (repeatable); by "
        "default none is trusted and a client is its connection's address",
    )
    parser.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name accepted in the Host header beside localhost, 127.0.0.1 and [::1] "
        "(repeatable): the name clients reach the api by",
    )
    parser.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="a browser origin (https://ops.example) that may command the api beside its own "
        "pages (repeatable)",
    )
    add_zenoh_arguments(parser, user="api")


def allowed_hosts_of(args: argparse.Namespace) -> tuple[str, ...]:
    """The --allow-host names, and the --host address itself unless it is a wildcard."""
    names = list(getattr(args, "allow_host", []))
    if args.host not in ("0.0.0.0", "::", ""):
        names.append(args.host)
    return tuple(dict.fromkeys(names))


def settings_from_args(args: argparse.Namespace, api_token: str | None = None) -> ApiSettings:
    """ApiSettings from the flags of ``add_arguments`` (the token is passed apart: it must
    never sit in ``args``, which the process logs)."""
    return ApiSettings(
        workspace_radius_m=args.workspace_radius,
        expected_services=tuple(dict.fromkeys(args.expect)),
        max_body_bytes=DEFAULT_MAX_BODY_BYTES,
        api_token=api_token,
        allowed_hosts=allowed_hosts_of(args),
        allowed_origins=tuple(getattr(args, "allow_origin", [])),
    )


def token_from_args(args: argparse.Namespace) -> str | None:
    """The configured token; TokenError if it is required and missing, or unreadable."""
    token = load_token(getattr(args, "token_file", None))
    check_token_policy(args.host, token, getattr(args, "require_token", False))
    return token


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM; 0 then, 1 if the bus or the port cannot be opened, 2 if
    a token is required and missing (checked before anything is opened)."""
    try:
        token = token_from_args(args)
    except TokenError as error:
        print(f"railstep api: {error}", file=sys.stderr)
        return 2
    settings = settings_from_args(args, token)
    try:
        with ServiceProcess(SERVICE_NAME, args) as process:
            if not process.running:  # a signal came while the bus was opening
                return 0
            _log_auth(process, args.host, token)
            server = api_server(
                create_app(process.bus, settings),
                args.host,
                args.port,
                HttpLimits(trusted_proxies=tuple(getattr(args, "trusted_proxy", []))),
                lifespan="on",
                log_level="debug" if args.verbose else "info",
                access_log=args.verbose,  # a monitor polling /state must not flood the log
                timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
            )
            # A signal before uvicorn takes the signals over (or after it hands them back)
            # reaches the ServiceProcess handler: it must stop uvicorn too, or it serves on.
            process.on_stop(lambda: setattr(server, "should_exit", True))
            try:
                server.run()
            except SystemExit:  # how uvicorn reports a port it cannot bind
                process.log.error("cannot serve on %s:%s", args.host, args.port)
                return 1
            return 0 if server.started else 1
    except BusError as error:
        print(f"railstep api: {error}", file=sys.stderr)
        return 1


def _log_auth(process: ServiceProcess, host: str, token: str | None) -> None:
    """Say whether commands need the token (never the token itself)."""
    if token is None:
        process.log.info("commands need no token: serving on loopback %s only", host)
        return
    process.log.info("commands need the bearer token")
    if len(token) < MIN_RECOMMENDED_TOKEN_CHARS:
        process.log.warning(
            "the api token is shorter than %d characters: easy to guess",
            MIN_RECOMMENDED_TOKEN_CHARS,
        )
    if not is_loopback_host(host):
        process.log.info("serving on %s: use TLS in front of it, the token is a password", host)
