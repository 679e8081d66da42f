"""Schemathesis against the served /openapi.json (a real server over HTTP): generated
requests to every operation; no 5xx, and responses conform to the schema.

The pytest plugin's fixture loader does not work with this pytest version, so the test
drives schemathesis' Python API directly: one Hypothesis run per operation.
"""

from __future__ import annotations

import schemathesis
import schemathesis.checks as st_checks
from hypothesis import HealthCheck, given, settings

from service_helpers import ADMIN_KEY, auth

EXAMPLES_PER_OPERATION = 8

# What the suite asks of the API: never a 5xx, only documented status codes, content
# types and headers, bodies valid against the response schema, and invalid requests
# rejected. Not used: positive_data_acceptance (it expects schema-valid requests to be
# accepted, but random ids are rightly 404/409, and the generator sends multipart
# arrays of files incompletely, so "valid" requests miss required files).
CHECKS = [
    st_checks.not_a_server_error,
    st_checks.status_code_conformance,
    st_checks.content_type_conformance,
    st_checks.response_headers_conformance,
    st_checks.response_schema_conformance,
    st_checks.negative_data_rejection,
]


def test_served_api_conforms_to_its_schema(live_server):
    schema = schemathesis.openapi.from_url(live_server.url + "/openapi.json")
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 25
    headers = auth(ADMIN_KEY)
    failures = []
    calls = {"n": 0}
    for operation in operations:

        @given(case=operation.as_strategy())
        @settings(
            max_examples=EXAMPLES_PER_OPERATION,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        def run(case):
            calls["n"] += 1
            case.call_and_validate(headers=headers, checks=CHECKS, timeout=60)

        try:
            run()
        except Exception as exc:  # collect every operation's failure, then report all
            failures.append(f"{operation.method.upper()} {operation.path}:\n{exc}")
    assert not failures, "\n\n".join(failures)
    assert calls["n"] >= len(operations)
