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
- connections accepted by a ``_Doorway``, held as bare sockets until their request head is
  complete: a flood of silent or slow connections builds no HTTP protocol, so it costs little
  memory while it lasts and leaves none behind (a flood of 21,000 left the api 4 % larger,
  44 % before);
- at most ``max_connections`` connections: past it, the oldest bare socket, else the HTTP
  connection that has waited longest without sending a complete request (head and body), is
  closed to make room (a flood of idle connections costs the attacker its own connections,
  never a stop's), and if none is waiting the new one is refused at once;
- after a churn of connections, a full garbage collection and the C allocator's free pages
  handed back (``tidy``);
- accept failures (EMFILE) logged as one line per ``ACCEPT_ERROR_LOG_PERIOD_S`` with a count.
"""

import asyncio
import errno
import functools
import gc
import logging
import resource
import socket
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import h11
import uvicorn
from uvicorn.config import STARTUP_FAILURE
from uvicorn.protocols.http.h11_impl import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE, H11Protocol

from services.common.allocator import release_free_memory

logger = logging.getLogger("railstep.api")

DEFAULT_HEADER_TIMEOUT_S = 5.0
DEFAULT_BODY_TIMEOUT_S = 5.0
DEFAULT_IDLE_TIMEOUT_S = 5.0
DEFAULT_MAX_CONNECTIONS = 4096
# File descriptors kept for everything but HTTP connections: zenoh, logs, the thread pool.
RESERVED_FILES = 256
ACCEPT_ERROR_LOG_PERIOD_S = 10.0
# Connections accepted per wake-up of the listening socket (asyncio's own takes its backlog).
ACCEPT_BATCH = 100
# Out of files, accepting pauses this long (s) instead of spinning on a ready listener.
ACCEPT_RETRY_S = 1.0
# Bare sockets are swept at most this often (s).
SWEEP_MIN_S = 0.5
# Memory is tidied once this many connections closed, then every TIDY_PERIOD_S (s) while
# connections keep closing.
TIDY_AFTER_CLOSED = 1000
TIDY_PERIOD_S = 2.0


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
    """The HTTP connections of one server that wait for a request (or its body), oldest
    first: the ones to close first when the cap is reached."""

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


class _Book:
    """What one server's connections share: the waiting list, and a count of the connections
    closed since memory was last tidied (see ``tidy``)."""

    def __init__(self) -> None:
        self.waiting = _Waiting()
        self.closed = 0
        self.on_churn: Callable[[], None] | None = None  # called once TIDY_AFTER_CLOSED closed

    def note_closed(self) -> None:
        """Count one closed connection."""
        self.closed += 1
        if self.closed >= TIDY_AFTER_CLOSED and self.on_churn is not None:
            self.on_churn()


def guarded_protocol(limits: HttpLimits, book: _Book) -> type[H11Protocol]:
    """An H11Protocol class enforcing ``limits``' read timeouts, its connections noted in
    ``book`` (one class per server). The cap is the doorway's: a connection reaches this
    protocol only once it has sent its first byte."""
    waiting = book.waiting

    class GuardedH11Protocol(H11Protocol):
        """H11 with a deadline for each request's headers and body."""

        _deadline: asyncio.TimerHandle | None = None
        _reading_body = False
        # Set by the doorway before connection_made: loop.time() (s) the connection was
        # accepted at (its first headers are due header_timeout_s after it, however long it
        # sat in the doorway) and the bytes the doorway read from it (its request head).
        accepted_at: float | None = None
        early: bytes = b""

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            waiting.add(self)
            elapsed_s = 0.0 if self.accepted_at is None else self.loop.time() - self.accepted_at
            self._arm(max(0.0, limits.header_timeout_s - elapsed_s))
            if self.early:  # before the transport reads anything more: the order is kept
                early, self.early = self.early, b""
                self.data_received(early)

        def evict(self) -> None:
            """Close this waiting connection at once to make room for a new one."""
            waiting.discard(self)
            self._disarm()
            self.transport.abort()  # its connection_lost drops it from connections
            self.connections.discard(self)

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
                if not self._reading_body:  # it stays evictable: a slow body is a slowloris
                    self._reading_body = True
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
            book.note_closed()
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


class _Doorway:
    """Accepts one server's connections itself and holds each as a bare socket, reading
    what it sends, until its request head is complete (or over ``max_head_bytes``); only
    then are an asyncio transport and an HTTP protocol built, and given those bytes.

    Why: a flood of silent or slow connections (20,000 half-open) otherwise builds a
    transport, an H11Protocol and an h11 state machine for each, a few kB of small Python
    objects per connection interleaved with the api's own; Python's allocator keeps an arena
    of 1 MiB while one object in it lives, so the api stayed 44 % larger after a flood had
    ended. A bare socket costs an epoll registration, a dict entry and the bytes it sent.

    The cap (``cap``) counts bare sockets and HTTP connections together. Past it, room is
    made by closing the oldest bare socket, else the HTTP connection that has waited longest
    for a request (so a flood costs the attacker its own connections, never a stop's), else
    the new connection is refused at once. A bare socket whose head is not complete
    ``header_timeout_s`` after it was accepted is closed. After a churn of
    ``TIDY_AFTER_CLOSED`` connections, memory is tidied (``tidy``).
    """

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        listener: socket.socket,
        protocol_factory: Callable[[], H11Protocol],
        connections: set[Any],
        book: _Book,
        cap: int,
        header_timeout_s: float,
        max_head_bytes: int,
    ) -> None:
        self.loop = loop
        self.listener = listener
        self.protocol_factory = protocol_factory
        self.connections = connections
        self.book = book
        self.cap = cap
        self.header_timeout_s = header_timeout_s
        self.max_head_bytes = max_head_bytes
        # fd -> (socket, loop.time() it was accepted at, what it sent so far), oldest first.
        self.bare: OrderedDict[int, tuple[socket.socket, float, bytes]] = OrderedDict()
        self.serving: set[asyncio.Task[Any]] = set()
        self.sweep: asyncio.TimerHandle | None = None
        self.tidying: asyncio.TimerHandle | None = None
        self.open = True
        self.refused = _CountedLog(
            "refused %d connections over the cap of %d", ACCEPT_ERROR_LOG_PERIOD_S
        )
        self.accept_errors = _CountedLog(
            "%d connections not accepted: %s (file limit reached?)", ACCEPT_ERROR_LOG_PERIOD_S
        )

    def start(self) -> None:
        """Take the listening socket over from asyncio's own accept handler."""
        self.loop.remove_reader(self.listener.fileno())
        self.loop.add_reader(self.listener.fileno(), self._accept)
        self.book.on_churn = self._tidy_soon

    def close(self) -> None:
        """Stop accepting and close every bare socket (the HTTP ones are uvicorn's)."""
        self.open = False
        if self.listener.fileno() >= 0:
            self.loop.remove_reader(self.listener.fileno())
        for fd in list(self.bare):
            self._drop(fd)
        for timer in (self.sweep, self.tidying):
            if timer is not None:
                timer.cancel()

    def _accept(self) -> None:
        for _ in range(ACCEPT_BATCH):
            try:
                conn, _address = self.listener.accept()
            except (BlockingIOError, InterruptedError, ConnectionAbortedError):
                return
            except OSError as error:
                if error.errno not in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
                    raise
                # Out of files: wait a moment rather than spin on a listener that stays ready.
                self.accept_errors.note(error)
                self.loop.remove_reader(self.listener.fileno())
                self.loop.call_later(ACCEPT_RETRY_S, self._resume_accepting)
                return
            if not self._make_room():
                self.refused.note(self.cap)
                conn.close()
                continue
            conn.setblocking(False)
            fd = conn.fileno()
            self.bare[fd] = (conn, self.loop.time(), b"")
            self.loop.add_reader(fd, self._read, fd)
            self._schedule_sweep(self.header_timeout_s)

    def _resume_accepting(self) -> None:
        if self.open and self.listener.fileno() >= 0:
            self.loop.add_reader(self.listener.fileno(), self._accept)

    def _make_room(self) -> bool:
        """Close connections until one more fits under the cap; False if none can go."""
        while len(self.connections) + len(self.bare) >= self.cap:
            if self.bare:
                self._drop(next(iter(self.bare)))
                continue
            oldest = self.book.waiting.oldest()
            if oldest is None:
                return False
            oldest.evict()  # type: ignore[attr-defined]
        return True

    def _drop(self, fd: int) -> None:
        conn, _accepted_at, _head = self.bare.pop(fd)
        self.loop.remove_reader(fd)
        conn.close()
        self.book.note_closed()

    def _read(self, fd: int) -> None:
        conn, accepted_at, head = self.bare[fd]
        try:
            data = conn.recv(self.max_head_bytes + 1)
        except (BlockingIOError, InterruptedError):
            return  # woken for nothing: keep waiting
        except OSError:
            data = b""  # reset by the peer
        if not data:  # closed before its request was complete
            self._drop(fd)
            return
        searched_from = max(0, len(head) - 3)  # the end of the head may straddle two reads
        head += data
        if head.find(b"\r\n\r\n", searched_from) < 0 and len(head) <= self.max_head_bytes:
            self.bare[fd] = (conn, accepted_at, head)
            return
        del self.bare[fd]
        self.loop.remove_reader(fd)
        task = self.loop.create_task(self._serve(conn, accepted_at, head))
        self.serving.add(task)
        task.add_done_callback(self.serving.discard)

    async def _serve(self, conn: socket.socket, accepted_at: float, head: bytes) -> None:
        """Hand ``conn`` to a new HTTP protocol, with the bytes read from it so far."""

        def protocol() -> H11Protocol:
            made = self.protocol_factory()
            made.accepted_at = accepted_at  # type: ignore[attr-defined]
            made.early = head  # type: ignore[attr-defined]
            return made

        try:
            await self.loop.connect_accepted_socket(protocol, conn)
        except OSError:
            conn.close()

    def _schedule_sweep(self, wait_s: float) -> None:
        if self.sweep is None and self.open:
            self.sweep = self.loop.call_later(wait_s, self._sweep)

    def _sweep(self) -> None:
        """Close the bare sockets whose head is late."""
        self.sweep = None
        due = self.loop.time() - self.header_timeout_s
        while self.bare:
            fd, (_conn, accepted_at, _head) = next(iter(self.bare.items()))
            if accepted_at > due:
                break
            self._drop(fd)
        if self.bare:
            oldest_at = next(iter(self.bare.values()))[1]
            due_in_s = oldest_at + self.header_timeout_s - self.loop.time()
            self._schedule_sweep(max(SWEEP_MIN_S, due_in_s))

    def _tidy_soon(self) -> None:
        """A churn began (TIDY_AFTER_CLOSED connections closed): tidy shortly."""
        if self.tidying is None and self.open:
            self.tidying = self.loop.call_later(SWEEP_MIN_S, self._tidy_while_churning)

    def _tidy_while_churning(self) -> None:
        """Tidy, and again every TIDY_PERIOD_S while connections keep closing, so the last
        of a flood's connections are tidied too; the churn ends when none closed."""
        self.tidying = None
        if self.book.closed == 0 or not self.open:
            return
        self.book.closed = 0
        tidy()
        self.tidying = self.loop.call_later(TIDY_PERIOD_S, self._tidy_while_churning)


def tidy() -> None:
    """Give back the memory closed connections leave: a full collection (an asyncio
    transport is freed only by it: it refers to itself through a bound method) and the C
    allocator's free pages to the system (``release_free_memory``)."""
    gc.collect()
    release_free_memory()


def _bound(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host``:``port`` (its first address), as asyncio would bind
    it; SystemExit (how uvicorn reports it, after a log line) if it cannot be."""
    try:
        family, kind, proto, _name, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except socket.gaierror as error:
        logger.error("cannot serve on %s: %s", host, error)
        sys.exit(STARTUP_FAILURE)
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as error:
        sock.close()
        reason = (error.strerror or str(error)).lower()
        logger.error("error while attempting to bind on address %r: %s", address, reason)
        sys.exit(STARTUP_FAILURE)
    return sock


class _ApiServer(uvicorn.Server):
    """uvicorn.Server whose connections come in through a ``_Doorway`` (the cap, bare
    sockets until a first byte) and whose event loop logs other accept failures as counted
    lines."""

    def __init__(self, config: uvicorn.Config, limits: HttpLimits, cap: int, book: _Book) -> None:
        super().__init__(config)
        self.limits = limits
        self.cap = cap
        self.book = book
        self.doorways: list[_Doorway] = []

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        """Start serving, with the doorway, the connection cap and the timeouts installed."""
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
        # The listening sockets are ours (bound here unless given), so the doorway can
        # accept on them once uvicorn has set its server up on them.
        listeners = sockets if sockets is not None else [_bound(self.config.host, self.config.port)]
        await super().startup(listeners)
        if sockets is None:
            self._log_started_message(listeners)  # uvicorn logs it only for sockets it bound
        config = self.config
        max_head_bytes = config.h11_max_incomplete_event_size or DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
        protocol_factory = functools.partial(
            config.http_protocol_class,
            config=config,
            server_state=self.server_state,
            app_state=self.lifespan.state,
        )
        for listener in listeners:
            doorway = _Doorway(
                loop,
                listener,
                protocol_factory,  # type: ignore[arg-type]
                self.server_state.connections,
                self.book,
                self.cap,
                self.limits.header_timeout_s,
                max_head_bytes,
            )
            doorway.start()
            self.doorways.append(doorway)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        """Close the doorways (and their bare sockets), then shut down as uvicorn does."""
        for doorway in self.doorways:
            doorway.close()
        await super().shutdown(sockets)


def api_server(app: Any, host: str, port: int, limits: HttpLimits, **config: Any) -> uvicorn.Server:
    """A uvicorn.Server for ``app`` on ``host``:``port`` under ``limits`` (more
    ``uvicorn.Config`` options in ``config``); the open-file limit is raised first."""
    cap = connection_cap(limits, raise_file_limit())
    book = _Book()
    server_config = uvicorn.Config(
        app,
        host=host,
        port=port,
        http=guarded_protocol(limits, book),
        loop="asyncio",
        proxy_headers=bool(limits.trusted_proxies),
        forwarded_allow_ips=list(limits.trusted_proxies) or None,
        timeout_keep_alive=limits.idle_timeout_s,  # type: ignore[arg-type]  # used as s
        **config,
    )
    return _ApiServer(server_config, limits, cap, book)
