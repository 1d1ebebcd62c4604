"""schemathesis against the api's own OpenAPI: a real uvicorn over an InMemoryBus, >= 100
generated cases per operation, every check (no 5xx, status codes, content types, headers and
bodies as the spec declares them, authentication enforced)."""

from collections.abc import Iterator

import httpx
import pytest
from hypothesis import HealthCheck, settings

# A dev dependency (pyproject's [dev] extra); skipped, not failed, where it is not installed.
schemathesis = pytest.importorskip("schemathesis", reason="pip install schemathesis")
from schemathesis.checks import positive_data_acceptance  # noqa: E402

from schemas import ROBOT_STATE_KEY  # noqa: E402
from services.api import DEFAULT_EXPECTED_SERVICES, ApiSettings, create_app  # noqa: E402
from services.api.ratelimit import RateLimit  # noqa: E402
from services.common.bus import InMemoryBus, InMemoryNetwork  # noqa: E402
from tests.test_api import robot_state, serve  # noqa: E402

TOKEN = "schemathesis-token-0123456789abcdef"
# Large enough that the generated cases exercise validation rather than the rate limit
# (which tests/test_security_api.py covers); 429 is declared all the same.
GENEROUS = RateLimit(rate_per_s=10_000.0, burst=10_000)
CASES_PER_OPERATION = 100
# The one check left out: a target outside the workspace circle (x^2 + y^2 > r^2, a setting)
# is schema-valid but refused with a declared 422; JSON Schema cannot say "within a circle".
EXCLUDED = [positive_data_acceptance]


def make_app(network: InMemoryNetwork):
    settings = ApiSettings(
        api_token=TOKEN,
        target_rate=GENEROUS,
        stop_rate=GENEROUS,
        steer_rate=GENEROUS,
        refusal_rate=GENEROUS,
    )
    return create_app(InMemoryBus(network), settings)


schema = schemathesis.openapi.from_dict(make_app(InMemoryNetwork()).openapi())
# Valid and invalid inputs both (bad input is the point): 100 cases of each per operation
# with a body; GET /state and /health take no input, so one case each is all there is.
schema.config.generation.update(modes=list(schemathesis.GenerationMode))


@pytest.fixture(scope="module")
def api_url() -> Iterator[str]:
    network = InMemoryNetwork()
    with serve(make_app(network)) as url:
        robot = InMemoryBus(network)
        # every service up (a 503 /health is declared but counts as a server error) and a
        # robot state, so robot-frame targets are accepted rather than all 409
        for service in DEFAULT_EXPECTED_SERVICES:
            robot.declare_liveliness(service)
        robot.publish(ROBOT_STATE_KEY, robot_state())
        yield url
        robot.close()


@schema.parametrize()
@settings(
    max_examples=CASES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,  # the same cases on every run: a failure is reproducible
)
def test_every_operation_conforms(case, api_url):
    case.call_and_validate(
        base_url=api_url,
        headers={"Authorization": f"Bearer {TOKEN}"},
        excluded_checks=EXCLUDED,
    )


def test_the_schema_covers_every_route(api_url):
    spec = httpx.get(f"{api_url}/openapi.json").json()
    assert set(spec["paths"]) == {"/target", "/stop", "/steer", "/state", "/plan", "/health"}


@pytest.mark.parametrize(
    ("path", "body"), [("/target", {"x": 0.1, "y": 0.0}), ("/stop", None)], ids=["target", "stop"]
)
def test_the_guards_answers_conform_too(path, body):
    """401 and 429 never come up above (a token and a generous budget): made here, and
    checked by the same schemathesis checks, headers included."""
    tight = RateLimit(rate_per_s=0.001, burst=1)
    network = InMemoryNetwork()
    settings = ApiSettings(api_token=TOKEN, target_rate=tight, stop_rate=tight)
    kwargs = {} if body is None else {"body": body, "media_type": "application/json"}
    with serve(create_app(InMemoryBus(network), settings)) as url:
        operation = schema[path]["POST"]
        unauthorized = operation.Case(**kwargs).call(base_url=url)
        assert unauthorized.status_code == 401
        operation.Case(**kwargs).validate_response(unauthorized, excluded_checks=EXCLUDED)
        bearer = {"Authorization": f"Bearer {TOKEN}"}
        statuses = []
        for _ in range(2):
            response = operation.Case(headers=bearer, **kwargs).call(base_url=url)
            operation.Case(headers=bearer, **kwargs).validate_response(
                response, excluded_checks=EXCLUDED
            )
            statuses.append(response.status_code)
        assert statuses == [202, 429]
