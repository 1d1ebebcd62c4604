"""``railstep foxglove``: serve the live scene over Foxglove's WebSocket protocol; take steering
and pose goals back from Foxglove's Teleop panel and 3D panel.

The shell only: flags, the process (signals, bus, liveliness), the ``foxglove-sdk`` server and
the loop. What is shown is the recorder's derivation (``services.recorder.core``), what is
understood from clients is ``services.foxglove_bridge.core``. The liveliness token
``railstep/alive/foxglove`` appears once the server listens.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time

import foxglove
from foxglove import Channel, Context
from foxglove.websocket import (
    Capability,
    ChannelView,
    Client,
    ClientChannel,
    ServerListener,
    WebSocketServer,
)

from schemas import WORKSPACE_RADIUS_M
from schemas.dataflow import FOXGLOVE
from schemas.keys import STEER_KEY, TARGET_KEY
from schemas.messages import Message, Steer
from services.common.bus import Bus, Subscription
from services.common.cli import positive_number, run_standalone
from services.common.errors import BusError
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments
from services.foxglove_bridge.core import (
    DEFAULT_TWIST_HOLD_S,
    SCENE_INPUT_KEYS,
    STATE_KEYS,
    SUPPORTED_ENCODINGS,
    ClientChannels,
    ClientMessageError,
    RateLimitedLog,
    SteerHold,
)
from services.foxglove_bridge.options import FOXGLOVE_HOST, FOXGLOVE_PORT, foxglove_port
from services.recorder.core import FOXGLOVE_TOPICS, Derived, FoxgloveDeriver
from services.recorder.foxglove_schemas import foxglove_schema

SERVICE = "foxglove"
TICK_S = FOXGLOVE.period_s  # the loop: held-stick repeats and the periodic robot body


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bridge's flags, zenoh's included."""
    parser.add_argument("--host", default=FOXGLOVE_HOST, help=f"default {FOXGLOVE_HOST}")
    parser.add_argument(
        "--port",
        type=foxglove_port,
        default=FOXGLOVE_PORT,
        help=f"WebSocket port (default {FOXGLOVE_PORT}; 0 = any free port, logged)",
    )
    parser.add_argument(
        "--twist-hold-s",
        type=positive_number,
        default=DEFAULT_TWIST_HOLD_S,
        metavar="S",
        help="a client's stick holds this long after its last Twist (Teleop publishes a held "
        f"button at 1 Hz by default); default {DEFAULT_TWIST_HOLD_S:g}",
    )
    parser.add_argument(
        "--workspace-radius",
        type=positive_number,
        default=WORKSPACE_RADIUS_M,
        metavar="M",
        help="pose goals farther than this from the world origin are refused; "
        f"default {WORKSPACE_RADIUS_M:g} m",
    )
    add_zenoh_arguments(parser, user="foxglove")


class Bridge(ServerListener):
    """The wiring: bus messages -> Foxglove channels, client messages -> bus commands.

    Called from zenoh's threads (bus callbacks), the SDK's thread (listener callbacks) and
    the shell's loop (``tick``); the deriver and the held stick each have their lock.
    """

    def __init__(
        self, bus: Bus, context: Context, args: argparse.Namespace, log: logging.Logger
    ) -> None:
        self._bus = bus
        self._log = log
        self._lock = threading.Lock()  # the deriver
        self._steer_lock = threading.Lock()  # the held stick and its publishing
        self._subscriptions_lock = threading.Lock()
        self._state_subscriptions: list[Subscription] = []
        self._deriver = FoxgloveDeriver()
        self._channels = {
            topic: Channel(topic, schema=foxglove_schema(schema_name), context=context)
            for topic, schema_name in FOXGLOVE_TOPICS.items()
        }
        self._clients = ClientChannels(workspace_radius_m=args.workspace_radius)
        self._hold = SteerHold(hold_s=args.twist_hold_s)
        self._problems = RateLimitedLog()

    def watched(self) -> bool:
        """True when some client subscribes to one of the channels."""
        return any(channel.has_sinks() for channel in self._channels.values())

    # -- railstep -> Foxglove ---------------------------------------------------------
    def on_bus_message(self, key: str, message: Message) -> None:
        """A railstep message: what it changes in the Foxglove channels, sent now."""
        with self._lock:
            self._send(self._deriver.on_message(key, message, time.time_ns()))

    def follow_states(self) -> None:
        """Subscribe to the robot and joint states while a client watches, not otherwise:
        300 states a second decoded for nobody cost a few % of a core. Called by ``tick``:
        states flow within TICK_S of a client subscribing."""
        watched = self.watched()
        with self._subscriptions_lock:
            if watched and not self._state_subscriptions:
                self._state_subscriptions = [
                    self._bus.subscribe(key, self.on_bus_message, latest_only=True)
                    for key in STATE_KEYS
                ]
            elif not watched and self._state_subscriptions:
                for subscription in self._state_subscriptions:
                    subscription.close()
                self._state_subscriptions = []

    def tick(self) -> None:
        """The periodic work: states followed or not, the robot body and the held stick when
        due."""
        self.follow_states()
        with self._lock:
            if self.watched():
                self._send(self._deriver.tick(time.time_ns()))
        with self._steer_lock:  # held while publishing: a release cannot overtake a repeat
            repeat = self._hold.due(time.monotonic(), time.time())
            if repeat is not None:
                self._publish(STEER_KEY, repeat)

    def _send(self, derived: list[Derived]) -> None:
        for item in derived:
            self._channels[item.topic].log(item.payload, log_time=item.time_ns)

    def close(self) -> None:
        """Drop the state subscriptions and unadvertise the channels."""
        with self._subscriptions_lock:
            for subscription in self._state_subscriptions:
                subscription.close()
            self._state_subscriptions = []
        for channel in self._channels.values():
            channel.close()

    # -- Foxglove -> railstep (the SDK's listener) ------------------------------------
    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A client subscribed to one of the channels."""
        self._log.info("client %d subscribed to %s", client.id, channel.topic)
        with self._lock:
            self._deriver.new_file()  # a newcomer needs the body and the whole scene now
        # the states are followed from the next tick, on the shell's thread: not declaring
        # zenoh subscriptions from the SDK's callback

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """A client unsubscribed (or left); the states stop being followed at the next tick
        if nobody watches any more."""
        self._log.debug("client %d unsubscribed from %s", client.id, channel.topic)

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        """A client will publish on ``channel``: taken if its schema is understood."""
        try:
            advertised = self._clients.advertise(
                client.id, channel.id, channel.topic, channel.encoding, channel.schema_name
            )
        except ClientMessageError as error:
            self._problem("advertise", f"client {client.id} channel {channel.topic!r}: {error}")
            return
        self._log.info(
            "client %d publishes %s on %r: %s",
            client.id,
            advertised.schema_name,
            advertised.topic,
            "steering" if advertised.command == "steer" else "pose goals",
        )

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        """A client's channel is gone (unadvertised, or the client disconnected)."""
        # also called when a client disconnects: a stick it held is let go at once
        if self._clients.unadvertise(client.id, client_channel_id):
            with self._steer_lock:
                stop = self._hold.release(time.time())
                if stop is not None:
                    self._publish(STEER_KEY, stop)
            if stop is not None:
                self._log.info("client %d stopped steering: the stick is released", client.id)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        """One client message: a Steer or a Target onto the bus, or one log line why not."""
        try:
            command = self._clients.to_command(client.id, client_channel_id, data, time.time())
        except ClientMessageError as error:
            self._problem("message", f"client {client.id}: ignored a message: {error}")
            return
        if isinstance(command, Steer):
            with self._steer_lock:
                self._publish(STEER_KEY, self._hold.update(command, time.monotonic()))
        else:
            self._log.info("pose goal from client %d: %s", client.id, command)
            self._publish(TARGET_KEY, command)

    def _publish(self, key: str, message: Message) -> None:
        try:
            self._bus.publish(key, message)
        except BusError as error:
            self._problem("publish", f"cannot publish on {key}: {error}")

    def _problem(self, kind: str, text: str) -> None:
        suppressed = self._problems.allow(kind, time.monotonic())
        if suppressed is not None:
            more = f" ({suppressed} more like it suppressed)" if suppressed else ""
            self._log.warning("%s%s", text, more)


def start_server(args: argparse.Namespace, bridge: Bridge, context: Context) -> WebSocketServer:
    """The SDK's WebSocket server: JSON, client publishing on. RuntimeError if it cannot bind."""
    return foxglove.start_server(
        name="railstep",
        host=args.host,
        port=args.port,
        capabilities=[Capability.ClientPublish],
        supported_encodings=list(SUPPORTED_ENCODINGS),
        server_listener=bridge,
        context=context,
    )


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM; 0 then, 1 if the bus cannot be opened or the port bound."""
    try:
        with ServiceProcess(SERVICE, args, announce=False) as proc:
            context = Context()
            bridge = Bridge(proc.bus, context, args, proc.log)
            # the states are followed only while a client watches (Bridge.follow_states)
            subscriptions = [
                proc.bus.subscribe(key, bridge.on_bus_message)
                for key in SCENE_INPUT_KEYS
                if key not in STATE_KEYS
            ]
            try:
                try:
                    server = start_server(args, bridge, context)
                except RuntimeError as error:
                    proc.log.error("cannot serve on %s:%d: %s", args.host, args.port, error)
                    return 1
                proc.log.info("serving Foxglove on ws://%s:%d", args.host, server.port)
                proc.announce()
                try:
                    while not proc.wait(TICK_S):
                        bridge.tick()
                finally:
                    server.stop()
            finally:
                for subscription in subscriptions:
                    subscription.close()
                bridge.close()
    except BusError as error:
        print(f"railstep foxglove: {error}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the command line) and run the bridge; its exit status."""
    return run_standalone("railstep foxglove", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
