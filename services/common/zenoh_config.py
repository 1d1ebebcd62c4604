"""Building a zenoh 1.x ``Config`` from command-line flags or ``ZENOH_CONFIG``, and finding
the bus credentials ``railstep up`` made.

A service's defaults (no ``ZENOH_CONFIG``, no flags): a client of ``tcp/127.0.0.1:7447`` (the
router of ``railstep up``) with scouting off, so it neither listens nor is found, and with
its user's password from the state directory (``--state-dir``, else ``$RAILSTEP_STATE_DIR``,
else ``$XDG_STATE_HOME/railstep``, else ``~/.local/state/railstep``) when ``railstep up`` has
written one there; ``--insecure`` connects without. Every session sends and receives at most
``MAX_MESSAGE_BYTES`` per message.

Config keys used (zenoh 1.x, checked against zenoh 1.10 with ``Config.get_json``):
``mode``, ``connect/endpoints``, ``listen/endpoints``, ``scouting/multicast/enabled``,
``connect/timeout_ms`` (-1 = wait forever: a client's ``zenoh.open`` blocks until its router
answers instead of failing), ``connect/exit_on_failure`` and ``connect/retry``
(``period_init_ms``, ``period_max_ms``, ``period_increase_factor``),
``low_pass_filter`` (size_limit), ``transport/auth/usrpwd/{user,password}`` (a client)
and ``transport/auth/usrpwd/dictionary_file`` (the router).
"""

import argparse
import faulthandler
import json
import logging
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from services.common.errors import BusError, OpenCancelled, ZenohConfigError

MODES = ("peer", "client", "router")
DEFAULT_MODE = "peer"
ZENOH_CONFIG_ENV = "ZENOH_CONFIG"

# Forever: a process started before its router waits for it instead of dying.
CONNECT_TIMEOUT_MS = -1
# First retry after 100 ms, backing off to 1 s: a router that comes up is found within ~1 s.
CONNECT_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
# zenoh drops a DROP-policy sample after 1 ms with 2 batches queued: a busy 2-core machine lost
# a few 200 Hz samples in 500. A deeper queue and 20 ms of patience lost none (the recorder's
# tests); `--cfg` or $ZENOH_CONFIG still override these.
TX_QUEUE_DEFAULTS = {
    "transport/link/tx/queue/size/data": 16,
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 20_000,  # us
}
# Where `railstep up` runs its router, and where clients look for it by default.
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
# The largest message any session (and the router) passes: railstep's largest is a few KiB
# (a log line with a traceback); a larger one is dropped by zenoh's low-pass filter, on the way
# in and out, before anyone parses it, the link staying up. (transport/link/rx/
# max_message_size did not drop them on zenoh 1.10: five 2 MiB puts of five went through a
# router set to 100 kB.) bus.MAX_PAYLOAD_BYTES is the same limit.
MAX_MESSAGE_BYTES = 1 << 20
SIZE_FILTER = [
    {
        "id": "max-message-size",
        "flows": ["ingress", "egress"],
        "messages": ["put", "delete", "query", "reply"],
        "key_exprs": ["**"],
        "size_limit": MAX_MESSAGE_BYTES,
    }
]
# The state directory: where `railstep up` keeps the bus credentials (outside the repo).
STATE_DIR_ENV = "RAILSTEP_STATE_DIR"
# Inside it: the router's dictionary ("user:password" lines) and one client config per user.
CREDENTIALS_SUBDIR = "zenoh"
CREDENTIALS_FILE = "credentials.txt"
# The deployment files: the router's access-control list, the client templates.
DEPLOY_ZENOH_DIR = Path(__file__).resolve().parents[2] / "deploy" / "zenoh"
ROUTER_CONFIG = DEPLOY_ZENOH_DIR / "router.json5"
# How often a blocked open looks up for a Ctrl-C; costs nothing measurable.
_OPEN_POLL_S = 0.05
# A client still not connected after this long (s) says why it may be waiting, once.
OPEN_PATIENCE_S = 5.0

logger = logging.getLogger("railstep.bus")


def add_zenoh_arguments(parser: argparse.ArgumentParser, user: str | None = None) -> None:
    """Add the zenoh flags every railstep service accepts to ``parser``; ``user`` is the bus
    user whose credentials the service presents (its name in deploy/zenoh/router.json5)."""
    group = parser.add_argument_group(
        "zenoh", f"applied on top of the file named by ${ZENOH_CONFIG_ENV}, if set"
    )
    group.add_argument(
        "--mode", choices=MODES, default=None, help="default client (of --connect's router)"
    )
    group.add_argument(
        "--connect",
        metavar="ENDPOINT",
        nargs="+",
        action="extend",
        default=None,
        help=f"default {DEFAULT_ROUTER_ENDPOINT} for a client",
    )
    group.add_argument("--listen", metavar="ENDPOINT", nargs="+", action="extend", default=None)
    scouting = group.add_mutually_exclusive_group()
    scouting.add_argument(
        "--multicast-scouting", action="store_true", help="find peers by multicast (default off)"
    )
    scouting.add_argument(
        "--no-multicast-scouting", action="store_true", help="the default, kept for old scripts"
    )
    group.add_argument(
        "--state-dir",
        default=None,
        help=f"where railstep up keeps the bus credentials (default ${STATE_DIR_ENV}, "
        "else $XDG_STATE_HOME/railstep, else ~/.local/state/railstep)",
    )
    group.add_argument(
        "--insecure",
        action="store_true",
        help="connect without credentials (to a router started with railstep up --insecure)",
    )
    parser.set_defaults(zenoh_user=user)
    group.add_argument(
        "--cfg",
        metavar="KEY:JSON5VALUE",
        action="append",
        default=None,
        help="any zenoh config key, e.g. --cfg 'transport/shared_memory/enabled:false'",
    )


def _insert(config: zenoh.Config, key: str, value: Any) -> None:
    _insert_json5(config, key, json.dumps(value))


def _insert_json5(config: zenoh.Config, key: str, json5_value: str) -> None:
    try:
        config.insert_json5(key, json5_value)
    except zenoh.ZError as error:
        raise ZenohConfigError(f"zenoh config {key}={json5_value}: {error}") from error


def parse_cfg_flag(flag: str) -> tuple[str, str]:
    """Split ``KEY:JSON5VALUE`` at its first colon (keys never contain one)."""
    key, separator, value = flag.partition(":")
    if not separator or not key or not value:
        raise ZenohConfigError(f"--cfg {flag!r}: expected KEY:JSON5VALUE")
    return key, value


def build_zenoh_config(
    *,
    mode: str | None = None,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    multicast_scouting: bool = True,
    cfg: Sequence[str] = (),
    base: zenoh.Config | None = None,
) -> zenoh.Config:
    """A zenoh Config from explicit settings, applied on top of ``base`` (default: zenoh's)."""
    config = base if base is not None else zenoh.Config()
    if mode is not None:
        if mode not in MODES:
            raise ZenohConfigError(f"zenoh mode {mode!r}: expected one of {MODES}")
        _insert(config, "mode", mode)
    elif base is None:
        _insert(config, "mode", DEFAULT_MODE)
    if base is None:
        for key, value in TX_QUEUE_DEFAULTS.items():
            _insert(config, key, value)
    if connect:
        _insert(config, "connect/endpoints", list(connect))
        _insert(config, "connect/timeout_ms", CONNECT_TIMEOUT_MS)
        _insert(config, "connect/exit_on_failure", False)
        _insert(config, "connect/retry", CONNECT_RETRY)
    if listen:
        _insert(config, "listen/endpoints", list(listen))
    if not multicast_scouting:
        _insert(config, "scouting/multicast/enabled", False)
    _insert(config, "low_pass_filter", SIZE_FILTER)
    for flag in cfg:
        _insert_json5(config, *parse_cfg_flag(flag))
    return config


def zenoh_config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """The Config for parsed flags: ``$ZENOH_CONFIG``'s file if set, flags given on top.

    Without that file: a client of ``DEFAULT_ROUTER_ENDPOINT`` unless told otherwise,
    multicast scouting off unless ``--multicast-scouting``, and the credentials of
    ``args.zenoh_user`` from the state directory unless ``--insecure``."""
    mode = getattr(args, "mode", None)
    connect = getattr(args, "connect", None) or ()
    listen = getattr(args, "listen", None) or ()
    cfg = getattr(args, "cfg", None) or ()
    if os.environ.get(ZENOH_CONFIG_ENV):
        try:
            base = zenoh.Config.from_env()
        except zenoh.ZError as error:
            path = os.environ[ZENOH_CONFIG_ENV]
            raise ZenohConfigError(f"${ZENOH_CONFIG_ENV}={path}: {error}") from error
        # the file decides; flags only add to it
        multicast = not getattr(args, "no_multicast_scouting", False)
        return build_zenoh_config(
            mode=mode, connect=connect, listen=listen, multicast_scouting=multicast, cfg=cfg,
            base=base,
        )  # fmt: skip
    mode = mode or "client"
    if mode == "client" and not connect:
        connect = (DEFAULT_ROUTER_ENDPOINT,)
    config = build_zenoh_config(
        mode=mode,
        connect=connect,
        listen=listen,
        multicast_scouting=getattr(args, "multicast_scouting", False),
        cfg=(),
    )
    user = getattr(args, "zenoh_user", None)
    if user is not None and mode != "router" and not getattr(args, "insecure", False):
        with_credentials(config, user, state_dir(getattr(args, "state_dir", None)))
    for flag in cfg:  # last: a --cfg overrides everything, credentials included
        _insert_json5(config, *parse_cfg_flag(flag))
    return config


def state_dir(
    explicit: str | os.PathLike | None = None, env: Mapping[str, str] = os.environ
) -> Path:
    """The railstep state directory: ``explicit``, else ``$RAILSTEP_STATE_DIR``, else
    ``$XDG_STATE_HOME/railstep``, else ``~/.local/state/railstep``."""
    if explicit:
        return Path(explicit).expanduser()
    if env.get(STATE_DIR_ENV):
        return Path(env[STATE_DIR_ENV]).expanduser()
    if env.get("XDG_STATE_HOME"):
        return Path(env["XDG_STATE_HOME"]).expanduser() / "railstep"
    return Path.home() / ".local" / "state" / "railstep"


def credentials_dir(state: Path) -> Path:
    """Where the bus credentials of state directory ``state`` are (made by ``railstep up``)."""
    return state / CREDENTIALS_SUBDIR


def read_credentials(dictionary: Path) -> dict[str, str]:
    """The ``user:password`` lines of a router dictionary; {} if there is none to read."""
    try:
        text = dictionary.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        return {}
    except OSError as error:
        raise ZenohConfigError(f"cannot read the bus credentials {dictionary}: {error}") from error
    pairs = (line.partition(":") for line in text.splitlines() if line.strip())
    return {user: password for user, _, password in pairs}


def with_credentials(config: zenoh.Config, user: str, state: Path) -> zenoh.Config:
    """``config`` presenting ``user``'s password from state directory ``state``, if
    ``railstep up`` wrote one there (logged either way: a refused client waits silently)."""
    dictionary = credentials_dir(state) / CREDENTIALS_FILE
    password = read_credentials(dictionary).get(user)
    if password is None:
        logger.info("no bus credentials for %s in %s: connecting without", user, dictionary)
        return config
    _insert(config, "transport/auth/usrpwd", {"user": user, "password": password})
    logger.info("bus user %s (credentials from %s)", user, dictionary)
    return config


class _SessionOpener:
    """Runs ``zenoh.open`` on a helper thread so the caller can still be interrupted.

    A client waiting for its router blocks inside zenoh.open, in Rust, where Ctrl-C is not
    seen until it returns (checked: SIGINT left it waiting). Waiting on the helper thread
    instead keeps the main thread in Python, where KeyboardInterrupt is raised at once; a
    session that opens after its caller gave up is closed on the spot.
    """

    def __init__(self, config: zenoh.Config) -> None:
        self._config = config
        self._lock = threading.Lock()
        self._abandoned = False
        self.session: zenoh.Session | None = None
        self.error: zenoh.ZError | None = None

    def run(self) -> None:
        """Open the session (the thread's body), keeping the result or the error."""
        try:
            session = zenoh.open(self._config)
        except zenoh.ZError as error:
            self.error = error
            return
        with self._lock:
            if not self._abandoned:
                self.session = session
                return
        session.close()

    def abandon(self) -> None:
        """Give up waiting: a session opened after this is closed at once."""
        with self._lock:
            self._abandoned = True


def open_session(
    config: zenoh.Config, cancelled: Callable[[], bool] | None = None
) -> zenoh.Session:
    """``zenoh.open`` with its ZError wrapped; blocks while a client waits for its router,
    interruptibly: Ctrl-C raises KeyboardInterrupt here, and ``cancelled()`` turning true
    (looked at every ``_OPEN_POLL_S`` s; a SIGTERM handler's flag) raises OpenCancelled."""
    opener = _SessionOpener(config)
    thread = threading.Thread(target=opener.run, name="zenoh-open", daemon=True)
    thread.start()
    started, warned = time.monotonic(), False
    try:
        while thread.is_alive():
            thread.join(_OPEN_POLL_S)
            if cancelled is not None and cancelled() and thread.is_alive():
                raise OpenCancelled("stopped while the zenoh session was opening")
            if not warned and thread.is_alive() and time.monotonic() - started > OPEN_PATIENCE_S:
                warned = True
                logger.warning("%s", waiting_hint(config, OPEN_PATIENCE_S))
    except BaseException:
        opener.abandon()
        raise
    if opener.error is not None:
        raise BusError(f"cannot open zenoh session: {opener.error}") from opener.error
    if opener.session is None:
        raise BusError("zenoh.open returned no session")
    return opener.session


def waiting_hint(config: zenoh.Config, waited_s: float) -> str:
    """Why a client may still wait for its router after ``waited_s`` s: the router is not up,
    or it refuses this session's credentials (an open router refuses a client that presents
    some; a secured one refuses a client that has none)."""
    endpoints = ", ".join(_json_setting(config, "connect/endpoints") or ["(none)"])
    user = _json_setting(config, "transport/auth/usrpwd/user")
    if user:
        why = (
            f"as bus user {user}: if that router is open (railstep up --insecure, or "
            "services.router without --dictionary) it refuses credentials: pass --insecure"
        )
    else:
        why = (
            "without credentials: if that router is railstep up's (secured) it refuses "
            "them: drop --insecure, or give --state-dir where railstep up keeps them"
        )
    return (
        f"still connecting to the router at {endpoints} after {waited_s:g} s {why}; "
        "or is the router not running?"
    )


def _json_setting(config: zenoh.Config, key: str):
    """The setting at ``key`` of ``config`` as a Python value (None when it is not set)."""
    try:
        return json.loads(config.get_json(key))
    except (zenoh.ZError, ValueError, TypeError):
        return None


def router_config(
    listen_endpoint: str, *, dictionary: Path | None = None, multicast_scouting: bool = False
) -> zenoh.Config:
    """A router listening on ``listen_endpoint`` only. With ``dictionary`` (a ``user:password``
    file): deploy/zenoh/router.json5's user/password authentication and access-control list;
    without, an open bus."""
    base = None
    if dictionary is not None:
        try:
            base = zenoh.Config.from_file(str(ROUTER_CONFIG))
        except zenoh.ZError as error:
            raise ZenohConfigError(f"router config {ROUTER_CONFIG}: {error}") from error
        _insert(base, "transport/auth/usrpwd/dictionary_file", str(dictionary))
    return build_zenoh_config(
        mode="router",
        listen=[listen_endpoint],
        multicast_scouting=multicast_scouting,
        base=base,
    )


def close_session(session: zenoh.Session, timeout_s: float) -> bool:
    """Close ``session``, waiting at most ``timeout_s`` wall s; False if it was still closing
    then (every thread's stack is dumped to stderr, and the close goes on in a daemon thread:
    the caller may exit without it). A router stopped under a loaded make test once did not
    close in 30 s, holding its SIGTERM up."""
    closer = threading.Thread(target=session.close, name="zenoh-close", daemon=True)
    closer.start()
    closer.join(timeout_s)
    if not closer.is_alive():
        return True
    faulthandler.dump_traceback(all_threads=True)
    return False


def start_router(
    listen_endpoint: str, *, dictionary: Path | None = None, multicast_scouting: bool = False
) -> zenoh.Session:
    """Open a zenoh session in router mode listening on ``listen_endpoint`` (see
    ``router_config``; ``dictionary`` turns authentication and the ACL on).

    Enough for ``railstep up`` (no zenohd binary). Use it as a context manager: the router
    lives until the session is closed.
    """
    config = router_config(
        listen_endpoint, dictionary=dictionary, multicast_scouting=multicast_scouting
    )
    return open_session(config)
