#!/bin/sh
# Runs CMD [ARGS...] inside a private network namespace that has only the loopback interface
# (multicast on, 224.0.0.0/4 routed to lo): DDS discovery and Zenoh stay on this machine and
# nothing is sent to any other address. Every networked test and demo runs through this
# script (docs/network-safety.md). Needs root (or an unprivileged user namespace: run it under
# `unshare -r` then).
#
#   scripts/ci/netns.sh cargo run -p sim_node -- run P.toml --ros2
set -eu
if [ "$#" -lt 1 ]; then
    echo "usage: scripts/ci/netns.sh CMD [ARGS...]" >&2
    exit 2
fi
exec unshare -n sh -c 'ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec "$@"' netns.sh "$@"
