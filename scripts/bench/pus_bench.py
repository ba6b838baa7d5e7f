#!/usr/bin/env python3
"""Benchmark of the PUS gateway, from the ground side (tmtccmd 8.2.0's UDP client, spacepackets
0.28): TC -> TM[1,7] latency at realtime pace (wall clock from sending a TC to receiving its
completion report; pings and SET_DRIVE commands), and housekeeping throughput with every
structure at its shortest interval (1 ms of simulated time). Run by scripts/bench/pus_bench.sh
inside the loopback-only namespace; prints the figures and one JSON line.
"""

import argparse
import json
import os
import statistics
import struct
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "oracles"))
from pus_ground import APID, Ground, connect, set_drive_args  # noqa: E402

from spacepackets.ecss.pus_verificator import StatusField  # noqa: E402
from tmtccmd.com.tcpip_utils import EthAddr  # noqa: E402
from tmtccmd.com.udp import UdpClient  # noqa: E402


def percentile(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100.0 * (len(xs) - 1))))]


def latency(ground, n, rate_hz, make):
    """Wall-clock latency (ms) from each TC's send to its TM[1,7], one TC every 1/rate_hz s."""
    out = []
    for i in range(n):
        t0 = time.perf_counter()
        req = ground.send(make(i))
        ok = ground.wait(lambda: ground.status(req).completed != StatusField.UNSET, 2.0)
        if ok and ground.status(req).completed == StatusField.SUCCESS:
            out.append((time.perf_counter() - t0) * 1e3)
        left = 1.0 / rate_hz - (time.perf_counter() - t0)
        if left > 0:
            ground.pump(left)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, default=10025)
    ap.add_argument("--commands", type=int, default=500)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--hk-s", type=float, default=3.0)
    args = ap.parse_args()
    com = UdpClient("bench", EthAddr("127.0.0.1", args.port))
    com.open()
    ground = Ground(com)
    # Short polls: tmtccmd's receive() returns only after this long without a datagram, which
    # would otherwise be counted as latency.
    ground.poll_s = 0.0002
    if connect(ground, 30.0) is None:
        print("the twin did not answer", file=sys.stderr)
        return 1
    pings = latency(ground, args.commands, args.rate_hz, lambda i: ground.tc(17, 1))
    drives = latency(
        ground,
        args.commands,
        args.rate_hz,
        lambda i: ground.tc(8, 1, set_drive_args(1000 + i, 2, 0.001 + 1e-6 * (i % 2), 10.0, float("nan"), 0.0)),
    )
    # Every structure at 1 ms, then count what arrives for hk_s of wall time.
    data = b"\x05" + b"".join(struct.pack(">HI", sid, 1) for sid in range(1, 6))
    req = ground.send(ground.tc(3, 31, data))
    if not ground.wait(lambda: ground.finished(req), 3.0) or ground.status(req).completed != StatusField.SUCCESS:
        print(f"TC[3,31] not completed: {ground.status(req)} {ground.failure(req)}", file=sys.stderr)
        return 1
    ground.wait(lambda: False, 0.2)
    n0, bytes0 = len(ground.hk), sum(len(r) // 2 for r in ground.received)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < args.hk_s:
        ground.pump(ground.poll_s)
    wall = time.perf_counter() - t0
    hk = len(ground.hk) - n0
    hk_bytes = sum(len(r) // 2 for r in ground.received) - bytes0
    figures = {
        "ping_to_tm_1_7_ms": {"n": len(pings), "median": statistics.median(pings), "p99": percentile(pings, 99)},
        "set_drive_to_tm_1_7_ms": {"n": len(drives), "median": statistics.median(drives), "p99": percentile(drives, 99)},
        "hk_packets_per_s": hk / wall,
        "tm_bytes_per_s": hk_bytes / wall,
    }
    p, d = figures["ping_to_tm_1_7_ms"], figures["set_drive_to_tm_1_7_ms"]
    print(f"TC[17,1] -> TM[1,7]: median {p['median']:.2f} ms, p99 {p['p99']:.2f} ms ({p['n']} at {args.rate_hz:g}/s)")
    print(f"TC[8,1] SET_DRIVE -> TM[1,7]: median {d['median']:.2f} ms, p99 {d['p99']:.2f} ms ({d['n']})")
    print(f"housekeeping at 1 ms per structure: {figures['hk_packets_per_s']:.0f} packets/s, "
          f"{figures['tm_bytes_per_s'] / 1e3:.0f} kB/s of TM")
    print(json.dumps(figures))
    com.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
