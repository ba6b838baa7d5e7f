#!/usr/bin/env bash
# Benchmark of the PUS gateway (docs/pus.md, "Benchmark"): the twin at realtime pace with
# `--pus udp:127.0.0.1:10025`, operated by scripts/bench/pus_bench.py (tmtccmd), inside the
# loopback-only network namespace (scripts/ci/netns.sh, as root).
#
#   cargo build -p sim_node && scripts/bench/pus_bench.sh [COMMANDS] [SIM_NODE]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
commands="${1:-500}"
sim_node="${2:-${CARGO_TARGET_DIR:-$root/target}/debug/sim_node}"
bash "$root/scripts/setup-python.sh"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
exec sh "$root/scripts/ci/netns.sh" bash -c '
    set -euo pipefail
    "$1" run "$2/scripts/bench/pus-bench.toml" --out "$3" --pus udp:127.0.0.1:10025 \
        --bus-wait-s 0.2 >/dev/null 2>"$3/sim.log" &
    sim=$!
    "$2/.venv/bin/python" "$2/scripts/bench/pus_bench.py" --port 10025 --commands "$4"
    kill -INT "$sim" 2>/dev/null || true
    wait "$sim" || true
' pus_bench "$sim_node" "$root" "$out" "$commands"
