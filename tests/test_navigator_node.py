"""The navigator service: its core's event handling, and the real process over Zenoh."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from planar import Pose2, canonical_stance
from schemas import (
    MILESTONE_KEY,
    STEP_REQUEST_KEY,
    TARGET_KEY,
    Contacts,
    Heartbeat,
    RobotState,
    StepRequest,
    StopCommand,
    Target,
)
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from services.navigator.node import DeadMan, NavigatorNode, TargetRejected
from services.navigator.robot_params import robot_navigator_params
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until

PARAMS = robot_navigator_params()
START = canonical_stance(Pose2(0.0, 0.0, 0.0), PARAMS.p_fc, PARAMS.theta_fb)


def request(i: int, stance=START) -> StepRequest:
    return StepRequest(t=0.5 * i, i=i, left=tuple(stance.left), right=tuple(stance.right))


def robot_state(x=0.0, y=0.0, yaw=0.0) -> RobotState:
    return RobotState(
        t=1.0,
        base=(x, y, 0.23, 0.0, 0.0, yaw),
        left_foot=(x, y + 0.044, 0.0, yaw),
        right_foot=(x, y - 0.044, 0.0, yaw),
        contacts=Contacts(left=True, right=True),
        cop=None,
        fallen=False,
        step=0,
    )


def target(x, y, theta=0.0, frame="world") -> Target:
    return Target(t=1.0, x=x, y=y, theta=theta, frame=frame, source="test")


def test_a_request_is_answered_for_its_step_and_again_when_the_target_changes():
    node = NavigatorNode(PARAMS)
    assert node.on_step_request(request(3)) == []  # no target yet: nothing to say
    first = node.on_target(target(0.5, 0.0))
    assert len(first) == 1 and first[0].i == 3 and first[0].swing is not None
    second = node.on_target(target(0.0, 0.5))
    assert second[0].i == 3 and second[0] != first[0]  # step 3 has not started: replanned
    assert second[0].target == (0.0, 0.5, 0.0)


def test_stop_stands_in_the_canonical_stance_where_the_current_step_ends():
    node = NavigatorNode(PARAMS)
    node.on_target(target(1.0, 0.0))
    [walking] = node.on_step_request(request(1))
    [stop] = node.on_stop(StopCommand(t=1.0, source="test"))
    assert walking.swing is not None
    assert stop.i == 1 and stop.swing is None  # already canonical there: stand
    assert stop.target[:2] == pytest.approx((0.0, 0.0))


def test_a_robot_frame_target_is_taken_from_the_measured_base():
    node = NavigatorNode(PARAMS)
    with pytest.raises(TargetRejected):
        node.on_target(target(0.3, 0.0, frame="robot"))
    node.on_robot_state(robot_state(1.0, 2.0, math.pi / 2))
    node.on_step_request(request(1))
    [milestone] = node.on_target(target(0.3, 0.0, 0.5, frame="robot"))
    assert milestone.target == pytest.approx((1.0, 2.3, math.pi / 2 + 0.5))


def test_a_target_outside_the_workspace_is_refused_by_the_navigator_itself():
    node = NavigatorNode(PARAMS, workspace_radius=2.0)
    with pytest.raises(TargetRejected, match="workspace"):
        node.on_target(target(3.0, 0.0))
    assert node.navigator.target is None


def test_the_deadman_stops_once_the_operator_heartbeat_is_lost_for_half_a_second():
    node = NavigatorNode(PARAMS, deadman=DeadMan(timeout=0.5))
    node.on_target(target(1.0, 0.0))
    node.on_step_request(request(1))
    assert node.on_tick(10.0) == []  # never armed: REST clients send no heartbeat
    node.on_heartbeat(Heartbeat(t=0.0, source="op", seq=0), now=10.0)
    assert node.on_tick(10.4) == []
    [announced, stop] = node.on_tick(10.6)
    assert isinstance(announced, StopCommand) and announced.source == "navigator"
    assert "heartbeat" in announced.reason  # on railstep/stop, so the recording has it
    assert stop.target[:2] == pytest.approx((0.0, 0.0))
    assert node.on_tick(11.0) == []  # fires once, disarmed until the operator is back


def test_the_navigator_process_answers_over_zenoh_and_survives_garbage():
    endpoint = free_tcp_endpoint()
    bus = ZenohBus(build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "services.navigator",
            "--mode",
            "client",
            "--connect",
            endpoint,
            "--no-multicast-scouting",
        ],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        inbox = Inbox()
        bus.subscribe(MILESTONE_KEY, inbox)
        assert bus.wait_for_services(["navigator"], timeout_s=20)
        bus.publish_raw(TARGET_KEY, b"{not json")
        bus.publish_raw(STEP_REQUEST_KEY, b'{"t": 0, "i": "one"}')

        def ask() -> bool:
            bus.publish(STEP_REQUEST_KEY, request(7))
            bus.publish(TARGET_KEY, target(0.4, 0.1, 0.3))
            return bool(inbox.items)

        assert wait_until(ask)
        milestone = inbox.messages()[0]
        assert milestone.i == 7 and milestone.target == pytest.approx((0.4, 0.1, 0.3))
        assert proc.poll() is None
        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
        assert time.monotonic() - start < 2.0
    finally:
        if proc.poll() is None:
            proc.kill()
        bus.close()
    assert "Traceback" not in proc.stderr.read()


def test_a_replanned_step_keeps_the_foot_already_announced():
    fresh = NavigatorNode(PARAMS)
    fresh.on_step_request(request(2))
    [right_first] = fresh.on_target(target(0.3, -0.1))
    node = NavigatorNode(PARAMS)
    node.on_step_request(request(2))
    [left_first] = node.on_target(target(0.3, 0.1))
    [replanned] = node.on_target(target(0.3, -0.1))
    assert right_first.swing == "right" and left_first.swing == "left"
    assert replanned.swing == "left" and replanned.target[:2] == pytest.approx((0.3, -0.1))
    [next_step] = node.on_step_request(request(3, START))
    assert next_step.swing == "right"  # a new step chooses its foot afresh


def test_measured_feet_within_millimetres_of_the_canonical_stance_stand_still():
    node = NavigatorNode(PARAMS)
    nudged = START._replace(left=START.left._replace(x=START.left.x + 0.002))
    node.on_step_request(request(4, nudged))
    [milestone] = node.on_target(target(0.0, 0.0))
    assert milestone.swing is None
