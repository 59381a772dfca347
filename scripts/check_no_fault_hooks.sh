#!/usr/bin/env bash
# The default release build of `csm` (what users install) must carry none of the worker's
# fault-injection hooks (csm-worker's `fault-hooks` feature: CSM_WORKER_DEBUG_DELAY_MS,
# _POISON, _PANIC). Builds it with default features and looks for the hooks' names in the
# binary; exits 1 if any is there (a member or a dependency that turned the feature on would
# put them into every csm built with it).
set -euo pipefail
cd "$(dirname "$0")/.."
exe=$(cargo build --release -p csm --locked --message-format=json-render-diagnostics \
    | sed -n 's/.*"executable":"\([^"]*\/csm\)".*/\1/p' | tail -n 1)
if [ -z "$exe" ] || [ ! -x "$exe" ]; then
    echo "check_no_fault_hooks: cargo did not report the csm executable" >&2
    exit 1
fi
if grep -a -q CSM_WORKER_DEBUG "$exe"; then
    echo "check_no_fault_hooks: $exe (default features) contains the worker's fault hooks (CSM_WORKER_DEBUG_*):" >&2
    grep -a -o 'CSM_WORKER_DEBUG_[A-Z]*' "$exe" | sort -u >&2
    echo "something enables csm-worker/fault-hooks in a default build; only the csm package's own fault-hooks feature may" >&2
    exit 1
fi
if "$exe" --version | grep -q 'fault-hooks'; then
    echo "check_no_fault_hooks: $exe --version reports fault hooks" >&2
    exit 1
fi
echo "fault hooks: none in $exe"
