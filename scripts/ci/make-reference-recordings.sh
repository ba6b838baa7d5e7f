#!/usr/bin/env bash
# Regenerates recordings/reference/<protocol>.mcap: one short run (UNTIL_S of simulated time,
# default 0.1 s, fast fidelity, the protocol's seed) of each shipped protocol
# (recordings/protocols/*.toml and operations/*.toml), small enough for the repository. The runs are deterministic, so
# regenerating with the same code gives the same files byte for byte. The checks of a protocol
# are evaluated on the short run and usually fail (their windows lie beyond it): a run that exits
# 1 is kept, any other failure stops the script. The JSON reports (wall-clock figures) are not kept.
#
# Usage: scripts/ci/make-reference-recordings.sh       (from anywhere in the repository)
#        UNTIL_S=0.1 scripts/ci/make-reference-recordings.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
until_s="${UNTIL_S:-0.1}"
out=recordings/reference
mkdir -p "$out"
cargo build --quiet -p sim_node --bin sim_node
target_dir="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')"
sim_node="$target_dir/debug/sim_node"
for protocol in recordings/protocols/*.toml recordings/protocols/operations/*.toml; do
    name="$(basename "$protocol" .toml)"
    echo "== $name (until $until_s s)"
    set +e
    "$sim_node" run "$protocol" --out "$out" --until "$until_s" --fidelity fast --threads 2 >"$out/$name.log" 2>&1
    code=$?
    set -e
    if [ "$code" -ne 0 ] && [ "$code" -ne 1 ]; then
        cat "$out/$name.log" >&2
        echo "make-reference-recordings: $name exited $code" >&2
        exit 1
    fi
    grep -E '^(simulated|recording)' "$out/$name.log" || true
    rm -f "$out/$name.json" "$out/$name.log"
done
du -ch "$out"/*.mcap | tail -1
