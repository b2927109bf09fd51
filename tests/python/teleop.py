# Forward, turn, stop, with the stock client (pip install eclipse-zenoh==1.10.2).
import json, sys, time
import zenoh

robot = sys.argv[1] if len(sys.argv) > 1 else "r1"
endpoint = sys.argv[2] if len(sys.argv) > 2 else "tcp/127.0.0.1:7447"
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    token = session.liveliness().declare_token(f"cpe/{robot}/alive/teleop")  # the dead-man's
    cmd = session.declare_publisher(f"cpe/{robot}/cmd")
    seq = 0
    for v_m_s, omega_rad_s, seconds in [(0.2, 0.0, 3.0), (0.0, 1.0, 2.0), (0.0, 0.0, 1.0)]:
        end = time.monotonic() + seconds
        while time.monotonic() < end:  # a fixed 20 Hz, even when nothing changes
            seq += 1
            cmd.put(json.dumps({"seq": seq, "v_m_s": v_m_s, "omega_rad_s": omega_rad_s,
                                "source": "teleop"}))
            time.sleep(0.05)
    print(f"sent {seq} commands")
