"""How the api is served: uvicorn with read timeouts, a connection cap and no proxy trust.

uvicorn alone waits forever for a request's headers and body, accepts connections until the
process runs out of file descriptors (then asyncio logs a traceback per failed accept), and
trusts ``X-Forwarded-For`` from loopback, so any local client can pick the address its rate
limit is counted under. ``api_server`` serves an app with:

- ``X-Forwarded-For`` / ``X-Forwarded-Proto`` ignored unless trusted proxies are named;
- the request headers due ``header_timeout_s`` after a connection opens (or after the first
  byte of a later request on it), the body ``body_timeout_s`` after the headers, and an idle
  keep-alive connection closed after ``idle_timeout_s``: a slow or half-open connection is
  closed, never held;
- at most ``max_connections`` HTTP connections: past it, the connection that has waited longest
  without sending a complete request is closed to make room (a flood of idle connections costs
  the attacker its own connections, never a stop's), and if none is waiting the new one is
  refused at once;
- accept failures (EMFILE) logged as one line per ``ACCEPT_ERROR_LOG_PERIOD_S`` with a count.
"""

import asyncio
import logging
import resource
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import h11
import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

logger = logging.getLogger("railstep.api")

DEFAULT_HEADER_TIMEOUT_S = 5.0
DEFAULT_BODY_TIMEOUT_S = 5.0
DEFAULT_IDLE_TIMEOUT_S = 5.0
DEFAULT_MAX_CONNECTIONS = 4096
# File descriptors kept for everything but HTTP connections: zenoh, logs, the thread pool.
RESERVED_FILES = 256
ACCEPT_ERROR_LOG_PERIOD_S = 10.0


@dataclass(frozen=True)
class HttpLimits:
    """Timeouts (s) and the connection cap of one api server.

    ``trusted_proxies``: the addresses whose ``X-Forwarded-For`` names the client (uvicorn's
    ``forwarded_allow_ips``); empty (the default) trusts none, so a client is always its
    connection's peer address.
    """

    header_timeout_s: float = DEFAULT_HEADER_TIMEOUT_S
    body_timeout_s: float = DEFAULT_BODY_TIMEOUT_S
    idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S
    max_connections: int = DEFAULT_MAX_CONNECTIONS
    trusted_proxies: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("header_timeout_s", "body_timeout_s", "idle_timeout_s"):
            value = getattr(self, name)
            if not 0 < value < float("inf"):
                raise ValueError(f"{name} must be a positive number of s, not {value!r}")
        if self.max_connections < 1:
            raise ValueError(f"max_connections must be >= 1, not {self.max_connections!r}")


def raise_file_limit() -> int:
    """Raise this process's RLIMIT_NOFILE soft limit to its hard limit; the new soft limit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and soft < hard:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
            soft = hard
        except (ValueError, OSError) as error:  # a container may forbid it: keep the soft one
            logger.warning("cannot raise the open-file limit to %d: %s", hard, error)
    return soft


def connection_cap(limits: HttpLimits, file_limit: int) -> int:
    """``limits.max_connections``, lowered so connections never use up ``file_limit``."""
    return max(1, min(limits.max_connections, file_limit - RESERVED_FILES))


class _Waiting:
    """The connections of one server that wait for a request, oldest first."""

    def __init__(self) -> None:
        self.protocols: OrderedDict[int, H11Protocol] = OrderedDict()

    def add(self, protocol: H11Protocol) -> None:
        """Note a connection waiting for its request."""
        self.protocols[id(protocol)] = protocol

    def discard(self, protocol: H11Protocol) -> None:
        """Forget a connection (its request came, or it closed)."""
        self.protocols.pop(id(protocol), None)

    def oldest(self) -> H11Protocol | None:
        """The connection that has waited longest, or None."""
        return next(iter(self.protocols.values()), None)


def guarded_protocol(limits: HttpLimits, cap: int) -> type[H11Protocol]:
    """An H11Protocol class enforcing ``limits``' read timeouts and the cap of ``cap``
    connections (one class per server: the waiting list is the server's)."""
    waiting = _Waiting()
    refused = _CountedLog("refused %d connections over the cap of %d", ACCEPT_ERROR_LOG_PERIOD_S)

    class GuardedH11Protocol(H11Protocol):
        """H11 with a deadline for each request's headers and body, and the cap."""

        _deadline: asyncio.TimerHandle | None = None
        _reading_body = False

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            if self._over_cap():
                refused.note(cap)
                transport.abort()
                return
            waiting.add(self)
            self._arm(limits.header_timeout_s)

        def _over_cap(self) -> bool:
            while len(self.connections) > cap:
                oldest = waiting.oldest()
                if oldest is None:
                    return True
                waiting.discard(oldest)
                oldest._disarm()
                oldest.transport.abort()  # its connection_lost drops it from connections
                self.connections.discard(oldest)
            return False

        def data_received(self, data: bytes) -> None:
            if self._deadline is None and self.conn.their_state is h11.IDLE:
                self._arm(limits.header_timeout_s)  # the first byte of a next request
            super().data_received(data)
            if self not in self.connections:  # upgraded to a WebSocket: no longer ours
                self._disarm()
                waiting.discard(self)
                return
            state = self.conn.their_state
            if state is h11.SEND_BODY:
                if not self._reading_body:
                    self._reading_body = True
                    waiting.discard(self)
                    self._arm(limits.body_timeout_s)
            elif state is not h11.IDLE:  # the whole request is in: the app's turn
                self._reading_body = False
                waiting.discard(self)
                self._disarm()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if (
                self.conn.our_state is h11.IDLE and not self.transport.is_closing()
            ):  # kept alive: it waits for a request again
                waiting.add(self)

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            waiting.discard(self)
            super().connection_lost(exc)

        def _arm(self, timeout_s: float) -> None:
            self._disarm()
            self._deadline = self.loop.call_later(timeout_s, self._expire)

        def _disarm(self) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
                self._deadline = None

        def _expire(self) -> None:
            self._deadline = None
            waiting.discard(self)
            if not self.transport.is_closing():
                self.transport.abort()

    return GuardedH11Protocol


class _CountedLog:
    """One warning per ``period_s`` at most, saying how many events it stands for."""

    def __init__(self, message: str, period_s: float) -> None:
        self.message = message
        self.period_s = period_s
        self.count = 0
        self.last = -float("inf")

    def note(self, *args: object) -> None:
        """Count one event; log one line with the count at most once per period."""
        self.count += 1
        now = time.monotonic()
        if now - self.last >= self.period_s:
            logger.warning(self.message, self.count, *args)
            self.count = 0
            self.last = now


class _ApiServer(uvicorn.Server):
    """uvicorn.Server whose event loop logs accept failures (EMFILE) as counted lines."""

    async def startup(self, sockets: list[Any] | None = None) -> None:
        """Start serving, with the connection cap and timeouts installed."""
        accept_errors = _CountedLog(
            "%d connections not accepted: %s (file limit reached?)", ACCEPT_ERROR_LOG_PERIOD_S
        )
        loop = asyncio.get_running_loop()

        def handler(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
            if "out of system resource" in str(context.get("message", "")):
                accept_errors.note(context.get("exception"))
                return
            loop.default_exception_handler(context)

        loop.set_exception_handler(handler)
        await super().startup(sockets)


def api_server(app: Any, host: str, port: int, limits: HttpLimits, **config: Any) -> uvicorn.Server:
    """A uvicorn.Server for ``app`` on ``host``:``port`` under ``limits`` (more
    ``uvicorn.Config`` options in ``config``); the open-file limit is raised first."""
    cap = connection_cap(limits, raise_file_limit())
    server_config = uvicorn.Config(
        app,
        host=host,
        port=port,
        http=guarded_protocol(limits, cap),
        loop="asyncio",
        proxy_headers=bool(limits.trusted_proxies),
        forwarded_allow_ips=list(limits.trusted_proxies) or None,
        timeout_keep_alive=limits.idle_timeout_s,  # type: ignore[arg-type]  # used as s
        **config,
    )
    return _ApiServer(server_config)
