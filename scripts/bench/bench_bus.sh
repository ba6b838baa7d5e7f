#!/usr/bin/env bash
# Benchmark for the report (not a test): the quick-start protocol in realtime pace over DDS
# or over Zenoh, inside the loopback-only namespace (scripts/ci/netns.sh). An independent client
# (DDS: Cyclone DDS, scripts/oracles/dds_interop.py; Zenoh: eclipse-zenoh + rosbags,
# scripts/oracles/zenoh_twin.py) decodes the telemetry and sends N commands one at a time, timing
# command -> drive/ack. Prints the latency figures, the telemetry throughput of the run, the
# twin's pacing summary (lag, real-time factor) and its bus counters; the JSON files stay in
# OUT (default target/bench-<transport>). Extra arguments go to `sim_node run` (e.g.
# `--engine dem`; the default engine of realtime pace is the event-driven one).
#
# The protocol is quick-start with its driven phase held HOLD_S seconds (default 10; the file
# itself holds 1 s, too short for a peer to discover the twin, run its checks and time N
# commands): a copy with `duration_s = HOLD_S` is written to OUT.
#
#   cargo build -p sim_node && [HOLD_S=10] [COUNT_ALL=1] scripts/bench/bench_bus.sh dds|zenoh [N_COMMANDS] [OUT] [SIM_ARGS...]
set -euo pipefail
cd "$(dirname "$0")/../.."
transport="${1:?usage: scripts/bench/bench_bus.sh dds|zenoh [N_COMMANDS] [OUT] [SIM_ARGS...]}"
n="${2:-200}"
out="${3:-target/bench-$transport}"
shift $(( $# < 3 ? $# : 3 ))
case "$transport" in
    dds)
        bus=(--ros2)
        peer=(scripts/oracles/dds_interop.py)
        ;;
    zenoh)
        bus=(--zenoh config/zenoh-peer-loopback.json5)
        peer=(scripts/oracles/zenoh_twin.py --endpoint tcp/127.0.0.1:7448)
        # The client also counts everything it hears on '**' (throughput at the receiver);
        # COUNT_ALL=0 leaves that out (one Python process less decoding 20-30 MB/s).
        if [ "${COUNT_ALL:-1}" = 1 ]; then peer+=(--count-all); fi
        ;;
    *)
        echo "bench_bus.sh: unknown transport '$transport' (dds or zenoh)" >&2
        exit 2
        ;;
esac
hold="${HOLD_S:-10}"
mkdir -p "$out"
grep -q '^duration_s = 1.0$' recordings/protocols/quick-start.toml
sed "s/^duration_s = 1.0$/duration_s = $hold/" recordings/protocols/quick-start.toml >"$out/quick-start.toml"
bash scripts/setup-python.sh
scripts/ci/netns.sh bash -c '
  set -u
  n="$1"; out="$2"; nbus="$3"; npeer="$4"; shift 4
  bus=("${@:1:$nbus}"); peer=("${@:$((nbus + 1)):$npeer}"); extra=("${@:$((nbus + npeer + 1))}")
  target/debug/sim_node run "$out/quick-start.toml" "${bus[@]}" --pace realtime \
      --out "$out" "${extra[@]}" >"$out/sim.txt" 2>"$out/sim.err" &
  sim=$!
  .venv/bin/python "${peer[@]}" --no-service --latency-commands "$n" \
      --target-amplitude-m 0.005 --timeout-s 120 >"$out/peer.json" 2>"$out/peer.txt"
  echo "peer exit $?"
  wait "$sim"; echo "sim_node exit $?"
  cat "$out/sim.txt"
' bench "$n" "$out" "${#bus[@]}" "${#peer[@]}" "${bus[@]}" "${peer[@]}" "$@"
.venv/bin/python - "$out" "$transport" <<'PY'
import json, sys
from mcap.reader import make_reader
out, transport = sys.argv[1], sys.argv[2]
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
    print(f"latency   n={len(lat)} median {lat[len(lat) // 2]:.2f} ms, p99 {p99:.2f} ms, max {lat[-1]:.2f} ms")
print(f"telemetry {count} msgs, {payload / 1e6:.1f} MB in {wall:.1f} s wall: {count / wall:.0f} msgs/s, {payload / 1e6 / wall:.2f} MB/s")
print(f"engine    {rep.get('engine')}, {rep['simulated_s']:.1f} s simulated, {rep['grains']} grains")
print(f"pacing    {rep['pacing']}")
print(f"{transport:<9} {rep['transports'][transport]}")
ca = peer.get("count_all")
if ca and ca["span_s"] > 0:
    print(f"client    heard {ca['messages']} msgs, {ca['bytes'] / 1e6:.1f} MB on '**' in {ca['span_s']:.1f} s: "
          f"{ca['messages'] / ca['span_s']:.0f} msgs/s, {ca['bytes'] / 1e6 / ca['span_s']:.2f} MB/s")
print(f"peer      received {peer['received']}, checks ok: {peer['ok']}")
PY
