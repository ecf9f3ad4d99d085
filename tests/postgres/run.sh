#!/usr/bin/env bash
# The PostgreSQL store's tests (run by .ci/run after `cargo test`): installs
# Debian's postgresql when no server is installed, starts a throw-away
# cluster (own directory, free port, stopped at exit) and runs against it
# the store's conformance suite, the one every backend passes (the sled
# instance runs in `cargo test`), then two replicas on one database
# (tests/replicas/), and the crash test's kill loop on PostgreSQL.
# `--install` installs PostgreSQL and stops.
set -euo pipefail
cd "$(dirname "$0")/../.."
source tests/postgres/cluster.sh
if ! pg_bin_dir >/dev/null; then
  echo "installing Debian's postgresql for the store's tests" >&2
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  # One apt at a time: the browser test's install may run beside this one.
  $sudo flock /tmp/travd-apt.lock apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo flock /tmp/travd-apt.lock \
    apt-get install -y -qq --no-install-recommends postgresql >/dev/null
fi
# `--install`: only the above (.ci/run fetches it while it builds).
if [ "${1:-}" = "--install" ]; then exit 0; fi
trap stop_cluster EXIT
start_cluster
export TRAVD_TEST_POSTGRES="$PG_URL"
cargo test --locked --lib store:: -- --ignored
# The crash test's kill loop, on a database of its own.
"$PG_BIN/psql" -q -d "$PG_URL" -c "CREATE DATABASE crash"
TRAVD_CRASH_KILLS=10 TRAVD_CRASH_STORE="${PG_URL%/*}/crash" cargo test --locked --test crash -- --nocapture
# Two `travd serve` replicas on one database: one killed mid-retrain, a
# mission deleted mid-retrain, the database stopped for 15 s under both,
# a replica started before it, one cut off past its lease, and pg_dump /
# pg_restore under a streaming rover. One at a time (`--test-threads 1`):
# the outage tests stop the one server every test uses.
TRAVD_TEST_PG_CTL="$PG_CTL" TRAVD_TEST_PG_BIN="$PG_BIN" cargo test --locked --test replicas -- --ignored --nocapture --test-threads 1
