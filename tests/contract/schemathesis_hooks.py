"""Schemathesis hooks for tests/contract/schemathesis.sh.

Telemetry bodies are `application/x-ndjson`, which Schemathesis has no
serializer for: the generated value (a string, as the schema says) is sent
as its UTF-8 bytes, as a client sends JSON lines.

A change or a deletion of m1, the document's example id and the mission
the queries need, goes to a spare instead (m2 for changes, m3 for
deletions; schemathesis.sh makes them): otherwise the first such case
would change or delete it for every case after.
"""

import json

import schemathesis


@schemathesis.serializer("application/x-ndjson")
def json_lines(ctx, value):
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    if isinstance(value, str):
        return value.encode("utf-8", "surrogatepass")
    return json.dumps(value).encode()


SPARE_MISSION = {"PATCH": "m2", "DELETE": "m3"}


@schemathesis.hook
def before_call(ctx, case, kwargs):
    # Every phase's calls pass here (generated, coverage, stateful).
    if case.operation.path != "/v1/missions/{id}":
        return
    spare = SPARE_MISSION.get(case.method.upper())
    if spare and case.path_parameters and case.path_parameters.get("id") == "m1":
        case.path_parameters = {**case.path_parameters, "id": spare}
