"""A real uvicorn server in a thread of the test, on a free loopback port."""

import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import uvicorn

from tests.waiting import PATIENCE_S, wait_until


@contextmanager
def serve_in_thread(server_on: Callable[[int], uvicorn.Server]) -> Iterator[str]:
    """Run ``server_on(port)`` on a free loopback port in a thread; yields its base URL and
    stops it (and checks it stopped) on exit."""
    # proto=IPPROTO_TCP: asyncio sets TCP_NODELAY only on sockets that say so; with proto 0
    # every response waits ~40 ms for the client's delayed ACK (Nagle).
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = server_on(port)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        assert wait_until(lambda: server.started or not thread.is_alive()), "uvicorn hung"
        assert server.started, "uvicorn did not start"
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(PATIENCE_S)
        sock.close()
    assert not thread.is_alive(), "uvicorn did not stop"
