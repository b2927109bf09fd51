#!/usr/bin/env python3
"""Send command lines to the emulated firmware (or a real MBED) and check its answers.

    check_commands.py DEVICE [--limit MRAD_S] [--timeout-us US] [--decel MRAD_S2] [--wait S]

DEVICE is the pty of firmware/qemu/run.sh (or a board's serial port). For each case a line is
written (its checksum worked out here from docs/interface.md, not by the firmware's code), and
the next `cpe-fw: cmd ...` answers must be the expected ones: accepted with the same seq and
speeds, `stop`, or refused for the expected reason (bad checksum, missing checksum, field count,
not a number, out of range, over the firmware's limit, unknown sentence, not a sentence, garbage,
too long, stale seq). A blank line gets no answer. Then the watchdog: one accepted command and
nothing after it must give `cpe-fw: watchdog: no valid command for N us` with
timeout <= N < timeout + 1 ms on the MBED clock, and `cpe-fw: stopped: zero current` after the
number of samples the deceleration ramp takes. Every `$CPE1` sample line read meanwhile must be
well formed with a good checksum. Prints one line per case; exits 0 if all pass, 1 otherwise.
"""

import argparse
import os
import re
import select
import sys
import termios
import time
import tty

SAMPLE = re.compile(rb"^\$(CPE1(?:,-?\d+){8})\*([0-9A-F]{2})\r$")
ANSWER = b"cpe-fw: cmd "


def xor(payload: bytes) -> int:
    x = 0
    for b in payload:
        x ^= b
    return x


def sentence(payload: str, lower=False, cr=True) -> bytes:
    cs = f"{xor(payload.encode()):02X}"
    if lower:
        cs = cs.lower()
    return f"${payload}*{cs}".encode() + (b"\r\n" if cr else b"\n")


class Port:
    """The device, read line by line while the checks wait; counts the sample lines."""

    def __init__(self, path: str):
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        if os.isatty(self.fd):
            tty.setraw(self.fd, termios.TCSANOW)
        self.buf = b""
        self.samples = 0
        self.bad_samples = 0

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [self.fd], [], 0.1)

    def line(self, deadline: float):
        """The next text line (not a sample), or None at the deadline."""
        while True:
            while b"\n" in self.buf:
                raw, self.buf = self.buf.split(b"\n", 1)
                if raw.startswith(b"$"):
                    m = SAMPLE.match(raw)
                    if m is None or xor(m.group(1)) != int(m.group(2), 16):
                        self.bad_samples += 1
                        print("BAD SAMPLE:", raw)
                    else:
                        self.samples += 1
                    continue
                return raw.rstrip(b"\r")
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            r, _, _ = select.select([self.fd], [], [], min(left, 0.2))
            if r:
                try:
                    self.buf += os.read(self.fd, 65536)
                except BlockingIOError:
                    pass

    def answers(self, n: int, wait: float):
        """The next n `cpe-fw: cmd` answers (other text is skipped)."""
        got = []
        deadline = time.monotonic() + wait
        while len(got) < n:
            line = self.line(deadline)
            if line is None:
                break
            if line.startswith(ANSWER):
                got.append(line[len(ANSWER):].decode("ascii", "replace"))
        return got


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("device")
    ap.add_argument("--limit", type=int, default=20000, help="the firmware's max_speed_mrad_s")
    ap.add_argument("--timeout-us", type=int, default=500000, help="the firmware's timeout_us")
    ap.add_argument("--decel", type=int, default=40000, help="the firmware's max_decel_mrad_s2")
    ap.add_argument("--wait", type=float, default=15.0, help="seconds to wait for an answer")
    args = ap.parse_args()
    port = Port(args.device)
    lim = args.limit

    # Wait for the stream: the guest is running and reads its UART.
    deadline = time.monotonic() + args.wait
    while port.samples == 0 and time.monotonic() < deadline:
        port.line(min(deadline, time.monotonic() + 0.2))
    if port.samples == 0:
        print("check_commands: FAIL: no sample line from", args.device)
        return 1

    too_long = b"$CMD1," + b"0" * 100 + b"\r\n"
    # (what is sent, the answers expected in order)
    cases = [
        (sentence("CMD1,1,1000,-1000"), ["accepted seq=1 wl=1000 wr=-1000"]),
        (sentence(f"CMD1,2,-{lim},{lim}", lower=True, cr=False), [f"accepted seq=2 wl=-{lim} wr={lim}"]),
        # Sent together, so no watchdog comes between them: the second seq is not newer.
        (
            sentence("CMD1,3,5,5") + sentence("CMD1,3,6,6"),
            ["accepted seq=3 wl=5 wr=5", 'refused stale: "' + sentence("CMD1,3,6,6")[:-2].decode() + '"'],
        ),
        (b"$CMD1,4,1,1*00\r\n", ['refused bad_checksum: "$CMD1,4,1,1*00"']),
        (b"$CMD1,4,1,1\r\n", ['refused missing_checksum: "$CMD1,4,1,1"']),
        (sentence("CMD1,4,1000"), ["refused field_count: "]),
        (sentence("CMD1,4,x,0"), ["refused not_a_number wl_mrad_s: "]),
        (sentence("CMD1,4,0,100001"), ["refused out_of_range wr_mrad_s: "]),
        (sentence(f"CMD1,4,{lim + 1},0"), ["refused over_limit wl_mrad_s: "]),
        (sentence("CMD2,4,0,0"), ["refused unknown_sentence: "]),
        (b"hello\r\n", ['refused not_a_sentence: "hello"']),
        (b"\x01\xfe\r\n", ['refused garbage: "??"']),
        (too_long + sentence("CMD1,5,7,7"), ["refused too_long: ", "accepted seq=5 wl=7 wr=7"]),
        # A blank line gets no answer: the next answer is the stop's.
        (b"\r\n" + sentence("STOP"), ["stop"]),
        # After a stop any seq starts a new stream.
        (sentence("CMD1,0,0,0"), ["accepted seq=0 wl=0 wr=0"]),
    ]
    failed = 0
    for k, (data, want) in enumerate(cases):
        port.write(data)
        got = port.answers(len(want), args.wait)
        ok = len(got) == len(want) and all(g.startswith(w) for g, w in zip(got, want))
        failed += not ok
        print(f"case {k:2}: {'ok  ' if ok else 'FAIL'} sent {data!r} -> {got}")
        if not ok:
            print(f"         expected {want}")

    # The watchdog: one command, then nothing.
    speed = 500
    port.write(sentence(f"CMD1,7,{speed},{speed}"))
    got = port.answers(1, args.wait)
    ok = got == [f"accepted seq=7 wl={speed} wr={speed}"]
    fired_us = None
    ramp_samples = None
    deadline = time.monotonic() + args.wait
    while ok and time.monotonic() < deadline:
        line = port.line(deadline)
        if line is None:
            break
        m = re.match(rb"cpe-fw: watchdog: no valid command for (\d+) us", line)
        if m:
            fired_us = int(m.group(1))
            fired_at = port.samples
        elif fired_us is not None and line == b"cpe-fw: stopped: zero current":
            ramp_samples = port.samples - fired_at
            break
    # The ramp's first step is the one in which the watchdog fires; the text follows its sample.
    per_step = args.decel  # urad/s per 1 ms step: mrad/s^2 * 1000 us / 1000
    want_ramp = -(-speed * 1000 // per_step) - 1
    wd_ok = (
        ok
        and fired_us is not None
        and args.timeout_us <= fired_us < args.timeout_us + 1000
        and ramp_samples == want_ramp
    )
    failed += not wd_ok
    print(
        f"watchdog: {'ok  ' if wd_ok else 'FAIL'} fired after {fired_us} us "
        f"(timeout {args.timeout_us}), stopped {ramp_samples} samples later (want {want_ramp})"
    )
    print(f"samples read: {port.samples}, bad: {port.bad_samples}")
    failed += port.bad_samples > 0
    if failed:
        print(f"check_commands: FAIL ({failed} failed)")
        return 1
    print(f"check_commands: OK ({len(cases) + 1} cases)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
