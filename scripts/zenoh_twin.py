#!/usr/bin/env python3
"""End-to-end Zenoh check of the running twin (`sim_node run P.toml --zenoh CONFIG`) with an
independent client: PyPI `eclipse-zenoh` for the session and `rosbags` for CDR, acting as a
ROS 2 node on rmw_zenoh would. Nothing of the twin's code is used: the data keys are found the
way rmw_zenoh finds them, from the twin's liveliness tokens (`@ros2_lv/<domain>/**`), and the
spacegrains_msgs types are read from their .msg files (msgs/msg_defs/spacegrains_msgs/).

Run it inside the loopback-only namespace (scripts/netns.sh) while the twin runs. It:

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
   until the twin has been quiet for 2 s (throughput as the client receives it).

Prints one JSON summary line on stdout; exit code 0 when every check held, 1 otherwise.
"""

import argparse
import json
import math
import os
import struct
import sys
import threading
import time

import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSG_DIR = os.path.join(ROOT, "msgs", "msg_defs", "spacegrains_msgs")


def log(*args):
    print(*args, file=sys.stderr, flush=True)


def attachment(seq, gid):
    """rmw_zenoh attachment: i64 LE sequence number, i64 LE source time, u8 16, 16-byte GID."""
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


def typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in sorted(os.listdir(os.path.join(MSG_DIR, "msg"))):
        if name.endswith(".msg"):
            text = open(os.path.join(MSG_DIR, "msg", name)).read()
            types.update(get_types_from_msg(text, f"spacegrains_msgs/msg/{name[:-4]}"))
    req, resp = open(os.path.join(MSG_DIR, "srv", "SetDrive.srv")).read().split("\n---\n")
    # rosbags files service request/response types under msg.
    types.update(get_types_from_msg(req, "spacegrains_msgs/msg/SetDrive_Request"))
    types.update(get_types_from_msg(resp, "spacegrains_msgs/msg/SetDrive_Response"))
    ts.register(types)
    return ts


class Checks:
    def __init__(self):
        self.results = []

    def check(self, name, ok, detail):
        self.results.append({"check": name, "ok": bool(ok), "detail": detail})
        log(f"[{'pass' if ok else 'FAIL'}] {name}: {detail}")
        return ok


def open_client(endpoint, deadline):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    while True:
        try:
            return zenoh.open(conf)
        except Exception as e:  # noqa: BLE001 - the twin may not listen yet
            if time.monotonic() > deadline:
                raise
            log(f"connecting to {endpoint}: {e}; retrying")
            time.sleep(0.2)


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
    ap.add_argument("--flood-s", type=float, default=0.0)
    ap.add_argument("--flood-rate", type=float, default=10000.0)
    ap.add_argument("--count-all", action="store_true",
                    help="count every message on '**' (and its bytes) until the twin is quiet for 2 s")
    args = ap.parse_args()
    ns = args.namespace.rstrip("/")
    checks = Checks()
    deadline = time.monotonic() + args.timeout_s
    ts = typestore()

    session = open_client(args.endpoint, deadline)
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
        print(json.dumps({"ok": False, "checks": checks.results}))
        return 1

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
        session.put(command_key, bytes(cdr), attachment=attachment(seq[0], gid))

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
    clocks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in snap["clock"]]
    checks.check("clock received", len(clocks) >= 3 and all(b > a for a, b in zip(clocks, clocks[1:])),
                 f"{len(clocks)} samples, {clocks[:1]}..{clocks[-1:]} s, strictly increasing")
    acc = snap["accel"]
    checks.check("accelerometer decoded",
                 len(acc) >= 3 and all(a.header.frame_id == "piston_bottom" and a.orientation_covariance[0] == -1.0
                                       and math.isfinite(a.linear_acceleration.z) for a in acc),
                 f"{len(acc)} Imu, a_z = {acc[-1].linear_acceleration.z if acc else None} m/s^2")
    frc = snap["force"]
    checks.check("wall force decoded", len(frc) >= 3 and all(math.isfinite(f.wrench.force.z) for f in frc),
                 f"{len(frc)} WrenchStamped, last F_z = {frc[-1].wrench.force.z if frc else None} N")
    img = snap["image"]
    checks.check("camera image decoded",
                 len(img) >= 1 and all(i.encoding == "mono8" and len(i.data) == i.step * i.height and i.step == i.width
                                       for i in img),
                 f"{len(img)} Image, {img[0].width}x{img[0].height} mono8" if img else "none")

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
    f = s[-1] if s else None
    checks.check("drive state follows",
                 f is not None and abs(f.bottom_target_amplitude_m - target_m) < 1e-12
                 and abs(f.top_target_amplitude_m - target_m) < 1e-12,
                 f"target amplitudes {f.bottom_target_amplitude_m if f else None} / "
                 f"{f.top_target_amplitude_m if f else None} m (sent {target_m} m)")

    # 3. bad commands
    bad = {
        102: dict(id=102, piston=2, amplitude_m=float("nan"), frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
        103: dict(id=103, piston=2, amplitude_m=1.0, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
        104: dict(id=104, piston=9, amplitude_m=0.001, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
        105: dict(id=105, piston=2, amplitude_m=0.001, frequency_hz=float("inf"), phase_rad=0.0, ramp_s=0.0),
    }
    for c in bad.values():
        command(**c)
    # A malformed payload: a CDR header and two bytes, no whole DriveCommand.
    put_cdr(b"\x00\x01\x00\x00\x07\x02")
    # Its ack has id 0 (no readable id).
    malformed = lambda: [a for a in acks.get(0, []) if not a.accepted and "malformed" in a.reason]  # noqa: E731
    wait(lambda: all(i in acks for i in bad) and malformed())
    with lock:
        for i, c in bad.items():
            a = acks.get(i, [None])[0]
            checks.check(f"bad command {i} rejected", a is not None and not a.accepted and len(a.reason) > 0,
                         f"{c} -> {a.reason if a else 'no ack'}")
        m = malformed()
    checks.check("malformed payload rejected", len(m) == 1, m[0].reason if m else f"no such ack in {acks.get(0)}")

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
                                     attachment=struct.pack("<qqB", sq, time.time_ns(), 16) + client_gid,
                                     timeout=10.0):
                if reply.ok is None:
                    replies.setdefault(sq, []).append(("error", reply.err.payload.to_bytes()))
                    continue
                att = reply.ok.attachment and reply.ok.attachment.to_bytes()
                echo = att is not None and len(att) == 33 and struct.unpack_from("<q", att)[0] == sq \
                    and att[17:] == client_gid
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
        lat = sorted(latencies_ms)
        med = lat[len(lat) // 2] if lat else None
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None
        checks.check("latency commands acknowledged", len(lat) == args.latency_commands,
                     f"{len(lat)} of {args.latency_commands}; median {med} ms, p99 {p99} ms")

    # 6. flood: R commands per second for S seconds, every tenth one bad (five kinds in turn).
    # Every command is serialised beforehand by rosbags, so that the paced loop only puts bytes
    # (a put is a few us; serialising in the loop would cap the rate well below 10 000/s).
    flood = None
    if args.flood_s > 0:
        first = 100000
        n = int(args.flood_s * args.flood_rate)
        cls = ts.types["spacegrains_msgs/msg/DriveCommand"]
        bad_kinds = (  # (what is wrong, the field the reason must name, the fields)
            ("amplitude beyond the envelope", "amplitude_m",
             dict(piston=2, amplitude_m=1.0, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0)),
            ("NaN amplitude", "amplitude_m",
             dict(piston=2, amplitude_m=float("nan"), frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0)),
            ("unknown piston", "piston",
             dict(piston=9, amplitude_m=target_m, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0)),
            ("infinite frequency", "frequency_hz",
             dict(piston=2, amplitude_m=target_m, frequency_hz=float("inf"), phase_rad=0.0, ramp_s=0.0)),
            ("negative ramp", "ramp_s",
             dict(piston=2, amplitude_m=target_m, frequency_hz=10.0, phase_rad=0.0, ramp_s=-1.0)),
        )
        expect, kind, wire = {}, {}, []
        for k in range(n):
            cid = first + k
            if k % 10 == 9:
                what, field, fields = bad_kinds[(k // 10) % len(bad_kinds)]
                expect[cid], kind[cid] = field, what
            else:
                fields = dict(piston=2, amplitude_m=target_m, frequency_hz=10.0, phase_rad=float("nan"),
                              ramp_s=0.0)
                expect[cid] = None
            wire.append(bytes(ts.serialize_cdr(cls(id=cid, **fields), "spacegrains_msgs/msg/DriveCommand")))
        raw_acks = []
        t0 = time.monotonic()
        k = 0
        max_behind = 0
        while k < n:
            due = min(n, int((time.monotonic() - t0) * args.flood_rate) + 1)
            max_behind = max(max_behind, due - k)
            while k < due:
                put_cdr(wire[k])
                k += 1
            pause = min(t0 + (k + 1) / args.flood_rate - time.monotonic(), 0.001)
            if pause > 0:
                time.sleep(pause)
        send_s = time.monotonic() - t0
        limit = time.monotonic() + max(30.0, args.flood_s * 3)
        while time.monotonic() < limit:
            if len(raw_acks) >= n and time.monotonic() - raw_acks[-1][1] > 0.5:
                break
            time.sleep(0.01)
        taken, raw_acks = raw_acks, None
        for data, t in taken:
            a = ts.deserialize_cdr(data, "spacegrains_msgs/msg/CommandAck")
            with lock:
                acks.setdefault(a.id, []).append(a)
                ack_times.setdefault(a.id, t)
        with lock:
            answered = [i for i in expect if i in acks]
            wrong = [i for i in answered if acks[i][0].accepted != (expect[i] is None)]
            no_reason = [i for i in answered if not acks[i][0].accepted and not acks[i][0].reason]
            wrong_reason = [i for i in answered if expect[i] is not None and not acks[i][0].accepted
                            and expect[i] not in acks[i][0].reason]
            duplicated = [i for i in answered if len(acks[i]) > 1]
            last_ack_s = max((ack_times[i] for i in answered), default=t0) - t0
            examples = {}
            for i, what in kind.items():
                if i in acks and what not in examples:
                    examples[what] = acks[i][0].reason
        flood = {"sent": n, "send_s": round(send_s, 3), "rate_hz": round(n / send_s, 1),
                 "max_behind": max_behind, "answered": len(answered),
                 "invalid": sum(1 for v in expect.values() if v is not None),
                 "accepted": sum(1 for i in answered if acks[i][0].accepted),
                 "wrong_verdict": len(wrong), "rejected_without_reason": len(no_reason),
                 "wrong_reason": len(wrong_reason), "duplicated": len(duplicated),
                 "last_ack_after_s": round(last_ack_s, 3), "reasons": examples,
                 "missing_first": sorted(i for i in expect if i not in acks)[:10]}
        checks.check("flood: every command answered, each bad one rejected with a reason",
                     len(answered) == n and not wrong and not no_reason and not wrong_reason,
                     json.dumps(flood))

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
    summary = {
        "ok": all(r["ok"] for r in checks.results),
        "checks": checks.results,
        "received": received,
        "acks": n_acks,
        "commands_sent": seq[0],
        "service": service,
        "flood": flood,
        "latency_ms": latencies_ms,
        "count_all": counted,
    }
    print(json.dumps(summary, default=str))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
