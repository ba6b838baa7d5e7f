#!/usr/bin/env bash
# The project's one test command (README's second command; .ci/run calls it).
# Installs what the tests need (a Python venv with the independent MCAP readers),
# then checks formatting, lints and runs every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== python tools (scripts/setup-python.sh)"
bash scripts/setup-python.sh
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== layout: no module cycles (scripts/ci/check-module-cycles.py)"
python3 scripts/ci/check-module-cycles.py
echo "== layout: no production function over 120 lines (scripts/ci/check-function-length.py)"
python3 scripts/ci/check-function-length.py
echo "== cargo clippy -D warnings (default features, then all features: the Rerun sink)"
cargo clippy --workspace --all-targets --quiet -- -D warnings
cargo clippy --workspace --all-targets --all-features --quiet -- -D warnings
echo "== cargo test (all features: the Rerun sink and its .rrd checks included)"
mkdir -p target
cargo test --workspace --all-features 2>&1 | tee target/test.log
# One closing line for the whole run, counted from cargo's per-binary results.
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i; if ($(i+1) ~ /^ignored/) s += $i } }
     END { printf "%d passed, %d failed, %d skipped\n", p, f, s }' target/test.log
