#!/usr/bin/env bash
# Builds cpe-qemu.elf: the C core (line encoder, command decoder, speed loop) plus a synthetic
# CPE1 stream that answers command lines, bare metal for QEMU's lm3s6965evb (Cortex-M3). Usage: build.sh [OUT_DIR]   (default: firmware/qemu/build)
#
# Needs arm-none-eabi-gcc (apt-get install -y gcc-arm-none-eabi); exits non-zero without it
# or on any warning. Run the result with run.sh, or directly:
#   qemu-system-arm -M lm3s6965evb -display none -monitor none -serial pty -kernel OUT/cpe-qemu.elf
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:-$here/build}"
cc="${ARM_CC:-arm-none-eabi-gcc}"

if ! command -v "$cc" >/dev/null 2>&1; then
    echo "qemu/build.sh: $cc not found (apt-get install -y gcc-arm-none-eabi)" >&2
    exit 1
fi
mkdir -p "$out"

"$cc" -mcpu=cortex-m3 -mthumb -Os -g -ffreestanding -nostdlib -std=c99 -pedantic \
    -Wall -Wextra -Werror -ffunction-sections -fdata-sections \
    -I"$here/.." \
    "$here/startup.c" "$here/main.c" "$here/../cpe_wire.c" "$here/../cpe_cmd.c" "$here/../cpe_drive.c" \
    -T "$here/lm3s6965.ld" -Wl,--gc-sections -lgcc \
    -o "$out/cpe-qemu.elf"
"${ARM_SIZE:-arm-none-eabi-size}" "$out/cpe-qemu.elf"
echo "built $out/cpe-qemu.elf"
