"""Schemathesis hooks for tests/contract/schemathesis.sh.

Telemetry bodies are `application/x-ndjson`, which Schemathesis has no
serializer for: the generated value (a string, as the schema says) is sent
as its UTF-8 bytes, as a client sends JSON lines.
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
