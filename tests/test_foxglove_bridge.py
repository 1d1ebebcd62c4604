"""The Foxglove bridge: its pure core, then the real bridge process on real zenoh, spoken to by a
WebSocket client of the Foxglove protocol (tests/foxglove_client.py)."""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from schemas import (
    MILESTONE_KEY,
    ROBOT_TICKS_KEY,
    STEER_KEY,
    TARGET_KEY,
    LogRecord,
    RobotTick,
    RobotTicks,
    Steer,
    Target,
    log_key,
)
from schemas.rates import STEER_REPEAT_PERIOD_S
from services.foxglove_bridge.core import (
    ClientChannels,
    ClientMessageError,
    RateLimitedLog,
    SteerHold,
    command_of,
    steer_from_twist,
    target_from_pose_stamped,
    yaw_of,
)
from services.recorder.core import BODY_TOPIC, FOXGLOVE_TOPICS, LOG_TOPIC, SCENE_TOPIC, TF_TOPIC
from services.recorder.foxglove_schemas import foxglove_schema
from tests import processes
from tests.foxglove_client import SUBPROTOCOLS, FoxgloveClient, pose_stamped, twist
from tests.test_bus import PATIENCE_S, Inbox, free_tcp_endpoint, wait_until
from tests.test_recorder import joint_state, milestone, robot_state, schema_errors


def data(payload) -> bytes:
    return json.dumps(payload).encode()


# -- the core: client messages -> railstep commands ----------------------------------------------


def test_a_twist_maps_onto_the_stick_clamped_to_its_range():
    steer = steer_from_twist(data(twist(x=0.5, y=-0.25, yaw=0.75)), 12.0)
    assert (steer.t, steer.x, steer.y, steer.yaw, steer.source) == (
        12.0,
        0.5,
        -0.25,
        0.75,
        "foxglove",
    )
    clamped = steer_from_twist(data(twist(x=3.0, y=-2.0, yaw=-9.0)), 0.0)
    assert (clamped.x, clamped.y, clamped.yaw) == (1.0, -1.0, -1.0)
    # axes the robot has no use for are ignored; missing ones are 0
    assert steer_from_twist(data({"linear": {"x": 1, "z": 5}, "angular": {"x": 3}}), 0.0) == Steer(
        t=0.0, x=1.0, y=0.0, yaw=0.0, source="foxglove"
    )
    assert steer_from_twist(data({"linear": {}, "angular": {}}), 0.0).centred
    stamped = data({"header": {"frame_id": ""}, "twist": twist(x=-0.5)})
    assert steer_from_twist(stamped, 0.0, stamped=True).x == -0.5


@pytest.mark.parametrize(
    ("payload", "words"),
    [
        (b"{not json", "not JSON"),
        (b"\xff\xfe", "not JSON"),
        (b"[1, 2]", "JSON object"),
        (data({"linear": {"x": "fast"}}), "linear.x must be a number"),
        (data({"linear": {"x": True}}), "linear.x must be a number"),
        (b'{"linear": {"x": NaN}}', "finite"),
        (b'{"angular": {"z": Infinity}}', "finite"),
        (data({"linear": [1, 0, 0]}), "linear must be an object"),
    ],
    ids=["garbage", "not-utf8", "array", "string", "bool", "nan", "infinity", "vector-as-list"],
)
def test_a_malformed_twist_is_refused_with_what_is_wrong(payload, words):
    with pytest.raises(ClientMessageError, match=words):
        steer_from_twist(payload, 0.0)


def test_a_pose_stamped_is_a_world_target_facing_the_quaternion_yaw():
    target = target_from_pose_stamped(
        data(pose_stamped(1.5, -0.5, 2.0)), 3.0, workspace_radius_m=10
    )
    assert target == Target(t=3.0, x=1.5, y=-0.5, theta=2.0, frame="world", source="foxglove")
    assert target.theta == pytest.approx(2.0)
    # a quaternion turned through more than pi: theta comes back wrapped
    assert yaw_of((0.0, 0.0, math.sin(3.5 / 2), math.cos(3.5 / 2))) == pytest.approx(3.5 - math.tau)
    # an unnormalised quaternion gives the same heading; roll and pitch do not leak into it
    assert yaw_of((0.0, 0.0, 2.0, 2.0)) == pytest.approx(math.pi / 2)
    tilted = (math.sin(0.1), 0.0, 0.0, math.cos(0.1))  # 0.2 rad of roll, no yaw
    assert yaw_of(tilted) == pytest.approx(0.0)
    no_orientation = {"header": {"frame_id": ""}, "pose": {"position": {"x": 1, "y": 2}}}
    assert target_from_pose_stamped(data(no_orientation), 0.0, workspace_radius_m=10).theta == 0.0


@pytest.mark.parametrize(
    ("payload", "words"),
    [
        (pose_stamped(1.0, 0.0, 0.0, frame_id="pelvis"), "not the world"),
        (pose_stamped(11.0, 0.0, 0.0), "beyond the workspace radius of 10 m"),
        ({"header": {}, "pose": {"orientation": {"w": 1}}}, "pose.position is missing"),
        ({"pose": {"position": {"x": 1, "y": 0}, "orientation": {"w": 0}}}, "zero quaternion"),
        ({"pose": {"position": {"x": None, "y": 0}}}, "pose.position.x must be a number"),
    ],
    ids=["other-frame", "far", "no-position", "zero-quaternion", "null"],
)
def test_a_pose_stamped_the_robot_cannot_take_is_refused(payload, words):
    with pytest.raises(ClientMessageError, match=words):
        target_from_pose_stamped(data(payload), 0.0, workspace_radius_m=10.0)


def test_channels_are_understood_by_schema_name_in_json_only():
    assert command_of("geometry_msgs/Twist", "json") == "steer"
    assert command_of("geometry_msgs/msg/Twist", "json") == "steer"
    assert command_of("geometry_msgs/msg/PoseStamped", "json") == "target"
    with pytest.raises(ClientMessageError, match="not understood"):
        command_of("geometry_msgs/PoseWithCovarianceStamped", "json")
    with pytest.raises(ClientMessageError, match="encoding 'cdr'"):
        command_of("geometry_msgs/msg/Twist", "cdr")
    clients = ClientChannels(workspace_radius_m=10.0)
    clients.advertise(1, 5, "/cmd_vel", "json", "geometry_msgs/Twist")
    assert clients.to_command(1, 5, data(twist(x=1)), 0.0).x == 1.0
    with pytest.raises(ClientMessageError, match="did not advertise"):
        clients.to_command(2, 5, data(twist(x=1)), 0.0)  # another client's channel id
    with pytest.raises(ClientMessageError, match="'/cmd_vel'"):
        clients.to_command(1, 5, b"{", 0.0)  # says which channel it came on
    with pytest.raises(ClientMessageError):
        clients.advertise(1, 5, "/cmd_vel", "json", "std_msgs/String")  # refused: forgotten
    with pytest.raises(ClientMessageError, match="did not advertise"):
        clients.to_command(1, 5, data(twist(x=1)), 0.0)
    clients.advertise(1, 6, "/goal", "json", "geometry_msgs/PoseStamped")
    assert clients.unadvertise(1, 6) is False  # a goal channel leaving stops nothing
    clients.advertise(1, 5, "/cmd_vel", "json", "geometry_msgs/Twist")
    assert clients.unadvertise(1, 5) is True and clients.unadvertise(1, 5) is False


def test_a_held_stick_repeats_until_the_hold_runs_out():
    hold = SteerHold(hold_s=1.5, repeat_s=0.1)
    forward = Steer(t=1.0, x=1.0, y=0.0, yaw=0.0, source="foxglove")
    assert hold.update(forward, now=10.0) is forward
    assert hold.due(10.05, t=1.05) is None  # just sent
    again = hold.due(10.125, t=1.125)
    assert again is not None and again.x == 1.0 and again.t == 1.125
    assert hold.due(10.15, t=1.15) is None
    assert hold.due(11.5, t=2.5) is not None  # 1.5 s after the last Twist: still held
    assert hold.due(11.51, t=2.51) is None and hold.due(12.0, t=3.0) is None  # let go
    assert hold.release(3.0) is None  # nothing held: nothing to send
    hold.update(forward, now=20.0)
    stop = hold.release(4.0)
    assert stop is not None and stop.centred and stop.t == 4.0
    assert hold.due(20.2, t=4.2) is None
    hold.update(Steer(t=5.0, x=0.0, y=0.0, yaw=0.0, source="foxglove"), now=30.0)
    assert hold.due(30.2, t=5.2) is None  # a centred stick is sent once, not repeated


def test_problems_are_logged_once_per_period_with_a_count_of_the_rest():
    limiter = RateLimitedLog(period_s=5.0)
    assert limiter.allow("message", 0.0) == 0
    assert [limiter.allow("message", t) for t in (1.0, 2.0, 3.0)] == [None, None, None]
    assert limiter.allow("advertise", 3.0) == 0  # each kind on its own
    assert limiter.allow("message", 5.0) == 3


# -- the real bridge on real zenoh ---------------------------------------------------------------


class Bridge:
    """Router and bridge processes (the bridge on a free port it logs), a test bus."""

    def __init__(self, tmp: Path, *extra: str) -> None:
        self.router = free_tcp_endpoint()
        self.stderr = tmp / "bridge.err"
        self.processes = [processes.start("services.router", "--listen", self.router)]
        self.processes.append(
            processes.start(
                "services.foxglove_bridge",
                "--port",
                "0",
                *extra,
                *processes.client_flags(self.router),
                stderr=self.stderr.open("w"),
            )
        )
        self.bus = processes.client_bus(self.router)
        assert self.bus.wait_for_services(["foxglove"], PATIENCE_S), self.log()
        found = re.search(r"serving Foxglove on (ws://127\.0\.0\.1:\d+)", self.log())
        assert found, self.log()
        self.url = found.group(1)

    def log(self) -> str:
        return self.stderr.read_text()

    def close(self) -> None:
        self.bus.close()
        processes.stop(self.processes)


@pytest.fixture(scope="module")
def bridge(tmp_path_factory) -> Iterator[Bridge]:
    running = Bridge(tmp_path_factory.mktemp("foxglove"))
    try:
        yield running
    finally:
        running.close()
    assert [p.returncode for p in running.processes] == [0, 0], running.log()


def publish_scene(bridge: Bridge, step: int) -> None:
    """What a running stack sends, a little of each: states and joints (the robot's block of
    ticks), a milestone, a log line."""
    joints = joint_state(step)
    tick = RobotTick(
        state=robot_state(step), positions=joints.positions, velocities=joints.velocities, age_s=0
    )
    bridge.bus.publish(ROBOT_TICKS_KEY, RobotTicks(t=tick.state.t, ticks=(tick,)))
    bridge.bus.publish(MILESTONE_KEY, milestone(step % 7))
    record = LogRecord(t=0.0, level="warning", service="navigator", message=f"note {step}")
    bridge.bus.publish(log_key("navigator"), record)


def test_the_scene_channels_are_advertised_and_streamed_after_subscribing(bridge):
    with FoxgloveClient(bridge.url) as client:
        assert client.ws.subprotocol in SUBPROTOCOLS
        assert client.receive_until(lambda: set(FOXGLOVE_TOPICS) <= set(client.channels))
        info = client.server_info
        assert info is not None and "clientPublish" in info["capabilities"]
        assert "json" in info["supportedEncodings"]
        for topic, schema_name in FOXGLOVE_TOPICS.items():
            channel = client.channels[topic]
            assert channel["encoding"] == "json" and channel["schemaName"] == schema_name
            assert channel["schemaEncoding"] == "jsonschema"
            assert json.loads(channel["schema"]) == foxglove_schema(schema_name)
        publish_scene(bridge, 0)
        time.sleep(0.3)
        assert client.messages == []  # nothing flows before a subscription
        client.subscribe(list(FOXGLOVE_TOPICS))
        step = 0

        def every_channel_heard() -> bool:
            nonlocal step
            step += 1
            publish_scene(bridge, step)
            client.receive_until(lambda: False, timeout=0.05)
            # A scene built before the bridge heard its first tick has no measured feet yet.
            return all(client.received(topic) for topic in FOXGLOVE_TOPICS) and {
                "feet/measured",
                "com/measured",
            } <= {e["id"] for m in client.received(SCENE_TOPIC) for e in m["entities"]}

        assert wait_until(every_channel_heard), {
            t: len(client.received(t)) for t in FOXGLOVE_TOPICS
        }
    for topic, schema_name in FOXGLOVE_TOPICS.items():
        strict = foxglove_schema(schema_name, strict=True)
        for message in client.received(topic):
            assert schema_errors(message, strict) == [], (topic, message)
    frames = {t["child_frame_id"] for m in client.received(TF_TOPIC) for t in m["transforms"]}
    assert {"pelvis", "left_sole", "right_sole"} <= frames
    entities = {e["id"] for m in client.received(SCENE_TOPIC) for e in m["entities"]}
    assert {"feet/measured", "com/measured", "footsteps/planned"} <= entities
    assert any(e["frame_locked"] for m in client.received(BODY_TOPIC) for e in m["entities"])
    logs = client.received(LOG_TOPIC)
    assert any(m["name"] == "navigator" and m["message"].startswith("note") for m in logs)


def test_a_published_twist_is_a_steer_on_zenoh_and_a_pose_a_target(bridge):
    steers, targets = Inbox(), Inbox()
    with (
        bridge.bus.subscribe(STEER_KEY, steers),
        bridge.bus.subscribe(TARGET_KEY, targets),
        FoxgloveClient(bridge.url) as client,
    ):
        assert client.receive_until(lambda: client.server_info is not None)
        client.advertise(1, "/cmd_vel", "geometry_msgs/Twist")
        client.advertise(2, "/move_base_simple/goal", "geometry_msgs/PoseStamped")

        def steered() -> bool:  # the bus's subscription reaches the bridge through the router
            client.publish(1, twist(x=2.0, yaw=-0.5))
            return steers.wait_for(lambda items: bool(items))

        assert wait_until(steered)
        _, steer = steers.items[-1]
        assert (steer.x, steer.y, steer.yaw, steer.source) == (1.0, 0.0, -0.5, "foxglove")
        assert abs(steer.t - time.time()) < 60  # the bridge's wall clock, as the api stamps
        client.publish(2, pose_stamped(0.4, 0.2, 1.0))
        assert targets.wait_for(lambda items: bool(items))
        _, target = targets.items[-1]
        assert (target.x, target.y, target.frame, target.source) == (0.4, 0.2, "world", "foxglove")
        assert target.theta == pytest.approx(1.0)
        # held: the stick is repeated while the Teleop panel's next message is due
        count = len(steers.items)
        assert steers.wait_for(lambda items: len(items) >= count + 3)
        # the client leaves while steering: the stick is released at once, not timed out
        client.unadvertise(1)
        assert steers.wait_for(lambda items: items[-1][1].centred)


def test_malformed_client_messages_are_logged_and_the_bridge_carries_on(bridge):
    logs, steers = Inbox(), Inbox()
    with (
        bridge.bus.subscribe(log_key("foxglove"), logs),
        bridge.bus.subscribe(STEER_KEY, steers),
        FoxgloveClient(bridge.url) as client,
    ):
        assert client.receive_until(lambda: client.server_info is not None)
        client.advertise(3, "/cmd_vel", "geometry_msgs/Twist")
        client.advertise(4, "/chatter", "std_msgs/String")

        def complained() -> bool:
            for bad in (b"{oops", data({"linear": {"x": "fast"}}), data({"angular": []})):
                client.publish(3, bad)
            client.publish(9, data(twist(x=1)))  # never advertised
            return logs.wait_for(lambda items: any("ignored" in r.message for _, r in items))

        assert wait_until(complained)
        first = next(record for _, record in logs.items if "ignored" in record.message)
        assert first.level == "warning" and "client" in first.message, first
        time.sleep(0.5)
        # rate-limited: a burst of bad messages is one line (and one for the channel refused)
        assert len([r for _, r in logs.items if "ignored a message" in r.message]) == 1
        assert "std_msgs/String" in bridge.log() and "not understood" in bridge.log()
        assert steers.items == []  # nothing malformed became a stick
        client.publish(3, twist(y=0.5))  # the same channel still works
        assert steers.wait_for(lambda items: bool(items) and items[-1][1].y == 0.5)
        client.publish(3, twist())  # and a centred stick stops
        assert steers.wait_for(lambda items: items[-1][1].centred)
    assert bridge.processes[1].poll() is None


def test_a_client_that_disconnects_while_steering_releases_the_stick(bridge):
    steers = Inbox()
    with bridge.bus.subscribe(STEER_KEY, steers):
        client = FoxgloveClient(bridge.url)
        assert client.receive_until(lambda: client.server_info is not None)
        client.advertise(1, "/cmd_vel", "geometry_msgs/Twist")

        def steered() -> bool:
            client.publish(1, twist(x=0.3))
            return steers.wait_for(lambda items: bool(items))

        assert wait_until(steered)
        client.close()  # no unadvertise: the connection just ends
        assert steers.wait_for(lambda items: items[-1][1].centred)
        held = len(steers.items)
        time.sleep(5 * STEER_REPEAT_PERIOD_S)
        assert len(steers.items) == held  # and it is not repeated after


def test_the_port_taken_is_a_clear_error_and_exit_1(bridge, tmp_path):
    port = bridge.url.rsplit(":", 1)[1]
    err = tmp_path / "second.err"
    second = processes.start(
        "services.foxglove_bridge",
        "--port",
        port,
        *processes.client_flags(bridge.router),
        stderr=err.open("w"),
    )
    try:
        assert second.wait(timeout=PATIENCE_S) == 1
    finally:
        processes.stop([second])
    assert f"cannot serve on 127.0.0.1:{port}" in err.read_text()
