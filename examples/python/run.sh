#!/usr/bin/env bash
# The Python client against a started travd (run by .ci/run): installs the
# pinned grpcio and grpcio-tools into a virtualenv under target/ when
# missing, generates the stubs from proto/ (grpcio-tools carries its own
# protoc), starts `travd serve --demo` on free ports, streams the demo's
# gentle rough-sand samples and checks the printed predictions against REST.
# `--install` installs the client and stops.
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
# `--install`: only the above (.ci/run fetches it while it builds).
if [ "${1:-}" = "--install" ]; then exit 0; fi

source tests/common/travd.sh

mkdir -p "$WORK/stubs"
"$VENV/bin/python" -m grpc_tools.protoc -I proto --python_out="$WORK/stubs" \
  --grpc_python_out="$WORK/stubs" proto/travd/v1/*.proto

start_travd

gentle_samples "$WORK/gentle.csv"
PYTHONPATH="$WORK/stubs" "$VENV/bin/python" examples/python/mission_client.py \
  --server "127.0.0.1:$GRPC" --csv "$WORK/gentle.csv" \
  --sources compacted_sand,small_rocks,gravel,bedrock --pitch 5,12,18 > "$WORK/predictions.json"
"$VENV/bin/python" examples/python/agrees_with_rest.py "$WORK/predictions.json" "http://127.0.0.1:$HTTP"
