#!/usr/bin/env bash
# Rerun every fuzz target for SECONDS each (default 20), starting from the kept corpus in
# fuzz/corpus/<target>; exits non-zero on the first crash (its input is in
# fuzz/artifacts/<target>/, and the reproduce command is printed).
#
#   bash fuzz/run.sh [SECONDS]
#
# Needs a nightly toolchain (installed with rustup if missing) and cargo-fuzz (installed if
# missing). New inputs found go to a temporary directory: the kept corpus is only read. Honours
# CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-20}
case $secs in '' | *[!0-9]*) echo "usage: bash fuzz/run.sh [SECONDS]" >&2; exit 2 ;; esac

CARGO_FUZZ_VERSION=0.13.2 # builds with the project's rustc 1.95
if ! rustc +nightly --version >/dev/null 2>&1; then
    echo "fuzz: installing a nightly toolchain (cargo-fuzz needs one)"
    rustup toolchain install nightly --profile minimal
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz $CARGO_FUZZ_VERSION"
    cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked --quiet
fi

targets=(wire command config payloads estimator_step)
declare -A opts=(
    [wire]="-max_len=8192 -dict=fuzz/dict/wire.dict"
    [command]="-max_len=4096 -dict=fuzz/dict/command.dict"
    [config]="-dict=fuzz/dict/config.dict"
    [payloads]="-dict=fuzz/dict/json.dict"
    [estimator_step]=""
)

echo "fuzz: building ${#targets[@]} targets (cargo +nightly fuzz build)"
cargo +nightly fuzz build

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for t in "${targets[@]}"; do
    mkdir -p "$scratch/$t"
    echo "fuzz: $t for ${secs}s"
    # shellcheck disable=SC2086 # the options are words
    if ! cargo +nightly fuzz run "$t" "$scratch/$t" "fuzz/corpus/$t" -- \
        -max_total_time="$secs" -print_final_stats=1 ${opts[$t]} >"$scratch/$t.log" 2>&1; then
        tail -n 60 "$scratch/$t.log"
        echo "fuzz: $t FAILED (the input is in fuzz/artifacts/$t/)" >&2
        exit 1
    fi
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$scratch/$t.log")
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$scratch/$t.log")
    echo "fuzz: $t ok: ${runs:-?} runs, ${rate:-?} execs/s, no crash"
done
