#!/usr/bin/env python3
"""A real Zenoh client (eclipse-zenoh==1.10.2) against the running cpe estimator.

It opens a session (client or peer mode, multicast scouting off) to --connect, waits for the
estimator's liveliness token, prints READY, subscribes to cpe/<robot>/contact and, once enough
messages came (with at least one in contact and one not), queries cpe/<robot>/latest. Every
payload is checked against interface section 2: field names, JSON types, and
from_left_m/from_right_m/std_m being null exactly when in_contact is false. Exits non-zero on
the first failure, with the reason on stderr; prints one JSON summary line on success.

With --encoding cbor it expects the estimator's `--encoding cbor` (application/cbor, decoded
with cbor2). With --batches it also subscribes to cpe/<robot>/batch/contact (CBOR by default),
checks every row of every batch the same way, and that the rows carry the samples seen on
cpe/<robot>/contact: same seq, t_s and in_contact, positions within float32 precision.

    python3 tests/python/client_check.py --connect tcp/127.0.0.1:7447 --robot r1
"""

import argparse
import json
import sys
import threading
import time

import cbor2
import zenoh

NUMBER = (int, float)


class CheckFailed(Exception):
    pass


def need(cond, what):
    if not cond:
        raise CheckFailed(what)


def is_number(v):
    return isinstance(v, NUMBER) and not isinstance(v, bool)


def check_contact(c, where):
    need(isinstance(c, dict), f"{where}: not an object: {c!r}")
    for f in ("t_s", "force_n"):
        need(is_number(c.get(f)), f"{where}.{f} is not a number: {c!r}")
    need(isinstance(c.get("seq"), int) and not isinstance(c.get("seq"), bool), f"{where}.seq is not an integer: {c!r}")
    need(isinstance(c.get("in_contact"), bool), f"{where}.in_contact is not a bool: {c!r}")
    for f in ("from_left_m", "from_right_m", "std_m"):
        need(f in c, f"{where}.{f} is missing: {c!r}")
        v = c[f]
        if c["in_contact"]:
            need(v is None or is_number(v), f"{where}.{f} is neither a number nor null: {c!r}")
        else:
            need(v is None, f"{where}.{f} must be null when not in contact: {c!r}")
    need("force_magnitude_n" in c, f"{where}.force_magnitude_n is missing: {c!r}")
    if c["in_contact"]:
        # The push plus the lateral part on a curve: never smaller than the push.
        need(is_number(c["force_magnitude_n"]) and c["force_magnitude_n"] >= c["force_n"] - 1e-9,
             f"{where}.force_magnitude_n is not a number >= force_n in contact: {c!r}")
    else:
        need(c["force_magnitude_n"] is None, f"{where}.force_magnitude_n must be null when not in contact: {c!r}")
    if c["in_contact"] and is_number(c["from_left_m"]) and is_number(c["from_right_m"]):
        need(c["from_left_m"] + c["from_right_m"] > 0.0, f"{where}: from_left_m + from_right_m <= 0: {c!r}")


def decode(sample):
    """A payload by its Zenoh encoding (docs/interface.md, "Encodings")."""
    enc = str(sample.encoding)
    data = sample.payload.to_bytes()
    if enc.startswith("application/cbor"):
        return cbor2.loads(data)
    need(enc.startswith("application/json"), f"{sample.key_expr}: unexpected encoding {enc}")
    return json.loads(data)


def rows_of(batch, where):
    """A batch's columns as one dict per sample."""
    need(isinstance(batch, dict), f"{where}: not an object: {batch!r}")
    n = len(batch.get("t_s", []))
    for k, col in batch.items():
        need(isinstance(col, list) and len(col) == n, f"{where}.{k}: not a column of {n}: {col!r}")
    return [{k: col[i] for k, col in batch.items()} for i in range(n)]


def check_wheel(w, where):
    need(isinstance(w, dict), f"{where}: not an object: {w!r}")
    for f in ("command_nm", "disturbance_nm", "reaction_nm"):
        need(is_number(w.get(f)), f"{where}.{f} is not a number: {w!r}")


def check_latest(j, robot):
    need(isinstance(j, dict), f"latest: not an object: {j!r}")
    for part in ("torque", "pose", "contact"):
        need(part in j, f"latest.{part} is missing: {j!r}")
    t = j["torque"]
    need(is_number(t.get("t_s")) and isinstance(t.get("seq"), int), f"latest.torque t_s/seq: {t!r}")
    check_wheel(t.get("left"), "latest.torque.left")
    check_wheel(t.get("right"), "latest.torque.right")
    p = j["pose"]
    for f in ("t_s", "x_m", "y_m", "heading_rad", "v_m_s", "omega_rad_s"):
        need(is_number(p.get(f)), f"latest.pose.{f} is not a number: {p!r}")
    need(isinstance(p.get("seq"), int), f"latest.pose.seq is not an integer: {p!r}")
    check_contact(j["contact"], "latest.contact")
    if "robot" in j:
        need(j["robot"] == robot, f"latest.robot is {j['robot']!r}, expected {robot!r}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="endpoint of the estimator, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--robot", default="r1")
    ap.add_argument("--mode", choices=("client", "peer"), default="client")
    ap.add_argument("--min-messages", type=int, default=200)
    ap.add_argument("--timeout-s", type=float, default=30.0)
    ap.add_argument("--encoding", choices=("json", "cbor"), default="json")
    ap.add_argument("--batches", action="store_true")
    args = ap.parse_args()
    want_encoding = "application/" + args.encoding

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(args.mode))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    deadline = time.monotonic() + args.timeout_s
    try:
        # The estimator is up once its liveliness token is visible.
        alive_key = f"cpe/{args.robot}/alive/estimator"
        while True:
            if any(r.ok is not None for r in session.liveliness().get(alive_key, timeout=1.0)):
                break
            need(time.monotonic() < deadline, f"no liveliness token {alive_key} within {args.timeout_s} s")
            time.sleep(0.05)

        lock = threading.Lock()
        messages = []
        batch_rows = {}
        bad = []

        def on_contact(sample):
            try:
                need(str(sample.encoding) == want_encoding, f"contact encoding is {sample.encoding}")
                c = decode(sample)
                check_contact(c, f"cpe/{args.robot}/contact")
                with lock:
                    messages.append(c)
            except (CheckFailed, ValueError, cbor2.CBORDecodeError) as e:
                with lock:
                    bad.append(str(e))

        def on_batch(sample):
            try:
                where = f"cpe/{args.robot}/batch/contact"
                need(str(sample.encoding) == "application/cbor", f"batch encoding is {sample.encoding}")
                for row in rows_of(decode(sample), where):
                    check_contact(row, where)
                    with lock:
                        batch_rows[row["seq"]] = row
            except (CheckFailed, ValueError, cbor2.CBORDecodeError) as e:
                with lock:
                    bad.append(str(e))

        sub = session.declare_subscriber(f"cpe/{args.robot}/contact", on_contact)
        batch_sub = (
            session.declare_subscriber(f"cpe/{args.robot}/batch/contact", on_batch) if args.batches else None
        )
        time.sleep(0.3)  # let the subscription reach the estimator
        print("READY", flush=True)

        while True:
            with lock:
                need(not bad, bad[0] if bad else "")
                n = len(messages)
                states = {m["in_contact"] for m in messages}
            if n >= args.min_messages and states == {True, False}:
                break
            need(
                time.monotonic() < deadline,
                f"only {n} contact messages (states seen {sorted(states)}) within {args.timeout_s} s",
            )
            time.sleep(0.05)
        sub.undeclare()
        common = 0
        if batch_sub is not None:
            time.sleep(0.3)  # the batch holding the last samples seen
            batch_sub.undeclare()
            with lock:
                for m in messages:
                    r = batch_rows.get(m["seq"])
                    if r is None:
                        continue
                    common += 1
                    need(r["t_s"] == m["t_s"] and r["in_contact"] == m["in_contact"],
                         f"batch row {r!r} is not sample {m!r}")
                    for f in ("from_left_m", "std_m", "force_n"):
                        a, b = r[f], m[f]
                        need((a is None) == (b is None), f"batch {f} {a!r} vs sample {b!r}")
                        if a is not None:
                            need(abs(a - b) <= 1e-6 * max(1.0, abs(b)), f"batch {f} {a!r} vs sample {b!r}")
            need(common >= args.min_messages // 2, f"only {common} samples both in batches and per sample")

        replies = list(session.get(f"cpe/{args.robot}/latest", timeout=5.0))
        oks = [r.ok for r in replies if r.ok is not None]
        errs = [r.err.payload.to_string() for r in replies if r.err is not None]
        need(len(oks) == 1, f"expected one latest reply, got {len(oks)} (errors: {errs})")
        need(str(oks[0].key_expr) == f"cpe/{args.robot}/latest", f"latest answered on {oks[0].key_expr}")
        latest = json.loads(oks[0].payload.to_bytes())
        check_latest(latest, args.robot)
        with lock:
            in_contact = sum(1 for m in messages if m["in_contact"])
            total = len(messages)
        print(json.dumps({"ok": True, "mode": args.mode, "contact_messages": total, "in_contact": in_contact,
                          "latest_seq": latest["contact"]["seq"], "in_batches": common}), flush=True)
    except CheckFailed as e:
        print(f"client_check FAILED: {e}", file=sys.stderr, flush=True)
        return 1
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
