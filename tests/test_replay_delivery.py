"""DeliveryWatch: a replay knows when the router has taken in the last message it sent."""

from __future__ import annotations

import threading

from operator_cli.log_tools.delivery import DeliveryWatch


def test_the_last_message_heard_back_means_through():
    watch = DeliveryWatch()
    assert watch.wait_last_heard(0.0)  # nothing sent: nothing to wait for
    for n in range(5):
        watch.sent("railstep/robot/state", b"%d" % n)
    watch.heard("railstep/robot/state", b"0")
    assert not watch.wait_last_heard(0.01)
    watch.heard("railstep/robot/state", b"4")
    assert watch.wait_last_heard(0.0)
    assert (watch.sent_count, watch.heard_count, watch.missing) == (5, 2, 3)


def test_other_traffic_and_copies_are_told_apart():
    watch = DeliveryWatch()
    watch.sent("railstep/target", b"a")
    watch.sent("railstep/target", b"a")  # the same message twice: both copies must come back
    watch.heard("railstep/stop", b"a")  # another key
    watch.heard("railstep/target", b"b")  # not ours
    watch.heard("railstep/target", b"a")
    assert not watch.wait_last_heard(0.01) and watch.heard_count == 1
    done = threading.Timer(0.05, watch.heard, ("railstep/target", b"a"))
    done.start()
    assert watch.wait_last_heard(5.0)
    done.join()
    watch.heard("railstep/target", b"a")  # a third echo of two sent is not counted
    assert watch.heard_count == 2
