"""`railstep up`: the embedded default. A zenoh router on loopback and every service as its own
process connected to it (robot headless unless --gui, recorder writing into logs/); Ctrl-C
stops everything in order, leaving a complete MCAP file.

The bus is authenticated: on first start, per-service passwords are written into the state
directory (services.common.credentials); the router checks them and applies the ACL of
deploy/zenoh/router.json5, and each service reads its own from there (``--state-dir`` on its
command line, never a password). ``--insecure`` runs today's open bus, with a warning."""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
import urllib.error
import urllib.request

from schemas.dataflow import up_services
from services.common.allocator import jemalloc_environment, small_objects_environment
from services.common.cli import LOG_LEVEL_ENV, level_name, log_level
from services.common.control_link import add_control_link_argument
from services.common.credentials import ensure_credentials
from services.common.errors import ZenohConfigError
from services.common.process import configure_logging
from services.common.signal_relay import SignalRelay
from services.common.zenoh_config import (
    CREDENTIALS_FILE,
    DEFAULT_ROUTER_ENDPOINT,
    STATE_DIR_ENV,
    credentials_dir,
    state_dir,
)
from services.foxglove_bridge.options import FOXGLOVE_HOST, FOXGLOVE_PORT, foxglove_port
from services.robot.options import COMMAND_LAG_TICKS, add_command_lag_argument
from services.supervisor.supervisor import ProcessSpec, Supervisor

POLL_S = 0.05
HEALTH_POLL_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`railstep up`'s flags: router endpoint, REST port, robot speed and lag, control link, GUI,
    log dir."""
    parser.add_argument("--router", default=DEFAULT_ROUTER_ENDPOINT, help="zenoh router endpoint")
    parser.add_argument("--port", type=int, default=8000, help="REST port on 127.0.0.1")
    parser.add_argument("--speed", type=float, default=1.0, help="robot speed x real time")
    parser.add_argument("--gui", action="store_true", help="PyBullet window (needs a display)")
    parser.add_argument("--log-dir", default="logs", help="where the recorder writes MCAP files")
    parser.add_argument("--no-recorder", action="store_true")
    parser.add_argument(
        "--foxglove-port",
        type=foxglove_port,
        default=FOXGLOVE_PORT,
        help=f"Foxglove WebSocket on {FOXGLOVE_HOST} (default {FOXGLOVE_PORT}; 0 = off)",
    )
    add_command_lag_argument(parser, f"the robot's --command-lag (default {COMMAND_LAG_TICKS})")
    add_control_link_argument(parser, "passed to the robot and the pattern generator")
    parser.add_argument(
        "--state-dir",
        default=None,
        help=f"where the bus credentials are kept (default ${STATE_DIR_ENV}, else "
        "$XDG_STATE_HOME/railstep, else ~/.local/state/railstep)",
    )
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="open bus: no authentication, no ACL (development only)",
    )
    parser.add_argument(
        "--no-spares",
        action="store_true",
        help="no warm spare per service (each ~40-90 MB; a killed service then restarts "
        "from a fresh interpreter)",
    )


INSECURE_BANNER = """
################################################################################
WARNING: railstep up --insecure: the bus has NO authentication and NO access control.
Any process that reaches {router} can drive the robot (joint commands, targets) and
fake its state. For development only; drop --insecure to secure it.
################################################################################"""


def process_specs(args: argparse.Namespace) -> list[ProcessSpec]:
    """The router, then the services the dataflow contract has `railstep up` start, in its
    order (`schemas.dataflow.up_services`), each a zenoh client of the router."""
    client = ["--mode", "client", "--connect", args.router, "--no-multicast-scouting"]
    state = state_dir(args.state_dir)
    # a path, not a password: each service reads its own from there (an --insecure stack's
    # robot and pattern generator still meet in its private control-link directory)
    client += ["--state-dir", str(state), *(["--insecure"] if args.insecure else [])]
    router = [sys.executable, "-m", "services.router", "--listen", args.router]
    if not args.insecure:
        router += ["--dictionary", str(credentials_dir(state) / CREDENTIALS_FILE)]

    def service(name: str, *extra: str, stop_last: bool = False, **env: str) -> ProcessSpec:
        argv = [sys.executable, "-m", "operator_cli.cli", name, *extra, *client]
        return ProcessSpec(name, argv, stop_last, env, spare=not args.no_spares)

    # Both ends of the control link, on the same socket (by default one per router endpoint
    # in the state directory): the hot path bypasses the router.
    link = ["--control-link", args.control_link]
    robot = ["--speed", str(args.speed), "--command-lag", str(args.command_lag), *link]
    robot += ["--gui"] if args.gui else []
    wanted = {"recorder": not args.no_recorder, "foxglove": bool(args.foxglove_port)}
    started = [flow for flow in up_services() if wanted.get(flow.name, True)]
    # /health requires the services started here that a walk needs (the api's own included).
    expected = [flow.name for flow in started if flow.health]
    api = ["--host", "127.0.0.1", "--port", str(args.port), "--expect", *expected]
    bridge = ["--host", FOXGLOVE_HOST, "--port", str(args.foxglove_port)]
    specs = [ProcessSpec("router", router, stop_last=True, spare=not args.no_spares)]
    extra = {"robot": robot, "pattern-generator": link, "api": api, "foxglove": bridge}
    for flow in started:
        if flow.name == "recorder":
            allocator = jemalloc_environment(os.environ)  # see services.common.allocator
            specs.append(service(flow.name, "--log-dir", args.log_dir, stop_last=True, **allocator))
        elif flow.name == "api":
            allocator = small_objects_environment(os.environ)  # see services.common.allocator
            specs.append(service(flow.name, *extra["api"], **allocator))
        else:
            specs.append(service(flow.name, *extra.get(flow.name, [])))
    return specs


def run(args: argparse.Namespace) -> int:
    """Start the router and the services, print the banner once /health answers, stop all on
    Ctrl-C."""
    log = configure_logging("up", args)
    if args.verbose or args.quiet:  # the services inherit the environment: same verbosity
        os.environ[LOG_LEVEL_ENV] = level_name(log_level(args))
    if args.insecure:
        log.warning(INSECURE_BANNER.format(router=args.router))
    else:
        try:
            dictionary, made = ensure_credentials(state_dir(args.state_dir))
        except ZenohConfigError as error:
            log.error("%s (or pass --state-dir DIR, or --insecure)", error)
            return 2
        log.info("bus credentials %s %s", "written to" if made else "from", dictionary)
    stop = threading.Event()
    # Set from the relay's thread: Event.set in the handler can deadlock on stop.wait's lock.
    SignalRelay(lambda _signum: stop.set()).install()
    supervisor = Supervisor(process_specs(args))
    supervisor.start()
    url = f"http://127.0.0.1:{args.port}"
    announced, next_health = False, 0.0
    try:
        while not stop.wait(POLL_S):
            now = time.monotonic()
            supervisor.poll(now)
            if not announced and now >= next_health:
                next_health = now + HEALTH_POLL_S
                if healthy(url):
                    announced = True
                    print(banner(url, args), flush=True)
    finally:
        started = time.monotonic()
        supervisor.stop()
        log.info("stopped in %.2f s", time.monotonic() - started)
    return 0


def healthy(url: str) -> bool:
    """True when the api at ``url`` answers /health with 200 (every expected service alive)."""
    try:
        with urllib.request.urlopen(f"{url}/health", timeout=0.2) as response:
            return response.status == 200
    except (urllib.error.URLError, OSError):
        return False


def banner(url: str, args: argparse.Namespace) -> str:
    """The text printed once the stack is up: where the monitor, REST and logs are."""
    return f"""
railstep is up (robot at {args.speed:g}x real time{", GUI" if args.gui else ""}).
  monitor:  {url}/   (live top view in a browser: click-drag a target, keys, stop)
  REST:     {url}   (API docs: {url}/docs, state: {url}/state)
  walk:     curl -X POST {url}/target -H 'content-type: application/json' \\
                 -d '{{"x": 0.3, "y": 0.0, "theta": 1.57}}'
  keyboard: {operator_command(args)}
{foxglove_line(args)}  logs:     {args.log_dir}/ (MCAP)        Ctrl-C stops everything.
"""


def operator_command(args: argparse.Namespace) -> str:
    """How to start the keyboard operator on this stack (its defaults where they fit)."""
    words = ["railstep operator"]
    if args.router != DEFAULT_ROUTER_ENDPOINT:
        words += ["--connect", args.router]
    if args.insecure:
        words.append("--insecure")
    elif args.state_dir:
        words += ["--state-dir", args.state_dir]
    return " ".join(words)


def foxglove_line(args: argparse.Namespace) -> str:
    """The banner's Foxglove line (empty when the bridge is off)."""
    if not args.foxglove_port:
        return ""
    return (
        f"  foxglove: ws://{FOXGLOVE_HOST}:{args.foxglove_port}  (Foxglove app: open connection, "
        "Foxglove WebSocket; Teleop steers, the 3D panel's pose tool sets a goal)\n"
    )
