"""ZenohBus.listened follows who subscribes, through a router: a subscriber that was there
before the publisher's bus opened (a tool watching a robot that restarts), one that leaves,
one that comes back. Real zenoh sessions, loopback, scouting off."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from schemas import ROBOT_STATE_KEY
from tests.processes import client_bus, running_router
from tests.test_bus import Inbox, robot_state, wait_until

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def router() -> Iterator[str]:
    yield from running_router()


def test_a_publisher_hears_of_a_subscriber_older_than_it_and_of_one_leaving(router):
    with client_bus(router) as tool:
        heard = Inbox()
        watching = tool.subscribe(ROBOT_STATE_KEY, heard)
        with client_bus(router) as robot:  # the robot (re)started after the tool subscribed
            assert wait_until(lambda: robot.listened(ROBOT_STATE_KEY))
            robot.publish(ROBOT_STATE_KEY, robot_state(0.005))
            assert heard.wait_count(1)
            watching.close()
            assert wait_until(lambda: not robot.listened(ROBOT_STATE_KEY))
            again = Inbox()
            tool.subscribe(ROBOT_STATE_KEY, again)
            assert wait_until(lambda: robot.listened(ROBOT_STATE_KEY))
            robot.publish(ROBOT_STATE_KEY, robot_state(0.01))
            assert again.wait_count(1)
    assert [m.t for m in heard.messages()] == [0.005]
