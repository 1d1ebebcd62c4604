"""The contract: round trips, every malformed case refused, keys and schemas."""

import contextlib
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planar
import schemas
from schemas import (
    Contacts,
    Heartbeat,
    JointCommand,
    JointState,
    LogRecord,
    MessageError,
    Milestone,
    RobotState,
    StopCommand,
    Target,
    decode,
    encode,
)

NAMES = schemas.JOINT_NAMES

MILESTONE = Milestone(
    t=0.5,
    i=3,
    swing="left",
    left=(0.1, 0.1, 0.0),
    right=(0.0, -0.1, 0.0),
    com=(0.05, 0.0, 0.0),
    target=(2.0, 0.0, 0.0),
    s=0.25,
    feasible=True,
    escape=False,
)

SAMPLES: dict[str, schemas.Message] = {
    schemas.TARGET_KEY: Target(t=1.5, x=1.0, y=-2.0, theta=0.5, frame="robot", source="api"),
    schemas.HEARTBEAT_KEY: Heartbeat(t=2.0, source="operator", seq=7),
    schemas.STOP_KEY: StopCommand(t=3.0, source="api", reason="user"),
    schemas.STEER_KEY: schemas.Steer(t=3.5, x=0.5, y=-0.25, yaw=1.0, source="operator"),
    schemas.MILESTONE_KEY: MILESTONE,
    schemas.PLAN_KEY: schemas.NavigatorPlan(
        t=0.5,
        steps=(MILESTONE,),
        rail=schemas.PlannedRail(
            i=3, start=(0.0, 0.0, 0.0), goal=(2.0, 0.0, 0.0), s=0.25, p_fc=(0.0, 0.1), theta_fb=0.0
        ),
        landing_area=schemas.PlannedLandingArea(
            i=3,
            swing="left",
            support=(0.0, -0.1, 0.0),
            x=(-0.05, 0.09),
            y=(0.08, 0.15),
            theta=(-0.25, 0.7),
        ),
        command="target",
    ),
    schemas.NAVIGATOR_GOAL_KEY: schemas.NavigatorGoal(
        t=1.7e9,
        command="steer",
        stick=schemas.HeldStick(x=0.5, y=0.0, yaw=-0.25, source="operator"),
        deadman_armed=True,
    ),
    schemas.STEP_REQUEST_KEY: schemas.StepRequest(
        t=0.5, i=4, left=(0.1, 0.1, 0.0), right=(0.0, -0.1, 0.0)
    ),
    schemas.ROBOT_STATE_KEY: RobotState(
        t=0.01,
        base=(0.0, 0.0, 0.8, 0.0, 0.01, 0.2),
        left_foot=(0.0, 0.1, 0.0, 0.0),
        right_foot=(0.0, -0.1, 0.0, 0.0),
        contacts=Contacts(left=True, right=False),
        cop=(0.01, 0.09),
        fallen=False,
        step=4,
    ),
    schemas.JOINT_COMMAND_KEY: JointCommand(t=0.005, names=NAMES, positions=[0.1] * 12, seq=1),
    schemas.JOINT_STATE_KEY: JointState(
        t=0.005, names=NAMES, positions=[0.1] * 12, velocities=[-0.2] * 12
    ),
    schemas.log_key("navigator"): LogRecord(
        t=4.0, level="warning", service="navigator", message="no path"
    ),
}


def robot_ticks(count: int = schemas.ROBOT_TICKS_PER_BLOCK, t0: float = 1.0) -> schemas.RobotTicks:
    """A block of ``count`` consecutive ticks from ``t0`` (s)."""
    state = SAMPLES[schemas.ROBOT_STATE_KEY]
    ticks = tuple(
        schemas.RobotTick(
            state=state.model_copy(update={"t": t0 + 0.005 * k}),
            positions=[0.01 * k] * 12,
            velocities=[-0.1] * 12,
            age_s=0.005 * (count - 1 - k),
        )
        for k in range(count)
    )
    return schemas.RobotTicks(t=ticks[-1].state.t, ticks=ticks)


def joint_commands(count: int = schemas.ROBOT_TICKS_PER_BLOCK) -> schemas.JointCommands:
    """A block of ``count`` consecutive commands."""
    ticks = tuple(
        schemas.CommandTick(
            command=JointCommand(t=1.0 + 0.005 * k, positions=[0.1] * 12, seq=7 + k), age_s=0.0
        )
        for k in range(count)
    )
    return schemas.JointCommands(t=ticks[-1].command.t, ticks=ticks)


SAMPLES[schemas.ROBOT_TICKS_KEY] = robot_ticks()
SAMPLES[schemas.JOINT_COMMANDS_KEY] = joint_commands()


def sample_dict(key: str) -> dict:
    return json.loads(encode(SAMPLES[key]))


@pytest.mark.parametrize("key", SAMPLES)
def test_round_trip(key):
    message = SAMPLES[key]
    payload = encode(message)
    assert b" " not in payload.replace(b"no path", b"")  # compact JSON
    assert decode(key, payload) == message
    assert decode("replay/" + key, payload.decode()) == message


def test_every_topic_has_a_sample_and_a_schema():
    sampled = {schemas.model_for_key(key) for key in SAMPLES}
    assert sampled == {topic.model for topic in schemas.TOPICS}
    for key_expr, schema in schemas.json_schemas().items():
        model = schemas.model_for_key(key_expr.replace("*", "someone"))
        assert schema["title"] == f"railstep.{model.__name__}"
        assert schema["type"] == "object"
        assert schema["additionalProperties"] is False
        assert "t" in schema["required"]


MALFORMED_VALUES = [
    pytest.param("1.0", id="string-number"),
    pytest.param(True, id="bool-as-number"),
    pytest.param(None, id="null"),
    pytest.param([1.0], id="array"),
]


@pytest.mark.parametrize("key", SAMPLES)
def test_unknown_field_refused(key):
    body = sample_dict(key) | {"extra": 1}
    with pytest.raises(MessageError, match="extra"):
        decode(key, json.dumps(body))


@pytest.mark.parametrize("key", SAMPLES)
def test_missing_stamp_refused(key):
    body = sample_dict(key)
    del body["t"]
    with pytest.raises(MessageError, match=key):
        decode(key, json.dumps(body))


@pytest.mark.parametrize("value", MALFORMED_VALUES)
@pytest.mark.parametrize("key", SAMPLES)
def test_wrong_stamp_type_refused(key, value):
    body = sample_dict(key) | {"t": value}
    with pytest.raises(MessageError, match="t:"):
        decode(key, json.dumps(body))


# Raw JSON texts: NaN, Infinity and 1e400 cannot be produced by json.dumps(allow_nan=False).
@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400", "-1e400"])
@pytest.mark.parametrize("key", SAMPLES)
def test_non_finite_refused(key, literal):
    text = encode(SAMPLES[key]).decode()
    stamp = json.dumps(SAMPLES[key].t)
    text = text.replace(f'"t":{stamp}', f'"t":{literal}', 1)
    assert literal in text
    with pytest.raises(MessageError, match="finite"):
        decode(key, text)


@pytest.mark.parametrize(
    ("key", "field", "value"),
    [
        (schemas.TARGET_KEY, "x", "1"),
        (schemas.TARGET_KEY, "theta", True),
        (schemas.TARGET_KEY, "frame", "map"),
        (schemas.MILESTONE_KEY, "i", 1.0),
        (schemas.MILESTONE_KEY, "i", True),
        (schemas.MILESTONE_KEY, "left", [0.0, 0.0]),
        (schemas.MILESTONE_KEY, "left", [0.0, "0", 0.0]),
        (schemas.MILESTONE_KEY, "swing", "both"),
        (schemas.MILESTONE_KEY, "feasible", 1),
        (schemas.MILESTONE_KEY, "s", "0.5"),
        (schemas.ROBOT_STATE_KEY, "contacts", {"left": True}),
        (schemas.ROBOT_STATE_KEY, "contacts", {"left": True, "right": False, "x": True}),
        (schemas.ROBOT_STATE_KEY, "step", -1),
        (schemas.ROBOT_STATE_KEY, "cop", [0.0, False]),
        (schemas.JOINT_COMMAND_KEY, "positions", [0.0] * 11),
        (schemas.JOINT_COMMAND_KEY, "names", list(NAMES[:11]) + [NAMES[0]]),
        (schemas.JOINT_STATE_KEY, "velocities", [0.0] * 13),
        (schemas.HEARTBEAT_KEY, "seq", "1"),
        (schemas.NAVIGATOR_GOAL_KEY, "command", "walk"),
        (schemas.NAVIGATOR_GOAL_KEY, "command", "target"),  # a target without its pose
        (schemas.NAVIGATOR_GOAL_KEY, "target", [1.0, 0.0, 0.0]),  # a pose with a stick
        (schemas.NAVIGATOR_GOAL_KEY, "stick", None),  # steering by no stick
        (schemas.NAVIGATOR_GOAL_KEY, "stick", {"x": 2.0, "y": 0.0, "yaw": 0.0, "source": "a"}),
        (schemas.NAVIGATOR_GOAL_KEY, "deadman_armed", 1),
    ],
)
def test_malformed_field_refused(key, field, value):
    body = sample_dict(key) | {field: value}
    with pytest.raises(MessageError) as raised:
        decode(key, json.dumps(body))
    assert key in str(raised.value)


@pytest.mark.parametrize("payload", [b"", b"{", b"[]", b"null", b"\xff\xfe", b'{"t": 1}'])
def test_garbage_refused(payload):
    with pytest.raises(MessageError, match="railstep/target"):
        decode(schemas.TARGET_KEY, payload)


def test_unknown_key_refused():
    with pytest.raises(MessageError, match="railstep/nothing"):
        decode("railstep/nothing", b"{}")
    with pytest.raises(MessageError):
        decode("other/target", encode(SAMPLES[schemas.TARGET_KEY]))


def test_log_record_must_come_from_its_own_key():
    payload = encode(SAMPLES[schemas.log_key("navigator")])
    with pytest.raises(MessageError, match="robot"):
        decode(schemas.log_key("robot"), payload)


def test_numbers_strict_in_python_construction_too():
    with pytest.raises(ValueError):
        Target(t=0, x="1", y=0, source="api")
    with pytest.raises(ValueError):
        Target(t=0, x=True, y=0, source="api")
    with pytest.raises(ValueError):
        Target(t=0, x=math.nan, y=0, source="api")
    assert Target(t=0, x=1, y=0, source="api").x == 1.0  # ints are numbers


@settings(deadline=None)  # noisy machines: no timing in tests
@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_theta_wrapped_to_half_open_interval(theta):
    wrapped = Target(t=0, x=0, y=0, theta=theta, source="api").theta
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(theta), abs_tol=1e-6)
    assert math.isclose(math.sin(wrapped), math.sin(theta), abs_tol=1e-6)


def test_theta_boundaries():
    assert planar.wrap_angle(math.pi) == math.pi
    assert planar.wrap_angle(-math.pi) == math.pi
    assert planar.wrap_angle(3 * math.pi) == math.pi


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(deadline=None)  # noisy machines: no timing in tests
@given(
    t=st.floats(min_value=0, max_value=1e9, allow_nan=False),
    left=st.tuples(finite, finite, finite),
    s=st.none() | finite,
    swing=st.sampled_from(["left", "right", None]),
)
def test_milestone_round_trip_any_values(t, left, s, swing):
    sample = SAMPLES[schemas.MILESTONE_KEY]
    message = sample.model_copy(update={"t": t, "left": left, "s": s, "swing": swing})
    assert decode(schemas.MILESTONE_KEY, encode(message)) == message


def test_keys_build_and_parse():
    assert schemas.log_key("navigator") == "railstep/log/navigator"
    assert schemas.alive_key("robot", prefix="replay") == "replay/railstep/alive/robot"
    assert schemas.parse_alive_key("replay/x/railstep/alive/robot") == "robot"
    assert schemas.parse_log_key("railstep/log/api") == "api"
    assert schemas.split_prefix("replay/railstep/target") == ("replay", "railstep/target")
    assert schemas.with_prefix(schemas.TARGET_KEY, "replay") == "replay/railstep/target"
    assert schemas.with_prefix(schemas.ALL_KEY_EXPR) == "railstep/**"
    for bad in ("a/b", "*", "", "x y"):
        with pytest.raises(MessageError):
            schemas.alive_key(bad)
    with pytest.raises(MessageError):
        schemas.parse_alive_key("railstep/log/robot")
    with pytest.raises(MessageError):
        schemas.with_prefix(schemas.TARGET_KEY, "re*play")


def test_check_key_for():
    schemas.check_key_for(schemas.TARGET_KEY, SAMPLES[schemas.TARGET_KEY])
    with pytest.raises(MessageError, match="Target"):
        schemas.check_key_for(schemas.TARGET_KEY, SAMPLES[schemas.STOP_KEY])


def test_rates_and_periods_agree():
    assert schemas.JOINT_COMMAND_RATE_HZ == 200
    assert schemas.STEP_PERIOD_S == 0.5
    assert math.isclose(schemas.JOINT_COMMAND_PERIOD_S * schemas.JOINT_COMMAND_RATE_HZ, 1.0)
    assert schemas.ROBOT_STATE_RATE_HZ >= 100


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


@settings(deadline=None)  # noisy machines: no timing in tests
@given(payload=st.binary(max_size=64))
def test_random_bytes_only_ever_raise_message_error(payload):
    for key in SAMPLES:
        with contextlib.suppress(MessageError):
            decode(key, payload)


@settings(deadline=None)  # noisy machines: no timing in tests
@given(mutation=st.dictionaries(st.sampled_from(["t", "x", "i", "names", "base"]), json_values))
def test_mutated_messages_only_ever_raise_message_error(mutation):
    for key in SAMPLES:
        body = sample_dict(key) | mutation
        try:
            decoded = decode(key, json.dumps(body))
        except MessageError:
            continue
        assert encode(decoded)  # whatever got through is a valid, encodable message


@pytest.mark.parametrize(
    "axes",
    [
        {"x": 1.5, "y": 0.0, "yaw": 0.0},
        {"x": 0.0, "y": -1.01, "yaw": 0.0},
        {"x": 0.0, "y": 0.0, "yaw": float("nan")},
        {"x": "0.5", "y": 0.0, "yaw": 0.0},
        {"x": 0.0, "y": 0.0},
    ],
)
def test_steer_refuses_axes_outside_the_stick(axes):
    payload = json.dumps({"t": 0.0, "source": "operator", **axes}).replace("NaN", "NaN")
    with pytest.raises(MessageError):
        decode(schemas.STEER_KEY, payload)


def test_steer_centred_is_a_released_stick():
    assert schemas.Steer(t=0.0, x=0.0, y=0.0, yaw=0.0, source="api").centred
    assert not schemas.Steer(t=0.0, x=0.0, y=0.0, yaw=0.1, source="api").centred


# -- contract v2: joint names once, blocks ------------------------------------------------------


def test_joint_names_are_defined_once_and_the_robot_model_uses_them():
    from robot_sim import model

    assert model.JOINT_NAMES is schemas.JOINT_NAMES
    assert len(schemas.JOINT_NAMES) == schemas.JOINT_COUNT == 12
    assert schemas.JOINT_NAMES[3] == "left_knee"


@pytest.mark.parametrize("key", [schemas.JOINT_COMMAND_KEY, schemas.JOINT_STATE_KEY])
def test_joint_messages_leave_names_out_and_still_take_v1_ones(key):
    message = SAMPLES[key]
    assert "names" not in sample_dict(key)  # v2: never sent
    assert message.names == schemas.JOINT_NAMES  # but there for whoever reads them
    v1 = sample_dict(key) | {"names": list(schemas.JOINT_NAMES)}  # an old recording's
    assert decode(key, json.dumps(v1)) == message
    swapped = list(schemas.JOINT_NAMES)
    swapped[0], swapped[6] = swapped[6], swapped[0]
    with pytest.raises(MessageError, match="schemas.JOINT_NAMES"):
        decode(key, json.dumps(v1 | {"names": swapped}))


def test_a_block_round_trips_and_gives_back_each_tick():
    block = robot_ticks()
    again = decode(schemas.ROBOT_TICKS_KEY, encode(block))
    assert again == block
    tick = again.ticks[3]
    joints = tick.joint_state()
    assert joints == JointState(
        t=tick.state.t, positions=tick.positions, velocities=tick.velocities
    )
    assert again.t == again.ticks[-1].state.t
    assert decode(schemas.ROBOT_TICKS_KEY, encode(robot_ticks(1))).ticks[0].age_s == 0.0


def _tick_dicts(block: schemas.Message) -> tuple[dict, list[dict]]:
    body = json.loads(encode(block))
    return body, body["ticks"]


BAD_ROBOT_TICKS = [
    pytest.param(lambda b, ticks: ticks[2].update(positions=[0.0] * 11), "positions", id="short"),
    pytest.param(lambda b, ticks: ticks[2].update(velocities=[0.0] * 13), "velocities", id="long"),
    pytest.param(
        lambda b, ticks: ticks[0]["state"].update(base=[float("nan")] * 6), "finite", id="nan"
    ),
    pytest.param(lambda b, ticks: ticks[1].update(age_s=-0.1), "age_s", id="negative-age"),
    pytest.param(lambda b, ticks: ticks.append(dict(ticks[-1])), "at most 10", id="too-many-ticks"),
    pytest.param(lambda b, ticks: ticks.clear(), "at least 1", id="empty"),
    pytest.param(
        lambda b, ticks: ticks[4]["state"].update(t=ticks[3]["state"]["t"]), "increase", id="same-t"
    ),
    pytest.param(lambda b, ticks: b.update(t=0.5), "stamped with its last", id="block-stamp"),
    pytest.param(lambda b, ticks: ticks[0].update(names=list(NAMES)), "names", id="names"),
]


@pytest.mark.parametrize(("spoil", "says"), BAD_ROBOT_TICKS)
def test_bad_robot_blocks_are_refused_with_a_clear_error(spoil, says):
    body, ticks = _tick_dicts(robot_ticks())
    spoil(body, ticks)
    payload = json.dumps(body).replace("NaN", "NaN")
    with pytest.raises(MessageError, match=says) as raised:
        decode(schemas.ROBOT_TICKS_KEY, payload)
    assert "railstep/robot/ticks: malformed RobotTicks" in str(raised.value)


@pytest.mark.parametrize(
    ("spoil", "says"),
    [
        pytest.param(
            lambda b, ticks: ticks[1]["command"].update(positions=[0.0] * 13),
            "positions",
            id="long",
        ),
        pytest.param(
            lambda b, ticks: ticks[1]["command"].update(positions=[float("nan")] * 12),
            "finite",
            id="nan",
        ),
        pytest.param(
            lambda b, ticks: ticks.extend([ticks[-1]] * 3), "at most 10", id="too-many-ticks"
        ),
        pytest.param(
            lambda b, ticks: ticks[2]["command"].update(seq=1),
            "command.seq must increase",
            id="seq",
        ),
    ],
)
def test_bad_command_blocks_are_refused_with_a_clear_error(spoil, says):
    body, ticks = _tick_dicts(joint_commands())
    spoil(body, ticks)
    with pytest.raises(MessageError, match=says) as raised:
        decode(schemas.JOINT_COMMANDS_KEY, json.dumps(body))
    assert "railstep/joint/commands: malformed JointCommands" in str(raised.value)


def test_blocks_are_reliable_and_the_latched_key_is_the_view():
    assert {schemas.ROBOT_TICKS_KEY, schemas.JOINT_COMMANDS_KEY} <= schemas.RELIABLE_KEYS
    assert schemas.RESPAWN_KEY == schemas.ROBOT_VIEW_KEY in schemas.keys.LATCHED_KEYS
    period = schemas.ROBOT_TICKS_PER_BLOCK * schemas.JOINT_COMMAND_PERIOD_S
    assert math.isclose(schemas.ROBOT_TICKS_PERIOD_S, period)
