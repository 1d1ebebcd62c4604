"""The dataflow contract (schemas/dataflow.py) against the running services, `railstep up` and
the docs.

The services run as real processes, zenoh clients of a router this test hosts with its admin
space on: the router lists every subscriber and publisher declared through it, with the zenoh
id of the session behind it, and each service's liveliness token names its session.
"""

from __future__ import annotations

import argparse
import json
import re
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
import zenoh

from schemas import TARGET_KEY, Target
from schemas.dataflow import SERVICES, ServiceFlow, markdown, service, up_services
from services.api import DEFAULT_EXPECTED_SERVICES
from services.common.zenoh_config import build_zenoh_config, open_session
from tests.processes import client_bus, client_flags, start, stop
from tests.test_api_zenoh import free_port
from tests.test_bus import free_tcp_endpoint, wait_until

ARCHITECTURE = Path(__file__).resolve().parent.parent / "docs" / "architecture.md"
BEGIN, END = "<!-- dataflow:begin -->", "<!-- dataflow:end -->"
ALIVE = "railstep/alive/"
ADMIN_QUERY_TIMEOUT_S = 5.0
PATIENCE_S = 120.0  # five processes starting on a loaded 2-core machine (no PyBullet)


def test_the_docs_table_is_the_generated_one():
    text = ARCHITECTURE.read_text()
    match = re.search(re.escape(BEGIN) + r"\n(.*?)" + re.escape(END), text, re.S)
    assert match, f"{ARCHITECTURE} lacks the {BEGIN} ... {END} markers"
    assert match.group(1) == markdown(), "regenerate it: python -m schemas.dataflow --markdown"


def test_railstep_up_starts_the_contracts_services_and_health_expects_them():
    from operator_cli.up_cmd import add_arguments, process_specs

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    names = [spec.name for spec in process_specs(parser.parse_args([]))]
    assert names == ["router", *(flow.name for flow in up_services())]
    without = [spec.name for spec in process_specs(parser.parse_args(["--no-recorder"]))]
    assert "recorder" not in without
    assert set(DEFAULT_EXPECTED_SERVICES) == {flow.name for flow in up_services() if flow.health}
    without = [spec.name for spec in process_specs(parser.parse_args(["--foxglove-port", "0"]))]
    assert "foxglove" not in without


def test_every_service_is_named_once_and_found_by_name():
    names = [flow.name for flow in SERVICES]
    assert len(names) == len(set(names))
    assert service("navigator").name == "navigator"
    with pytest.raises(KeyError, match="robot"):
        service("no-such-service")


def _declarations(router: zenoh.Session) -> dict[str, dict[str, set[str]]]:
    """zenoh id -> {"subscriber": keys, "publisher": keys, "token": keys}, from the router."""
    found: dict[str, dict[str, set[str]]] = {}
    # Bounded: an admin query that some session never finishes answering must not hang the
    # test (seen once in a full run: the reply channel never ended).
    for reply in router.get("@/*/router/**", timeout=ADMIN_QUERY_TIMEOUT_S):
        if reply.ok is None:
            continue
        path = str(reply.ok.key_expr).split("/", 3)  # @, router id, "router", kind/key...
        if len(path) < 4:
            continue
        kind, _, key = path[3].partition("/")
        if kind not in ("subscriber", "publisher", "token"):
            continue
        for zid in json.loads(reply.ok.payload.to_string()).get("clients", []):
            entry = found.setdefault(zid, {"subscriber": set(), "publisher": set(), "token": set()})
            entry[kind].add(key)
    return found


def _by_service(router: zenoh.Session) -> dict[str, dict[str, set[str]]]:
    by_service = {}
    for entry in _declarations(router).values():
        for token in entry["token"]:
            if token.startswith(ALIVE):
                by_service[token.removeprefix(ALIVE)] = entry
    return by_service


def _required(flow: ServiceFlow) -> set[str]:
    """The inputs a service subscribes to with nobody watching (no Foxglove client here)."""
    return (set(flow.inputs) - set(flow.on_demand)) | set(flow.latches)


def _missing(flows, seen) -> dict[str, set[str]]:  # type: ignore[no-untyped-def]
    """Per service, the inputs it has not subscribed to (yet)."""
    return {f.name: _required(f) - seen.get(f.name, {}).get("subscriber", set()) for f in flows}


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=1.0):
            return True
    except urllib.error.HTTPError:
        return True  # 503 until every service is there: the server is up all the same
    except OSError:
        return False


# In the soak suite for now: in full runs it sometimes hung (more than 5 minutes inside the
# router's admin-space query loop, the get's timeout notwithstanding; 4 s when it passes).
@pytest.mark.slow
def test_each_service_subscribes_to_its_inputs_and_publishes_only_its_outputs(tmp_path):
    endpoint = free_tcp_endpoint()
    config = build_zenoh_config(mode="router", listen=[endpoint], multicast_scouting=False)
    config.insert_json5("adminspace/enabled", "true")
    client = client_flags(endpoint)
    port = free_port()
    flows = list(up_services())
    with open_session(config) as router:
        processes = [
            start("services.recorder", "--log-dir", str(tmp_path), *client),
            start("services.robot", "--backend", "kinematic", *client),
            start("services.pattern_generator", *client),
            start("services.navigator", *client),
            start("services.foxglove_bridge", "--host", "127.0.0.1", "--port", "0", *client),
            start("services.api", "--host", "127.0.0.1", "--port", str(port), *client),
        ]
        try:
            with client_bus(endpoint) as bus:
                names = [flow.name for flow in flows]
                assert bus.wait_for_services(names, PATIENCE_S), bus.alive_services()
                # The api subscribes when its server starts, after its token is up.
                assert wait_until(lambda: _answers(f"http://127.0.0.1:{port}/health"), PATIENCE_S)
                # Publishers are declared at the first put: walk a little so they all are.
                goal = Target(t=time.time(), x=0.2, y=0.0, theta=0.0, source="test")

                def milestone_published() -> bool:
                    bus.publish(TARGET_KEY, goal)
                    navigator = _by_service(router).get("navigator", {})
                    return "railstep/milestone" in navigator.get("publisher", set())

                assert wait_until(milestone_published, PATIENCE_S), _by_service(router)

                def inputs_declared() -> bool:
                    seen = _by_service(router)
                    return all(_required(f) <= seen[f.name]["subscriber"] for f in flows)

                assert wait_until(inputs_declared, PATIENCE_S), _missing(flows, _by_service(router))
                seen = _by_service(router)
        finally:
            stop(processes)
    for flow in flows:
        declared = seen[flow.name]
        subscribed = {key for key in declared["subscriber"] if not key.startswith("@")}
        assert _required(flow) <= subscribed <= {*flow.inputs, *flow.latches}, flow.name
        assert declared["publisher"] <= {*flow.outputs, flow.log_key}, flow.name
    # What the short walk exercised: the robot and pattern-generator loop, a milestone.
    for name in ("robot", "pattern-generator"):
        assert seen[name]["publisher"] >= set(service(name).outputs), name
