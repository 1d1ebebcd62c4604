"""Building a zenoh 1.x ``Config`` from command-line flags or ``ZENOH_CONFIG``.

Config keys used (zenoh 1.x, checked against zenoh 1.10 with ``Config.get_json``):
``mode``, ``connect/endpoints``, ``listen/endpoints``, ``scouting/multicast/enabled``,
``connect/timeout_ms`` (-1 = wait forever: a client's ``zenoh.open`` blocks until its router
answers instead of failing), ``connect/exit_on_failure`` and ``connect/retry``
(``period_init_ms``, ``period_max_ms``, ``period_increase_factor``).
"""

import argparse
import json
import os
import threading
from collections.abc import Callable, Sequence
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
# How often a blocked open looks up for a Ctrl-C; costs nothing measurable.
_OPEN_POLL_S = 0.05


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the zenoh flags every railstep service accepts to ``parser``."""
    group = parser.add_argument_group(
        "zenoh", f"applied on top of the file named by ${ZENOH_CONFIG_ENV}, if set"
    )
    group.add_argument("--mode", choices=MODES, default=None, help=f"default {DEFAULT_MODE}")
    group.add_argument(
        "--connect",
        metavar="ENDPOINT",
        nargs="+",
        action="extend",
        default=None,
        help="e.g. tcp/127.0.0.1:7447",
    )
    group.add_argument("--listen", metavar="ENDPOINT", nargs="+", action="extend", default=None)
    group.add_argument("--no-multicast-scouting", action="store_true", default=False)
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
    for flag in cfg:
        _insert_json5(config, *parse_cfg_flag(flag))
    return config


def zenoh_config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """The Config for parsed flags: ``$ZENOH_CONFIG``'s file if set, flags given on top."""
    base = None
    if os.environ.get(ZENOH_CONFIG_ENV):
        try:
            base = zenoh.Config.from_env()
        except zenoh.ZError as error:
            path = os.environ[ZENOH_CONFIG_ENV]
            raise ZenohConfigError(f"${ZENOH_CONFIG_ENV}={path}: {error}") from error
    return build_zenoh_config(
        mode=getattr(args, "mode", None),
        connect=getattr(args, "connect", None) or (),
        listen=getattr(args, "listen", None) or (),
        multicast_scouting=not getattr(args, "no_multicast_scouting", False),
        cfg=getattr(args, "cfg", None) or (),
        base=base,
    )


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
    try:
        while thread.is_alive():
            thread.join(_OPEN_POLL_S)
            if cancelled is not None and cancelled() and thread.is_alive():
                raise OpenCancelled("stopped while the zenoh session was opening")
    except BaseException:
        opener.abandon()
        raise
    if opener.error is not None:
        raise BusError(f"cannot open zenoh session: {opener.error}") from opener.error
    if opener.session is None:
        raise BusError("zenoh.open returned no session")
    return opener.session


def start_router(listen_endpoint: str, *, multicast_scouting: bool = False) -> zenoh.Session:
    """Open a zenoh session in router mode listening on ``listen_endpoint``.

    Enough for ``railstep up`` (no zenohd binary). Use it as a context manager: the router
    lives until the session is closed.
    """
    config = build_zenoh_config(
        mode="router", listen=[listen_endpoint], multicast_scouting=multicast_scouting
    )
    return open_session(config)
