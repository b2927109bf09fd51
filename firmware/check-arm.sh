#!/usr/bin/env bash
# Cross-compiles the C core (cpe_wire.c, cpe_cmd.c, cpe_drive.c) for the LPC1768 (Cortex-M3,
# Thumb-2) with the flags the firmware build uses, warnings as errors, and prints the objects'
# sizes.
#
# Exit status: 0 if it compiled (or if arm-none-eabi-gcc is absent: then it says so and skips),
# non-zero if the compiler is there and the core does not build cleanly.
# Install the compiler on Debian/Ubuntu with: apt-get install -y gcc-arm-none-eabi
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cc="${ARM_CC:-arm-none-eabi-gcc}"
size="${ARM_SIZE:-arm-none-eabi-size}"

if ! command -v "$cc" >/dev/null 2>&1; then
    echo "check-arm: SKIPPED: $cc not found (apt-get install -y gcc-arm-none-eabi)"
    exit 0
fi

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

core=(cpe_wire cpe_cmd cpe_drive)
for name in "${core[@]}"; do
    "$cc" -mcpu=cortex-m3 -mthumb -Os -ffreestanding -std=c99 -pedantic \
        -Wall -Wextra -Werror -Wconversion -Wsign-conversion \
        -I"$here" -c "$here/$name.c" -o "$out/$name.o"
done
objs=()
for name in "${core[@]}"; do objs+=("$out/$name.o"); done
"$size" "${objs[@]}"
echo "check-arm: OK: ${core[*]/%/.c} build for cortex-m3 with $("$cc" -dumpversion)"
