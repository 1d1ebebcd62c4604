"""When to restart a process that died: back-off, as compose's restart policy does."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class RestartPolicy:
    """Exponential back-off from `first_delay` to `max_delay` (s); a process that ran for
    `healthy_after` s before dying starts again from `first_delay`.

    The first delay is short (compose's is 0.1-0.2 s): a service that ran fine and died is
    wanted back at once (each 0.1 s is a twentieth of a kill -9's 2 s budget to walk on), and
    a crash loop still backs off to `max_delay` within seven restarts."""

    first_delay: float = 0.05
    max_delay: float = 5.0
    healthy_after: float = 10.0
    _delay: float = 0.0

    def delay_after_exit(self, ran_for: float) -> float:
        """How long to wait before restarting a process that ran `ran_for` s."""
        if ran_for >= self.healthy_after or self._delay == 0.0:
            self._delay = self.first_delay
        else:
            self._delay = min(self.max_delay, 2.0 * self._delay)
        return self._delay
