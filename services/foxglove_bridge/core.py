"""The Foxglove bridge's core: client messages in, railstep commands out; no Zenoh, no sockets.

Outgoing (railstep -> Foxglove) is the recorder's own derivation, reused as is:
``services.recorder.core.FoxgloveDeriver`` turns robot states, joint states, milestones,
targets and log records into the ``foxglove/*`` channels (scene, frame transforms, robot body,
log) the recorder writes into its MCAP files; ``SCENE_INPUT_KEYS`` are the keys it reads.

Incoming (Foxglove -> railstep): a client advertises a channel with a schema name, then sends
JSON messages on it. Two shapes are understood, by schema name (ROS 1 and ROS 2 spellings):

- ``geometry_msgs/Twist`` (Foxglove's Teleop panel): ``{linear: {x, y, z}, angular: {x, y, z}}``
  becomes a ``Steer``: ``linear.x`` -> x (forward), ``linear.y`` -> y (left), ``angular.z`` ->
  yaw (counter-clockwise), each clamped to [-1, 1], body frame; the other axes are ignored.
  ``geometry_msgs/TwistStamped`` (``{header, twist}``) likewise.
- ``geometry_msgs/PoseStamped`` (the 3D panel's pose tool): ``{header, pose: {position,
  orientation}}`` becomes a ``Target`` in the world frame (``header.frame_id`` "world" or empty):
  x, y from the position (m), theta the yaw of the quaternion (rad).

A held Teleop button publishes at the panel's rate (1 Hz by default), slower than the
navigator's STEER_TIMEOUT_S: ``SteerHold`` repeats the newest off-centre stick every
STEER_REPEAT_PERIOD_S for up to ``hold_s`` after the client's last message, so a held button
walks and a released one (or a closed connection) stops within ``hold_s``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from schemas.dataflow import FOXGLOVE
from schemas.errors import MessageError
from schemas.messages import Steer, Target
from schemas.rates import STEER_REPEAT_PERIOD_S
from services.common.targets import TargetRefused, world_target

SOURCE = "foxglove"  # the ``source`` of every command the bridge publishes

# What the scene is derived from (services.recorder.core.FoxgloveDeriver reads these), as the
# dataflow contract says; of those, the state streams of which only the newest matters are
# followed only while a client watches.
SCENE_INPUT_KEYS = FOXGLOVE.inputs
STATE_KEYS = FOXGLOVE.on_demand
# How long after a client's last Twist its stick still holds: Foxglove's Teleop panel
# publishes a held button at 1 Hz by default, so a hold shorter than 1 s would stutter.
DEFAULT_TWIST_HOLD_S = 1.5

WORLD_FRAMES = ("", "world")  # the 3D panel publishes in its display frame; ours is "world"

Command = Literal["steer", "target"]
_SCHEMAS: dict[str, Command] = {
    "geometry_msgs/Twist": "steer",
    "geometry_msgs/msg/Twist": "steer",
    "geometry_msgs/TwistStamped": "steer",
    "geometry_msgs/msg/TwistStamped": "steer",
    "geometry_msgs/PoseStamped": "target",
    "geometry_msgs/msg/PoseStamped": "target",
}
SUPPORTED_SCHEMAS = tuple(_SCHEMAS)
SUPPORTED_ENCODINGS = ("json",)


class ClientMessageError(MessageError):
    """A client's channel or message the bridge cannot turn into a railstep command."""


def command_of(schema_name: str, encoding: str) -> Command:
    """What a client channel of ``schema_name`` and ``encoding`` commands; ClientMessageError
    when the bridge does not understand it."""
    if encoding not in SUPPORTED_ENCODINGS:
        raise ClientMessageError(f"encoding {encoding!r} is not supported: use json")
    try:
        return _SCHEMAS[schema_name]
    except KeyError:
        raise ClientMessageError(
            f"schema {schema_name!r} is not understood: use one of {', '.join(SUPPORTED_SCHEMAS)}"
        ) from None


def _json_object(data: bytes) -> dict[str, Any]:
    try:
        payload = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ClientMessageError(f"not JSON: {error}") from None
    if not isinstance(payload, dict):
        raise ClientMessageError(f"expected a JSON object, got {type(payload).__name__}")
    return payload


def _object(parent: Mapping[str, Any], name: str, path: str) -> Mapping[str, Any]:
    value = parent.get(name, {})
    if not isinstance(value, Mapping):
        raise ClientMessageError(f"{path}{name} must be an object, got {type(value).__name__}")
    return value


def _number(parent: Mapping[str, Any], name: str, path: str, default: float = 0.0) -> float:
    value = parent.get(name, default)
    # bool is an int in Python: refused, as the railstep contract refuses it
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ClientMessageError(f"{path}{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ClientMessageError(f"{path}{name} must be finite, got {value!r}")
    return float(value)


def _clamp(value: float) -> float:
    return max(-1.0, min(1.0, value))


def steer_from_twist(data: bytes, t: float, *, stamped: bool = False) -> Steer:
    """A ``Steer`` from a ``geometry_msgs/Twist``-shaped JSON message (``TwistStamped`` when
    ``stamped``): linear.x, linear.y, angular.z clamped to [-1, 1]; a missing axis is 0.
    ``t`` is the bridge's clock (s). ClientMessageError when malformed."""
    twist: Mapping[str, Any] = _json_object(data)
    path = ""
    if stamped:
        twist, path = _object(twist, "twist", ""), "twist."
    linear = _object(twist, "linear", path)
    angular = _object(twist, "angular", path)
    return Steer(
        t=t,
        x=_clamp(_number(linear, "x", f"{path}linear.")),
        y=_clamp(_number(linear, "y", f"{path}linear.")),
        yaw=_clamp(_number(angular, "z", f"{path}angular.")),
        source=SOURCE,
    )


def yaw_of(quaternion: tuple[float, float, float, float]) -> float:
    """The heading (rad, about world z, in (-pi, pi]) of the unit quaternion (x, y, z, w):
    the Z of its Z-Y-X Euler angles. ClientMessageError for a zero quaternion."""
    x, y, z, w = quaternion
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-9:
        raise ClientMessageError("pose.orientation is a zero quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def target_from_pose_stamped(data: bytes, t: float, *, workspace_radius_m: float) -> Target:
    """A world ``Target`` from a ``geometry_msgs/PoseStamped``-shaped JSON message: x, y (m)
    of pose.position, theta (rad) the yaw of pose.orientation. ``header.frame_id`` must be
    the world ("world" or empty); a point farther than ``workspace_radius_m`` from the
    origin is refused, as the api refuses it. ClientMessageError when malformed."""
    message = _json_object(data)
    header = _object(message, "header", "")
    frame = header.get("frame_id", "")
    if frame not in WORLD_FRAMES:
        raise ClientMessageError(
            f"header.frame_id {frame!r} is not the world: set the 3D panel's display frame "
            "to 'world'"
        )
    pose = _object(message, "pose", "")
    if "position" not in pose:
        raise ClientMessageError("pose.position is missing")
    position = _object(pose, "position", "pose.")
    orientation = _object(pose, "orientation", "pose.")
    x, y = _number(position, "x", "pose.position."), _number(position, "y", "pose.position.")
    qx, qy, qz = (_number(orientation, c, "pose.orientation.") for c in "xyz")
    qw = _number(orientation, "w", "pose.orientation.", default=1.0)
    theta = yaw_of((qx, qy, qz, qw))
    target = Target(t=t, x=x, y=y, theta=theta, frame="world", source=SOURCE)
    try:
        world_target(target, None, workspace_radius_m)  # the one workspace check
    except TargetRefused as refused:
        raise ClientMessageError(refused.reason) from None
    return target


def to_command(
    command: Command, schema_name: str, data: bytes, t: float, *, workspace_radius_m: float
) -> Steer | Target:
    """The railstep command of one client message on a channel of ``command`` kind."""
    if command == "steer":
        return steer_from_twist(data, t, stamped=schema_name.endswith("TwistStamped"))
    return target_from_pose_stamped(data, t, workspace_radius_m=workspace_radius_m)


@dataclass
class SteerHold:
    """The newest stick of Foxglove clients, repeated while it holds.

    ``update(steer, now)`` takes a client's stick; ``due(now)`` says what to publish now:
    the held stick again every ``repeat_s`` (s) until ``hold_s`` after the last update,
    then nothing (the navigator's own timeout stops the robot). A centred stick is sent
    once and not repeated. ``release(now)`` (a client left) returns the centred stick to
    send at once if a stick was held. Times are monotonic seconds.
    """

    hold_s: float = DEFAULT_TWIST_HOLD_S
    repeat_s: float = STEER_REPEAT_PERIOD_S
    _held: Steer | None = None
    _updated_at: float = 0.0
    _sent_at: float = 0.0

    def update(self, steer: Steer, now: float) -> Steer:
        """Hold ``steer`` (received at ``now``); returns it, to publish at once."""
        self._held = None if steer.centred else steer
        self._updated_at = self._sent_at = now
        return steer

    def due(self, now: float, t: float) -> Steer | None:
        """The held stick, restamped ``t`` (s, sender clock), if a repeat is due at ``now``."""
        if self._held is None:
            return None
        if now - self._updated_at > self.hold_s:
            self._held = None  # let go: no repeat; the navigator times the stick out
            return None
        if now - self._sent_at < self.repeat_s:
            return None
        self._sent_at = now
        return self._held.model_copy(update={"t": t})

    def release(self, t: float) -> Steer | None:
        """A centred stick stamped ``t`` if one was held (a client left while steering)."""
        if self._held is None:
            return None
        self._held = None
        return Steer(t=t, x=0.0, y=0.0, yaw=0.0, source=SOURCE)


@dataclass
class RateLimitedLog:
    """Lets one line per ``period_s`` through for each kind of problem; counts the rest.

    ``allow(kind, now)`` -> the number of lines suppressed since the last one let through,
    or None if this one is to be suppressed too (``now`` monotonic s)."""

    period_s: float = 5.0
    _last: dict[str, float] = field(default_factory=dict)
    _suppressed: dict[str, int] = field(default_factory=dict)

    def allow(self, kind: str, now: float) -> int | None:
        """Whether a line of ``kind`` goes out at ``now`` (see the class)."""
        last = self._last.get(kind)
        if last is not None and now - last < self.period_s:
            self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
            return None
        self._last[kind] = now
        return self._suppressed.pop(kind, 0)


@dataclass(frozen=True)
class ClientChannel:
    """A channel a client advertised: what it commands and with which schema."""

    topic: str
    schema_name: str
    command: Command


class ClientChannels:
    """The client channels the bridge understands, by (client id, channel id).

    ``advertise`` refuses (ClientMessageError) a channel it cannot read; ``to_command`` turns
    one message into a railstep command; ``unadvertise`` forgets a channel and says whether
    it steered (then its stick must be released)."""

    def __init__(self, *, workspace_radius_m: float) -> None:
        self.workspace_radius_m = workspace_radius_m
        self._channels: dict[tuple[int, int], ClientChannel] = {}

    def advertise(
        self, client: int, channel: int, topic: str, encoding: str, schema_name: str
    ) -> ClientChannel:
        """Take the client's channel; ClientMessageError (and forgotten) if not understood."""
        self._channels.pop((client, channel), None)  # a refused re-advertisement forgets it
        advertised = ClientChannel(topic, schema_name, command_of(schema_name, encoding))
        self._channels[(client, channel)] = advertised
        return advertised

    def unadvertise(self, client: int, channel: int) -> bool:
        """Forget the channel; True if it was a steering one."""
        advertised = self._channels.pop((client, channel), None)
        return advertised is not None and advertised.command == "steer"

    def to_command(self, client: int, channel: int, data: bytes, t: float) -> Steer | Target:
        """The command of one message (stamped ``t``, s); ClientMessageError naming the
        channel when it is malformed or the channel unknown."""
        advertised = self._channels.get((client, channel))
        if advertised is None:
            raise ClientMessageError(
                f"client {client} sent on channel {channel}, which it did not advertise "
                "or whose schema is not understood"
            )
        try:
            return to_command(
                advertised.command,
                advertised.schema_name,
                data,
                t,
                workspace_radius_m=self.workspace_radius_m,
            )
        except ClientMessageError as error:
            raise ClientMessageError(
                f"{advertised.schema_name} on {advertised.topic!r}: {error}"
            ) from None
