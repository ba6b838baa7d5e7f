#!/usr/bin/env bash
# The DDS half of scripts/bench/bench_bus.sh (kept for the commands already written down):
#
#   cargo build -p sim_node && scripts/bench/bench_dds.sh [N_COMMANDS] [OUT] [SIM_ARGS...]
set -euo pipefail
exec "$(dirname "$0")/bench_bus.sh" dds "$@"
