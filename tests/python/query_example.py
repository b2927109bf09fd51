# Watch a robot's contact for 5 s and ask every robot's newest estimate (pip install eclipse-zenoh==1.10.2).
import json, sys, time
import zenoh

endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    received = []
    sub = session.declare_subscriber("cpe/r1/contact", lambda s: received.append(json.loads(s.payload.to_bytes())))
    for reply in session.get("cpe/*/latest", timeout=2.0):
        if reply.ok is not None:
            print(reply.ok.key_expr, json.loads(reply.ok.payload.to_bytes())["contact"])
    time.sleep(5.0)  # the subscriber lives as long as the session: keep it open while you listen
    print(f"{len(received)} contact messages in 5 s; the last: {received[-1] if received else None}")
