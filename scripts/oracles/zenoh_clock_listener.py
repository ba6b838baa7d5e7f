#!/usr/bin/env python3
"""Listens to the running twin's /clock over Zenoh with an independent client (PyPI
`eclipse-zenoh` for the session, `rosbags` for the CDR) and prints what arrived: each sample's
stamp (ns, from the decoded rosgraph_msgs/msg/Clock) and its arrival on this client's
monotonic clock (s), in arrival order. The Rust test compares them with the twin's recording
(mission time on the bus; a loss of signal dropping or holding telemetry on the bus only).

Run it inside the loopback-only namespace (scripts/ci/netns.sh) while the twin runs: it opens a
client session on --endpoint (retrying while the twin is not listening yet), subscribes to
`<domain>/clock/**` (rmw_zenoh's data key of /clock, whatever its type hash), and stops once
samples have come and none has for --quiet-s, or at --timeout-s.

Prints one JSON line on stdout: {"stamps_ns": [...], "arrival_s": [...]}.
"""

import argparse
import json
import threading
import time

from oracle_common import log, zenoh_client


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7448")
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--timeout-s", type=float, default=60.0)
    ap.add_argument("--quiet-s", type=float, default=3.0)
    args = ap.parse_args()

    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    lock = threading.Lock()
    stamps, arrivals = [], []

    def on_sample(sample):
        now = time.monotonic()
        msg = store.deserialize_cdr(sample.payload.to_bytes(), "rosgraph_msgs/msg/Clock")
        with lock:
            stamps.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
            arrivals.append(now)

    deadline = time.monotonic() + args.timeout_s
    session = zenoh_client(args.endpoint, deadline)
    sub = session.declare_subscriber(f"{args.domain}/clock/**", on_sample)
    log("subscribed to /clock")
    while time.monotonic() < deadline:
        time.sleep(0.1)
        with lock:
            if arrivals and time.monotonic() - arrivals[-1] > args.quiet_s:
                break
    sub.undeclare()
    session.close()
    with lock:
        print(json.dumps({"stamps_ns": stamps, "arrival_s": arrivals}))


if __name__ == "__main__":
    main()
