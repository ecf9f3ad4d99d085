# Sourced by the scripts that drive a real travd from outside
# (examples/python/run.sh, tests/contract/schemathesis.sh): a scratch
# directory removed at exit, the server started on free ports and waited
# for, and the demo's gentle rough-sand samples as CSV.
#
#   source tests/common/travd.sh
#   start_travd [extra serve flags...]   # sets HTTP GRPC OPS SERVER_PID
#   gentle_samples FILE                  # writes the CSV

WORK=$(mktemp -d)
SERVER_PID=
cleanup() {
  if [ -n "$SERVER_PID" ]; then kill "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

start_travd() {
  # The binary `cargo test` builds, with the same features (dev-dependencies
  # included): `cargo build` resolves features without them and rebuilt
  # part of the tree, 70 s of a CI run.
  cargo test --locked --no-run --quiet
  read -r HTTP GRPC OPS < <(python3 -c "
import socket
ports = []
for _ in range(3):
    s = socket.socket(); s.bind(('127.0.0.1', 0)); ports.append(s)
print(*[s.getsockname()[1] for s in ports])")
  RUST_LOG=warn target/debug/travd serve --demo --data-dir "$WORK/store" \
    --http "127.0.0.1:$HTTP" --grpc "127.0.0.1:$GRPC" --ops "127.0.0.1:$OPS" "$@" \
    >/dev/null 2>"$WORK/travd.log" &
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
}

# The tour's target: rough sand, measured (not anchors), pitch under 5 deg.
gentle_samples() {
  awk -F, 'NR==1 || ($1=="rough_sand" && $7==0 && $2<5)' data/demo/surfaces.csv > "$1"
}
