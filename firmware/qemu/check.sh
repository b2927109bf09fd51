#!/usr/bin/env bash
# Builds the emulated firmware, runs it in QEMU and checks its answers to command lines:
# check_commands.py on its pty (good and bad $CMD1/$STOP lines, the watchdog), then stops QEMU.
#
# Usage: check.sh [check_commands.py options]
# Exit status: 0 if every check passed (or if arm-none-eabi-gcc or qemu-system-arm is absent:
# then it says SKIPPED), non-zero otherwise. Prints "check: OK" on success.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
for tool in "${ARM_CC:-arm-none-eabi-gcc}" qemu-system-arm python3; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "check: SKIPPED: $tool not found (apt-get install -y gcc-arm-none-eabi qemu-system-arm python3)"
        exit 0
    fi
done

out="$(mktemp -d)"
qemu_pid=""
cleanup() {
    if [[ -n "$qemu_pid" ]]; then
        # SIGKILL: with -icount QEMU may block on the pty and ignore SIGTERM (see run.sh).
        kill -KILL "$qemu_pid" 2>/dev/null || true
        wait "$qemu_pid" 2>/dev/null || true
    fi
    rm -rf "$out"
}
trap cleanup EXIT

bash "$here/build.sh" "$out" >/dev/null
bash "$here/run.sh" "$out/cpe-qemu.elf" >"$out/qemu.log" 2>&1 &
qemu_pid=$!

pty=""
for _ in $(seq 300); do
    pty="$(sed -n 's|.*redirected to \(/dev/pts/[0-9]*\).*|\1|p' "$out/qemu.log")"
    [[ -n "$pty" ]] && break
    kill -0 "$qemu_pid" 2>/dev/null || break
    sleep 0.1
done
if [[ -z "$pty" ]]; then
    echo "check: FAIL: QEMU did not name its pty" >&2
    cat "$out/qemu.log" >&2
    exit 1
fi

python3 "$here/check_commands.py" "$pty" "$@"
echo "check: OK"
