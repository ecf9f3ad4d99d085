#!/usr/bin/env bash
# The embedded store on a disk that fills (run by .ci/run): mounts a small
# tmpfs of its own (as root, or through sudo), runs the ignored test that
# fills it (tests/crash/full_disk.rs), and unmounts it at exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
disk=$(mktemp -d /tmp/travd-small-disk.XXXXXX)
cleanup() {
  $sudo umount "$disk" 2>/dev/null || true
  rmdir "$disk" 2>/dev/null || true
}
trap cleanup EXIT
$sudo mount -t tmpfs -o size=64m,mode=1777 tmpfs "$disk"
TRAVD_TEST_SMALL_DISK="$disk" cargo test --locked --test crash full_disk -- --ignored --nocapture
