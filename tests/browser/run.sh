#!/usr/bin/env bash
# The dashboard's browser test (tests/browser/main.rs): installs Debian's
# Chromium when it is missing, then runs the test, which saves a screenshot
# under target/tmp/browser/. `.ci/run` calls this after `cargo test`;
# `--install` installs Chromium and stops.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${TRAVD_CHROMIUM:-}" ] && ! command -v chromium >/dev/null 2>&1; then
  echo "installing Debian's chromium for the browser test" >&2
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  # One apt at a time: the PostgreSQL tests' install may run beside this one.
  $sudo flock /tmp/travd-apt.lock apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo flock /tmp/travd-apt.lock \
    apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
# `--install`: only the above (.ci/run fetches it while it builds).
if [ "${1:-}" = "--install" ]; then exit 0; fi
export TRAVD_CHROMIUM="${TRAVD_CHROMIUM:-$(command -v chromium)}"
cargo test --locked --test browser -- --ignored --nocapture
