#!/usr/bin/env bash
# The OpenAPI contract checked from outside (run by .ci/run): installs the
# pinned Schemathesis into a virtualenv under target/ when missing, starts
# `travd serve --demo` with an admin token on free ports, and runs every
# check against the document the server itself serves, bounded in time.
# Any failure fails CI. Usage: tests/contract/schemathesis.sh [extra args]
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

WORK=$(mktemp -d)
SERVER_PID=
cleanup() {
  if [ -n "$SERVER_PID" ]; then kill "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

cargo build --locked --quiet --bin travd
TOKEN=schemathesis-admin-token
cat > "$WORK/travd.toml" <<TOML
[[tokens]]
name = "schemathesis"
sha256 = "$(printf %s "$TOKEN" | target/debug/travd hash-token)"
scopes = ["admin"]
TOML
read -r HTTP GRPC OPS < <(python3 -c "
import socket
ports = []
for _ in range(3):
    s = socket.socket(); s.bind(('127.0.0.1', 0)); ports.append(s)
print(*[s.getsockname()[1] for s in ports])")
RUST_LOG=warn target/debug/travd serve --demo --config "$WORK/travd.toml" \
  --data-dir "$WORK/store" --http "127.0.0.1:$HTTP" --grpc "127.0.0.1:$GRPC" \
  --ops "127.0.0.1:$OPS" >/dev/null 2>"$WORK/travd.log" &
SERVER_PID=$!
python3 - "$OPS" <<'PY'
import sys, time, urllib.request
deadline = time.time() + 60
while True:
    try:
        urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/healthz", timeout=1)
        break
    except OSError:
        if time.time() > deadline:
            sys.exit("travd did not come up")
        time.sleep(0.1)
PY

# Mission m1 (the document's example id) with the demo's gentle rough-sand
# samples, so predict, risk, curve and promote reach a model.
awk -F, 'NR==1 || ($1=="rough_sand" && $7==0 && $2<5)' data/demo/surfaces.csv > "$WORK/gentle.csv"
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
