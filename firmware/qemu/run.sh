#!/usr/bin/env bash
# Runs cpe-qemu.elf in QEMU (lm3s6965evb) with UART0 on a new pseudo-terminal; QEMU prints
#   char device redirected to /dev/pts/N (label serial0)
# on stdout. Open that path like a serial port (any baud; it is ignored).
#
# Usage: run.sh [ELF]            (default: firmware/qemu/build/cpe-qemu.elf)
#   CPE_QEMU_MONITOR=/path/mon.sock run.sh
#     starts the CPU halted, with the QEMU monitor on that unix socket: open the pty first,
#     then send "cont\n" to the socket, and the boot text is not lost (QEMU discards what the
#     UART writes while no one has the pty open).
#   CPE_QEMU_ICOUNT=1 run.sh
#     adds -icount shift=auto: the guest clock follows executed instructions, so SysTick
#     interrupts are not lost when the host is busy (the line rate stays near 1 kHz instead of
#     falling to 600/s at a load of 7 on 2 cores). Caveat: once a reader has opened the pty and
#     closed it again, QEMU blocks on the full pty and ignores SIGTERM; stop it with SIGKILL.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
elf="${1:-$here/build/cpe-qemu.elf}"
[[ -f "$elf" ]] || { echo "run.sh: $elf not found; run build.sh first" >&2; exit 1; }

args=(-M lm3s6965evb -display none -serial pty -kernel "$elf")
if [[ -n "${CPE_QEMU_MONITOR:-}" ]]; then
    args+=(-S -monitor "unix:$CPE_QEMU_MONITOR,server=on,wait=off")
else
    args+=(-monitor none)
fi
if [[ "${CPE_QEMU_ICOUNT:-0}" == 1 ]]; then
    args+=(-icount shift=auto)
fi
exec qemu-system-arm "${args[@]}"
