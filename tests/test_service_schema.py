"""schemathesis against the live service (slow): requests generated from its own OpenAPI schema,
valid and invalid (negative mode for the bodies), get no 5xx and only documented status codes,
content types, headers and bodies."""

import pytest

pytest.importorskip("fastapi")
schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, given, settings
from schemathesis import checks as C
from service_server import start_cli_server

TOKEN = "schema-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
CHECKS = [C.not_a_server_error, C.status_code_conformance, C.content_type_conformance,
          C.response_schema_conformance, C.response_headers_conformance]


@pytest.fixture(scope="module")
def live():
    proc, url, _port, _log = start_cli_server("--workers", "2", "--token", TOKEN, "--budget", "3")
    yield url
    proc.terminate()
    proc.wait(30)


@pytest.mark.slow
def test_the_service_conforms_to_its_schema(live):
    schema = schemathesis.openapi.from_url(live + "/openapi.json", headers=AUTH)
    operations = [r.ok() for r in schema.get_all_operations()]
    assert {op.path for op in operations} >= {"/v1/plan", "/v1/check", "/v1/health", "/v1/robot"}
    answered: set = set()
    for op in operations:
        modes = [schemathesis.GenerationMode.POSITIVE]
        if op.method.upper() == "POST":  # bodies that break the schema: refused with a documented 4xx
            modes.append(schemathesis.GenerationMode.NEGATIVE)
        for mode in modes:
            _exercise(live, op, mode, answered)
    assert ("/v1/plan", "negative", 4) in answered and ("/v1/check", "positive", 4) in answered, answered


def _exercise(url, op, mode, answered):
    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(case=op.as_strategy(generation_mode=mode))
    def run(case):
        r = case.call_and_validate(base_url=url, headers=AUTH, checks=CHECKS, timeout=60)
        answered.add((op.path, mode.value, r.status_code // 100))

    run()
