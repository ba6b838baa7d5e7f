#!/usr/bin/env python3
"""Independent check of the twin's Zenoh transport (rmw_zenoh convention), with the PyPI
`eclipse-zenoh` client and `rosbags`' CDR (de)serializer: nothing here shares code with the Rust
side.

Run by bridge/tests/zenoh_interop.rs inside a private network namespace (loopback only):

    zenoh_interop.py SPEC.json

SPEC.json (written by the Rust test) gives the endpoint to connect to, the domain, the data keys
and types of the topics to expect with the values to find in them, the command and service keys,
the DriveCommand / SetDrive request to send and the response to expect, and the message
definitions of spacegrains_msgs (registered with rosbags). The script

1. opens a client session on the endpoint (multicast scouting off);
2. subscribes to `**` and to each expected key; prints `READY`;
3. for each expected topic, waits for messages (and, as a late joiner, for the one message the
   twin published on its latched topic before the script started, from the publication cache), decodes them with rosbags and checks the given
   field values and the 33-byte rmw_zenoh attachment (sequence number, source time, GID);
4. reads the liveliness tokens under `@ros2_lv/<domain>/**`;
5. puts a DriveCommand (CDR, with attachment) on the command key, then sends a SetDrive query
   (CDR request, attachment) and decodes the reply;
6. prints one line `RESULT <json>` and exits 0 if every check passed, 1 otherwise.

    zenoh_interop.py --stalled-subscriber ENDPOINT KEY

is the back-pressure test's slow consumer (bridge/tests/zenoh_backpressure.rs): it subscribes
to KEY with a callback that never returns (so it never reads anything after the first sample),
prints `READY`, and sleeps until killed.
"""

import json
import sys
import threading
import time

import zenoh.ext

from oracle_common import decode_attachment, encode_attachment, rosbags_name, time_ns, typestore_of, zenoh_client


def get_field(msg, path):
    value = msg
    for part in path.split("."):
        value = getattr(value, part)
    return value


def stalled_subscriber(endpoint, key):
    session = zenoh_client(endpoint)
    never = threading.Event()
    first = threading.Event()

    def stall(_sample):
        first.set()
        never.wait()  # blocks Zenoh's receiving thread: nothing more is read from the socket

    sub = session.declare_subscriber(key, stall)
    print("READY", flush=True)
    first.wait(60)
    print("STALLED", flush=True)
    time.sleep(3600)
    del sub


def main():
    if len(sys.argv) == 4 and sys.argv[1] == "--stalled-subscriber":
        stalled_subscriber(sys.argv[2], sys.argv[3])
        return 0
    spec = json.load(open(sys.argv[1]))
    failures = []
    result = {"topics": {}, "failures": failures}

    typestore = typestore_of(spec["definitions"])

    session = zenoh_client(spec["endpoint"])

    lock = threading.Lock()
    everything = {}  # key -> count, from the `**` subscriber
    specific = {t["key"]: [] for t in spec["topics"]}  # key -> [(payload, attachment)]

    def on_any(sample):
        with lock:
            k = str(sample.key_expr)
            everything[k] = everything.get(k, 0) + 1

    def on_specific(sample):
        with lock:
            k = str(sample.key_expr)
            if k in specific and len(specific[k]) < 50:
                specific[k].append((sample.payload.to_bytes(), sample.attachment and sample.attachment.to_bytes()))

    subs = [session.declare_subscriber("**", on_any)]
    for key in specific:
        subs.append(session.declare_subscriber(key, on_specific))

    # A late joiner on the latched topic, as rmw_zenoh's TRANSIENT_LOCAL subscription is: an
    # advanced subscriber that detects late publishers and queries their cache. The twin
    # published its one message before this script started.
    latched = spec.get("latched")
    latched_samples = []
    if latched:
        def on_latched(sample):
            with lock:
                latched_samples.append((sample.payload.to_bytes(), sample.attachment and sample.attachment.to_bytes()))

        subs.append(
            zenoh.ext.declare_advanced_subscriber(
                session,
                latched["key"],
                on_latched,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
            )
        )
    time.sleep(0.5)
    print("READY", flush=True)

    # 3. Expected topics.
    deadline = time.time() + spec.get("timeout_s", 20)
    while time.time() < deadline:
        with lock:
            if all(len(v) >= 3 for v in specific.values()) and (not latched or latched_samples):
                break
        time.sleep(0.05)
    with lock:
        received = {k: list(v) for k, v in specific.items()}
        seen_any = dict(everything)
    for topic in spec["topics"]:
        key, ros_type = topic["key"], topic["ros_type"]
        samples = received[key]
        report = {"count": len(samples), "seen_on_star_star": seen_any.get(key, 0)}
        result["topics"][topic["name"]] = report
        if len(samples) < 3:
            failures.append(f"{topic['name']}: {len(samples)} messages on {key} (expected >= 3)")
            continue
        if seen_any.get(key, 0) == 0:
            failures.append(f"{topic['name']}: the '**' subscriber saw nothing on {key}")
        atts = [decode_attachment(a) for _, a in samples]
        report["attachments"] = atts[:3]
        if any(a is None or "invalid" in a for a in atts):
            failures.append(f"{topic['name']}: missing or malformed attachment: {atts[:3]}")
        else:
            seqs = [a["sequence_number"] for a in atts]
            if any(b != a + 1 for a, b in zip(seqs, seqs[1:])):
                failures.append(f"{topic['name']}: sequence numbers not consecutive: {seqs}")
            if len({a["gid"] for a in atts}) != 1 or atts[0]["gid"] == "00" * 16:
                failures.append(f"{topic['name']}: GID not constant or zero: {atts[:3]}")
            stamps = [a["source_timestamp_ns"] for a in atts]
            if any(s not in topic["stamps_ns"] for s in stamps):
                failures.append(f"{topic['name']}: source times {stamps} not among those published")
        payload = samples[0][0]
        if payload[:4] != b"\x00\x01\x00\x00":
            failures.append(f"{topic['name']}: CDR header {payload[:4].hex()} (expected 00010000)")
        try:
            msg = typestore.deserialize_cdr(payload, ros_type)
        except Exception as e:  # noqa: BLE001 - any decode error is a failure to report
            failures.append(f"{topic['name']}: rosbags cannot decode {ros_type}: {e!r}")
            continue
        checked = {}
        for path, want in topic["fields"].items():
            got = get_field(msg, path)
            if hasattr(got, "tolist"):
                got = got.tolist()
            checked[path] = got if not isinstance(got, list) or len(got) < 16 else f"[{len(got)} items]"
            if isinstance(want, float):
                ok = isinstance(got, float) and abs(got - want) <= 1e-12 * max(1.0, abs(want))
            else:
                ok = got == want
            if not ok:
                failures.append(f"{topic['name']}: {path} = {got!r}, expected {want!r}")
        report["fields"] = checked
        # The message's own time (Clock.clock, Header.stamp) is the attachment's source time.
        if topic.get("stamp_field") and atts[0] and "invalid" not in atts[0]:
            t_ns = time_ns(get_field(msg, topic["stamp_field"]))
            checked[topic["stamp_field"]] = t_ns
            if t_ns != atts[0]["source_timestamp_ns"]:
                failures.append(f"{topic['name']}: {topic['stamp_field']} = {t_ns} ns, attachment says {atts[0]}")

    if latched:
        with lock:
            got = list(latched_samples)
        result["latched"] = {"count": len(got)}
        if len(got) != 1:
            failures.append(f"{latched['name']}: late joiner got {len(got)} messages from the cache (expected 1)")
        else:
            payload, att = got[0]
            a = decode_attachment(att)
            result["latched"]["attachment"] = a
            if a is None or "invalid" in a or a["sequence_number"] != 1 or a["source_timestamp_ns"] != latched["stamp_ns"]:
                failures.append(f"{latched['name']}: cached message attachment {a}")
            msg = typestore.deserialize_cdr(payload, latched["ros_type"])
            for path, want in latched["fields"].items():
                if get_field(msg, path) != want:
                    failures.append(f"{latched['name']}: {path} = {get_field(msg, path)!r}, expected {want!r}")

    # 4. Liveliness tokens.
    tokens = []
    for reply in session.liveliness().get(f"@ros2_lv/{spec['domain_id']}/**", timeout=5.0):
        if reply.ok is not None:
            tokens.append(str(reply.ok.key_expr))
    result["tokens"] = sorted(tokens)
    for want in spec["tokens"]:
        if want not in tokens:
            failures.append(f"liveliness token missing: {want}")

    # 5a. DriveCommand on the command topic.
    command = spec["command"]
    cls = typestore.types["spacegrains_msgs/msg/DriveCommand"]
    cdr = typestore.serialize_cdr(cls(**command["fields"]), "spacegrains_msgs/msg/DriveCommand")
    gid = bytes(range(0x40, 0x50))
    for seq in range(1, 4):  # a few times: the twin's subscription may still be propagating
        session.put(command["key"], bytes(cdr), attachment=encode_attachment(seq, gid))
        time.sleep(0.2)

    # 5b. SetDrive query.
    service = spec["service"]
    req_type = rosbags_name("spacegrains_msgs/srv/SetDrive_Request")
    req = typestore.serialize_cdr(typestore.types[req_type](**service["request"]), req_type)
    client_gid = bytes(range(0x60, 0x70))
    seq = 41
    replies = []
    for reply in session.get(
        service["key"],
        payload=bytes(req),
        attachment=encode_attachment(seq, client_gid),
        timeout=service.get("timeout_s", 10.0),
    ):
        if reply.ok is None:
            failures.append(f"SetDrive: error reply {reply.err.payload.to_bytes()!r}")
            continue
        replies.append((reply.ok.payload.to_bytes(), reply.ok.attachment and reply.ok.attachment.to_bytes(), str(reply.ok.key_expr)))
    result["service_replies"] = len(replies)
    if len(replies) != 1:
        failures.append(f"SetDrive: {len(replies)} replies (expected 1)")
    else:
        payload, att, key = replies[0]
        response = typestore.deserialize_cdr(payload, rosbags_name("spacegrains_msgs/srv/SetDrive_Response"))
        got = {
            "id": response.id,
            "accepted": bool(response.accepted),
            "reason": response.reason,
            "effective_time": {"sec": response.effective_time.sec, "nanosec": response.effective_time.nanosec},
        }
        result["service_response"] = got
        if got != service["response"]:
            failures.append(f"SetDrive: response {got} (expected {service['response']})")
        a = decode_attachment(att)
        result["service_reply_attachment"] = a
        if a is None or "invalid" in a or a["sequence_number"] != seq or a["gid"] != client_gid.hex():
            failures.append(f"SetDrive: reply attachment {a} does not echo sequence {seq} and client GID")
        if key != service["key"]:
            failures.append(f"SetDrive: reply on {key} (expected {service['key']})")

    for s in subs:
        s.undeclare()
    session.close()
    print("RESULT " + json.dumps(result), flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
