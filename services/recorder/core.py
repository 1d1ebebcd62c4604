"""What the recorder writes and when it starts a new file: no Zenoh, the clock passed in.

Clocks: an MCAP message's ``log_time`` is the recorder's receive time (wall clock,
``time.time_ns()``); its ``publish_time`` is the message's own stamp ``t`` on the *sender's*
clock, which for the robot is simulated time (it starts near 0 and runs faster than real time
when the simulation does). So order and pace by ``log_time`` (what ``railstep replay`` does),
and compare ``publish_time`` only between messages of one sender. The derived ``foxglove/*``
channels carry the receive time both as log time, publish time and in their ``timestamp``.

Blocks (contract v2): the robot's ticks and the pattern generator's commands arrive in blocks
(``railstep/robot/ticks``, ``railstep/joint/commands``); each tick is written as the per-tick
messages it holds (``railstep/robot/state`` and ``railstep/joint/state``, or
``railstep/joint/command``), so a recording has the same channels as before. A tick's
``log_time`` is the block's receive time less the tick's ``age_s`` (how long before the
block's publication the sender measured or sent it, on its own wall clock), never earlier
than the previous tick of its channel: about when it would have been received alone.

Files: one per run, named by the run's start time (UTC), ``railstep_YYYYmmddTHHMMSSZ_NNN.mcap``,
the part number ``NNN`` counting rotations (by size and by duration, whichever comes first).
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import pydantic_core

from schemas.keys import JOINT_COMMAND_KEY, JOINT_STATE_KEY, ROBOT_STATE_KEY
from schemas.messages import (
    JointCommand,
    JointCommands,
    JointState,
    LogRecord,
    Message,
    Milestone,
    NavigatorPlan,
    RobotState,
    RobotTick,
    RobotTicks,
    Target,
)
from schemas.registry import encode
from services.common.mcap_log import EncodedMessage
from services.recorder import foxglove
from services.recorder.block_json import slice_joint_commands, slice_robot_ticks
from services.recorder.foxglove_schemas import FRAME_TRANSFORMS, LOG, SCENE_UPDATE, foxglove_schema

TF_TOPIC = "foxglove/tf"
SCENE_TOPIC = "foxglove/scene"
BODY_TOPIC = "foxglove/robot"
LOG_TOPIC = "foxglove/log"
FOXGLOVE_TOPICS = {
    TF_TOPIC: FRAME_TRANSFORMS,
    SCENE_TOPIC: SCENE_UPDATE,
    BODY_TOPIC: SCENE_UPDATE,
    LOG_TOPIC: LOG,
}

TF_RATE_HZ = 50.0  # the 200 Hz joint stream would triple the file for no visible gain
SCENE_RATE_HZ = 10.0  # feet and COM from robot states; milestones and targets go out at once
BODY_PERIOD_S = 1.0  # the static robot body again, so a seek anywhere finds one close by
PLANNED_STEPS_SHOWN = 40  # planned footsteps kept in the scene, most recent indices
LOG_TIME = EncodedMessage._fields.index("log_time_ns")  # in a plain EncodedMessage tuple
_SCHEMAS = {name: foxglove_schema(name) for name in set(FOXGLOVE_TOPICS.values())}  # built once
# A block's ticks are logged up to a block period before the block arrives, so the clock the
# Foxglove channels are derived on can run back that much: held where it was instead (a scene
# re-sent each tick otherwise, as after a clock step). A larger step back is a clock step.
DERIVE_CLOCK_SLACK_NS = 2_000_000_000


class Derived(NamedTuple):
    """One Foxglove message to record: topic, schema name, JSON payload, time (ns)."""

    topic: str
    schema_name: str
    payload: bytes
    time_ns: int


def _json(payload: dict[str, Any]) -> bytes:
    """Compact JSON of a Foxglove message; ValueError for a non-finite number.

    By pydantic's Rust encoder, 6x faster than ``json.dumps`` on a frame transforms message
    (50 a second); what it cannot write as the standard library would (a NaN or infinity, which
    JSON has not, or a string it refuses) goes to ``json.dumps``, which refuses non-finite
    numbers."""
    try:
        out = pydantic_core.to_json(payload, inf_nan_mode="constants")
    except (ValueError, pydantic_core.PydanticSerializationError):
        out = b"NaN"
    if b"NaN" in out or b"Infinity" in out:  # maybe inside a string: then json.dumps writes it
        return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
    return out


class FoxgloveDeriver:
    """Turns the railstep stream into Foxglove channels, rate-limited on receive time.

    Not thread-safe: the Recorder calls it under its lock.
    """

    def __init__(
        self,
        *,
        tf_rate_hz: float = TF_RATE_HZ,
        scene_rate_hz: float = SCENE_RATE_HZ,
        body_period_s: float = BODY_PERIOD_S,
    ) -> None:
        self._tf_period_ns = round(1e9 / tf_rate_hz)
        self._scene_period_ns = round(1e9 / scene_rate_hz)
        self._body_period_ns = round(body_period_s * 1e9)
        self._state: RobotState | None = None
        # a block's tick stands for its JointState until one is needed (a few ticks in 20)
        self._joints: JointState | RobotTick | None = None
        self._milestones: OrderedDict[int, Milestone] = OrderedDict()
        self._target: tuple[float, float, float] | None = None
        self._rail: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._rail_published = False  # the navigator publishes its rail: draw that one
        self._last_tf_ns: int | None = None
        self._last_scene_ns: int | None = None
        self._last_body_ns: int | None = None

    def new_file(self) -> None:
        """A new file starts: its first messages re-send the body and the whole scene."""
        self._last_tf_ns = self._last_scene_ns = self._last_body_ns = None

    def on_message(self, key: str, message: Message, time_ns: int) -> list[Derived]:
        """What to record on the Foxglove channels after ``message`` arrived at ``time_ns``; of a
        RobotTicks block, what its newest tick's state and joints give."""
        if isinstance(message, RobotTicks):  # the live bridge's stream: its newest tick
            newest = message.ticks[-1]
            out = self.on_message(ROBOT_STATE_KEY, newest.state, time_ns)
            return out + self.on_message(JOINT_STATE_KEY, newest.joint_state(), time_ns)
        if isinstance(message, JointState):
            return self.on_joints(message, time_ns)
        if isinstance(message, RobotState):
            return self.on_state(message, time_ns)
        out = self.tick(time_ns)
        scene_now = False
        if isinstance(message, Milestone):
            self._on_milestone(message)
            scene_now = True
        elif isinstance(message, NavigatorPlan):
            if message.rail is not None:
                start, goal = message.rail.start, message.rail.goal
                self._rail = ((start[0], start[1]), (goal[0], goal[1]))
                self._rail_published = scene_now = True
        elif isinstance(message, Target):
            target = foxglove.target_in_world(message, self._state)
            if target is not None:
                self._target = target
                scene_now = True
        elif isinstance(message, LogRecord):
            out.append(Derived(LOG_TOPIC, LOG, _json(foxglove.log(message, time_ns)), time_ns))
        if scene_now:
            self._last_scene_ns = time_ns
            out.append(Derived(SCENE_TOPIC, SCENE_UPDATE, _json(self._scene(time_ns)), time_ns))
        return out

    def on_state(self, state: RobotState, time_ns: int) -> list[Derived]:
        """What a robot state arriving at ``time_ns`` gives: the scene when due."""
        out = self.tick(time_ns)
        self._state = state
        if self._due(self._last_scene_ns, self._scene_period_ns, time_ns):
            self._last_scene_ns = time_ns
            out.append(Derived(SCENE_TOPIC, SCENE_UPDATE, _json(self._scene(time_ns)), time_ns))
        return out

    def on_joints(self, joints: JointState | RobotTick, time_ns: int) -> list[Derived]:
        """What joint measurements (a JointState, or a block's tick, which holds them)
        arriving at ``time_ns`` give: the frame transforms when due."""
        out = self.tick(time_ns)
        self._joints = joints
        if self._state is not None and self._due(self._last_tf_ns, self._tf_period_ns, time_ns):
            self._last_tf_ns = time_ns
            tf = foxglove.frame_transforms(self._state, self._joint_state(), time_ns)
            out.append(Derived(TF_TOPIC, FRAME_TRANSFORMS, _json(tf), time_ns))
        return out

    def on_robot_ticks(
        self, ticks: Sequence[RobotTick], times_ns: Sequence[tuple[int, int]]
    ) -> list[Derived]:
        """What a block's ticks give, tick i's state arriving at ``times_ns[i][0]`` and its
        joints at ``times_ns[i][1]``: what on_state and on_joints one after the other give,
        without calling them for the ticks where nothing is due (most of them)."""
        out: list[Derived] = []
        quiet_from, quiet_until = self._quiet_interval()
        for tick, (state_ns, joints_ns) in zip(ticks, times_ns, strict=True):
            if quiet_from <= state_ns < quiet_until and quiet_from <= joints_ns < quiet_until:
                self._state, self._joints = tick.state, tick
                continue
            out += self.on_state(tick.state, state_ns)
            out += self.on_joints(tick, joints_ns)
            quiet_from, quiet_until = self._quiet_interval()
        return out

    def _quiet_interval(self) -> tuple[int, int]:
        """[from, until) (ns): the times at which neither the body, nor the scene, nor the
        frame transforms are due (an empty interval until each has been sent once)."""
        lasts = (self._last_body_ns, self._last_scene_ns, self._last_tf_ns)
        if self._state is None or any(last is None for last in lasts):
            return 0, 0
        periods = (self._body_period_ns, self._scene_period_ns, self._tf_period_ns)
        return max(lasts), min(last + period for last, period in zip(lasts, periods, strict=True))

    def _joint_state(self) -> JointState | None:
        if isinstance(self._joints, RobotTick):
            self._joints = self._joints.joint_state()
        return self._joints

    def tick(self, time_ns: int) -> list[Derived]:
        """The periodic robot body, if due at ``time_ns``."""
        if not self._due(self._last_body_ns, self._body_period_ns, time_ns):
            return []
        self._last_body_ns = time_ns
        body = _json(foxglove.robot_body(time_ns))
        return [Derived(BODY_TOPIC, SCENE_UPDATE, body, time_ns)]

    @property
    def rail(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """((x0, y0), (x1, y1)) (m, world): the rail the navigator last published (its plan's),
        or, in a recording without plans, from the COM where the current target was first
        planned for to the target."""
        return self._rail

    def _on_milestone(self, milestone: Milestone) -> None:
        target_xy = (milestone.target[0], milestone.target[1])
        if not self._rail_published and (self._rail is None or self._rail[1] != target_xy):
            self._rail = ((milestone.com[0], milestone.com[1]), target_xy)
        self._target = milestone.target
        if milestone.i in self._milestones and milestone.i < next(reversed(self._milestones)):
            # Replanned from an earlier step: what was planned beyond it no longer holds.
            for index in [i for i in self._milestones if i > milestone.i]:
                del self._milestones[index]
        self._milestones[milestone.i] = milestone
        self._milestones.move_to_end(milestone.i)
        while len(self._milestones) > PLANNED_STEPS_SHOWN:
            self._milestones.popitem(last=False)

    def _scene(self, time_ns: int) -> dict[str, Any]:
        return foxglove.scene(
            time_ns,
            state=self._state,
            joints=self._joint_state(),
            milestones=sorted(self._milestones.values(), key=lambda m: m.i),
            target=self._target,
            rail=self._rail,
        )

    @staticmethod
    def _due(last_ns: int | None, period_ns: int, now_ns: int) -> bool:
        # A clock stepping back (NTP) counts as due rather than silencing the stream.
        return last_ns is None or now_ns - last_ns >= period_ns or now_ns < last_ns


def unpack(message: Message) -> list[tuple[str, Message, float]]:
    """The per-tick messages a block holds, oldest first, as (canonical key, message, age in
    wall s before the block was published); a message that is no block is ``[]``."""
    if isinstance(message, RobotTicks):
        out: list[tuple[str, Message, float]] = []
        for tick in message.ticks:
            out.append((ROBOT_STATE_KEY, tick.state, tick.age_s))
            out.append((JOINT_STATE_KEY, tick.joint_state(), tick.age_s))
        return out
    if isinstance(message, JointCommands):
        return [(JOINT_COMMAND_KEY, tick.command, tick.age_s) for tick in message.ticks]
    return []


def encoded_ticks(
    message: Message, payload: bytes | None = None
) -> list[tuple[str, type[Message], bytes, float, float]] | None:
    """The per-tick messages a block holds, oldest first, each as (canonical key, model, its
    JSON, its stamp t in s, its age in wall s before the block was published); None for a
    message that is no block. ``payload``: the block's JSON, which ``message`` was validated
    from; each tick's JSON is cut from it when it can be (``block_json``), else encoded."""
    if payload is not None and not isinstance(payload, bytes):
        payload = bytes(payload)
    if isinstance(message, RobotTicks):
        ticks = message.ticks
        stamps = [tick.state.t for tick in ticks]
        sliced = None if payload is None else slice_robot_ticks(payload, stamps)
        if sliced is None:
            sliced = [(encode(tick.state), encode(tick.joint_state())) for tick in ticks]
        out: list[tuple[str, type[Message], bytes, float, float]] = []
        for tick, t, (state_json, joints_json) in zip(ticks, stamps, sliced, strict=True):
            out.append((ROBOT_STATE_KEY, RobotState, state_json, t, tick.age_s))
            out.append((JOINT_STATE_KEY, JointState, joints_json, t, tick.age_s))
        return out
    if isinstance(message, JointCommands):
        ticks = message.ticks
        commands = None if payload is None else slice_joint_commands(payload, len(ticks))
        if commands is None:
            commands = [encode(tick.command) for tick in ticks]
        return [
            (JOINT_COMMAND_KEY, JointCommand, data, tick.command.t, tick.age_s)
            for tick, data in zip(ticks, commands, strict=True)
        ]
    return None


@dataclass(frozen=True)
class RotationPolicy:
    """When to close a file and start the next part: past ``max_bytes`` on disk or
    ``max_duration_s`` since the part started; None (or 0) disables either."""

    max_bytes: int | None = None
    max_duration_s: float | None = None

    def due(self, bytes_written: int, elapsed_s: float) -> bool:
        """True when a part of ``bytes_written`` bytes, open ``elapsed_s`` s, is to be closed."""
        if self.max_bytes and bytes_written >= self.max_bytes:
            return True
        return bool(self.max_duration_s) and elapsed_s >= self.max_duration_s


def file_name(run_start_ns: int, part: int) -> str:
    """``railstep_20261213T100800Z_000.mcap`` for a run started at ``run_start_ns`` (UTC)."""
    start = datetime.fromtimestamp(run_start_ns / 1e9, tz=UTC)
    return f"railstep_{start:%Y%m%dT%H%M%S}Z_{part:03d}.mcap"


class Writer(Protocol):
    """What the recorder needs of a file writer (McapLogWriter has it)."""

    path: Path

    @property
    def bytes_written(self) -> int:
        """Bytes written to the file so far."""

    @property
    def message_count(self) -> int:
        """Messages written to the file so far."""

    def write(self, key: str, message: Message, *, log_time_ns: int | None = None) -> None:
        """Write railstep ``message`` on canonical ``key``, logged at ``log_time_ns`` (wall, ns)."""

    def write_many(self, items: Iterable[tuple[str, Message, int]]) -> None:
        """Write each (canonical key, railstep message, log time in ns), in order."""

    def write_encoded(self, messages: Iterable[EncodedMessage]) -> None:
        """Write each message already encoded as JSON (valid for its model), in order."""

    def write_json(
        self,
        topic: str,
        schema_name: str,
        schema: Any,
        payload: bytes,
        *,
        log_time_ns: int,
        publish_time_ns: int,
    ) -> None:
        """Write an already encoded JSON ``payload`` on ``topic`` with its JSON Schema (e.g. a
        Foxglove channel); times in ns since the epoch."""

    def close(self) -> None:
        """Finish the file (summary and index) and close it."""


class Recorder:
    """Writes every message it is given to the current file, rotating as the policy says.

    Thread-safe: ``on_message`` is a bus callback (zenoh threads, possibly concurrent).
    ``open_writer(path)`` makes a writer; the clock gives wall time in ns.
    """

    def __init__(
        self,
        log_dir: Path,
        open_writer: Callable[[Path], Writer],
        *,
        policy: RotationPolicy = RotationPolicy(),
        clock_ns: Callable[[], int],
        foxglove_channels: bool = True,
    ) -> None:
        self.log_dir = Path(log_dir)
        self._open_writer = open_writer
        self._policy = policy
        self._clock_ns = clock_ns
        self._lock = threading.Lock()
        self._deriver = FoxgloveDeriver() if foxglove_channels else None
        self._run_start_ns = clock_ns()
        self._part = 0
        self._files: list[Path] = []
        self._writer: Writer | None = None
        self._part_start_ns = self._run_start_ns
        self._closed = False
        self._last_tick_ns: dict[str, int] = {}  # log time of each per-tick channel's last tick
        self._derive_ns: int | None = None  # the deriver's clock (ns), see _derive_clock_locked
        with self._lock:
            self._start_part_locked(self._run_start_ns)

    @property
    def files(self) -> list[Path]:
        """Every file of this run so far, oldest first."""
        with self._lock:
            return list(self._files)

    @property
    def current_path(self) -> Path | None:
        """The file being written now, None once the recorder is closed."""
        with self._lock:
            return None if self._writer is None else self._writer.path

    def on_message(self, key: str, message: Message) -> None:
        """Record ``message`` received on canonical ``key`` now."""
        self.record(key, message, self._clock_ns())

    def record(self, key: str, message: Message, now: int, payload: bytes | None = None) -> None:
        """Record ``message`` received on canonical ``key`` at ``now`` (wall clock, ns); a block
        as the per-tick messages it holds (see the module's docstring). ``payload``: the JSON
        ``message`` was validated from, if at hand (a block's ticks are then cut from it)."""
        with self._lock:
            if self._closed or self._writer is None:
                return
            # Rotate first: a message at or past the limit opens the next part.
            self._maybe_rotate_locked(now)
            ticks = encoded_ticks(message, payload)
            if ticks is None:
                self._write_locked(key, message, now)
                return
            encoded = []
            last_tick_ns = self._last_tick_ns
            for tick_key, model, data, t, age_s in ticks:
                logged = now - round(age_s * 1e9)
                previous = last_tick_ns.get(tick_key)
                if previous is not None and logged <= previous:
                    logged = previous + 1  # never before the channel's previous tick: replay
                    # orders by log time
                last_tick_ns[tick_key] = logged
                encoded.append((tick_key, model, data, logged, round(t * 1e9)))  # EncodedMessage
            self._writer.write_encoded(encoded)  # one lock, one check per channel
            if self._deriver is not None:
                self._derive_block_locked(message, encoded)

    def _derive_block_locked(self, block: Message, encoded: list[EncodedMessage]) -> None:
        """The Foxglove channels of a block's ticks, as if each per-tick message came alone:
        ``encoded`` holds them in ``encoded_ticks``'s order."""
        assert self._deriver is not None
        deriver, clock = self._deriver, self._derive_clock_locked
        if isinstance(block, RobotTicks):
            times = [
                (clock(state[LOG_TIME]), clock(joints[LOG_TIME]))
                for state, joints in zip(encoded[::2], encoded[1::2], strict=True)
            ]
            self._write_derived_locked(deriver.on_robot_ticks(block.ticks, times))
        else:  # commands: only the periodic body is due
            for command in encoded:
                self._write_derived_locked(deriver.tick(clock(command[LOG_TIME])))

    def _write_locked(self, key: str, message: Message, log_time_ns: int) -> None:
        assert self._writer is not None
        self._writer.write(key, message, log_time_ns=log_time_ns)
        self._derive_locked(key, message, log_time_ns)

    def _derive_locked(self, key: str, message: Message, log_time_ns: int) -> None:
        if self._deriver is not None:
            derive_ns = self._derive_clock_locked(log_time_ns)
            self._write_derived_locked(self._deriver.on_message(key, message, derive_ns))

    def _derive_clock_locked(self, time_ns: int) -> int:
        """``time_ns`` for the deriver, held at the newest time it was given while it is less
        than DERIVE_CLOCK_SLACK_NS behind (a block's earlier ticks)."""
        last = self._derive_ns
        if last is not None and last - DERIVE_CLOCK_SLACK_NS < time_ns < last:
            return last
        self._derive_ns = time_ns
        return time_ns

    def tick(self) -> None:
        """Periodic work from the shell's loop: duration rotation, the robot body."""
        now = self._clock_ns()
        with self._lock:
            if self._closed or self._writer is None:
                return
            self._maybe_rotate_locked(now)
            if self._deriver is not None:
                self._write_derived_locked(self._deriver.tick(now))

    def close(self) -> list[Path]:
        """Finish the current file properly; returns every file of the run. Idempotent."""
        with self._lock:
            self._closed = True
            writer, self._writer = self._writer, None
            if writer is not None:
                writer.close()
            return list(self._files)

    def _write_derived_locked(self, derived: list[Derived]) -> None:
        if not derived:
            return
        assert self._writer is not None
        for item in derived:
            self._writer.write_json(
                item.topic,
                item.schema_name,
                _SCHEMAS[item.schema_name],
                item.payload,
                log_time_ns=item.time_ns,
                publish_time_ns=item.time_ns,
            )

    def _maybe_rotate_locked(self, now_ns: int) -> None:
        assert self._writer is not None
        elapsed_s = (now_ns - self._part_start_ns) / 1e9
        if self._policy.due(self._writer.bytes_written, elapsed_s):
            self._writer.close()
            self._writer = None
            self._part += 1
            self._start_part_locked(now_ns)

    def _start_part_locked(self, now_ns: int) -> None:
        path = self.log_dir / file_name(self._run_start_ns, self._part)
        suffix = 1
        while path.exists() or path in self._files:  # two runs within one second
            path = self.log_dir / f"{path.stem.rsplit('.', 1)[0]}.{suffix}.mcap"
            suffix += 1
        self._writer = self._open_writer(path)
        self._files.append(path)
        self._part_start_ns = now_ns
        if self._deriver is not None:
            self._deriver.new_file()
            self._write_derived_locked(self._deriver.tick(now_ns))
