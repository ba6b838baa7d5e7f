#!/usr/bin/env bash
# Benchmark for the report (not a test): the quick-start protocol in realtime pace over DDS,
# inside the loopback-only namespace (scripts/netns.sh). A Cyclone DDS peer
# (scripts/dds_interop.py) decodes the telemetry and sends N commands one at a time, timing
# command -> drive/ack. Prints the twin's summary (lag, real-time factor, bus counters) and
# the latency figures; the JSON files stay in OUT (default target/bench-dds).
#
#   cargo build -p sim_node && scripts/bench_dds.sh [N_COMMANDS] [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-200}"
out="${2:-target/bench-dds}"
mkdir -p "$out"
bash scripts/setup-python.sh
scripts/netns.sh bash -c '
  set -u
  n="$1"; out="$2"
  target/debug/sim_node run recordings/protocols/quick-start.toml --ros2 --pace realtime --out "$out" \
      >"$out/sim.txt" 2>"$out/sim.err" &
  sim=$!
  .venv/bin/python scripts/dds_interop.py --no-service --latency-commands "$n" \
      --target-amplitude-m 0.005 --timeout-s 300 >"$out/peer.json" 2>"$out/peer.txt"
  echo "peer exit $?"
  wait "$sim"; echo "sim_node exit $?"
  cat "$out/sim.txt"
' bench "$n" "$out"
.venv/bin/python - "$out" <<'PY'
import json, os, sys
from mcap.reader import make_reader
out = sys.argv[1]
peer = json.loads(open(out + "/peer.json").read().splitlines()[-1])
lat = sorted(peer["latency_ms"])
rep = json.load(open(out + "/quick-start.json"))
wall = rep["wall_s"]
payload = count = 0
with open(rep["recording"], "rb") as f:
    for _, _, m in make_reader(f).iter_messages():
        payload += len(m.data)
        count += 1
if lat:
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
    print(f"latency   n={len(lat)} median {lat[len(lat) // 2]:.1f} ms, p99 {p99:.1f} ms, max {lat[-1]:.1f} ms")
print(f"telemetry {count} msgs, {payload / 1e6:.1f} MB in {wall:.1f} s wall: {count / wall:.0f} msgs/s, {payload / 1e6 / wall:.2f} MB/s")
print(f"pacing    {rep['pacing']}")
print(f"dds       {rep['transports']['dds']}")
print(f"peer      received {peer['received']}, checks ok: {peer['ok']}")
PY
