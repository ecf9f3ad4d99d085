#!/usr/bin/env bash
# The OpenAPI contract checked from outside (run by .ci/run): installs the
# pinned Schemathesis into a virtualenv under target/ when missing, starts
# `travd serve --demo` with an admin token on free ports, and runs every
# check against the document the server itself serves, bounded in time.
# Any failure fails CI. Usage: tests/contract/schemathesis.sh [extra args],
# or `--install` to install Schemathesis and stop.
set -euo pipefail
cd "$(dirname "$0")/../.."

SCHEMATHESIS=4.32.5
VENV=target/schemathesis
MAX_TIME=${TRAVD_SCHEMATHESIS_SECS:-120}
if ! "$VENV/bin/schemathesis" --version 2>/dev/null | grep -q "$SCHEMATHESIS"; then
  echo "schemathesis: installing $SCHEMATHESIS"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "schemathesis==$SCHEMATHESIS"
fi
# `--install`: only the above (.ci/run fetches it while it builds).
if [ "${1:-}" = "--install" ]; then exit 0; fi

source tests/common/travd.sh

# The binary `cargo test` builds (tests/common/travd.sh says why not
# `cargo run`).
cargo test --locked --no-run --quiet
TOKEN=schemathesis-admin-token
cat > "$WORK/travd.toml" <<TOML
[[tokens]]
name = "schemathesis"
sha256 = "$(printf %s "$TOKEN" | target/debug/travd hash-token)"
scopes = ["admin"]
TOML
start_travd --config "$WORK/travd.toml"

# Mission m1 (the document's example id) with the demo's gentle rough-sand
# samples, so predict, risk, curve and promote reach a model; two spares.
gentle_samples "$WORK/gentle.csv"
python3 - "$HTTP" "$TOKEN" "$WORK/gentle.csv" <<'PY'
import json, sys, time, urllib.request
base, token, csv = f"http://127.0.0.1:{sys.argv[1]}", sys.argv[2], sys.argv[3]
def call(method, path, body, content_type):
    request = urllib.request.Request(base + path, data=body, method=method, headers={
        "Authorization": f"Bearer {token}", "Content-Type": content_type})
    with urllib.request.urlopen(request, timeout=30) as reply:
        return json.load(reply)
mission = call("POST", "/v1/missions", json.dumps({"name": "schemathesis",
    "sources": ["compacted_sand", "small_rocks", "gravel", "bedrock"]}).encode(), "application/json")
assert mission["id"] == "m1", mission
# m2 and m3: the spares that changes and deletions name (schemathesis_hooks.py).
for spare in ("m2", "m3"):
    made = call("POST", "/v1/missions", json.dumps({"name": f"spare {spare}",
        "sources": ["gravel"]}).encode(), "application/json")
    assert made["id"] == spare, made
call("POST", "/v1/missions/m1/samples", open(csv, "rb").read(), "text/csv")
deadline = time.time() + 120
while call("GET", "/v1/missions/m1/models/slip", None, "application/json")["status"] != "ready":
    if time.time() > deadline:
        sys.exit("the slip model of m1 was not ready in 120 s")
    time.sleep(0.5)
PY

# Every check; the few exclusions are in schemathesis.toml with their
# reasons. A fixed seed makes a failure reproducible (the same command,
# the same cases).
status=0
PYTHONPATH=tests/contract SCHEMATHESIS_HOOKS=schemathesis_hooks \
"$VENV/bin/schemathesis" --config-file tests/contract/schemathesis.toml \
  run "http://127.0.0.1:$HTTP/openapi.json" \
  -H "Authorization: Bearer $TOKEN" --max-time "$MAX_TIME" \
  --seed 16 --no-color "$@" || status=$?
if ! kill -0 "$SERVER_PID" 2>/dev/null; then
  echo "travd exited during the run; its log:"; tail -50 "$WORK/travd.log"; exit 1
fi
if [ "$status" -ne 0 ]; then echo "travd's log (last 30 lines):"; tail -30 "$WORK/travd.log"; fi
exit "$status"
