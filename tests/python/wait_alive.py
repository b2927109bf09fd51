#!/usr/bin/env python3
"""Wait until a cpe service's liveliness token is visible (eclipse-zenoh==1.10.2).

Opens a client session to --connect (multicast scouting off) and polls
cpe/<robot>/alive/<service> until it answers; exits 0 then, 1 after --timeout-s. A service
declares its token after its subscribers, so once a router answers for the token, the service's
subscriptions have reached that router too (docs/interface.md section 2).

    python3 tests/python/wait_alive.py --connect tcp/10.0.0.1:7447 --robot r1 --service viewer
"""

import argparse
import json
import sys
import time

import zenoh


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--robot", required=True)
    p.add_argument("--service", required=True)
    p.add_argument("--timeout-s", type=float, default=30.0)
    args = p.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    key = f"cpe/{args.robot}/alive/{args.service}"
    deadline = time.monotonic() + args.timeout_s
    session = zenoh.open(conf)
    try:
        while True:
            if any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0)):
                print(f"{key} is alive")
                return 0
            if time.monotonic() >= deadline:
                print(f"no liveliness token {key} within {args.timeout_s} s", file=sys.stderr)
                return 1
            time.sleep(0.05)
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
