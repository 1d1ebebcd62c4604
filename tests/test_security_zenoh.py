"""deploy/zenoh on real sessions: a router opened in-process from ``router.json5``, clients
from the configs ``make_secrets.py`` writes. Wrong credentials are refused, the ACL lets
each user put only its own keys, an unauthenticated peer sees nothing, and a service process
runs through it all with ``ZENOH_CONFIG``."""

import json
import os
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from schemas import (
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    STEP_REQUEST_KEY,
    TARGET_KEY,
    Milestone,
    StepRequest,
    Target,
)
from services.common.bus import ZenohBus
from services.common.zenoh_config import open_session
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until
from tests.test_replay import write_recording

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy" / "zenoh"
SERVICES = (
    "operator", "api", "navigator", "pattern-generator", "robot", "recorder", "foxglove",
    "viewer", "replay",
)  # fmt: skip
# Who may put what: the ACL of router.json5 as a table (liveliness and logs aside).
COMMAND_KEYS = (
    "railstep/target",
    "railstep/stop",
    "railstep/steer",
    "railstep/operator/heartbeat",
)
STREAM_KEYS = (
    "railstep/milestone",
    "railstep/navigator/plan",
    "railstep/navigator/goal",
    "railstep/navigator/request",
    "railstep/joint/command",
    "railstep/robot/state",
    "railstep/robot/view",
    "railstep/joint/state",  # in the robot's blocks only: nobody may put it live
    "railstep/robot/ticks",
    "railstep/joint/commands",
)
BLOCK = zenoh.CongestionControl.BLOCK
REPLAYED_TARGET_KEY = "replay/" + TARGET_KEY  # what `railstep replay` puts, under its prefix
ALL_KEYS = COMMAND_KEYS + STREAM_KEYS + (REPLAYED_TARGET_KEY,)
MAY_PUT: dict[str, set[str]] = {
    "operator": {
        "railstep/target",
        "railstep/stop",
        "railstep/steer",
        "railstep/operator/heartbeat",
    },
    "api": {"railstep/target", "railstep/stop", "railstep/steer"},
    "navigator": {
        "railstep/milestone",
        "railstep/navigator/plan",
        "railstep/navigator/goal",
        "railstep/stop",
    },
    "pattern-generator": {
        "railstep/joint/command",
        "railstep/joint/commands",
        "railstep/navigator/request",
    },
    "robot": {"railstep/robot/state", "railstep/robot/view", "railstep/robot/ticks"},
    "recorder": set(),
    "foxglove": {"railstep/target", "railstep/steer"},
    "viewer": set(),
    "replay": {REPLAYED_TARGET_KEY},
}
REFUSED_TIMEOUT_MS = 500  # how long a refused client retries before zenoh.open gives up


def insert(config: zenoh.Config, key: str, value: object) -> zenoh.Config:
    config.insert_json5(key, json.dumps(value))
    return config


@pytest.fixture(scope="module")
def secrets_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zenoh") / "secrets"
    done = subprocess.run(
        [sys.executable, str(DEPLOY / "make_secrets.py"), "--out", str(out)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out


def router_config(secrets_dir: Path, endpoint: str) -> zenoh.Config:
    """deploy/zenoh/router.json5 as shipped, on a loopback endpoint with the test's secrets."""
    config = zenoh.Config.from_file(str(DEPLOY / "router.json5"))
    insert(config, "listen/endpoints", [endpoint])
    return insert(
        config, "transport/auth/usrpwd/dictionary_file", str(secrets_dir / "credentials.txt")
    )


@pytest.fixture(scope="module")
def router(secrets_dir) -> Iterator[str]:
    endpoint = free_tcp_endpoint()
    session = open_session(router_config(secrets_dir, endpoint))
    yield endpoint
    session.close()


def client_config(
    secrets_dir: Path, user: str, endpoint: str, timeout_ms: int = int(PATIENCE_S * 1000)
) -> zenoh.Config:
    config = zenoh.Config.from_file(str(secrets_dir / f"{user}.json5"))
    insert(config, "connect/endpoints", [endpoint])
    return insert(config, "connect/timeout_ms", timeout_ms)


def password_of(secrets_dir: Path, user: str) -> str:
    for line in (secrets_dir / "credentials.txt").read_text().splitlines():
        name, _, password = line.partition(":")
        if name == user:
            return password
    raise KeyError(user)


class Samples:
    """(key, payload) pairs a subscriber received, from zenoh's threads."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self._changed = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))
            self._changed.notify_all()

    def wait_for(
        self, predicate: Callable[[list[tuple[str, bytes]]], bool], timeout_s: float = PATIENCE_S
    ) -> bool:
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self.items), timeout_s)

    def payloads(self) -> set[bytes]:
        with self._changed:
            return {payload for _, payload in self.items}


@pytest.fixture(scope="module")
def sessions(router, secrets_dir) -> Iterator[dict[str, zenoh.Session]]:
    opened = {user: zenoh.open(client_config(secrets_dir, user, router)) for user in SERVICES}
    yield opened
    for session in opened.values():
        session.close()


def test_the_templates_hold_no_password_and_secrets_are_private(secrets_dir):
    for user in SERVICES:
        template = (DEPLOY / "clients" / f"{user}.json5").read_text()
        assert "REPLACE_WITH_MAKE_SECRETS" in template
        written = (secrets_dir / f"{user}.json5").read_text()
        assert password_of(secrets_dir, user) in written
        assert (secrets_dir / f"{user}.json5").stat().st_mode & 0o077 == 0
    passwords = [password_of(secrets_dir, user) for user in SERVICES]
    assert len(set(passwords)) == len(passwords) and min(map(len, passwords)) >= 32
    again = subprocess.run(
        [sys.executable, str(DEPLOY / "make_secrets.py"), "--out", str(secrets_dir)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert again.returncode == 2 and "--force" in again.stderr  # never overwritten silently


@pytest.mark.parametrize(
    ("user", "password"),
    [("api", "wrong"), ("api", ""), ("intruder", "x"), (None, None)],
    ids=["wrong-password", "empty-password", "unknown-user", "no-credentials"],
)
def test_wrong_credentials_are_refused(router, secrets_dir, user, password):
    config = client_config(secrets_dir, "api", router, timeout_ms=REFUSED_TIMEOUT_MS)
    if user is None:
        insert(config, "transport/auth/usrpwd", {"user": None, "password": None})
    else:
        insert(config, "transport/auth/usrpwd/user", user)
        insert(config, "transport/auth/usrpwd/password", password)
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(config)


def test_each_user_puts_only_its_own_keys(sessions):
    """Every user puts on every key, then a marker on a key it may use, on the same session
    (one link, one priority: in order); once a marker arrives, anything forbidden that was
    put before it would have too. A round counts once every marker and every allowed put of
    it is heard: make test once heard a round's markers but not its very first put (the
    operator's railstep/target), as when the viewer's subscription reaches a putter between
    two of its puts; a forbidden put missing from a whole round was refused, not lost. The
    puts block rather than drop under congestion for the same reason."""
    samples = Samples()
    # the viewer listens: a session hears its own puts without the router, so the listener
    # must not be one of the putters
    listeners = [
        sessions["viewer"].declare_subscriber(tree, samples)
        for tree in ("railstep/**", "replay/railstep/**")
    ]
    try:
        users = [user for user in SERVICES if user != "viewer"]
        marker_of = {user: f"railstep/log/{user}" for user in users}
        marker_of["replay"] = "replay/railstep/log/replay"

        def round_trip(n: int) -> bool:
            for user in users:
                session = sessions[user]
                for key in ALL_KEYS:
                    session.put(key, f"{user} {key} {n}".encode(), congestion_control=BLOCK)
                session.put(
                    marker_of[user], f"{user} marker {n}".encode(), congestion_control=BLOCK
                )
            expected = {(marker_of[user], f"{user} marker {n}".encode()) for user in users} | {
                (key, f"{user} {key} {n}".encode()) for user in users for key in MAY_PUT[user]
            }
            return samples.wait_for(lambda items: expected <= set(items), timeout_s=0.5)

        # subscriptions propagate asynchronously: rounds until one is heard whole
        done: list[int] = []

        def next_round() -> bool:
            done.append(len(done) + 1)
            return round_trip(done[-1])

        finished = wait_until(next_round)
        n = done[-1]
        received = samples.payloads()
        if not finished:  # an allowed put never got through (or a marker): name them
            missing = [(user, key) for user in users for key in MAY_PUT[user]
                       if f"{user} {key} {n}".encode() not in received]  # fmt: skip
            pytest.fail(f"{len(done)} rounds, none heard whole; last missing {missing}")
        for user in users:
            for key in ALL_KEYS:
                heard = f"{user} {key} {n}".encode() in received
                assert heard == (key in MAY_PUT[user]), f"{user} on {key}: heard={heard}"
    finally:
        for listener in listeners:
            listener.undeclare()


def test_a_viewer_may_subscribe_but_not_put(sessions):
    viewer_heard, recorder_heard = Samples(), Samples()
    subscribers = [
        sessions["viewer"].declare_subscriber("railstep/**", viewer_heard),
        sessions["recorder"].declare_subscriber("railstep/**", recorder_heard),
        sessions["recorder"].declare_subscriber("replay/railstep/**", recorder_heard),
    ]
    try:

        def viewer_hears() -> bool:
            sessions["api"].put(TARGET_KEY, b"api target")
            return viewer_heard.wait_for(lambda items: (TARGET_KEY, b"api target") in items)

        assert wait_until(viewer_hears)
        for key in ALL_KEYS + ("railstep/log/viewer", "railstep/alive/x"):
            sessions["viewer"].put(key, b"from the viewer")
        # the viewer can put nothing to order a marker after; the api's put, sent after
        # the viewer's, stands in for one
        sessions["api"].put(TARGET_KEY, b"after the viewer")
        assert recorder_heard.wait_for(lambda items: (TARGET_KEY, b"after the viewer") in items)
        assert b"from the viewer" not in recorder_heard.payloads()
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()


def test_the_router_drops_oversized_messages_and_keeps_the_link(sessions):
    samples = Samples()
    listener = sessions["viewer"].declare_subscriber("railstep/**", samples)
    api = sessions["api"]
    try:

        def delivered(marker: bytes) -> bool:
            api.put(TARGET_KEY, marker)
            return samples.wait_for(lambda items: (TARGET_KEY, marker) in items, timeout_s=0.2)

        assert wait_until(lambda: delivered(b"before"))
        for _ in range(5):  # 2 MiB, over the router's 1 MiB (rx/max_message_size let 5 of 5 by)
            api.put(TARGET_KEY, b"x" * (2 << 20))
        assert wait_until(lambda: delivered(b"after"))  # same session, same link: in order
        assert all(len(payload) < 1 << 20 for payload in samples.payloads())
        assert list(api.info.routers_zid())  # still connected
    finally:
        listener.undeclare()


def test_liveliness_only_for_ones_own_name(sessions):
    alive: list[tuple[str, bool]] = []
    changed = threading.Condition()

    def on_token(sample: zenoh.Sample) -> None:
        with changed:
            alive.append((str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))
            changed.notify_all()

    watcher = (
        sessions["viewer"]
        .liveliness()
        .declare_subscriber("railstep/alive/*", on_token, history=True)
    )
    robot = sessions["robot"].liveliness()
    spoofed = robot.declare_token("railstep/alive/navigator")  # forbidden: not its name
    own = robot.declare_token("railstep/alive/robot")  # then its own, on the same session
    try:
        with changed:
            assert changed.wait_for(lambda: ("railstep/alive/robot", True) in alive, PATIENCE_S)
            assert ("railstep/alive/navigator", True) not in alive
    finally:
        own.undeclare()
        spoofed.undeclare()
        watcher.undeclare()


def test_an_unauthenticated_peer_sees_nothing(router, sessions):
    config = zenoh.Config()
    insert(config, "mode", "peer")
    insert(config, "connect/endpoints", [router])
    insert(config, "scouting/multicast/enabled", False)
    insert(config, "connect/timeout_ms", REFUSED_TIMEOUT_MS)
    insert(config, "connect/exit_on_failure", False)
    peer = zenoh.open(config)  # a peer opens without its connection: it keeps retrying
    try:
        heard = Samples()
        subscriber = peer.declare_subscriber("railstep/**", heard)
        recorder_heard = Samples()
        witness = sessions["recorder"].declare_subscriber("railstep/**", recorder_heard)

        def witnessed() -> bool:
            sessions["api"].put(TARGET_KEY, b"for the authenticated")
            return recorder_heard.wait_for(lambda items: bool(items), timeout_s=0.2)

        assert wait_until(witnessed)
        assert list(peer.info.routers_zid()) == [] and list(peer.info.peers_zid()) == []
        assert heard.items == []
        subscriber.undeclare()
        witness.undeclare()
    finally:
        peer.close()


def test_a_service_runs_through_the_router_with_zenoh_config(router, secrets_dir):
    """The navigator with ZENOH_CONFIG=secrets/navigator.json5 (and --connect on top): the
    pattern generator's request and the operator's target in, its milestone out."""
    env = {**os.environ, "ZENOH_CONFIG": str(secrets_dir / "navigator.json5")}
    env["PYTHONUNBUFFERED"] = "1"
    command = [sys.executable, "-m", "services.navigator", "--connect", router]
    with (
        ZenohBus(client_config(secrets_dir, "pattern-generator", router)) as generator,
        ZenohBus(client_config(secrets_dir, "operator", router)) as operator,
        ZenohBus(client_config(secrets_dir, "viewer", router)) as viewer,
    ):
        milestones: list[Milestone] = []
        viewer.subscribe(MILESTONE_KEY, lambda _key, message: milestones.append(message))
        process = subprocess.Popen(
            command, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip
        try:
            assert viewer.wait_for_services(["navigator"], PATIENCE_S)

            def answered() -> bool:
                request = StepRequest(t=1.0, i=5, left=(0.0, 0.1, 0.0), right=(0.0, -0.1, 0.0))
                generator.publish(STEP_REQUEST_KEY, request)
                operator.publish(TARGET_KEY, Target(t=1.0, x=0.4, y=0.0, source="operator"))
                return any(milestone.i == 5 for milestone in milestones)

            assert wait_until(answered)
        finally:
            process.terminate()
            output, _ = process.communicate(timeout=PATIENCE_S)
        assert process.returncode == 0, output


def test_a_replay_reaches_the_replay_tree_and_never_the_live_one(router, secrets_dir, tmp_path):
    """`railstep replay` as the `replay` user: with ``--prefix ''`` (onto the live keys) the
    router drops all of it; run again with the default prefix right after, all of it
    arrives. The router forwards in order of arrival, so the first run's samples, had any
    passed, would have come before the second's."""
    recording = write_recording(tmp_path / "run.mcap", seconds=0.5)
    env = {**os.environ, "ZENOH_CONFIG": str(secrets_dir / "replay.json5")}
    command = [sys.executable, "-m", "operator_cli.cli", "replay", str(recording),
               "--rate", "0", "--quiet", "--connect", router]  # fmt: skip
    heard = Samples()
    with zenoh.open(client_config(secrets_dir, "viewer", router)) as viewer:
        for tree in ("railstep/**", "replay/railstep/**"):
            viewer.declare_subscriber(tree, heard)
        for prefix in ("", "replay"):
            done = subprocess.run(
                [*command, "--prefix", prefix], cwd=REPO, env=env, stdin=subprocess.DEVNULL,
                capture_output=True, text=True, timeout=60,
            )  # fmt: skip
            assert done.returncode == 0, done.stderr
        replayed_states = "replay/" + ROBOT_STATE_KEY
        assert heard.wait_for(lambda items: sum(k == replayed_states for k, _ in items) == 51)
    assert {key.split("/")[0] for key, _ in heard.items} == {"replay"}


def test_the_latched_robot_view_is_held_by_api_and_recorder_and_asked_by_the_robot(
    router, secrets_dir
):
    """A robot that restarts reads where the last one was through the secured router: the
    api's and the recorder's latches answer it; a viewer can neither hold nor ask."""
    from schemas import RESPAWN_KEY
    from services.common.bus import ZenohBus
    from tests.test_bus import robot_state, wait_until

    buses = {
        user: ZenohBus(client_config(secrets_dir, user, router))
        for user in ("api", "recorder", "robot", "viewer")
    }
    try:
        latches = [buses[user].latch(RESPAWN_KEY) for user in ("api", "recorder")]
        state = robot_state(7.5)
        assert wait_until(
            lambda: (
                buses["robot"].publish(RESPAWN_KEY, state)
                or buses["robot"].get_latest(RESPAWN_KEY, timeout_s=0.5) == state
            )
        )
        assert buses["viewer"].get_latest(RESPAWN_KEY, timeout_s=0.5) is None  # may not ask
        for latch in latches:
            latch.close()
        with buses["viewer"].latch(RESPAWN_KEY):  # it holds the view, may not answer
            buses["robot"].publish(RESPAWN_KEY, state)
            assert buses["robot"].get_latest(RESPAWN_KEY, timeout_s=0.5) is None
    finally:
        for bus in buses.values():
            bus.close()


def test_the_navigator_goal_is_put_by_the_navigator_latched_by_api_and_recorder_and_asked_by_it(
    router, secrets_dir
):
    """A navigator that restarts reads the last one's goal memory through the secured router:
    the api's and the recorder's latches answer it; the robot may neither ask, nor put a goal,
    nor answer with one."""
    from schemas import NAVIGATOR_GOAL_KEY, NavigatorGoal
    from services.common.bus import ZenohBus
    from tests.test_bus import wait_until

    buses = {
        user: ZenohBus(client_config(secrets_dir, user, router))
        for user in ("api", "recorder", "navigator", "robot")
    }
    try:
        latches = [buses[user].latch(NAVIGATOR_GOAL_KEY) for user in ("api", "recorder")]
        goal = NavigatorGoal(t=5.0, command="target", target=(1.0, 2.0, 0.5), deadman_armed=True)
        assert wait_until(
            lambda: (
                buses["navigator"].publish(NAVIGATOR_GOAL_KEY, goal)
                or buses["navigator"].get_latest(NAVIGATOR_GOAL_KEY, timeout_s=0.5) == goal
            )
        )
        assert buses["robot"].get_latest(NAVIGATOR_GOAL_KEY, timeout_s=0.5) is None  # may not ask
        fake = NavigatorGoal(t=9.0, command="stop", deadman_armed=False)
        with buses["robot"].latch(NAVIGATOR_GOAL_KEY):  # holds its own fake, may not answer
            buses["robot"].publish(NAVIGATOR_GOAL_KEY, fake)  # nor put it: dropped
            assert buses["navigator"].get_latest(NAVIGATOR_GOAL_KEY, timeout_s=0.5) == goal
        for latch in latches:
            latch.close()
        assert buses["navigator"].get_latest(NAVIGATOR_GOAL_KEY, timeout_s=0.5) is None
    finally:
        for bus in buses.values():
            bus.close()
