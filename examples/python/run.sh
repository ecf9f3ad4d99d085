#!/usr/bin/env bash
# The Python client against a started travd (run by .ci/run): installs the
# pinned grpcio and grpcio-tools into a virtualenv under target/ when
# missing, generates the stubs from proto/ (grpcio-tools carries its own
# protoc), starts `travd serve --demo` on free ports, streams the demo's
# gentle rough-sand samples and checks the printed predictions against REST.
set -euo pipefail
cd "$(dirname "$0")/../.."

GRPCIO=1.85.1
PROTOBUF=7.37.0
VENV=target/pyclient
if ! "$VENV/bin/python" -c "import grpc, grpc_tools, google.protobuf as p, sys; \
    sys.exit(grpc.__version__ != '$GRPCIO' or p.__version__ != '$PROTOBUF')" 2>/dev/null; then
  echo "python client: installing grpcio $GRPCIO, grpcio-tools $GRPCIO, protobuf $PROTOBUF"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "grpcio==$GRPCIO" "grpcio-tools==$GRPCIO" "protobuf==$PROTOBUF"
fi

WORK=$(mktemp -d)
SERVER_PID=
cleanup() {
  if [ -n "$SERVER_PID" ]; then kill "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

mkdir -p "$WORK/stubs"
"$VENV/bin/python" -m grpc_tools.protoc -I proto --python_out="$WORK/stubs" \
  --grpc_python_out="$WORK/stubs" proto/travd/v1/*.proto

cargo build --locked --quiet --bin travd
read -r HTTP GRPC OPS < <(python3 -c "
import socket
ports = []
for _ in range(3):
    s = socket.socket(); s.bind(('127.0.0.1', 0)); ports.append(s); 
print(*[s.getsockname()[1] for s in ports])")
RUST_LOG=warn target/debug/travd serve --demo --data-dir "$WORK/store" \
  --http "127.0.0.1:$HTTP" --grpc "127.0.0.1:$GRPC" --ops "127.0.0.1:$OPS" >/dev/null 2>"$WORK/travd.log" &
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

awk -F, 'NR==1 || ($1=="rough_sand" && $7==0 && $2<5)' data/demo/surfaces.csv > "$WORK/gentle.csv"
PYTHONPATH="$WORK/stubs" "$VENV/bin/python" examples/python/mission_client.py \
  --server "127.0.0.1:$GRPC" --csv "$WORK/gentle.csv" \
  --sources compacted_sand,small_rocks,gravel,bedrock --pitch 5,12,18 > "$WORK/predictions.json"
"$VENV/bin/python" examples/python/agrees_with_rest.py "$WORK/predictions.json" "http://127.0.0.1:$HTTP"
