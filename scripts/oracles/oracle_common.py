"""What the independent Python oracles of the Rust tests (scripts/oracles/*.py) have in common:
the repository root, logging, the list of checks and its one-line JSON summary, ROS time
stamps, the spacegrains_msgs types for rosbags, the rmw_zenoh attachment and Zenoh sessions,
and the command checks of a client of the running twin (bad commands, latency, the flood's
plan, pacing and verdicts).

Nothing here comes from the twin's code: the oracles stay independent of what they check. Only
the standard library is imported here; rosbags and zenoh are imported by the functions that use
them, so that an oracle needs only the packages it uses. The oracles import this module as
`oracle_common` (Python puts a script's own folder first on sys.path).
"""

import json
import math
import os
import struct
import sys
import time

# scripts/oracles/ -> scripts/ -> the repository root.
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The spacegrains_msgs definitions (.msg/.srv files), read as a ROS 2 node's build would.
MSG_DIR = os.path.join(ROOT, "msgs", "msg_defs", "spacegrains_msgs")


def log(*args):
    """Prints to stderr at once (stdout carries the oracle's result)."""
    print(*args, file=sys.stderr, flush=True)


# ---- checks and the summary line ---------------------------------------------------------------


class Checks:
    """The oracle's checks, each logged as it is made: `[pass] name: detail` or `[FAIL] ...`."""

    def __init__(self):
        self.results = []

    def check(self, name, ok, detail):
        self.results.append({"check": name, "ok": bool(ok), "detail": detail})
        log(f"[{'pass' if ok else 'FAIL'}] {name}: {detail}")
        return ok

    @property
    def ok(self):
        return all(r["ok"] for r in self.results)


def finish(checks, **fields):
    """Prints the one JSON summary line on stdout ({"ok", "checks", **fields}, what the Rust tests
    parse) and returns the exit code: 0 when every check held, 1 otherwise."""
    summary = {"ok": checks.ok, "checks": checks.results, **fields}
    print(json.dumps(summary, default=str))
    return 0 if summary["ok"] else 1


# ---- ROS time ------------------------------------------------------------------------------------


def time_s(t):
    """builtin_interfaces/Time in seconds."""
    return t.sec + t.nanosec * 1e-9


def time_ns(t):
    """builtin_interfaces/Time in nanoseconds."""
    return t.sec * 1_000_000_000 + t.nanosec


# ---- rosbags -------------------------------------------------------------------------------------


def rosbags_name(ros_type):
    """The name rosbags gives a type: it files service request/response types under msg."""
    return ros_type.replace("/srv/", "/msg/")


def typestore_of(definitions):
    """A rosbags Jazzy typestore with `definitions` ({ROS type name: .msg text}) registered."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in definitions.items():
        types.update(get_types_from_msg(text, rosbags_name(name)))
    store.register(types)
    return store


def spacegrains_definitions():
    """{type name: definition} of every spacegrains_msgs message and service request/response,
    from the .msg and .srv files of msgs/msg_defs/spacegrains_msgs/."""
    defs = {}
    for name in sorted(os.listdir(os.path.join(MSG_DIR, "msg"))):
        if name.endswith(".msg"):
            with open(os.path.join(MSG_DIR, "msg", name)) as f:
                defs[f"spacegrains_msgs/msg/{name[:-4]}"] = f.read()
    for name in sorted(os.listdir(os.path.join(MSG_DIR, "srv"))):
        if name.endswith(".srv"):
            with open(os.path.join(MSG_DIR, "srv", name)) as f:
                request, response = f.read().split("\n---\n")
            defs[f"spacegrains_msgs/srv/{name[:-4]}_Request"] = request
            defs[f"spacegrains_msgs/srv/{name[:-4]}_Response"] = response
    return defs


def spacegrains_typestore():
    """A rosbags Jazzy typestore that also knows spacegrains_msgs (services under msg)."""
    return typestore_of(spacegrains_definitions())


# ---- Zenoh ---------------------------------------------------------------------------------------


def encode_attachment(seq, gid, ts_ns=None):
    """rmw_zenoh attachment: i64 LE sequence number, i64 LE source time (now if not given), u8 16,
    16-byte GID."""
    assert len(gid) == 16
    return struct.pack("<qqB", seq, time.time_ns() if ts_ns is None else ts_ns, 16) + gid


def decode_attachment(raw):
    """An rmw_zenoh attachment as {"sequence_number", "source_timestamp_ns", "gid" (hex)}; None
    when there is none, {"invalid": hex} when it is not 33 bytes in that layout."""
    if raw is None:
        return None
    raw = bytes(raw)
    if len(raw) != 33 or raw[16] != 16:
        return {"invalid": raw.hex()}
    seq, ts = struct.unpack_from("<qq", raw, 0)
    return {"sequence_number": seq, "source_timestamp_ns": ts, "gid": raw[17:].hex()}


def zenoh_config(mode, connect=(), listen=None):
    """A Zenoh session config: `mode`, these endpoints, multicast scouting off."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def zenoh_client(endpoint, deadline=None):
    """A client session connected to `endpoint`; with a `deadline` (time.monotonic()), retried
    until then while nobody listens there yet."""
    import zenoh

    conf = zenoh_config("client", connect=[endpoint])
    while True:
        try:
            return zenoh.open(conf)
        except Exception as e:  # noqa: BLE001 - the twin may not listen yet
            if deadline is None or time.monotonic() > deadline:
                raise
            log(f"connecting to {endpoint}: {e}; retrying")
            time.sleep(0.2)


# ---- a client of the running twin: telemetry and command checks ------------------------------


def check_telemetry(checks, clock, accel, force, image):
    """The telemetry checks: /clock strictly increasing, the bottom piston's Imu, the bottom
    wall's WrenchStamped and camera a's mono8 Image decoded with sane values."""
    clocks = [time_s(c.clock) for c in clock]
    checks.check("clock received", len(clocks) >= 3 and all(b > a for a, b in zip(clocks, clocks[1:])),
                 f"{len(clocks)} samples, {clocks[:1]}..{clocks[-1:]} s, strictly increasing")
    checks.check("accelerometer decoded",
                 len(accel) >= 3 and all(a.header.frame_id == "piston_bottom" and a.orientation_covariance[0] == -1.0
                                         and math.isfinite(a.linear_acceleration.z) for a in accel),
                 f"{len(accel)} Imu, frame {accel[0].header.frame_id if accel else None}, "
                 f"a_z = {accel[-1].linear_acceleration.z if accel else None} m/s^2")
    checks.check("wall force decoded", len(force) >= 3 and all(math.isfinite(f.wrench.force.z) for f in force),
                 f"{len(force)} WrenchStamped, last F_z = {force[-1].wrench.force.z if force else None} N")
    checks.check("camera image decoded",
                 len(image) >= 1 and all(i.encoding == "mono8" and len(i.data) == i.step * i.height
                                         and i.step == i.width for i in image),
                 f"{len(image)} Image, {image[0].width}x{image[0].height} mono8" if image else "none")


def check_drive_follows(checks, state, target_m):
    """drive/state after the valid command (None if none came): both target amplitudes set."""
    checks.check("drive state follows",
                 state is not None and abs(state.bottom_target_amplitude_m - target_m) < 1e-12
                 and abs(state.top_target_amplitude_m - target_m) < 1e-12,
                 f"target amplitudes {state.bottom_target_amplitude_m if state else None} / "
                 f"{state.top_target_amplitude_m if state else None} m (sent {target_m} m)")


# The bad commands sent one by one (id -> DriveCommand fields): NaN amplitude, amplitude beyond
# the envelope, unknown piston, infinite frequency. Each must be rejected with a reason.
BAD_COMMANDS = {
    102: dict(id=102, piston=2, amplitude_m=float("nan"), frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
    103: dict(id=103, piston=2, amplitude_m=1.0, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
    104: dict(id=104, piston=9, amplitude_m=0.001, frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0),
    105: dict(id=105, piston=2, amplitude_m=0.001, frequency_hz=float("inf"), phase_rad=0.0, ramp_s=0.0),
}


def malformed_acks(acks):
    """The rejections of the malformed payload: it has no readable id, so its ack has id 0 (as may
    the protocol's own first command, which is accepted)."""
    return [a for a in acks.get(0, []) if not a.accepted and "malformed" in a.reason]


def check_rejections(checks, sent, acks):
    """Each of the bad commands `sent` (id -> what was sent) and the malformed payload rejected
    with a reason."""
    for i, c in sent.items():
        a = acks.get(i, [None])[0]
        checks.check(f"bad command {i} rejected", a is not None and not a.accepted and len(a.reason) > 0,
                     f"{c} -> {a.reason if a else 'no ack'}")
    m = malformed_acks(acks)
    checks.check("malformed payload rejected", len(m) == 1, m[0].reason if m else f"no such ack in {acks.get(0)}")


def check_latencies(checks, latencies_ms, wanted):
    """The one-at-a-time commands: all `wanted` acknowledged; median and p99 command -> ack."""
    lat = sorted(latencies_ms)
    med = lat[len(lat) // 2] if lat else None
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None
    checks.check("latency commands acknowledged", len(lat) == wanted,
                 f"{len(lat)} of {wanted}; median {med} ms, p99 {p99} ms")


# ---- the command flood ---------------------------------------------------------------------------

FLOOD_FIRST_ID = 100000


def flood_bad_kinds(target_m):
    """The bad commands of the flood, in turn: (what is wrong, the field the reason must name, the
    DriveCommand fields but the id)."""
    return (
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


def flood_plan(n, target_m, first=FLOOD_FIRST_ID):
    """The flood's n commands (DriveCommand fields, ids from `first`), with `expect` (id -> None
    for a valid command, else the field its rejection must name) and `kind` (id of a bad command
    -> what is wrong with it). Every tenth command is bad, the kinds in turn; the others set the
    drive in force again, taking effect at once (no step, no queued ramp)."""
    bad = flood_bad_kinds(target_m)
    commands, expect, kind = [], {}, {}
    for k in range(n):
        cid = first + k
        if k % 10 == 9:
            what, field, fields = bad[(k // 10) % len(bad)]
            expect[cid], kind[cid] = field, what
        else:
            fields = dict(piston=2, amplitude_m=target_m, frequency_hz=10.0, phase_rad=float("nan"), ramp_s=0.0)
            expect[cid] = None
        commands.append(dict(id=cid, **fields))
    return commands, expect, kind


def send_paced(n, rate_hz, send, between=None):
    """Calls send(k) for k = 0 .. n-1 at rate_hz from now: everything due, then between() (if
    given), then a sleep of at most 1 ms towards the next. Returns (t0, send_s, max_behind)."""
    t0 = time.monotonic()
    k = 0
    max_behind = 0
    while k < n:
        due = min(n, int((time.monotonic() - t0) * rate_hz) + 1)
        max_behind = max(max_behind, due - k)
        while k < due:
            send(k)
            k += 1
        if between is not None:
            between()
        pause = min(t0 + (k + 1) / rate_hz - time.monotonic(), 0.001)
        if pause > 0:
            time.sleep(pause)
    return t0, time.monotonic() - t0, max_behind


def wait_for_acks(raw_acks, n, flood_s, poll=None):
    """Waits until `raw_acks` ([(bytes, monotonic time)], filled by poll() or a callback) holds n
    acks and 0.5 s more brought none, or max(30 s, 3 flood_s) passed."""
    limit = time.monotonic() + max(30.0, flood_s * 3)
    while time.monotonic() < limit:
        if poll is not None:
            poll()
        if len(raw_acks) >= n and time.monotonic() - raw_acks[-1][1] > 0.5:
            break
        time.sleep(0.01)


def flood_summary(n, t0, send_s, max_behind, expect, kind, acks, ack_times, **extra):
    """The flood's figures and verdicts: every command answered once, valid ones accepted, bad ones
    rejected with a reason naming the faulty field (`acks`: id -> [CommandAck], `ack_times`: id ->
    arrival)."""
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
    return {"sent": n, "send_s": round(send_s, 3), "rate_hz": round(n / send_s, 1),
            "max_behind": max_behind, **extra,
            "answered": len(answered), "invalid": sum(1 for v in expect.values() if v is not None),
            "accepted": sum(1 for i in answered if acks[i][0].accepted),
            "wrong_verdict": len(wrong), "rejected_without_reason": len(no_reason),
            "wrong_reason": len(wrong_reason), "duplicated": len(duplicated),
            "last_ack_after_s": round(last_ack_s, 3), "reasons": examples,
            "missing_first": sorted(i for i in expect if i not in acks)[:10]}


def check_flood(checks, flood):
    checks.check("flood: every command answered, each bad one rejected with a reason",
                 flood["answered"] == flood["sent"] and not flood["wrong_verdict"]
                 and not flood["rejected_without_reason"] and not flood["wrong_reason"],
                 json.dumps(flood))
