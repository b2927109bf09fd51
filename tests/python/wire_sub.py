#!/usr/bin/env python3
"""Subscribe to one cpe key for a while and decode every sample (eclipse-zenoh==1.10.2, cbor2).

A stock client of the contract: opens a client session to --connect (multicast scouting off;
with --compress it asks for Zenoh's transport compression), subscribes to --key, decodes each
payload by its Zenoh encoding (application/json or application/cbor, docs/interface.md
"Encodings") into a dict (a batch: a dict of columns), and prints one JSON object when
--duration-s has passed:

    {"samples": N, "records": N, "payload_bytes": N, "undecodable": N, "encodings": {...},
     "keys": [...]}

`records` counts the samples decoded (a batch holds several; zenoh-ext's heartbeats none). The wire benchmark runs it in the
lab namespace, one key at a time, and counts what crossed the link meanwhile.

    python3 tests/python/wire_sub.py --connect tcp/10.0.0.1:7447 --key 'cpe/r1/contact' --duration-s 3
"""

import argparse
import json
import sys
import threading
import time

import cbor2
import zenoh


def decode(encoding, data):
    """The payload as Python values; None for zenoh-ext's own bytes (its heartbeats)."""
    if encoding.startswith("application/cbor"):
        return cbor2.loads(data)
    if encoding.startswith("application/json"):
        return json.loads(data)
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--key", required=True)
    p.add_argument("--duration-s", type=float, default=3.0)
    p.add_argument("--compress", action="store_true")
    args = p.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.compress:
        conf.insert_json5("transport/unicast/compression/enabled", "true")
    lock = threading.Lock()
    counts = {"samples": 0, "records": 0, "payload_bytes": 0, "undecodable": 0}
    encodings = {}
    keys = set()

    def on_sample(sample):
        data = sample.payload.to_bytes()
        enc = str(sample.encoding)
        try:
            value = decode(enc, data)
            if value is None:
                records = 0
            elif isinstance(value, dict) and isinstance(value.get("t_s"), list):
                records = len(value["t_s"])  # a batch: columns
            else:
                records = 1
            ok = True
        except Exception:  # noqa: BLE001 - any failure to decode is counted, not fatal
            records, ok = 0, False
        with lock:
            counts["samples"] += 1
            counts["records"] += records
            counts["payload_bytes"] += len(data)
            counts["undecodable"] += 0 if ok else 1
            encodings[enc] = encodings.get(enc, 0) + 1
            keys.add(str(sample.key_expr))

    session = zenoh.open(conf)
    try:
        sub = session.declare_subscriber(args.key, on_sample)
        print("subscribed", file=sys.stderr, flush=True)
        time.sleep(args.duration_s)
        sub.undeclare()
    finally:
        session.close()
    with lock:
        out = dict(counts, encodings=encodings, keys=sorted(keys))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
