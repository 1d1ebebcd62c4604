"""The dataflow contract: which process subscribes to and publishes which key, how often.

In the spirit of dora's ``dataflow.yml``, as data: one `ServiceFlow` per railstep process,
naming the key expressions it subscribes to (``inputs``) and publishes (``outputs``), its loop
period, and whether ``railstep up`` starts it. Rates are the topics' (`schemas.registry`).
Besides what is listed, every service holds the liveliness token ``railstep/alive/<name>`` and
publishes its warnings on ``railstep/log/<name>``.

Read by ``railstep up`` (which services it starts, which /health expects), by the docs (the
data-flow table of docs/architecture.md is ``python -m schemas.dataflow --markdown``) and by
tests/test_dataflow.py, which runs each service on real zenoh and compares what it declares
on the router with this file.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from dataclasses import dataclass

from schemas import control_link, keys, rates
from schemas.registry import TOPICS


@dataclass(frozen=True)
class ServiceFlow:
    """One process of the dataflow.

    ``name``: its liveliness name (``railstep/alive/<name>``), also its ``railstep``
    subcommand. ``inputs`` / ``outputs``: canonical key expressions it subscribes to /
    publishes (its log key aside). ``period_s``: its loop period (s), None when it only reacts
    to messages. ``watches_liveliness``: it follows the others' ``railstep/alive/*`` tokens.
    ``on_demand``: those of its inputs it subscribes to only while someone watches them.
    ``latches``: keys whose newest message it keeps and answers queries with
    (`schemas.keys.LATCHED_KEYS`); a latch is a subscription too. ``asks``: latched keys it
    reads once when it (re)starts (`Bus.get_latest`), to go on where its predecessor was.
    ``in_up``: ``railstep up`` starts it; ``health``: the api's /health requires it there.
    ``summary``: what it does, one line.
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    period_s: float | None
    summary: str
    watches_liveliness: bool = False
    on_demand: tuple[str, ...] = ()
    latches: tuple[str, ...] = ()
    asks: tuple[str, ...] = ()
    in_up: bool = True
    health: bool = True

    @property
    def log_key(self) -> str:
        """``railstep/log/<name>``: where its LogRecords go."""
        return keys.log_key(self.name)


# What the recorder subscribes to on the live tree: every topic but the per-tick keys it gets
# in blocks (keys.BLOCK_KEYS), which it writes back per tick. Under a prefix (a replay, which
# puts the per-tick keys as recorded) it subscribes to the whole tree instead.
_IN_BLOCKS = frozenset(key for per_tick in keys.BLOCK_KEYS.values() for key in per_tick)
RECORDED_LIVE: tuple[str, ...] = tuple(
    topic.key_expr for topic in TOPICS if topic.key_expr not in _IN_BLOCKS
)

ROBOT = ServiceFlow(
    "robot",
    inputs=(keys.JOINT_COMMAND_KEY,),
    outputs=(keys.ROBOT_STATE_KEY, keys.ROBOT_VIEW_KEY, keys.ROBOT_TICKS_KEY),
    period_s=rates.JOINT_COMMAND_PERIOD_S,
    summary="simulated humanoid (PyBullet): one physics step per tick of robot time",
    asks=(keys.RESPAWN_KEY,),  # respawns where the last robot was
)
PATTERN_GENERATOR = ServiceFlow(
    "pattern-generator",
    inputs=(keys.ROBOT_STATE_KEY, keys.MILESTONE_KEY),
    outputs=(keys.JOINT_COMMAND_KEY, keys.JOINT_COMMANDS_KEY, keys.STEP_REQUEST_KEY),
    period_s=rates.JOINT_COMMAND_PERIOD_S,
    summary="milestones to joint commands (preview control); one command per robot state",
)
NAVIGATOR = ServiceFlow(
    keys.NAVIGATOR_SERVICE,
    inputs=(
        keys.TARGET_KEY,
        keys.STOP_KEY,
        keys.STEER_KEY,
        keys.HEARTBEAT_KEY,
        keys.STEP_REQUEST_KEY,
        keys.ROBOT_VIEW_KEY,
    ),
    outputs=(keys.MILESTONE_KEY, keys.STOP_KEY, keys.PLAN_KEY, keys.NAVIGATOR_GOAL_KEY),
    period_s=0.02,
    summary="goals and sticks to footstep milestones (Kobayashi & Sugihara); the dead-man; "
    "goes on with the last navigator's goal",
    asks=(keys.NAVIGATOR_GOAL_KEY,),  # its goal memory, left by the navigator before it
)
API = ServiceFlow(
    "api",
    inputs=(
        keys.ROBOT_VIEW_KEY,
        keys.MILESTONE_KEY,
        keys.PLAN_KEY,
        keys.TARGET_KEY,
        keys.STOP_KEY,
        keys.STEER_KEY,
        keys.LOG_KEY_EXPR,
    ),
    outputs=(keys.TARGET_KEY, keys.STOP_KEY, keys.STEER_KEY),
    period_s=None,
    summary="REST, WebSocket steering and the browser monitor",
    watches_liveliness=True,
    latches=keys.LATCHED_KEYS,
)
RECORDER = ServiceFlow(
    "recorder",
    inputs=RECORDED_LIVE,
    outputs=(),
    period_s=rates.MCAP_FLUSH_PERIOD_S,
    summary="every key into MCAP files (the blocks' ticks as per-tick messages), flushed",
    latches=keys.LATCHED_KEYS,
)
FOXGLOVE = ServiceFlow(
    "foxglove",
    inputs=(
        keys.ROBOT_TICKS_KEY,
        keys.MILESTONE_KEY,
        keys.TARGET_KEY,
        keys.LOG_KEY_EXPR,
    ),
    outputs=(keys.TARGET_KEY, keys.STEER_KEY),
    period_s=rates.STEER_REPEAT_PERIOD_S / 2,  # held-stick repeats, the periodic robot body
    summary="Foxglove live bridge: the scene to Foxglove, its clicks and sticks back as goals",
    on_demand=(keys.ROBOT_TICKS_KEY,),  # the newest block's newest tick
    health=False,
)
OPERATOR = ServiceFlow(
    "operator",
    inputs=(keys.ROBOT_VIEW_KEY, keys.TARGET_KEY, keys.STOP_KEY, keys.LOG_KEY_EXPR),
    outputs=(keys.TARGET_KEY, keys.STOP_KEY, keys.STEER_KEY, keys.HEARTBEAT_KEY),
    period_s=rates.HEARTBEAT_PERIOD_S,
    summary="keyboard or joystick operator in a terminal; its heartbeats are the dead-man",
    watches_liveliness=True,
    in_up=False,
)


@dataclass(frozen=True)
class DirectLink:
    """A point-to-point link that carries some keys' messages between two services on one
    host without the router (everything else still goes through it and its ACL).

    ``server`` listens at ``endpoint``, ``client`` connects; ``to_client`` / ``to_server``:
    the keys whose messages it carries each way (their models; the wire format is
    ``codec``'s), at ``rate_hz`` each way. While it is up, ``client`` unsubscribes those of
    ``to_client`` and does not publish those of ``to_server``; when it is down (``off``,
    another host, a peer killed) both ends go back to those keys on the bus.
    """

    name: str
    server: str
    client: str
    endpoint: str
    to_client: tuple[str, ...]
    to_server: tuple[str, ...]
    rate_hz: float
    codec: str
    summary: str


CONTROL_LINK = DirectLink(
    "control link",
    server="robot",
    client="pattern-generator",
    endpoint=f"unix SOCK_SEQPACKET `<state dir>/{control_link.SOCKET_SUBDIR}/<bus digest>.sock` "
    "(`--control-link`)",
    to_client=(keys.ROBOT_STATE_KEY,),
    to_server=(keys.JOINT_COMMAND_KEY,),
    rate_hz=control_link.RATE_HZ,
    codec="schemas.control_link",
    summary="the lockstep hot path: each tick's state out, its command back; the peer "
    "proves the pattern generator's bus credential",
)
LINKS: tuple[DirectLink, ...] = (CONTROL_LINK,)
"""Every direct link of the dataflow (the hot paths that bypass the router)."""

SERVICES: tuple[ServiceFlow, ...] = (
    RECORDER,
    ROBOT,
    PATTERN_GENERATOR,
    NAVIGATOR,
    FOXGLOVE,
    API,
    OPERATOR,
)
"""Every process of the dataflow, in the order ``railstep up`` starts those it starts (the
recorder first, to record from the start; the api last, once the others are there)."""


def service(name: str) -> ServiceFlow:
    """The flow of the service called ``name``; KeyError naming the known ones otherwise."""
    for flow in SERVICES:
        if flow.name == name:
            return flow
    raise KeyError(f"no service {name!r} in the dataflow: {', '.join(s.name for s in SERVICES)}")


def up_services() -> tuple[ServiceFlow, ...]:
    """The services ``railstep up`` starts, in start order."""
    return tuple(flow for flow in SERVICES if flow.in_up)


def _rate_text(key_expr: str) -> str:
    for topic in TOPICS:
        if topic.key_expr == key_expr:
            return "event" if topic.rate_hz is None else f"{topic.rate_hz:g} Hz"
    return "-"  # a wildcard expression (railstep/**): the rates of what it matches


def _keys_text(key_exprs: Iterable[str]) -> str:
    return ", ".join(f"`{key}`" for key in key_exprs) or "-"


def markdown() -> str:
    """The data-flow tables (services, topics, direct links), GitHub markdown, as in the docs."""
    lines = [
        "| service | subscribes | publishes | period | `railstep up` |",
        "| --- | --- | --- | --- | --- |",
    ]
    for flow in SERVICES:
        period = "events" if flow.period_s is None else f"{flow.period_s * 1e3:g} ms"
        inputs = ", ".join(
            f"`{key}`" + (" (while watched)" if key in flow.on_demand else "")
            for key in flow.inputs
        )
        inputs += ", `railstep/alive/*`" * flow.watches_liveliness
        inputs += "".join(f"; latches `{key}`" for key in flow.latches)
        inputs += "".join(f"; asks `{key}` at start" for key in flow.asks)
        up = ("yes" if flow.health else "yes, not awaited by /health") if flow.in_up else "no"
        lines.append(
            f"| `{flow.name}` | {inputs or '-'} | {_keys_text(flow.outputs)} | {period} | {up} |"
        )
    lines += [
        "",
        "| key | message | rate | published by | subscribed by |",
        "| --- | --- | --- | --- | --- |",
    ]
    blocks_of = {key: block for block, per_tick in keys.BLOCK_KEYS.items() for key in per_tick}
    for topic in TOPICS:
        if topic.key_expr == keys.LOG_KEY_EXPR:
            producers = "every service (`railstep/log/<service>`)"
        else:
            producers = ", ".join(f.name for f in SERVICES if topic.key_expr in f.outputs)
        if not producers and topic.key_expr in blocks_of:  # travels in its blocks only
            block = blocks_of[topic.key_expr]
            producers = ", ".join(f.name for f in SERVICES if block in f.outputs)
            producers += f" (in `{block}`)"
        producers = producers or "-"
        subscribers = [f for f in SERVICES if {topic.key_expr, keys.ALL_KEY_EXPR} & {*f.inputs}]
        readers = [
            f.name if f in subscribers else f"{f.name} (latch)"
            for f in SERVICES
            if f in subscribers or topic.key_expr in f.latches
        ]
        if topic.key_expr in blocks_of:  # recorded from its block, never subscribed to as such
            readers.append(f"recorder (from `{blocks_of[topic.key_expr]}`)")
        consumers = ", ".join(readers)
        lines.append(
            f"| `{topic.key_expr}` | `{topic.model.__name__}` | {_rate_text(topic.key_expr)} | "
            f"{producers} | {consumers or '-'} |"
        )
    lines += [
        "",
        "| direct link | listens / connects | carries | rate | endpoint | wire |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for link in LINKS:
        carries = (
            f"{_keys_text(link.to_client)} to {link.client}, "
            f"{_keys_text(link.to_server)} to {link.server}"
        )
        lines.append(
            f"| {link.name} | {link.server} / {link.client} | {carries} | "
            f"{link.rate_hz:g} Hz each way | {link.endpoint} | `{link.codec}` |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m schemas.dataflow --markdown``: print the data-flow tables."""
    parser = argparse.ArgumentParser(prog="python -m schemas.dataflow", description=__doc__)
    parser.add_argument("--markdown", action="store_true", help="the docs' tables (default)")
    parser.parse_args(argv)
    sys.stdout.write(markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
