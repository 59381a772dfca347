#!/usr/bin/env bash
# The full chaos run: a 400-configuration job (N = 8, L = 2) under 60 SIGKILLs of workers and
# the server, against its fault-free run, then the poisoned batch. Extra arguments go to
# `csm-lab chaos` (e.g. --chaos-seed 7 --dir chaos-logs --json).
set -euo pipefail
cd "$(dirname "$0")/.."
# The chaos run injects its delays and the poisoned batch through the worker's fault hooks,
# which only a `fault-hooks` build of csm has.
cargo build --release -p csm -p csm-lab --features csm/fault-hooks
exec "${CARGO_TARGET_DIR:-target}/release/csm-lab" chaos --workers 6 --configs 400 --faults 60 --fault-every-ms 400 "$@"
