# Print "<unix time> <v_m_s>" for every 10th cpe/<robot>/truth sample (100 Hz), flushed, until
# killed (tests/tests/link_cut_commands.rs watches the robot's true speed on the robot's side).
import json, sys, time
import zenoh

endpoint, robot = sys.argv[1], sys.argv[2]
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
count = 0


def on_truth(sample):
    global count
    count += 1
    if count % 10 == 0:
        t = json.loads(sample.payload.to_bytes())
        print(f"{time.time():.4f} {t['v_m_s']:.5f}", flush=True)


with zenoh.open(conf) as session:
    sub = session.declare_subscriber(f"cpe/{robot}/truth", on_truth)
    while True:
        time.sleep(1.0)
