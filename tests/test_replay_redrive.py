"""Re-drive: the navigator's inputs of a recorded run (its targets and the pattern generator's
step requests, which carry the measured feet) replayed into a fresh navigator on a fresh bus
give the same milestones: same feet to 1e-9, same order."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from planar import Pose2, canonical_stance
from schemas import MILESTONE_KEY, STEP_REQUEST_KEY, TARGET_KEY, StepRequest, Target
from services.common.bus import ZenohBus
from services.common.mcap_log import read_recording
from services.navigator.robot_params import robot_navigator_params
from tests.processes import client_bus, client_flags, start, stop
from tests.test_bus import Inbox, free_tcp_endpoint

PATIENCE_S = 60.0
ROBOT = robot_navigator_params()
TARGETS = {1: (0.4, 0.1, 0.5), 5: (0.1, -0.3, -1.0), 9: (0.6, 0.2, 2.5)}  # at request i


def drive(bus: ZenohBus, milestones: Inbox) -> None:
    """A pattern generator that walks perfectly: each request starts from the last answer.
    Inputs are 50 ms apart, so that a replay at rate 1 keeps their order across keys."""
    stance = canonical_stance(Pose2(0.0, 0.0, 0.0), ROBOT.p_fc, ROBOT.theta_fb)

    def request(i: int) -> StepRequest:
        return StepRequest(t=0.5 * i, i=i, left=tuple(stance.left), right=tuple(stance.right))

    def target(i: int) -> Target:
        x, y, theta = TARGETS[i]
        return Target(t=0.5 * i, x=x, y=y, theta=theta, source="test")

    for _ in range(round(PATIENCE_S / 0.1)):  # until the navigator hears us: subscriptions
        bus.publish(STEP_REQUEST_KEY, request(1))  # propagate lazily
        time.sleep(0.05)
        bus.publish(TARGET_KEY, target(1))
        time.sleep(0.05)
        if milestones.items:
            break
    for i in range(2, 13):
        if i in TARGETS:
            bus.publish(TARGET_KEY, target(i))
            time.sleep(0.05)
        answered = len(milestones.items)
        bus.publish(STEP_REQUEST_KEY, request(i))
        assert milestones.wait_for(lambda items, n=answered, i=i: any(
            m.i == i for _, m in items[n:]))  # fmt: skip
        answer = [m for m in milestones.messages() if m.i == i][-1]
        stance = type(stance)(Pose2(*answer.left), Pose2(*answer.right))
        time.sleep(0.05)


def test_replaying_the_navigator_inputs_into_a_fresh_navigator_gives_the_same_milestones(tmp_path):
    router = free_tcp_endpoint()
    recording = (
        start("services.router", "--listen", router),
        start("services.navigator", *client_flags(router)),
        start(
            "services.recorder", "--log-dir", str(tmp_path), "--no-foxglove", *client_flags(router)
        ),
    )
    try:
        with client_bus(router) as bus:
            assert bus.wait_for_services(["navigator", "recorder"], PATIENCE_S)
            live = Inbox()
            bus.subscribe(MILESTONE_KEY, live)
            drive(bus, live)
    finally:
        stop(recording)
    [log] = list(tmp_path.glob("*.mcap"))
    recorded = [r.message for r in read_recording(log, keys=[MILESTONE_KEY])]
    inputs = [r for r in read_recording(log, keys=[TARGET_KEY, STEP_REQUEST_KEY])]
    assert len(recorded) >= 12 and inputs

    fresh_router = free_tcp_endpoint()
    fresh = [
        start("services.router", "--listen", fresh_router),
        start("services.navigator", *client_flags(fresh_router)),
    ]
    try:
        with client_bus(fresh_router) as bus:
            assert bus.wait_for_services(["navigator"], PATIENCE_S)
            replayed = Inbox()
            bus.subscribe(MILESTONE_KEY, replayed)
            replay = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "operator_cli.cli",
                    "replay",
                    str(log),
                    "--topics",
                    TARGET_KEY,
                    STEP_REQUEST_KEY,
                    "--prefix",
                    "",
                    "--rate",
                    "1",
                    "--quiet",
                    *client_flags(fresh_router),
                ],
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert replay.returncode == 0, replay.stderr
            assert replayed.wait_for(lambda items: any(m.i == 12 for _, m in items))
    finally:
        stop(fresh)
    # The handshake (step 1, repeated until heard) may reach either side's subscribers a
    # different number of times; the driven steps 2-12 were each sent once, after it.
    recorded = [m for m in recorded if m.i >= 2]
    again = [m for m in replayed.messages() if m.i >= 2]
    assert [m.i for m in again] == [m.i for m in recorded]
    for ours, theirs in zip(again, recorded, strict=True):
        assert ours.swing == theirs.swing
        for field in ("left", "right", "com", "target"):
            assert getattr(ours, field) == pytest.approx(getattr(theirs, field), abs=1e-9)
