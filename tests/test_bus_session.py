"""A ZenohBus session's life on real zenoh over loopback: a client that starts before its
router, clients outliving a router restart, a forked child, and close() joining the bus's
threads."""

import threading
import time

from schemas import TARGET_KEY
from services.common.bus import ZenohBus
from services.common.errors import BusError
from services.common.zenoh_config import build_zenoh_config
from tests.test_bus import free_tcp_endpoint, target
from tests.waiting import Inbox, wait_until


def test_client_started_before_its_router_connects_when_it_appears():
    from services.common.zenoh_config import start_router

    endpoint = free_tcp_endpoint()
    client_config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    opened: list[ZenohBus] = []
    failures: list[BaseException] = []

    def open_client() -> None:
        try:
            opened.append(ZenohBus(client_config))
        except BaseException as error:  # reported by the main thread
            failures.append(error)

    opener = threading.Thread(target=open_client, daemon=True)
    opener.start()
    opener.join(timeout=0.5)
    assert not failures, failures  # waiting, not dead, without a router
    with start_router(endpoint):
        opener.join(timeout=15)
        assert not failures, failures
        assert opened, "client never connected to the router"
        client = opened[0]
        other = ZenohBus(
            build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
        )
        try:
            inbox = Inbox()
            client.subscribe(TARGET_KEY, inbox)
            assert wait_until(lambda: other.publish(TARGET_KEY, target(1)) or bool(inbox.items))
            other.declare_liveliness("operator")
            assert client.wait_for_services(["operator"], timeout_s=15)
        finally:
            other.close()
            client.close()


def test_clients_come_back_after_their_router_restarts():
    """`railstep up` restarted: clients reconnect and re-declare subscriptions and tokens."""
    from services.common.zenoh_config import start_router

    endpoint = free_tcp_endpoint()
    config = lambda: build_zenoh_config(  # noqa: E731
        mode="client", connect=[endpoint], multicast_scouting=False
    )
    router = start_router(endpoint)
    try:
        with ZenohBus(config()) as sender, ZenohBus(config()) as receiver:
            inbox = Inbox()
            receiver.subscribe(TARGET_KEY, inbox)
            sender.declare_liveliness("operator")
            assert receiver.wait_for_services(["operator"], timeout_s=15)
            router.close()
            assert receiver.wait_for_services_gone(["operator"], timeout_s=15)
            router = start_router(endpoint)
            assert receiver.wait_for_services(["operator"], timeout_s=15)
            assert wait_until(lambda: sender.publish(TARGET_KEY, target(4)) or bool(inbox.items))
    finally:
        router.close()


def test_forked_child_cannot_use_parents_session():
    """zenoh's runtime does not survive fork: the child is told to open its own bus."""
    import os

    endpoint = free_tcp_endpoint()
    config = build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False)
    with ZenohBus(config) as bus:
        pid = os.fork()
        if pid == 0:  # the child: report through the exit code, never return into pytest
            try:
                bus.publish(TARGET_KEY, target(1))
            except BusError:
                os._exit(0)
            except BaseException:
                os._exit(2)
            os._exit(1)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        bus.publish(TARGET_KEY, target(2))  # the parent's session is untouched


def test_closing_the_bus_ends_its_threads_before_it_returns():
    """A thread of the bus's still in zenoh's native receive when the interpreter finalizes
    is killed there, which aborts the process ("FATAL: exception not rethrown", seen as the
    navigator's exit -6): once close() returns, none of them may be left, however busy the
    stream into them, and none is a daemon that exit would not wait for."""
    endpoint = free_tcp_endpoint()
    sender = ZenohBus(build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False))
    config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    receiver = ZenohBus(config)
    seen: list[str] = []

    def slow(key: str, _message: object) -> None:
        seen.append(key)
        time.sleep(0.001)

    stop = threading.Event()

    def flood() -> None:
        step = 0
        while not stop.is_set():
            step += 1
            sender.publish(TARGET_KEY, target(float(step)))

    flooder = threading.Thread(target=flood)
    try:
        receiver.subscribe(TARGET_KEY, slow, latest_only=True)
        receiver.subscribe_payloads(TARGET_KEY, lambda key, _payload: seen.append(key))
        pumps = [t for t in threading.enumerate() if t.name.endswith(f" {TARGET_KEY}")]
        assert len(pumps) == 2 and not any(t.daemon for t in pumps)
        flooder.start()
        assert wait_until(lambda: len(seen) > 100)
        receiver.close()  # while samples still pour in
        assert [t.name for t in pumps if t.is_alive()] == []
    finally:
        stop.set()
        if flooder.is_alive():
            flooder.join()
        receiver.close()
        sender.close()
