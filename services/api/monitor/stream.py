"""The state stream: one producer builds each frame once, every client gets the latest.

A client is a one-slot mailbox (latest wins) and a sender task. The producer only overwrites
slots, so a client that reads slowly or not at all never holds it up: that client just skips
frames, and one whose send stalls longer than ``send_timeout_s`` is dropped.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable

logger = logging.getLogger("railstep.api.monitor")


class Mailbox:
    """A bounded queue of one item where a new item replaces the unread one."""

    def __init__(self) -> None:
        self._item: str | None = None
        self._ready = asyncio.Event()
        self.dropped = 0  # frames overwritten before they were sent: how slow the client is

    def put(self, item: str) -> None:
        """Leave ``item`` for the sender, replacing (and counting in ``dropped``) any unread one."""
        if self._item is not None:
            self.dropped += 1
        self._item = item
        self._ready.set()

    async def get(self) -> str:
        """Wait for an item and take it, leaving the mailbox empty."""
        await self._ready.wait()
        self._ready.clear()
        item, self._item = self._item, None
        assert item is not None
        return item


class Broadcaster:
    """Calls ``build`` ``rate_hz`` times a second while clients are connected, fans out."""

    def __init__(
        self,
        build: Callable[[], Awaitable[str]],
        rate_hz: float,
        send_timeout_s: float,
    ) -> None:
        self._build = build
        self.period_s = 1.0 / rate_hz
        self.send_timeout_s = send_timeout_s
        self._clients: set[Mailbox] = set()
        self._task: asyncio.Task[None] | None = None
        self._has_clients = asyncio.Event()
        self.frames_built = 0

    @property
    def client_count(self) -> int:
        """Clients connected now."""
        return len(self._clients)

    def start(self) -> None:
        """Start the producer task on the running loop (once; later calls do nothing)."""
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run())

    async def stop(self) -> None:
        """Cancel the producer task and wait for it to end."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    def join(self) -> Mailbox:
        """A new client's mailbox, fed the latest frame from the next tick on."""
        mailbox = Mailbox()
        self._clients.add(mailbox)
        self._has_clients.set()
        return mailbox

    def leave(self, mailbox: Mailbox) -> None:
        """Stop feeding ``mailbox``; the producer idles once no client is left."""
        self._clients.discard(mailbox)
        if not self._clients:
            self._has_clients.clear()

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        next_at = loop.time()
        while True:
            if not self._clients:  # nobody watching: build nothing until someone joins
                await self._has_clients.wait()
                next_at = loop.time()
            if self._clients:
                try:
                    frame = await self._build()
                except Exception:  # a bad message must not end the stream for good
                    logger.exception("cannot build a monitor frame")
                else:
                    self.frames_built += 1
                    for mailbox in list(self._clients):
                        mailbox.put(frame)
            # A fixed schedule, not sleep(period) after the work: the rate holds under load,
            # and after a stall it resumes rather than bursting to catch up.
            next_at = max(next_at + self.period_s, loop.time())
            await asyncio.sleep(next_at - loop.time())

    async def serve(
        self,
        send: Callable[[str], Awaitable[None]],
        closed: Callable[[], Awaitable[None]],
        hello: str,
    ) -> None:
        """Stream ``hello`` then frames through ``send`` until the client leaves or stalls.

        ``closed`` is awaited alongside: it returns (or raises) when the client disconnects,
        which a sender waiting for the next frame would not notice.
        """
        try:
            # Sent before joining: in the mailbox, a frame could overwrite it.
            await asyncio.wait_for(send(hello), self.send_timeout_s)
        except Exception as error:
            logger.debug("monitor client gone before its hello: %r", error)
            return
        mailbox = self.join()

        async def pump() -> None:
            while True:
                frame = await mailbox.get()
                await asyncio.wait_for(send(frame), self.send_timeout_s)

        tasks = [asyncio.ensure_future(pump()), asyncio.ensure_future(closed())]
        try:
            done, _pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                error = task.exception()
                if isinstance(error, TimeoutError):
                    logger.warning(
                        "monitor client stalled a send > %.1f s: dropped", self.send_timeout_s
                    )
                elif error is not None:
                    logger.debug("monitor client gone: %r", error)
        finally:
            self.leave(mailbox)
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
