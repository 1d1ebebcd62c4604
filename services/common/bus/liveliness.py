"""The set of services a bus sees alive, kept by one liveliness watch started on first use."""

import threading
from collections.abc import Callable

from services.common.bus.subscription import Subscription

# How the set is watched: ``watch(callback)`` calls ``callback(service, alive)`` for services
# already up and on every change (``Bus.watch_liveliness``).
Watch = Callable[[Callable[[str, bool], None]], Subscription]


class AliveServices:
    """Services whose liveliness token is seen, and waits on that set changing."""

    def __init__(self, watch: Watch) -> None:
        self._watch = watch
        self._alive: set[str] = set()
        self._changed = threading.Condition()
        self._subscription: Subscription | None = None

    def ensure_watching(self) -> None:
        """Start the watch unless it runs already (two threads may race: one watch is kept)."""
        with self._changed:
            if self._subscription is not None:
                return

        def on_change(service: str, alive: bool) -> None:
            with self._changed:
                if alive:
                    self._alive.add(service)
                else:
                    self._alive.discard(service)
                self._changed.notify_all()

        subscription = self._watch(on_change)
        with self._changed:
            if self._subscription is None:
                self._subscription = subscription
                return
        subscription.close()  # another thread won the race

    def snapshot(self) -> frozenset[str]:
        """The services alive now."""
        self.ensure_watching()
        with self._changed:
            return frozenset(self._alive)

    def wait(self, done: Callable[[frozenset[str]], bool], timeout_s: float) -> bool:
        """Block until ``done(alive services)`` holds; False after ``timeout_s`` (s)."""
        self.ensure_watching()
        with self._changed:
            return self._changed.wait_for(lambda: done(frozenset(self._alive)), timeout_s)

    def close(self) -> None:
        """Stop the watch (a later question starts it again); safe to call twice."""
        subscription, self._subscription = self._subscription, None
        if subscription is not None:
            subscription.close()
