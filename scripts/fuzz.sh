#!/usr/bin/env bash
# The longer fuzzing run for developers (CI runs the same property tests with few cases):
# every decoder and parser (CDR commands and every builtin type, protocol TOML, MCAP input, the
# PUS gateway's TCs: 20 packets per case) and
# the drive's command model, with PROPTEST_CASES cases each (default 20 000), release build.
#
# Usage: scripts/fuzz.sh [CASES]
# A failure prints proptest's minimal failing input; proptest keeps it in the test's
# proptest-regressions/ file, so the next run tries it first.
set -euo pipefail
cd "$(dirname "$0")/.."
cases="${1:-20000}"
export PROPTEST_CASES="$cases"
echo "== fuzz: $cases cases per property (PROPTEST_CASES)"
cargo test --release -p msgs --test fuzz_decoders
cargo test --release -p sim_node --test fuzz_protocols --test fuzz_command_model
cargo test --release -p bridge --features cli --test replay_proptest --test pus_fuzz
echo "== fuzz: done"
