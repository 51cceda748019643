#!/usr/bin/env bash
# Proves, by a link, that the generated controller's step path cannot panic
# (see docs/runtime.md). Exit 0: proven. Exit 1: panic paths remain; their
# kinds and counts are printed from the optimized LLVM IR. Exit 2: the build
# failed for another reason.
#
# `run.sh --canary` builds the canary instead (src/bin/canary.rs: one
# control step and one deliberate out-of-bounds index, in the same profile),
# which must fail with exit 1: the check can tell.
set -uo pipefail
cd "$(dirname "$0")"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
args=()
bin=mpcbf-panic-check
if [ "${1:-}" = "--canary" ]; then
    bin=canary
    args=(--features canary --bin canary)
fi
log="$CARGO_TARGET_DIR/panic-check-build.log"
mkdir -p "$CARGO_TARGET_DIR"
if cargo build --release --quiet "${args[@]}" 2>"$log"; then
    echo "the step path links without a panic handler: no panic is reachable"
    exit 0
fi
if ! grep -q "undefined symbol: mpcbf_step_path_can_panic" "$log"; then
    cat "$log"
    exit 2
fi
echo "panic paths remain in the step path (the link needs mpcbf_step_path_can_panic):"
features=()
if [ "$bin" = canary ]; then
    features=(--features canary)
fi
cargo rustc --release --quiet "${features[@]}" --bin "$bin" -- --emit=llvm-ir \
    -C link-arg=-Wl,--unresolved-symbols=ignore-all 2>/dev/null
ir=$(ls -t "$CARGO_TARGET_DIR"/release/deps/"${bin//-/_}"-*.ll | head -1)
grep -oE "call [^@]*@[^(]*(panic_bounds_check|slice_index_fail|panic_fmt|panic_const_[a-z_]*|unwrap_failed|expect_failed)" "$ir" \
    | sed -E 's/.*(panic_bounds_check|slice_index_fail|panic_fmt|panic_const_[a-z_]*|unwrap_failed|expect_failed)$/\1/' \
    | sort | uniq -c | sort -rn
exit 1
