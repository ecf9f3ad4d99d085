#!/usr/bin/env bash
# Validates what can be validated without a cluster or a Docker daemon:
# the systemd unit (systemd-analyze verify), the YAML files (parsed, and the
# Kubernetes objects checked for the fields travd relies on), the config
# example (parsed by travd itself), the Dockerfile's stages. A tool this
# machine lacks is reported as skipped, never silently.
set -euo pipefail
cd "$(dirname "$0")/.."
# The binary `cargo test` built (same features, so nothing is rebuilt).
travd=${TRAVD_BIN:-${CARGO_TARGET_DIR:-target}/debug/travd}
[ -x "$travd" ] || cargo test --locked --no-run --quiet

if command -v systemd-analyze >/dev/null; then
  tmp=$(mktemp -d)
  # verify checks ExecStart exists: point it at the built binary.
  sed "s#/usr/local/bin/travd#$(realpath "$travd")#" deploy/travd.service > "$tmp/travd.service"
  out=$(systemd-analyze verify "$tmp/travd.service" 2>&1 || true)
  # Users and directories of the target host do not exist here; anything
  # else is a real error.
  if echo "$out" | grep -v -e "^$" -e "Failed to resolve user" -e "Failed to resolve group" -e "Cannot add dependency" | grep -q .; then
    echo "$out"; echo "deploy: systemd unit: FAILED"; exit 1
  fi
  echo "deploy: systemd unit verified"
  rm -rf "$tmp"
else
  echo "deploy: systemd unit: skipped (systemd-analyze not installed)"
fi

if python3 -c "import yaml" 2>/dev/null; then
  python3 - <<'PY'
import yaml
compose = yaml.safe_load(open("deploy/docker-compose.yml"))
assert "travd" in compose["services"], "compose: no travd service"
docs = [d for d in yaml.safe_load_all(open("deploy/k8s/travd.yaml")) if d]
kinds = {d["kind"]: d for d in docs}
for k in ("ConfigMap", "Service", "StatefulSet"):
    assert k in kinds, f"k8s: no {k}"
sts = kinds["StatefulSet"]["spec"]
c = sts["template"]["spec"]["containers"][0]
assert sts["replicas"] == 1, "the embedded store is single-writer"
assert c["readinessProbe"]["httpGet"]["path"] == "/readyz", "readiness tells the store's truth"
assert c["readinessProbe"]["timeoutSeconds"] <= 1, "/readyz answers within a second"
assert c["livenessProbe"]["httpGet"]["path"] == "/healthz", "a database outage restarts no pod"
assert sts["volumeClaimTemplates"][0]["metadata"]["name"] == "store"
assert any(m["mountPath"] == "/var/lib/travd" for m in c["volumeMounts"])
replicas = yaml.safe_load(open("deploy/docker-compose.replicas.yml"))["services"]
for name in ("postgres", "travd-a", "travd-b", "front"):
    assert name in replicas, f"replicas compose: no {name}"
for name in ("travd-a", "travd-b"):
    env = replicas[name]["environment"]
    assert env["TRAVD_STORE"].startswith("postgres://"), f"{name}: not on PostgreSQL"
    assert replicas[name]["depends_on"]["postgres"]["condition"] == "service_healthy"
stateless = {d["kind"]: d for d in yaml.safe_load_all(open("deploy/k8s/travd-replicas.yaml")) if d}
dep = stateless["Deployment"]["spec"]
assert dep["replicas"] >= 2, "the stateless mode runs several replicas"
c = dep["template"]["spec"]["containers"][0]
store = [e for e in c["env"] if e["name"] == "TRAVD_STORE"]
assert store and store[0]["valueFrom"]["secretKeyRef"]["name"] == "travd-store", "the URL from the Secret"
assert "volumeClaimTemplates" not in dep and not c.get("volumeMounts", [])[1:], "stateless: no store volume"
print("deploy: compose and Kubernetes YAML checked (one replica on sled, two on PostgreSQL)")
PY
else
  echo "deploy: YAML: skipped (python3 yaml not installed)"
fi

# The example config must parse as travd's own settings (bad hash aside).
sed 's/REPLACE: travd hash-token <token>/'"$(echo x | "$travd" hash-token)"'/' deploy/travd.toml.example > /tmp/travd-example.toml
timeout 5 "$travd" serve --config /tmp/travd-example.toml --data-dir "$(mktemp -d)" --http 127.0.0.1:0 --grpc 127.0.0.1:0 --ops 127.0.0.1:0 >/dev/null 2>&1 &
pid=$!
sleep 2
if kill -0 "$pid" 2>/dev/null; then
  kill -TERM "$pid"; wait "$pid" || true
  echo "deploy: example config accepted by travd serve"
else
  wait "$pid" || { echo "deploy: example config refused by travd serve"; exit 1; }
fi

for stage in chef planner builder runtime; do
  grep -q "AS $stage" deploy/Dockerfile || { echo "deploy: Dockerfile lacks stage $stage"; exit 1; }
done
echo "deploy: Dockerfile stages present"
