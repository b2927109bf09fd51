# A commander that never stops: holds cpe/<robot>/alive/teleop and puts a forward twist at 20 Hz
# until killed (tests/tests/link_cut_commands.rs runs it on the lab's side of a cut link).
import json, sys, time
import zenoh

endpoint, robot, v_m_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    token = session.liveliness().declare_token(f"cpe/{robot}/alive/teleop")
    cmd = session.declare_publisher(f"cpe/{robot}/cmd")
    print("commanding", flush=True)
    seq = 0
    while True:
        seq += 1
        cmd.put(json.dumps({"seq": seq, "v_m_s": v_m_s, "omega_rad_s": 0.0, "source": "teleop"}))
        time.sleep(0.05)
