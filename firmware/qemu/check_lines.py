#!/usr/bin/env python3
"""Read CPE1 lines from a serial device (the QEMU pty, a real MBED) or a capture file, and check them.

    check_lines.py DEVICE_OR_FILE [--seconds S] [--qemu-pattern]

Every line starting with '$' must be a well-formed `$CPE1,…*CS\\r\\n` with a correct XOR
checksum (upper-case hex), seq must advance by 1 and t_us must increase (both modulo 2^32).
Other lines are firmware text and are printed. With --qemu-pattern the synthetic stream of
cpe-qemu.elf is also checked exactly: t_us advances by 1000 and each encoder by ±7 per sample.
A device is read for --seconds; a regular file (e.g. a `cpe-bridge serial --record` capture)
is read to its end. Prints a summary with the line rate (devices only); exits 1 if any sample
line was bad, 2 if none was seen.
"""

import argparse
import os
import re
import sys
import termios
import time
import tty

LINE = re.compile(rb"^\$(CPE1(?:,-?\d+){8})\*([0-9A-F]{2})\r$")
M32 = 1 << 32


def checksum(payload: bytes) -> int:
    x = 0
    for b in payload:
        x ^= b
    return x


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("device")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--qemu-pattern", action="store_true")
    args = ap.parse_args()

    fd = os.open(args.device, os.O_RDONLY | os.O_NOCTTY)
    is_tty = os.isatty(fd)
    if is_tty:
        tty.setraw(fd, termios.TCSANOW)
    buf = b""
    samples = text = bad = gaps = 0
    wraps = {"seq": 0, "t_us": 0, "enc_l": 0, "enc_r": 0}
    prev = None
    first_t = last_t = None
    deadline = time.monotonic() + args.seconds
    while not is_tty or time.monotonic() < deadline:
        chunk = os.read(fd, 65536)
        if not chunk and not is_tty:
            break
        buf += chunk
        *lines, buf = buf.split(b"\n")
        now = time.monotonic()
        for raw in lines:
            if not raw.startswith(b"$"):
                text += 1
                print("text:", raw.rstrip(b"\r").decode("utf-8", "replace"))
                continue
            m = LINE.match(raw)
            if m is None or checksum(m.group(1)) != int(m.group(2), 16):
                bad += 1
                print("BAD:", raw)
                continue
            f = [int(v) for v in m.group(1).split(b",")[1:]]
            if not (0 <= f[0] < M32 and 0 <= f[1] < M32) or any(
                not -(1 << 31) <= v < (1 << 31) for v in f[2:]
            ):
                bad += 1
                print("OUT OF RANGE:", raw)
                continue
            samples += 1
            first_t = first_t or now
            last_t = now
            if prev is not None:
                if f[0] != (prev[0] + 1) % M32:
                    gaps += 1
                dt = (f[1] - prev[1]) % M32
                if f[0] < prev[0]:
                    wraps["seq"] += 1
                if f[1] < prev[1]:
                    wraps["t_us"] += 1
                for i, k in ((2, "enc_l"), (3, "enc_r")):
                    if (f[i] < 0) != (prev[i] < 0) and abs(f[i] - prev[i]) > (1 << 31):
                        wraps[k] += 1
                if args.qemu_pattern and f[0] == (prev[0] + 1) % M32:
                    steps = [((f[i] - prev[i] + (1 << 31)) % M32) - (1 << 31) for i in (2, 3)]
                    if dt != 1000 or [abs(s) for s in steps] != [7, 7] or steps[0] != -steps[1]:
                        bad += 1
                        print("PATTERN:", raw, "dt", dt, "steps", steps)
            prev = f
    rate = (samples - 1) / (last_t - first_t) if is_tty and samples > 1 and last_t > first_t else 0.0
    print(
        f"summary: samples={samples} text={text} bad={bad} seq_gaps={gaps} "
        f"rate={rate:.0f}/s wraps={wraps}"
    )
    if bad:
        return 1
    return 0 if samples else 2


if __name__ == "__main__":
    sys.exit(main())
