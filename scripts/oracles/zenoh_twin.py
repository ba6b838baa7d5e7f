#!/usr/bin/env python3
"""End-to-end Zenoh check of the running twin (`sim_node run P.toml --zenoh CONFIG`) with an
independent client: PyPI `eclipse-zenoh` for the session and `rosbags` for CDR, acting as a
ROS 2 node on rmw_zenoh would. Nothing of the twin's code is used: the data keys are found the
way rmw_zenoh finds them, from the twin's liveliness tokens (`@ros2_lv/<domain>/**`), and the
spacegrains_msgs types are read from their .msg files (msgs/msg_defs/spacegrains_msgs/).

Run it inside the loopback-only namespace (scripts/ci/netns.sh) while the twin runs. It:

1. opens a client session on --endpoint (multicast scouting off), retrying while the twin is
   not listening yet, and waits for the twin's node and entity tokens;
2. receives /clock, the bottom piston's accelerometer, the bottom wall's force, camera a's
   image and drive/state (a late-joining advanced subscriber, as rmw_zenoh's TRANSIENT_LOCAL
   subscription), and checks what they decode to (frame, sizes, finite values, monotonic clock);
3. puts a valid DriveCommand on the command key and sees drive/ack accept it and drive/state's
   target amplitudes follow it;
4. puts bad commands (NaN amplitude, amplitude beyond the envelope, unknown piston, infinite
   frequency, a malformed payload) and sees each rejected on drive/ack with a reason;
5. calls SetDrive (a query on the service key, CDR request, rmw_zenoh attachment) with a valid
   and an invalid request and checks both replies and their acks on drive/ack;
6. optionally (--latency-commands N) sends N valid commands one at a time and times each
   command -> drive/ack (the ack's arrival, taken in the subscriber callback);
7. optionally (--flood-s S --flood-rate R) puts R commands per second for S seconds (every
   tenth bad: beyond the envelope, NaN, unknown piston, infinite frequency, negative ramp, in
   turn; all serialised beforehand) and checks that every one is answered with the right
   verdict, bad ones with a reason naming the faulty field;
8. optionally (--count-all) counts every message on `**` and its payload bytes from the start
   until the twin has been quiet for 2 s (throughput as the client receives it);
9. alone, instead of 2-7 (--byte-flood N --byte-flood-kib K): puts N payloads of K KiB on the
   command key as fast as it can (a byte flood no command is), then one valid command, and
   checks that the twin still acknowledges it.

Prints one JSON summary line on stdout; exit code 0 when every check held, 1 otherwise.
"""

import argparse
import sys
import threading
import time

import zenoh.ext

from oracle_common import (BAD_COMMANDS, Checks, check_drive_follows, check_flood, check_latencies,
                           check_rejections, check_telemetry, decode_attachment, encode_attachment, finish,
                           flood_plan, flood_summary, malformed_acks, send_paced, spacegrains_typestore,
                           wait_for_acks, zenoh_client)


def entities(session, domain, ns, node, deadline, wanted):
    """Data keys by (kind, ROS name), from the node's liveliness tokens (rmw_zenoh's graph)."""
    prefix_ns = ns.replace("/", "%")
    while True:
        found = {}
        for reply in session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=2.0):
            if reply.ok is None:
                continue
            parts = str(reply.ok.key_expr).split("/")
            # @ros2_lv/<domain>/<zid>/0/<id>/<kind>/%/<ns>/<node>/<name>/<type>/<hash>/<qos>
            if len(parts) != 13 or parts[7] != prefix_ns or parts[8] != node:
                continue
            kind, name, ros_type, type_hash = parts[5], parts[9].replace("%", "/"), parts[10], parts[11]
            found[(kind, name)] = f"{domain}/{name.lstrip('/')}/{ros_type}/{type_hash}"
        if all(w in found for w in wanted) or time.monotonic() > deadline:
            return found
        time.sleep(0.2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7448")
    ap.add_argument("--namespace", default="/spacegrains")
    ap.add_argument("--node", default="spacegrains_twin")
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--timeout-s", type=float, default=60.0)
    ap.add_argument("--no-service", action="store_true")
    ap.add_argument("--target-amplitude-m", type=float, default=0.0031,
                    help="amplitude of the valid commands (use the protocol's own to change nothing)")
    ap.add_argument("--latency-commands", type=int, default=0)
    ap.add_argument("--byte-flood", type=int, default=0)
    ap.add_argument("--byte-flood-kib", type=int, default=512)
    ap.add_argument("--flood-s", type=float, default=0.0)
    ap.add_argument("--flood-rate", type=float, default=10000.0)
    ap.add_argument("--count-all", action="store_true",
                    help="count every message on '**' (and its bytes) until the twin is quiet for 2 s")
    args = ap.parse_args()
    ns = args.namespace.rstrip("/")
    checks = Checks()
    deadline = time.monotonic() + args.timeout_s
    ts = spacegrains_typestore()

    session = zenoh_client(args.endpoint, deadline)
    names = {
        "clock": "/clock",
        "accel": f"{ns}/piston/bottom/accel",
        "force": f"{ns}/wall/bottom/force",
        "image": f"{ns}/camera/a/image_raw",
        "state": f"{ns}/drive/state",
        "ack": f"{ns}/drive/ack",
    }
    wanted = [("MP", n) for n in names.values()] + [("MS", f"{ns}/drive/command"), ("SS", f"{ns}/drive/set")]
    keys = entities(session, args.domain, ns, args.node, deadline, wanted)
    missing = [w for w in wanted if w not in keys]
    checks.check("liveliness tokens of the twin", not missing,
                 f"{len(keys)} entities of {ns}/{args.node}; missing {missing}")
    if missing:
        return finish(checks)

    lock = threading.Lock()
    got = {k: [] for k in names if k != "ack"}
    acks = {}
    ack_times = {}
    types = {
        "clock": "rosgraph_msgs/msg/Clock",
        "accel": "sensor_msgs/msg/Imu",
        "force": "geometry_msgs/msg/WrenchStamped",
        "image": "sensor_msgs/msg/Image",
        "state": "spacegrains_msgs/msg/DriveState",
    }
    decode_errors = []

    def on_topic(which):
        def cb(sample):
            try:
                msg = ts.deserialize_cdr(sample.payload.to_bytes(), types[which])
            except Exception as e:  # noqa: BLE001 - a decode error is a failure to report
                with lock:
                    decode_errors.append(f"{which}: {e!r}")
                return
            with lock:
                if len(got[which]) < 100000:
                    got[which].append(msg)
        return cb

    # During a flood the callback only keeps the bytes (decoded afterwards): decoding 10 000
    # acks a second in the callback would take the GIL from the sending loop.
    raw_acks = None  # a list while flooding

    def on_ack(sample):
        now = time.monotonic()
        flooding = raw_acks  # read once: the main thread swaps it back to None
        if flooding is not None:
            flooding.append((sample.payload.to_bytes(), now))
            return
        try:
            a = ts.deserialize_cdr(sample.payload.to_bytes(), "spacegrains_msgs/msg/CommandAck")
        except Exception as e:  # noqa: BLE001
            with lock:
                decode_errors.append(f"ack: {e!r}")
            return
        with lock:
            acks.setdefault(a.id, []).append(a)
            ack_times.setdefault(a.id, now)

    subs = []
    everything = {"messages": 0, "bytes": 0, "first": None, "last": None}

    command_key = keys[("MS", f"{ns}/drive/command")]

    def on_any(sample):
        now = time.monotonic()
        if str(sample.key_expr) == command_key:
            return  # this client's own commands, delivered locally
        n = len(sample.payload)
        with lock:
            everything["messages"] += 1
            everything["bytes"] += n
            everything["first"] = everything["first"] or now
            everything["last"] = now

    if args.count_all:
        subs.append(session.declare_subscriber("**", on_any))
    for which in ("clock", "accel", "force", "image"):
        subs.append(session.declare_subscriber(keys[("MP", names[which])], on_topic(which)))
    subs.append(session.declare_subscriber(keys[("MP", names["ack"])], on_ack))
    subs.append(zenoh.ext.declare_advanced_subscriber(
        session, keys[("MP", names["state"])], on_topic("state"),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1)))
    service_key = keys[("SS", f"{ns}/drive/set")]
    gid = bytes(range(0x40, 0x50))
    seq = [0]

    def put_cdr(cdr):
        seq[0] += 1
        session.put(command_key, bytes(cdr), attachment=encode_attachment(seq[0], gid))

    def command(**fields):
        cls = ts.types["spacegrains_msgs/msg/DriveCommand"]
        put_cdr(ts.serialize_cdr(cls(**fields), "spacegrains_msgs/msg/DriveCommand"))

    def wait(cond, limit=None):
        end = deadline if limit is None else min(deadline, time.monotonic() + limit)
        while time.monotonic() < end:
            with lock:
                if cond():
                    return True
            time.sleep(0.002)
        with lock:
            return cond()

    # 1. telemetry
    wait(lambda: all(len(got[k]) >= 3 for k in ("clock", "accel", "force", "image")))
    with lock:
        snap = {k: list(v) for k, v in got.items()}
    check_telemetry(checks, snap["clock"], snap["accel"], snap["force"], snap["image"])

    if args.byte_flood:
        # A byte flood, then a valid command: the twin still takes it (its inbox is bounded in
        # bytes, and payloads no command has are discarded and counted before they are queued).
        junk = bytes([0, 1, 0, 0]) + bytes(1024 * args.byte_flood_kib)
        t0 = time.monotonic()
        for _ in range(args.byte_flood):
            put_cdr(junk)
        sent_s = time.monotonic() - t0
        command(id=777, piston=2, amplitude_m=0.002, frequency_hz=10.0, phase_rad=float("nan"), ramp_s=0.01)
        wait(lambda: 777 in acks, 30.0)
        with lock:
            a = acks.get(777, [None])[0]
        checks.check("a command after the byte flood is acknowledged", a is not None and a.accepted,
                     f"{args.byte_flood} x {args.byte_flood_kib} KiB in {sent_s:.1f} s; ack {a}")
        return finish(checks)

    # 2. a valid command: accepted, drive/state's targets follow.
    target_m = args.target_amplitude_m
    t_sent = time.monotonic()
    command(id=101, piston=2, amplitude_m=target_m, frequency_hz=10.0, phase_rad=float("nan"), ramp_s=0.01)
    wait(lambda: 101 in acks)
    with lock:
        a = acks.get(101, [None])[0]
        dt_ms = (ack_times.get(101, t_sent) - t_sent) * 1e3
    checks.check("valid command acknowledged", a is not None and a.accepted and a.reason == "",
                 f"ack {a} after {dt_ms:.1f} ms")
    wait(lambda: any(s.last_command_id == 101 for s in got["state"]))
    with lock:
        s = [x for x in got["state"] if x.last_command_id == 101]
    check_drive_follows(checks, s[-1] if s else None, target_m)

    # 3. bad commands
    bad = BAD_COMMANDS
    for c in bad.values():
        command(**c)
    # A malformed payload: a CDR header and two bytes, no whole DriveCommand.
    put_cdr(b"\x00\x01\x00\x00\x07\x02")
    wait(lambda: all(i in acks for i in bad) and malformed_acks(acks))
    with lock:
        check_rejections(checks, bad, acks)

    # 4. SetDrive over a query
    service = None
    if not args.no_service:
        req_type = "spacegrains_msgs/msg/SetDrive_Request"
        cls = ts.types[req_type]
        client_gid = bytes(range(0x60, 0x70))
        replies = {}
        for sq, req in ((1, cls(id=201, piston=0, amplitude_m=target_m, frequency_hz=10.0,
                                phase_rad=float("nan"), ramp_s=0.01)),
                        (2, cls(id=202, piston=1, amplitude_m=0.5, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0))):
            for reply in session.get(service_key, payload=bytes(ts.serialize_cdr(req, req_type)),
                                     attachment=encode_attachment(sq, client_gid), timeout=10.0):
                if reply.ok is None:
                    replies.setdefault(sq, []).append(("error", reply.err.payload.to_bytes()))
                    continue
                att = decode_attachment(reply.ok.attachment and reply.ok.attachment.to_bytes())
                echo = att is not None and "invalid" not in att and att["sequence_number"] == sq \
                    and att["gid"] == client_gid.hex()
                r = ts.deserialize_cdr(reply.ok.payload.to_bytes(), "spacegrains_msgs/msg/SetDrive_Response")
                replies.setdefault(sq, []).append((r, echo))
        r1, r2 = replies.get(1, []), replies.get(2, [])
        ok1 = len(r1) == 1 and r1[0][1] and r1[0][0].id == 201 and r1[0][0].accepted
        ok2 = len(r2) == 1 and r2[0][1] and r2[0][0].id == 202 and not r2[0][0].accepted \
            and "amplitude" in r2[0][0].reason
        checks.check("service accepts a valid request (reply echoes sequence and GID)", ok1, f"{r1}")
        checks.check("service rejects an invalid request with the reason", ok2, f"{r2}")
        wait(lambda: 201 in acks and 202 in acks, limit=10)
        checks.check("service requests are acknowledged on drive/ack too", 201 in acks and 202 in acks,
                     f"acks for {sorted(i for i in acks if i >= 200)}")
        service = {"replies": {k: len(v) for k, v in replies.items()}}

    # 5. latency: one command at a time
    latencies_ms = []
    for k in range(args.latency_commands):
        cid = 1000 + k
        t0 = time.monotonic()
        # The setting in force again, taking effect at once (a step of the drive would be a jump
        # of the pistons; a ramp would queue behind the previous one).
        command(id=cid, piston=2, amplitude_m=target_m, frequency_hz=10.0, phase_rad=float("nan"), ramp_s=0.0)
        if wait(lambda: cid in acks, limit=10):
            with lock:
                latencies_ms.append((ack_times[cid] - t0) * 1e3)
    if args.latency_commands:
        check_latencies(checks, latencies_ms, args.latency_commands)

    # 6. flood: R commands per second for S seconds, every tenth one bad (five kinds in turn).
    # Every command is serialised beforehand by rosbags, so that the paced loop only puts bytes
    # (a put is a few us; serialising in the loop would cap the rate well below 10 000/s).
    flood = None
    if args.flood_s > 0:
        n = int(args.flood_s * args.flood_rate)
        cls = ts.types["spacegrains_msgs/msg/DriveCommand"]
        commands, expect, kind = flood_plan(n, target_m)
        wire = [bytes(ts.serialize_cdr(cls(**fields), "spacegrains_msgs/msg/DriveCommand")) for fields in commands]
        raw_acks = []
        t0, send_s, max_behind = send_paced(n, args.flood_rate, lambda k: put_cdr(wire[k]))
        wait_for_acks(raw_acks, n, args.flood_s)
        taken, raw_acks = raw_acks, None
        for data, t in taken:
            a = ts.deserialize_cdr(data, "spacegrains_msgs/msg/CommandAck")
            with lock:
                acks.setdefault(a.id, []).append(a)
                ack_times.setdefault(a.id, t)
        with lock:
            flood = flood_summary(n, t0, send_s, max_behind, expect, kind, acks, ack_times)
        check_flood(checks, flood)

    counted = None
    if args.count_all:
        while time.monotonic() < deadline:
            with lock:
                if everything["last"] is not None and time.monotonic() - everything["last"] > 2.0:
                    break
            time.sleep(0.1)
        with lock:
            span = (everything["last"] or 0) - (everything["first"] or 0)
            counted = {"messages": everything["messages"], "bytes": everything["bytes"], "span_s": round(span, 3)}
    with lock:
        checks.check("every message decoded", not decode_errors, f"{decode_errors[:3]}")
        received = {k: len(v) for k, v in got.items()}
        n_acks = sum(len(v) for v in acks.values())
    for sub in subs:
        sub.undeclare()
    session.close()
    return finish(checks, received=received, acks=n_acks, commands_sent=seq[0], service=service, flood=flood,
                  latency_ms=latencies_ms, count_all=counted)


if __name__ == "__main__":
    sys.exit(main())
