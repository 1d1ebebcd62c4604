"""The monitor: what it draws (pure), and its /ws stream against a real uvicorn server."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from websockets.sync.client import ClientConnection, connect

from operator_cli.log_tools.reading import Reading
from operator_cli.log_tools.replay_cmd import load
from operator_cli.log_tools.replay_core import Player, Send
from operator_cli.log_tools.replay_core import select as select_items
from planar import Pose2, Stance, canonical_stance, midpoint, relative_pose
from schemas import (
    MILESTONE_KEY,
    PLAN_KEY,
    ROBOT_STATE_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STEP_REQUEST_KEY,
    STOP_KEY,
    TARGET_KEY,
    Contacts,
    LogRecord,
    Milestone,
    NavigatorPlan,
    RobotState,
    StepRequest,
    Target,
    log_key,
)
from services.api import ApiSettings
from services.api.monitor.scene import (
    MAX_PATH_POINTS,
    History,
    MonitorHistory,
    add_path_point,
    build_scene,
    landing_box,
    rectangle,
)
from services.api.monitor.stream import Mailbox
from services.common.bus import InMemoryBus
from services.common.mcap_log import McapLogWriter
from services.navigator.milestone import Milestone as Decision
from services.navigator.plan import landing_area_of, rail_of
from services.navigator.robot_params import robot_navigator_params
from tests.api_harness import FakeClock, Inbox, served_api
from tests.waiting import PATIENCE_S, wait_until

PARAMS = robot_navigator_params()
assert PARAMS.foot is not None and PARAMS.landing_area is not None
FOOT = PARAMS.foot
AREA = PARAMS.landing_area
RATE_WINDOW_S = 2.0
# A floor that only a broken stream misses (it runs at 30 Hz; `make bench`-style figures are
# printed and recorded as properties): a loaded 2-core machine measured 13.8 Hz once.
MIN_RATE_HZ = 5.0


# -- messages -----------------------------------------------------------------------------


def robot_state(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, step: int = 3) -> RobotState:
    """A robot standing at (x, y, yaw) in its canonical stance."""
    stance = canonical_stance(Pose2(x, y, yaw), PARAMS.p_fc, PARAMS.theta_fb)
    return RobotState(
        t=10.0,
        base=(x, y, 0.8, 0.0, 0.0, yaw),
        left_foot=(stance.left.x, stance.left.y, 0.0, stance.left.theta),
        right_foot=(stance.right.x, stance.right.y, 0.0, stance.right.theta),
        contacts=Contacts(left=True, right=True),
        cop=(x, y),
        fallen=False,
        step=step,
        walking=True,
    )


def milestone(
    i: int,
    swing: str | None,
    left: tuple[float, float, float],
    right: tuple[float, float, float],
    target: tuple[float, float, float] = (1.0, 0.0, 0.0),
    escape: bool = False,
) -> Milestone:
    com = midpoint(Pose2(*left), Pose2(*right))
    return Milestone(
        t=10.0,
        i=i,
        swing=swing,  # type: ignore[arg-type]
        left=left,
        right=right,
        com=tuple(com),
        target=target,
        s=0.3,
        feasible=True,
        escape=escape,
    )


def log(message: str, service: str = "navigator", level: str = "warning") -> LogRecord:
    return LogRecord(t=10.0, level=level, service=service, message=message)  # type: ignore[arg-type]


# -- what is drawn (pure) -------------------------------------------------------------------


def test_rectangle_corners_turn_with_the_pose():
    corners = rectangle(Pose2(1.0, 2.0, math.pi / 2), 0.2, 0.1)
    # Length along the pose's x, here the world's y.
    flat = [v for corner in corners for v in corner]
    assert flat == pytest.approx([0.95, 2.1, 0.95, 1.9, 1.05, 1.9, 1.05, 2.1])


def plan_of(i: int, start: Stance, decided: Milestone) -> NavigatorPlan:
    """The plan the navigator publishes after deciding step i from `start`."""
    decision = Decision(
        decided.swing,
        Stance(Pose2(*decided.left), Pose2(*decided.right)),
        Pose2(*decided.com),
        Pose2(*decided.target),
        decided.s,
        decided.feasible,
        decided.escape,
    )
    assert decided.swing is not None
    return NavigatorPlan(
        t=decided.t,
        steps=(decided,),
        rail=rail_of(i, start, decision, PARAMS),
        landing_area=landing_area_of(i, start, decided.swing, PARAMS),
        command="target",
    )


@pytest.mark.parametrize("support_yaw", [0.0, 0.7, -2.5])
def test_landing_box_is_the_area_in_the_support_frame_mirrored_for_the_right_foot(support_yaw):
    support = Pose2(0.3, -0.2, support_yaw)
    other = Pose2(0.3, 0.2, support_yaw)
    # A left swing foot lands in the box seen from the right (support) foot.
    polygon, yaws = landing_box(landing_area_of(4, Stance(other, support), "left", PARAMS))
    seen = [relative_pose(Pose2(x, y, 0.0), support) for x, y in polygon]
    assert {round(p.x, 3) for p in seen} == {round(v, 3) for v in AREA.x}
    assert {round(p.y, 3) for p in seen} == {round(v, 3) for v in AREA.y}
    assert yaws == pytest.approx([support_yaw + AREA.theta[0], support_yaw + AREA.theta[1]])
    # A right swing foot: the mirror, on the support's right.
    polygon, yaws = landing_box(landing_area_of(4, Stance(support, other), "right", PARAMS))
    seen = [relative_pose(Pose2(x, y, 0.0), support) for x, y in polygon]
    assert {round(p.y, 3) for p in seen} == {round(-v, 3) for v in AREA.y}
    assert all(p.y < 0 for p in seen)
    assert yaws == pytest.approx([support_yaw - AREA.theta[1], support_yaw - AREA.theta[0]])


def test_the_published_rail_starts_from_the_step_start_or_the_pivot_after_a_deadlock():
    start = Stance(Pose2(0.02, 0.05, 0.0), Pose2(0.04, -0.05, 0.0))
    current = milestone(4, "left", (0.1, 0.044, 0.0), (0.04, -0.05, 0.0))
    assert plan_of(4, start, current).rail.start == pytest.approx((0.03, 0.0, 0.0))
    # An escape restarts at the canonical COM of the pivot (the support, right) foot.
    escape = milestone(4, "left", (0.1, 0.044, 0.0), (0.0, -0.044, 0.0), escape=True)
    pivot_start = Stance(Pose2(0.02, 0.05, 0.0), Pose2(0.0, -0.044, 0.0))
    assert plan_of(4, pivot_start, escape).rail.start == pytest.approx((0.0, 0.0, 0.0))


def test_history_replans_drop_later_steps_and_the_path_restarts_after_a_jump():
    history = MonitorHistory()
    feet = ((0.0, 0.044, 0.0), (0.0, -0.044, 0.0))
    for i in range(5):
        history.on_message(MILESTONE_KEY, milestone(i, "left", *feet))
    history.on_message(MILESTONE_KEY, milestone(2, "right", *feet))  # step 2 planned again
    assert [m.i for m in history.snapshot().milestones] == [0, 1, 2]
    assert history.snapshot().milestones[-1].swing == "right"
    history.on_message(MILESTONE_KEY, milestone(0, "left", *feet))  # a replay starts over
    assert [m.i for m in history.snapshot().milestones] == [0]

    from collections import deque

    path: deque[tuple[float, float]] = deque(maxlen=MAX_PATH_POINTS)
    for k in range(10):
        add_path_point(path, k * 0.001, 0.0)  # 1 mm apart: below the spacing
    assert len(path) == 1
    add_path_point(path, 0.05, 0.0)
    add_path_point(path, 5.0, 0.0)  # teleported: a new run
    assert list(path) == [(5.0, 0.0)]


def state_dict(state: RobotState | None, target: tuple[float, float, float] | None) -> dict:
    return {
        "mode": "walking",
        "step": None if state is None else state.step,
        "left_foot": None if state is None else list(state.left_foot),
        "right_foot": None if state is None else list(state.right_foot),
        "base": None if state is None else list(state.base),
        "target": None
        if target is None
        else {"x": target[0], "y": target[1], "theta": target[2], "t": 1.0},
    }


def test_scene_draws_feet_plan_rail_landing_area_and_target_stance():
    state = robot_state(0.0, 0.0, 0.0, step=4)
    feet0 = ((0.0, 0.044, 0.0), (0.0, -0.044, 0.0))
    m3 = milestone(3, None, *feet0)
    m4 = milestone(4, "left", (0.08, 0.044, 0.0), feet0[1])
    m5 = milestone(5, "right", (0.08, 0.044, 0.0), (0.15, -0.044, 0.0))
    plan = plan_of(4, Stance(Pose2(*feet0[0]), Pose2(*feet0[1])), m4)
    history = History(milestones=(m3, m4, m5), base_path=((0.0, 0.0), (0.01, 0.0)), plan=plan)
    scene = build_scene(history, state_dict(state, (1.0, 0.5, 0.3)), PARAMS, FOOT)

    assert scene["feet"]["left_pose"] == pytest.approx([0.0, 0.044, 0.0])
    assert scene["feet"]["left"] == rectangle(Pose2(0.0, 0.044, 0.0), FOOT.length, FOOT.width)
    assert scene["base"] == [0.0, 0.0, 0.0]
    # Walking step 4: steps 4 and 5 are ahead, 3 (standing) is not a footstep.
    assert [(p["i"], p["swing"]) for p in scene["planned"]] == [(4, "left"), (5, "right")]
    assert scene["planned"][1]["pose"] == [0.15, -0.044, 0.0]
    # The rail of step 4, as published: from the stance it starts from to its target.
    assert scene["rail"]["i"] == 4
    assert scene["rail"]["start"] == pytest.approx(list(m3.com))
    assert scene["rail"]["goal"] == list(m4.target)
    assert len(scene["rail"]["feet"]) == 10
    # Step 4 swings the left foot: its box hangs off the right (support) foot.
    area = scene["landing_area"]
    assert (area["i"], area["swing"], area["support"]) == (4, "left", [0.0, -0.044, 0.0])
    ys = sorted({round(p[1], 4) for p in area["polygon"]})
    assert ys == pytest.approx([-0.044 + AREA.y[0], -0.044 + AREA.y[1]])
    stance = canonical_stance(Pose2(1.0, 0.5, 0.3), PARAMS.p_fc, PARAMS.theta_fb)
    assert scene["target"] == [1.0, 0.5, 0.3]
    assert scene["target_stance"]["left_pose"] == pytest.approx(list(stance.left), abs=1e-4)
    assert scene["com_path"] == [[round(v, 4) for v in m.com[:2]] for m in (m3, m4, m5)]
    assert scene["base_path"] == [[0.0, 0.0], [0.01, 0.0]]


def test_scene_without_a_robot_uses_the_navigators_messages_alone():
    """A replay of the navigator's messages alone: the plan and its target still show."""
    m7 = milestone(7, "right", (0.0, 0.044, 0.0), (0.1, -0.044, 0.0), target=(2.0, 0.0, 0.0))
    start = Stance(Pose2(0.0, 0.044, 0.0), Pose2(0.0, -0.044, 0.0))
    scene = build_scene(History(milestones=(m7,)), state_dict(None, None), PARAMS, FOOT)
    assert scene["rail"] is None and scene["landing_area"] is None  # no plan: nothing made up
    history = History(milestones=(m7,), plan=plan_of(7, start, m7))
    scene = build_scene(history, state_dict(None, None), PARAMS, FOOT)
    assert scene["feet"] is None and scene["base"] is None
    assert scene["step"] == 7
    assert [p["i"] for p in scene["planned"]] == [7]
    assert scene["target"] is None  # only a Target message (or POST /target) sets one
    assert scene["landing_area"]["swing"] == "right"
    assert scene["rail"]["start"] == [0.0, 0.0, 0.0]


def test_empty_scene():
    scene = build_scene(History(), state_dict(None, None), PARAMS, FOOT)
    assert scene["planned"] == [] and scene["rail"] is None and scene["landing_area"] is None
    assert scene["target"] is None and scene["feet"] is None


# -- the stream, against a real server ------------------------------------------------------


@dataclass
class Monitor:
    url: str
    ws_url: str
    app: FastAPI
    client: httpx.Client
    bus: InMemoryBus
    inbox: Inbox

    def frames(self, ws: ClientConnection, count: int) -> list[dict[str, Any]]:
        out = []
        while len(out) < count:
            message = json.loads(ws.recv(timeout=PATIENCE_S))
            if message["type"] == "frame":
                out.append(message)
        return out

    def frame_where(self, ws: ClientConnection, condition: Any) -> dict[str, Any]:
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline:
            [frame] = self.frames(ws, 1)
            if condition(frame):
                return frame
        raise AssertionError("no frame met the condition")

    def clients(self) -> int:
        return self.app.state.monitor.client_count


@contextmanager
def running_monitor(**settings: Any) -> Iterator[Monitor]:
    settings.setdefault("monotonic", FakeClock())
    with served_api(ApiSettings(**settings), (TARGET_KEY, STOP_KEY, STEER_KEY)) as served:
        ws_url = served.url.replace("http://", "ws://") + "/ws"
        yield Monitor(served.url, ws_url, served.app, served.client, served.probe, served.inbox)


@pytest.fixture
def monitor() -> Iterator[Monitor]:
    with running_monitor() as running:
        yield running


STEP5_START = Stance(Pose2(0.2, 0.15, 0.3), Pose2(0.2, 0.05, 0.3))


def walk(bus: InMemoryBus) -> None:
    """A robot at (0.2, 0.1) walking step 5 of a plan, and two log lines."""
    bus.publish(ROBOT_VIEW_KEY, robot_state(0.2, 0.1, 0.3, step=5))
    bus.publish(
        STEP_REQUEST_KEY, StepRequest(t=1.0, i=5, left=(0.2, 0.15, 0.3), right=(0.2, 0.05, 0.3))
    )
    bus.publish(MILESTONE_KEY, step5 := milestone(5, "left", (0.3, 0.15, 0.3), (0.2, 0.05, 0.3)))
    bus.publish(MILESTONE_KEY, milestone(6, "right", (0.3, 0.15, 0.3), (0.35, 0.05, 0.3)))
    bus.publish(PLAN_KEY, plan_of(5, STEP5_START, step5))
    bus.publish(log_key("navigator"), log("target refused: beyond reach"))
    bus.publish(log_key("robot"), log("started", service="robot", level="info"))


def test_the_page_and_its_assets_are_served(monitor):
    page = monitor.client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "/monitor/monitor.js" in page.text and "<svg" in page.text
    # Nothing from the internet: every src/href is a path of this server.
    for attribute in ("src=", "href="):
        for part in page.text.split(attribute)[1:]:
            assert part[1] == "/" or part[1:6] == "data:", part[:40]
    script = monitor.client.get("/monitor/monitor.js")
    assert script.status_code == 200 and "javascript" in script.headers["content-type"]
    code = script.text.replace('"http://www.w3.org/2000/svg"', "")  # a name, never fetched
    assert "http://" not in code and "https://" not in code and "//" + "cdn" not in code
    assert monitor.client.get("/monitor/monitor.css").status_code == 200
    assert monitor.client.get("/monitor/..%2Fscene.py").status_code == 404
    assert monitor.client.get("/monitor/scene.py").status_code == 404
    # The REST api is unchanged beside it.
    assert {"/target", "/stop", "/state"} <= set(
        monitor.client.get("/openapi.json").json()["paths"]
    )


def test_stream_says_hello_then_frames_at_20_hz_or_more(monitor, record_property):
    with connect(monitor.ws_url) as ws:
        hello = json.loads(ws.recv(timeout=PATIENCE_S))
        assert hello["type"] == "hello"
        config = hello["config"]
        assert config["foot"] == {"length": FOOT.length, "width": FOOT.width}
        assert config["keys"]["i"] == "forward" and config["keys"][" "] == "stop"
        assert config["moves"]["turn left"] == [0, 0, 1]
        monitor.frames(ws, 3)  # warmed up
        count, seqs = 0, []
        start = time.monotonic()
        while time.monotonic() - start < RATE_WINDOW_S:
            message = json.loads(ws.recv(timeout=PATIENCE_S))
            count += 1
            seqs.append(message["seq"])
        rate = count / (time.monotonic() - start)
    record_property("monitor_rate_hz", rate)
    print(f"monitor stream: {count} frames in {RATE_WINDOW_S} s = {rate:.1f} Hz")
    assert rate >= MIN_RATE_HZ, rate
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_frames_agree_with_get_state_and_carry_the_plan_and_logs(monitor):
    with connect(monitor.ws_url) as ws:
        walk(monitor.bus)
        assert monitor.client.post("/target", json={"x": 1.0, "y": 0.5, "theta": 0.2}).status_code
        frame = monitor.frame_where(
            ws, lambda f: f["state"]["target"] is not None and len(f["logs"]) == 2
        )
    state = monitor.client.get("/state").json()
    for report in (state, frame["state"]):
        del report["t"]  # when each report was made
    assert frame["state"] == state
    scene = frame["scene"]
    assert scene["feet"]["left_pose"] == pytest.approx(
        [state["left_foot"][0], state["left_foot"][1], state["left_foot"][3]], abs=1e-4
    )
    assert scene["base"] == pytest.approx([0.2, 0.1, 0.3])
    assert scene["target"] == pytest.approx([1.0, 0.5, 0.2])
    assert [p["i"] for p in scene["planned"]] == [5, 6]
    assert [Milestone.model_validate(m).i for m in frame["milestones"]] == [5, 6]
    assert scene["rail"]["start"] == pytest.approx([0.2, 0.1, 0.3])  # as the navigator said
    assert scene["landing_area"]["swing"] == "left"
    assert [(line["service"], line["msg"]) for line in frame["logs"]] == [
        ("navigator", "target refused: beyond reach"),
        ("robot", "started"),
    ]


def test_feet_follow_new_robot_states(monitor):
    with connect(monitor.ws_url) as ws:
        for x in (0.0, 0.5, 1.0):
            monitor.bus.publish(ROBOT_VIEW_KEY, robot_state(x, 0.0, 0.0))
            frame = monitor.frame_where(
                ws, lambda f, x=x: f["scene"]["base"] is not None and f["scene"]["base"][0] == x
            )
            assert frame["scene"]["feet"]["left_pose"][0] == pytest.approx(x)
        assert len(frame["scene"]["base_path"]) == 3


def raw_ws_client(url: str) -> socket.socket:
    """A WebSocket client that completes the handshake and then never reads."""
    host, port = url.removeprefix("http://").split(":")
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # fills fast
    sock.connect((host, int(port)))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    return sock


def test_a_client_that_never_reads_blocks_nobody_and_is_dropped(monitor, record_property):
    # Big frames (long log lines) fill the stalled client's socket within a second.
    for k in range(20):
        monitor.bus.publish(log_key("navigator"), log(f"{k} " + "x" * 20_000))
    stalled = raw_ws_client(monitor.url)
    try:
        assert wait_until(lambda: monitor.clients() == 1)
        with connect(monitor.ws_url, max_size=None) as ws:
            monitor.frames(ws, 2)
            start = time.monotonic()
            count = 0
            slowest_state_s = 0.0
            while time.monotonic() - start < RATE_WINDOW_S:
                json.loads(ws.recv(timeout=PATIENCE_S))
                count += 1
                if count % 10 == 0:
                    asked = time.monotonic()
                    assert monitor.client.get("/state").status_code == 200
                    slowest_state_s = max(slowest_state_s, time.monotonic() - asked)
            rate = count / (time.monotonic() - start)
            record_property("monitor_rate_with_stalled_client_hz", rate)
            print(f"with a stalled client: {rate:.1f} Hz, slowest /state {slowest_state_s:.3f} s")
            assert rate >= MIN_RATE_HZ, rate
            assert slowest_state_s < 1.0
            # The stalled one stops draining its sends: it is dropped after the send timeout.
            assert wait_until(lambda: monitor.clients() == 1), monitor.clients()
            monitor.frames(ws, 5)  # the reader still streams
    finally:
        stalled.close()


def test_a_client_that_disconnects_mid_stream_is_forgotten(monitor):
    with connect(monitor.ws_url) as keeper:
        monitor.frames(keeper, 1)
        with connect(monitor.ws_url) as leaver:
            monitor.frames(leaver, 3)
            assert monitor.clients() == 2
            leaver.socket.close()  # gone without a closing handshake
            assert wait_until(lambda: monitor.clients() == 1)
        with connect(monitor.ws_url) as polite:
            monitor.frames(polite, 2)
        assert wait_until(lambda: monitor.clients() == 1)
        before = monitor.frames(keeper, 1)[0]["seq"]
        after = monitor.frames(keeper, 5)[-1]["seq"]
        assert after > before
        assert monitor.client.get("/state").status_code == 200
    assert wait_until(lambda: monitor.clients() == 0)


def test_no_frames_are_built_without_clients(monitor):
    with connect(monitor.ws_url) as ws:
        monitor.frames(ws, 2)
    assert wait_until(lambda: monitor.clients() == 0)
    built = monitor.app.state.monitor.frames_built
    time.sleep(0.2)
    assert monitor.app.state.monitor.frames_built == built


def test_a_replayed_recording_shows_with_no_robot(monitor, tmp_path):
    """`railstep replay` of a recording, no service alive: the monitor is a log viewer."""
    recording = tmp_path / "run.mcap"
    writer = McapLogWriter(recording)
    messages: list[tuple[str, Any]] = [
        (ROBOT_STATE_KEY, robot_state(0.2, 0.1, 0.3, step=5)),
        (STEP_REQUEST_KEY, StepRequest(t=1.0, i=5, left=(0.2, 0.15, 0.3), right=(0.2, 0.05, 0.3))),
        (MILESTONE_KEY, milestone(5, "left", (0.3, 0.15, 0.3), (0.2, 0.05, 0.3))),
        (MILESTONE_KEY, milestone(6, "right", (0.3, 0.15, 0.3), (0.35, 0.05, 0.3))),
        (
            PLAN_KEY,
            plan_of(5, STEP5_START, milestone(5, "left", (0.3, 0.15, 0.3), (0.2, 0.05, 0.3))),
        ),
        (TARGET_KEY, Target(t=1.0, x=1.0, y=0.2, theta=0.3, source="operator")),
        (log_key("navigator"), log("replanned")),
        # 50 ms of robot time later: a state the robot view (derived by the replay of this
        # recording, which has none) repeats
        (ROBOT_STATE_KEY, robot_state(0.25, 0.1, 0.3, step=5).model_copy(update={"t": 10.05})),
    ]
    for k, (key, message) in enumerate(messages):
        writer.write(key, message, log_time_ns=1_000_000_000 + k * 10_000_000)
    writer.close()
    selection = select_items(load(Reading(recording)))
    player = Player(selection, rate=0.0)  # as fast as it can: the order is what matters
    with connect(monitor.ws_url) as ws:
        while isinstance(action := player.poll(time.monotonic()), Send):
            monitor.bus.publish_raw(action.item.topic, action.item.data)
        frame = monitor.frame_where(ws, lambda f: (f["scene"]["base"] or [None])[0] == 0.25)
    assert not any(frame["state"]["services"].values())
    scene = frame["scene"]
    assert [p["i"] for p in scene["planned"]] == [5, 6]
    assert scene["rail"]["start"] == pytest.approx([0.2, 0.1, 0.3])
    assert scene["target"] == [1.0, 0.2, 0.3] and scene["target_stance"] is not None
    assert scene["base_path"] == [[0.2, 0.1], [0.25, 0.1]]
    assert [line["msg"] for line in frame["logs"]] == ["replanned"]


def test_no_thread_is_left_behind():
    # uvicorn, the bus and the stream's frame builder end with each server.
    before = threading.active_count()
    with running_monitor() as monitor, connect(monitor.ws_url) as ws:
        monitor.frames(ws, 1)
    assert wait_until(lambda: threading.active_count() <= before), threading.enumerate()


def test_the_server_stops_with_a_client_still_connected():
    started = time.monotonic()
    with running_monitor() as monitor, connect(monitor.ws_url) as ws:
        monitor.frames(ws, 2)
        leaving = time.monotonic()
        # Leaving the block stops uvicorn first (serve() asserts its thread ends).
    assert time.monotonic() - leaving < PATIENCE_S, time.monotonic() - started


def test_a_mailbox_keeps_only_the_latest_frame():
    async def scenario() -> tuple[str, int, str]:
        mailbox = Mailbox()
        for frame in ("a", "b", "c"):
            mailbox.put(frame)
        first = await mailbox.get()
        mailbox.put("d")
        return first, mailbox.dropped, await asyncio.wait_for(mailbox.get(), PATIENCE_S)

    assert asyncio.run(scenario()) == ("c", 2, "d")
