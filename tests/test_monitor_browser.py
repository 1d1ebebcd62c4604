"""The monitor in a real headless browser (Debian's chromium through Playwright).

Loads the page from a real uvicorn server over an InMemoryBus, checks that the drawn feet
follow injected RobotStates, that a click-drag on the map and the operator's keys reach the
bus as Targets (and /state), and saves a screenshot for a person to look at. Under CI=true a
missing browser fails the test; elsewhere it is skipped, saying why.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from planar import Pose2, Stance, canonical_stance, midpoint
from schemas import (
    MILESTONE_KEY,
    PLAN_KEY,
    ROBOT_VIEW_KEY,
    STEP_REQUEST_KEY,
    Contacts,
    Milestone,
    NavigatorPlan,
    RobotState,
    StepRequest,
    StopCommand,
    Target,
    log_key,
)
from services.common.bus import InMemoryBus
from services.navigator.plan import landing_area_of, rail_of
from services.navigator.planner import Navigator
from services.navigator.robot_params import robot_navigator_params
from tests.test_monitor import MIN_RATE_HZ, RATE_WINDOW_S, Monitor, log, running_monitor
from tests.waiting import PATIENCE_S, wait_until

CHROMIUM = Path(os.environ.get("RAILSTEP_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REPO = Path(__file__).resolve().parent.parent
PARAMS = robot_navigator_params()
TIMEOUT_MS = PATIENCE_S * 1000


def _browser_missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    if not CHROMIUM.exists():
        return f"no browser at {CHROMIUM} (apt-get install chromium)"
    return None


MISSING = _browser_missing()
if MISSING is not None and os.environ.get("CI") != "true":
    pytest.skip(f"monitor browser test skipped: {MISSING}", allow_module_level=True)

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if MISSING is not None:
        # CI must run these tests: a missing browser there is a broken setup, not a skip.
        pytest.fail(f"CI=true but the monitor's browser test cannot run: {MISSING}")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True
        )
        yield browser
        browser.close()


@pytest.fixture
def monitor() -> Iterator[Monitor]:
    with running_monitor() as running:
        yield running


TOKEN = "s3cret-token-of-the-test"


@pytest.fixture
def monitor_with_token() -> Iterator[Monitor]:
    with running_monitor(api_token=TOKEN) as running:
        yield running


@pytest.fixture
def page(browser: Browser, monitor: Monitor) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(monitor.url + "/")
    page.wait_for_function("() => window.railstepMonitor && window.railstepMonitor.config")
    yield page
    context.close()
    assert not errors, errors


# -- a walk to draw: the real navigator's steps ------------------------------------------


def state_at(stance: Stance, step: int, walking: bool = True) -> RobotState:
    base = midpoint(stance.left, stance.right)
    return RobotState(
        t=20.0 + step * 0.5,
        base=(base.x, base.y, 0.8, 0.0, 0.0, base.theta),
        left_foot=(stance.left.x, stance.left.y, 0.0, stance.left.theta),
        right_foot=(stance.right.x, stance.right.y, 0.0, stance.right.theta),
        contacts=Contacts(left=True, right=True),
        cop=(base.x, base.y),
        fallen=False,
        step=step,
        walking=walking,
    )


def publish_walk(bus: InMemoryBus, target: Pose2, walked: int) -> Stance:
    """The navigator's first steps towards ``target`` from the canonical stance at the origin:
    milestones, step requests, robot states of the steps walked; the robot walks step
    ``walked``. Returns the measured stance."""
    navigator = Navigator(PARAMS)
    navigator.set_target(target)
    stance = canonical_stance(Pose2(0.0, 0.0, 0.0), PARAMS.p_fc, PARAMS.theta_fb)
    measured = stance
    for i in range(walked + 2):
        step = navigator.next_milestone(stance)
        left, right = step.stance.left, step.stance.right
        bus.publish(
            STEP_REQUEST_KEY,
            StepRequest(t=20.0, i=i, left=tuple(stance.left), right=tuple(stance.right)),
        )
        bus.publish(
            MILESTONE_KEY,
            Milestone(
                t=20.0 + i * 0.5,
                i=i,
                swing=step.swing,  # type: ignore[arg-type]
                left=tuple(left),
                right=tuple(right),
                com=tuple(step.com),
                target=tuple(step.target),
                s=step.s,
                feasible=step.feasible,
                escape=step.escape,
            ),
        )
        if i == walked:  # the navigator's plan: the rail and landing area it decided on
            assert step.swing is not None
            plan = NavigatorPlan(
                t=20.0,
                steps=(),
                rail=rail_of(i, stance, step, PARAMS),
                landing_area=landing_area_of(i, stance, step.swing, PARAMS),
                command="target",
            )
            bus.publish(PLAN_KEY, plan)
        if i <= walked:
            bus.publish(ROBOT_VIEW_KEY, state_at(stance, i))
            measured = stance
        stance = step.stance
    return measured


def drawn_left_foot(page: Page) -> tuple[float, float]:
    x = page.get_attribute("#foot-left", "data-x")
    y = page.get_attribute("#foot-left", "data-y")
    assert x is not None and y is not None
    return float(x), float(y)


def targets(monitor: Monitor) -> list[Target]:
    return monitor.inbox.of(Target)  # type: ignore[return-value]


# -- the tests ----------------------------------------------------------------------------


def test_feet_move_with_the_robot_state(page, monitor):
    stance = canonical_stance(Pose2(0.0, 0.0, 0.0), PARAMS.p_fc, PARAMS.theta_fb)
    monitor.bus.publish(ROBOT_VIEW_KEY, state_at(stance, 0))
    page.wait_for_function(
        "() => document.querySelector('#foot-left').dataset.x !== undefined", timeout=TIMEOUT_MS
    )
    assert drawn_left_foot(page) == pytest.approx((stance.left.x, stance.left.y), abs=1e-4)
    moved = canonical_stance(Pose2(0.3, 0.1, 0.4), PARAMS.p_fc, PARAMS.theta_fb)
    monitor.bus.publish(ROBOT_VIEW_KEY, state_at(moved, 1))
    page.wait_for_function(
        f"() => Math.abs(+document.querySelector('#foot-left').dataset.x - {moved.left.x}) < 1e-3",
        timeout=TIMEOUT_MS,
    )
    assert drawn_left_foot(page) == pytest.approx((moved.left.x, moved.left.y), abs=1e-4)
    points = page.get_attribute("#foot-left", "points")
    assert points and len(points.split()) == 4


def test_the_page_gets_20_frames_a_second_or_more(page, record_property):
    count = "() => window.railstepMonitor.framesReceived"
    page.wait_for_function(f"() => ({count})() > 3", timeout=TIMEOUT_MS)
    before, started = page.evaluate(count), time.monotonic()
    time.sleep(RATE_WINDOW_S)
    rate = (page.evaluate(count) - before) / (time.monotonic() - started)
    record_property("monitor_page_rate_hz", rate)
    print(f"monitor page: {rate:.1f} frames/s")
    assert rate >= MIN_RATE_HZ, rate


def test_commands_carry_the_token_typed_in_the_page(browser, monitor_with_token):
    monitor = monitor_with_token
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    try:
        page.goto(monitor.url + "/")
        page.wait_for_function("() => window.railstepMonitor.config", timeout=TIMEOUT_MS)
        drag(page, (0.5, 0.0), (0.8, 0.0))
        page.wait_for_function("() => window.railstepMonitor.sent.length === 1")
        assert page.evaluate("() => window.railstepMonitor.sent[0].status") == 401
        assert "token" in page.text_content("#notice")
        assert not targets(monitor)
        page.click("summary")
        page.fill("#token", TOKEN)
        drag(page, (0.5, 0.0), (0.8, 0.0))
        assert wait_until(lambda: len(targets(monitor)) == 1)
        assert targets(monitor)[0].x == pytest.approx(0.5, abs=0.01)
    finally:
        context.close()


# A gamepad the page reads through navigator.getGamepads(), moved by the test.
FAKE_GAMEPAD = """
window.__pad = {
  id: "railstep test pad", index: 0, connected: true, mapping: "standard", timestamp: 0,
  axes: [0, 0, 0, 0],
  buttons: Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0})),
};
navigator.getGamepads = () => [window.__pad, null, null, null];
"""


def sticks(monitor: Monitor) -> list:
    from schemas import Steer

    return monitor.inbox.of(Steer)


def test_a_gamepad_steers_streams_while_off_centre_and_stops(browser, tmp_path):
    from schemas import Steer

    with running_monitor(monotonic=time.monotonic) as monitor:
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        context.add_init_script(FAKE_GAMEPAD)
        page = context.new_page()
        try:
            page.goto(monitor.url + "/")
            page.wait_for_function("() => window.railstepMonitor.gamepad", timeout=TIMEOUT_MS)
            page.wait_for_function(
                "() => document.querySelector('#gamepad-status').textContent.includes('test pad')",
                timeout=TIMEOUT_MS,
            )
            time.sleep(0.3)
            assert sticks(monitor) == []  # a centred pad sends nothing

            # Left stick pushed up 0.8: forward, past the 0.12 dead zone, rescaled.
            page.evaluate("() => { window.__pad.axes = [0, -0.8, 0, 0]; }")
            forward = round((0.8 - 0.12) / 0.88, 3)
            assert wait_until(lambda: len(sticks(monitor)) >= 5), "no stream of sticks"
            held = sticks(monitor)
            assert all((s.x, s.y, s.yaw) == (forward, 0.0, 0.0) for s in held)
            assert all(s.source == "api" for s in held)
            assert float(page.get_attribute("#gamepad", "data-x")) == forward
            assert float(page.get_attribute("#stick-left", "cy")) == -forward  # drawn up

            # Released: exactly one centred stick, then silence.
            page.evaluate("() => { window.__pad.axes = [0, 0, 0, 0]; }")
            assert wait_until(lambda: sticks(monitor)[-1].centred)
            time.sleep(0.3)
            released = sticks(monitor)
            assert sum(s.centred for s in released) == 1 and released[-1].centred
            assert page.evaluate("() => window.railstepMonitor.gamepad.releases") == 1

            # Left stick to the left (y), right stick to the right (clockwise yaw).
            page.evaluate("() => { window.__pad.axes = [-0.5, 0, 0.6, 0]; }")
            left, turn = round(0.38 / 0.88, 3), -round(0.48 / 0.88, 3)
            assert wait_until(
                lambda: (sticks(monitor)[-1].y, sticks(monitor)[-1].yaw) == (left, turn)
            )
            assert sticks(monitor)[-1].x == 0.0

            # The face button stops, and a stick held through it does not walk on.
            page.evaluate(
                "() => { window.__pad.buttons[0] = {pressed: true, touched: true, value: 1}; }"
            )
            assert wait_until(lambda: len(monitor.inbox.of(StopCommand)) == 1)
            count = len(sticks(monitor))
            page.evaluate(
                "() => { window.__pad.buttons[0] = {pressed: false, touched: false, value: 0}; }"
            )
            time.sleep(0.4)
            assert len(sticks(monitor)) == count, "a stick held through the stop walked on"
            assert "centre the sticks" in page.text_content("#gamepad-status")
            page.evaluate("() => { window.__pad.axes = [0, 0, 0, 0]; }")
            time.sleep(0.2)
            page.evaluate("() => { window.__pad.axes = [0, -1, 0, 0]; }")
            assert wait_until(lambda: sticks(monitor)[-1].x == 1.0)
            page.screenshot(path=str(tmp_path / "monitor_gamepad.png"))
        finally:
            context.close()
    assert all(isinstance(s, Steer) for s in sticks(monitor))


def test_a_gamepad_in_the_monitor_walks_the_real_stack_and_centring_it_stands_it(browser, tmp_path):
    """The whole path: headless Chromium with a gamepad on the monitor of `railstep up`
    (real zenoh, PyBullet, uvicorn): the left stick held forward walks the robot, centred it
    stands in its canonical stance."""
    from tests.test_stack_e2e import Stack, standing_still

    stack = Stack(tmp_path)
    context = None
    try:
        stack.wait_healthy()
        start = stack.wait(standing_still(stack))
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        context.add_init_script(FAKE_GAMEPAD)
        page = context.new_page()
        page.goto(stack.url + "/")
        page.wait_for_function("() => window.railstepMonitor.gamepad", timeout=TIMEOUT_MS)
        page.evaluate("() => { window.__pad.axes = [0, -1, 0, 0]; }")  # full forward
        stack.wait(lambda: stack.state()["step"] >= start["step"] + 4, timeout=90)
        assert page.evaluate("() => window.railstepMonitor.gamepad.sent") > 0
        page.evaluate("() => { window.__pad.axes = [0, 0, 0, 0]; }")
        # Counted from when the api took the centred stick: the page's 50 ms poll and its
        # request are wall time that a loaded machine stretches, and at 4x each 0.125 s of
        # it is a step walked before the stop was even sent.
        page.wait_for_function("() => window.railstepMonitor.gamepad.releases === 1")
        released = stack.state()
        final = stack.wait(standing_still(stack), timeout=90)
    finally:
        if context is not None:
            context.close()
        stack.stop()
    x0, y0, _, _, _, yaw0 = start["base"]
    x1, y1 = final["base"][:2]
    forward = (x1 - x0) * math.cos(yaw0) + (y1 - y0) * math.sin(yaw0)
    after = final["step"] - released["step"]
    walked = final["step"] - start["step"]
    print(f"gamepad: {walked} steps ({after} after release), {forward:.3f} m forward")
    assert forward > 0.1, (start["base"], final["base"])
    # the step in progress ends, and the next if already locked in, then it squares up
    assert after <= 3 and final["target"] is None, (released["step"], final["step"])


def drag(page: Page, start: tuple[float, float], end: tuple[float, float]) -> None:
    """Press at world point ``start``, move to ``end``, release (world m)."""
    a = page.evaluate("([x, y]) => window.railstepMonitor.worldToClient(x, y)", list(start))
    b = page.evaluate("([x, y]) => window.railstepMonitor.worldToClient(x, y)", list(end))
    page.mouse.move(a["x"], a["y"])
    page.mouse.down()
    page.mouse.move(b["x"], b["y"], steps=8)
    page.mouse.up()


def test_click_drag_sets_the_target_and_keys_nudge_it(page, monitor, tmp_path):
    goal = Pose2(0.9, 0.3, 0.5)
    publish_walk(monitor.bus, goal, walked=3)
    monitor.bus.publish(log_key("navigator"), log("step 4 planned", level="info"))
    monitor.bus.publish(log_key("robot"), log("slipped 2 mm", service="robot"))
    page.wait_for_function(
        "() => window.railstepMonitor.frame && window.railstepMonitor.frame.scene.rail",
        timeout=TIMEOUT_MS,
    )

    # Click at (0.9, 0.3), drag towards +0.5 rad: the target's position and yaw.
    yaw = 0.5
    drag(page, (0.9, 0.3), (0.9 + 0.3 * math.cos(yaw), 0.3 + 0.3 * math.sin(yaw)))
    assert wait_until(lambda: len(targets(monitor)) == 1)
    [clicked] = targets(monitor)
    pixel_m = 1.0 / page.evaluate("() => window.railstepMonitor.view.scale")
    assert (clicked.x, clicked.y) == pytest.approx((0.9, 0.3), abs=2 * pixel_m)
    assert clicked.theta == pytest.approx(yaw, abs=0.03)
    assert (clicked.frame, clicked.source) == ("world", "api")  # through POST /target
    target = monitor.client.get("/state").json()["target"]
    assert (target["x"], target["y"], target["theta"]) == pytest.approx(
        (clicked.x, clicked.y, clicked.theta)
    )
    page.wait_for_function(
        "() => window.railstepMonitor.frame.state.target !== null", timeout=TIMEOUT_MS
    )

    # i: forward one step (0.1 m at the default level) in the target's frame.
    page.keyboard.press("i")
    assert wait_until(lambda: len(targets(monitor)) == 2)
    forward = targets(monitor)[-1]
    expected = (
        clicked.x + 0.1 * math.cos(clicked.theta),
        clicked.y + 0.1 * math.sin(clicked.theta),
    )
    assert (forward.x, forward.y, forward.theta) == pytest.approx((*expected, clicked.theta))
    # u turns left 0.2 rad; + then an arrow: left 0.15 m, from the target just sent.
    page.keyboard.press("u")
    page.keyboard.press("+")
    page.keyboard.press("ArrowLeft")
    assert wait_until(lambda: len(targets(monitor)) == 4)
    turned, left = targets(monitor)[-2:]
    assert (turned.x, turned.y) == pytest.approx((forward.x, forward.y))
    assert turned.theta == pytest.approx(forward.theta + 0.2)
    assert (left.x, left.y) == pytest.approx(
        (turned.x - 0.15 * math.sin(turned.theta), turned.y + 0.15 * math.cos(turned.theta))
    )
    state = monitor.client.get("/state").json()["target"]
    assert (state["x"], state["y"]) == pytest.approx((left.x, left.y))

    page.wait_for_function(
        f"() => Math.abs(window.railstepMonitor.frame.state.target.x - {left.x}) < 1e-9",
        timeout=TIMEOUT_MS,
    )
    screenshot = tmp_path / "monitor.png"
    page.screenshot(path=str(screenshot))
    if (REPO / "out").is_dir():
        shutil.copy(screenshot, REPO / "out" / "monitor.png")
    assert screenshot.stat().st_size > 10_000

    # Space: POST /stop; the target is gone from /state and from the page.
    page.keyboard.press(" ")
    assert wait_until(lambda: bool(monitor.inbox.of(StopCommand)))
    assert monitor.client.get("/state").json()["target"] is None
    page.wait_for_function(
        "() => window.railstepMonitor.frame.state.target === null", timeout=TIMEOUT_MS
    )
    assert page.locator("#target-marker").get_attribute("class").count("hidden") == 1
    assert [sent["status"] for sent in page.evaluate("() => window.railstepMonitor.sent")] == [
        202
    ] * 5


def test_the_panel_shows_mode_step_services_and_logs(page, monitor):
    publish_walk(monitor.bus, Pose2(0.6, 0.0, 0.0), walked=1)
    monitor.bus.publish(log_key("navigator"), log("target refused: too far"))
    with monitor.bus.declare_liveliness("robot"):
        page.wait_for_function(
            "() => document.querySelector('#logs').textContent.includes('too far')",
            timeout=TIMEOUT_MS,
        )
        page.wait_for_function(
            "() => document.querySelector('#services li.up')", timeout=TIMEOUT_MS
        )
        assert page.text_content("#mode") == "walking"
        assert page.text_content("#step") == "1"
        assert page.text_content("#services li.up") == "robot"
        assert "navigator warning: target refused" in page.text_content("#logs")
        assert page.text_content("#connection") == "live"


def test_the_optional_3d_view_draws_the_same_frame(page, monitor, tmp_path):
    publish_walk(monitor.bus, Pose2(0.9, 0.3, 0.5), walked=3)
    monitor.client.post("/target", json={"x": 0.9, "y": 0.3, "theta": 0.5})
    page.wait_for_function(
        "() => window.railstepMonitor.frame && window.railstepMonitor.frame.scene.rail",
        timeout=TIMEOUT_MS,
    )
    page.click("#toggle-3d")
    assert page.is_visible("#view3d") and not page.is_visible("#map")
    inked = """() => {
        const c = document.querySelector('#view3d');
        const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let inked = 0;
        for (let k = 3; k < data.length; k += 4) if (data[k] > 0) inked += 1;
        return inked;
    }"""
    page.wait_for_function(f"() => ({inked})() > 5000", timeout=TIMEOUT_MS)
    screenshot = tmp_path / "monitor3d.png"
    page.screenshot(path=str(screenshot))
    if (REPO / "out").is_dir():
        shutil.copy(screenshot, REPO / "out" / "monitor3d.png")
    page.click("#toggle-3d")  # back to the top view, where clicks set targets
    assert page.is_visible("#map") and not page.is_visible("#view3d")
