#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 600) with a scratch corpus seeded from seeds/,
# two at a time (the machines here have 2 cores). Needs `cargo install cargo-fuzz` and nightly.
# Crashes land in fuzz/artifacts/<target>/ and make the script exit non-zero.
set -uo pipefail
cd "$(dirname "$0")"
SECONDS_PER_TARGET="${1:-600}"
TARGETS=(tum g2o pcd config mcap cdr ros1)
cargo +nightly fuzz build -O || exit 1
status=0
run() {
    local t="$1"
    mkdir -p "/tmp/rigcal-fuzz-corpus/$t"
    cargo +nightly fuzz run -O "$t" "/tmp/rigcal-fuzz-corpus/$t" "seeds/$t" -- \
        -max_total_time="$SECONDS_PER_TARGET" -rss_limit_mb=4096 -timeout=10 \
        > "/tmp/rigcal-fuzz-$t.log" 2>&1
    local rc=$?
    echo "$t: exit $rc, $(grep -E '^#[0-9]+.*(DONE|pulse)' "/tmp/rigcal-fuzz-$t.log" | tail -1)"
    return $rc
}
for ((i = 0; i < ${#TARGETS[@]}; i += 2)); do
    run "${TARGETS[i]}" & a=$!
    if ((i + 1 < ${#TARGETS[@]})); then run "${TARGETS[i + 1]}" & b=$!; wait $b || status=1; fi
    wait $a || status=1
done
exit $status
