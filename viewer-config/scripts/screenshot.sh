#!/usr/bin/env bash
# Headless screenshot of a cpe recording in the Rerun web viewer.
#
#   viewer-config/scripts/screenshot.sh [FILE.rrd] [OUT.png]
#
# Needs: the `rerun` CLI from `pip install rerun-sdk==0.36.3`, Debian's chromium
# (apt-get install -y chromium) and Node.js. Installs playwright-core next to this script on
# first use (node_modules is git-ignored). Only loopback traffic: the page aborts every request
# that is not to 127.0.0.1.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
rrd="$(realpath "${1:-cpe-demo.rrd}")"
out="$(realpath -m "${2:-$here/../docs/demo.png}")"
# The software-rendered wasm viewer needs ~3 min to load a 15 MB, 33 s demo recording.
wait_s="${CPE_SHOT_WAIT_S:-200}"

command -v rerun >/dev/null || { echo "rerun CLI missing: pip install rerun-sdk==0.36.3" >&2; exit 1; }
[ -x /usr/bin/chromium ] || { echo "chromium missing: apt-get install -y chromium" >&2; exit 1; }
# rerun-sdk's CLI collects usage analytics unless told not to: turn it off before any use.
rerun analytics disable >/dev/null

if [ ! -d "$here/node_modules/playwright-core" ]; then
  (cd "$here" && npm init -y >/dev/null && npm install --no-audit --no-fund playwright-core >/dev/null)
fi

# Two ports the OS picks, held until the end: `rerun` binds the ports it is given and cannot
# report ones it picked itself, so a helper keeps two sockets bound to them (SO_REUSEADDR, never
# listening). Nothing else can take them meanwhile, and rerun's own binds (which set
# SO_REUSEADDR too) succeed beside them on Linux.
coproc HOLD { python3 -c '
import socket, sys
held = []
for _ in range(2):
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", 0))
    held.append(s)
print(*(s.getsockname()[1] for s in held), flush=True)
sys.stdin.read()
'; }
read -r p_web p_grpc <&"${HOLD[0]}"
# In a session (and process group) of its own: the `rerun` entry point runs the viewer binary
# as a subprocess, and the whole group is ended on exit (and the ports' helper with it).
setsid rerun --serve-web --bind 127.0.0.1 --web-viewer-port "$p_web" --port "$p_grpc" "$rrd" >/tmp/cpe-shot-rerun.log 2>&1 &
rerun_pid=$!
trap 'kill -TERM -- "-$rerun_pid" 2>/dev/null || true; kill "$HOLD_PID" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  curl -sf "http://127.0.0.1:$p_web/" >/dev/null 2>&1 && break
  sleep 0.2
done
url="http://127.0.0.1:$p_web/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$p_grpc%2Fproxy&renderer=webgl"
node "$here/screenshot.mjs" "$url" "$out" "$wait_s"
echo "wrote $out"
