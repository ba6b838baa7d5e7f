#!/usr/bin/env python3
"""Independent receiver of a replay onto the bus (`bridge replay REC --ros2` or `--zenoh CONFIG`).

It knows nothing of the twin's code: it reads the recording REC with PyPI `mcap`, takes every
channel's topic, type, ros2msg definition (schema data), QoS (`offered_qos_profiles`) and type
hash (`topic_type_hash`) from it, parses the definitions with `rosbags`, and subscribes to every
topic as a ROS 2 node would:

- `--dds`: Eclipse Cyclone DDS (PyPI `cyclonedds`), DDS topic `rt<topic>`, type name
  `pkg::msg::dds_::Type_`, with IDL classes built at run time from the recording's definitions
  (a reliable reader for a reliable writer, keep-all history);
- `--zenoh-listen ENDPOINT`: eclipse-zenoh, a peer session listening on ENDPOINT (where the
  replayer's config/zenoh-peer-loopback.json5 connects, as to rmw_zenohd), one subscriber per
  rmw_zenoh data key `<domain>/<topic>/<DDS type>/<RIHS01 hash>`, plus one on `<domain>/**`
  to catch anything published on other keys.

When subscribed it prints `READY`, then receives until every topic has its recorded number of
messages, or nothing came for --idle-s after the first message, or --timeout-s passed. Each
message gets its receive wall time (time.time_ns(), taken as soon as it is handed over). It then
decodes each message's time stamp (the first `builtin_interfaces/Time` or `std_msgs/Header`
field: Header.stamp, Clock.clock, CommandAck.effective_time) from what arrived (Cyclone's own
decoding; rosbags' CDR decoder for Zenoh), compares the message with the recorded one of the
same rank on its topic (the serialised payload, byte for byte; over DDS up to 3 zero bytes of
RTPS alignment padding may follow), decodes the
rmw_zenoh attachment (sequence number, source time), and writes --out REPORT.json:

    {"transport": "dds"|"zenoh", "ready_unix_ns": ..., "unexpected_keys": {key: n},
     "topics": {topic: {"type": ..., "recorded": [[log_time_ns, publish_time_ns, stamp_ns], ...],
                        "received": [[recv_unix_ns, stamp_ns, source_ns|null, seq|null,
                                      same_bytes], ...]}}}

`received` is in arrival order. Exit code 0 when the report was written (the checks are the
caller's: bridge/tests/replay_bus.rs), 2 on bad arguments.
"""

import argparse
import dataclasses
import json
import re
import sys
import time
import types

from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.base import Nodetype

from oracle_common import decode_attachment, log, time_ns, zenoh_config

TIME = "builtin_interfaces/msg/Time"
HEADER = "std_msgs/msg/Header"
SEPARATOR = re.compile(r"^={40,}\s*$", re.M)


def full_name(name):
    """`pkg/Type` (rosbag2's MSG: lines) -> `pkg/msg/Type`."""
    parts = name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else "/".join(parts)


def parse_definitions(name, text):
    """rosbag2's concatenated ros2msg schema -> rosbags' type definitions."""
    chunks = SEPARATOR.split(text)
    defs = dict(get_types_from_msg(chunks[0], name))
    for chunk in chunks[1:]:
        head, _, body = chunk.lstrip("\n").partition("\n")
        if not head.startswith("MSG:"):
            raise ValueError(f"{name}: dependency block starts with {head!r}, expected 'MSG: pkg/Type'")
        defs.update(get_types_from_msg(body, full_name(head[4:])))
    return defs


def read_recording(path):
    """Channels (topic -> info) and, per topic, its messages in file order."""
    channels, messages = {}, {}
    defs = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            if topic not in channels:
                defs.update(parse_definitions(schema.name, schema.data.decode()))
                qos = channel.metadata.get("offered_qos_profiles", "")
                channels[topic] = {
                    "type": schema.name,
                    "hash": channel.metadata.get("topic_type_hash", ""),
                    "reliable": "reliability: best_effort" not in qos,
                }
                messages[topic] = []
            messages[topic].append((message.log_time, message.publish_time, bytes(message.data)))
    return channels, messages, defs


def stamp_path(defs, ros_type):
    """Field path to the message's time stamp, or None when it has no Time/Header field."""
    for field, (kind, detail) in defs[ros_type][1]:
        if kind == Nodetype.NAME and detail == TIME:
            return [field]
        if kind == Nodetype.NAME and detail == HEADER:
            return [field, "stamp"]
    return None


def stamp_of(msg, path):
    if path is None:
        return None
    value = msg
    for part in path:
        value = getattr(value, part)
    return time_ns(value)


# ---- Cyclone DDS ----------------------------------------------------------------------------


def cyclone_classes(defs):
    """IDL classes, named as rosidl_generator_dds_idl names them, for every definition."""
    import cyclonedds.idl as idl
    import cyclonedds.idl.types as T

    base = {"bool": bool, "byte": T.uint8, "char": T.uint8, "float32": T.float32, "float64": T.float64,
            "int8": T.int8, "uint8": T.uint8, "int16": T.int16, "uint16": T.uint16, "int32": T.int32,
            "uint32": T.uint32, "int64": T.int64, "uint64": T.uint64}
    classes = {}

    def annotation(node):
        kind, detail = node
        if kind == Nodetype.BASE:
            name, bound = detail
            if name == "string":
                return T.bounded_str[bound] if bound else str
            return base[name]
        if kind == Nodetype.NAME:
            return cls(detail)
        if kind == Nodetype.ARRAY:
            return T.array[annotation(detail[0]), detail[1]]
        if kind == Nodetype.SEQUENCE:
            sub, bound = detail
            return T.sequence[annotation(sub), bound] if bound else T.sequence[annotation(sub)]
        raise ValueError(f"unsupported field type {node!r}")

    def cls(name):
        if name not in classes:
            pkg, kind, short = name.split("/")
            fields = {field: annotation(node) for field, node in defs[name][1]}
            c = types.new_class(short, (idl.IdlStruct,), {"typename": f"{pkg}::{kind}::dds_::{short}_"},
                                lambda ns: ns.update({"__annotations__": fields}))
            classes[name] = dataclasses.dataclass(c)
        return classes[name]

    for name in defs:
        cls(name)
    return classes


# A receive buffer of 2 MiB for Cyclone's sockets (its default is the system's, ~208 KiB): a
# replayed 10 ms frame (two 128 KiB images and the rest) arrives as one burst of fragments, and
# a receive thread that the loaded machine schedules late overflows a smaller buffer. The
# samples lost so are not always repaired: the writer's keep-last history (5 images) may have
# moved on. As ROS 2's guidance for large messages on Cyclone DDS says; CYCLONEDDS_URI wins.
CYCLONE_CONFIG = (
    "<CycloneDDS><Domain Id='any'><Internal>"
    "<SocketReceiveBufferSize min='2MB' max='4MB'/>"
    "</Internal></Domain></CycloneDDS>"
)


# Samples taken at once from one reader (the take allocates room for this many).
TAKE_BATCH = 256


def receive_dds(args, channels, messages, defs, report):
    import os

    os.environ.setdefault("CYCLONEDDS_URI", CYCLONE_CONFIG)
    from cyclonedds._clayer import ddspy_take  # DataReader.take without the decoding
    from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    classes = cyclone_classes(defs)
    dp = DomainParticipant(args.domain)
    ws = WaitSet(dp)
    readers = {}
    mask = SampleState.Any | ViewState.Any | InstanceState.Any
    for topic, info in channels.items():
        policies = [
            Policy.Reliability.Reliable(duration(seconds=1)) if info["reliable"] else Policy.Reliability.BestEffort,
            Policy.Durability.Volatile,
            Policy.History.KeepAll,
            Policy.DataRepresentation(use_cdrv0_representation=True),
        ]
        reader = DataReader(dp, Topic(dp, "rt" + topic, classes[info["type"]]), qos=Qos(*policies))
        ws.attach(ReadCondition(reader, mask))
        readers[topic] = reader
    got = {topic: [] for topic in channels}
    report["ready_unix_ns"] = time.time_ns()
    print("READY", flush=True)

    def drain(timeout_s):
        ws.wait(duration(seconds=timeout_s))
        n = 0
        for topic, reader in readers.items():
            # The serialised samples as they arrived; decoded only after the replay, so that the
            # receive times are not held up by Python decoding (a 128 KiB image takes ~6 ms).
            now = time.time_ns()
            while True:
                ret = ddspy_take(reader._ref, mask, TAKE_BATCH)
                if isinstance(ret, int):
                    raise RuntimeError(f"take on rt{topic}: DDS error {ret}")
                for data, info in ret:
                    if info.valid_data:
                        got[topic].append((now, bytes(data), info.source_timestamp))
                        n += 1
                if len(ret) < TAKE_BATCH:
                    break
        return n

    wait_loop(args, channels, messages, got, drain)
    for topic, samples in got.items():
        ros_type = channels[topic]["type"]
        path = stamp_path(defs, ros_type)
        recorded = messages[topic]
        report["topics"][topic]["received"] = [
            [t, stamp_of(classes[ros_type].deserialize(data), path), source, None,
             i < len(recorded) and same_padded(data, recorded[i][2])]
            for i, (t, data, source) in enumerate(samples)
        ]


def same_padded(received, recorded):
    """The recorded bytes, followed by what RTPS adds: zero bytes up to a multiple of 4 (a DDS
    serialised payload is padded to 4-byte alignment; RustDDS leaves the encapsulation options'
    padding count at 0, as many writers do, and every reader ignores the tail)."""
    tail = received[len(recorded):]
    padded = len(received) % 4 == 0 and len(tail) < 4 and not any(tail)
    return received[:len(recorded)] == recorded and (not tail or padded)


# ---- Zenoh ----------------------------------------------------------------------------------


def receive_zenoh(args, channels, messages, defs, report):
    import zenoh

    typestore = get_typestore(Stores.EMPTY)
    typestore.register(defs)
    session = zenoh.open(zenoh_config("peer", listen=[args.zenoh_listen]))
    got = {topic: [] for topic in channels}
    unexpected = {}
    keys = {}
    for topic, info in channels.items():
        pkg, kind, short = info["type"].split("/")
        keys[f"{args.domain}/{topic.lstrip('/')}/{pkg}::{kind}::dds_::{short}_/{info['hash']}"] = topic

    def on_sample(topic):
        out = got[topic]

        def cb(sample):
            now = time.time_ns()
            att = sample.attachment
            out.append((now, sample.payload.to_bytes(), att.to_bytes() if att is not None else None))

        return cb

    def on_any(sample):
        key = str(sample.key_expr)
        if key not in keys:
            unexpected[key] = unexpected.get(key, 0) + 1

    subs = [session.declare_subscriber(key, on_sample(topic)) for key, topic in keys.items()]
    subs.append(session.declare_subscriber(f"{args.domain}/**", on_any))
    report["ready_unix_ns"] = time.time_ns()
    print("READY", flush=True)

    counted = [0]

    def pump(timeout_s):
        time.sleep(min(timeout_s, 0.01))
        total = sum(len(v) for v in got.values())
        new = total - counted[0]
        counted[0] = total
        return new

    wait_loop(args, channels, messages, got, pump)
    for s in subs:
        s.undeclare()
    session.close()
    report["unexpected_keys"] = unexpected
    for topic, samples in got.items():
        ros_type = channels[topic]["type"]
        path = stamp_path(defs, ros_type)
        recorded = messages[topic]
        rows = []
        for i, (t, payload, att) in enumerate(samples):
            try:
                stamp = stamp_of(typestore.deserialize_cdr(payload, ros_type), path)
            except Exception as e:  # noqa: BLE001 - an undecodable payload is reported, not fatal
                log(f"{topic}: message {i}: rosbags cannot decode it: {e!r}")
                stamp = None
            seq = source = None
            a = decode_attachment(att)
            if a is not None and "invalid" not in a:
                seq, source = a["sequence_number"], a["source_timestamp_ns"]
            rows.append([t, stamp, source, seq, i < len(recorded) and payload == recorded[i][2]])
        report["topics"][topic]["received"] = rows


# ---- common ---------------------------------------------------------------------------------


def wait_loop(args, channels, messages, got, step):
    """Calls step(timeout_s) -> new messages until every topic is complete, or idle, or timeout."""
    t0 = time.monotonic()
    last_new = None
    while True:
        now = time.monotonic()
        if all(len(got[t]) >= len(messages[t]) for t in channels):
            break
        if last_new is not None and now - last_new > args.idle_s:
            log(f"nothing new for {args.idle_s} s: stopping")
            break
        if now - t0 > args.timeout_s:
            log(f"timeout after {args.timeout_s} s")
            break
        if step(0.1):
            last_new = time.monotonic()
    # Anything that arrives after completion would be a duplicate: give it a moment to show.
    end = time.monotonic() + args.linger_s
    while time.monotonic() < end:
        step(0.05)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording")
    ap.add_argument("--out", required=True)
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--dds", action="store_true", help="receive over DDS (Cyclone)")
    mode.add_argument("--zenoh-listen", metavar="ENDPOINT", help="receive over Zenoh, listening on ENDPOINT")
    ap.add_argument("--domain", type=int, default=0, help="ROS domain (DDS domain, first chunk of Zenoh keys)")
    ap.add_argument("--timeout-s", type=float, default=60.0)
    ap.add_argument("--idle-s", type=float, default=5.0)
    ap.add_argument("--linger-s", type=float, default=0.3)
    args = ap.parse_args()
    if args.zenoh_listen and not args.zenoh_listen.startswith("tcp/127.0.0.1:"):
        log("--zenoh-listen: only tcp/127.0.0.1:PORT (loopback) is accepted")
        return 2
    channels, messages, defs = read_recording(args.recording)
    report = {
        "transport": "dds" if args.dds else "zenoh",
        "unexpected_keys": {},
        "topics": {
            topic: {
                "type": info["type"],
                "recorded": [[lt, pt, stamp_of_raw(defs, info["type"], data)] for lt, pt, data in messages[topic]],
                "received": [],
            }
            for topic, info in channels.items()
        },
    }
    if args.dds:
        receive_dds(args, channels, messages, defs, report)
    else:
        receive_zenoh(args, channels, messages, defs, report)
    with open(args.out, "w") as f:
        json.dump(report, f)
    n = sum(len(t["received"]) for t in report["topics"].values())
    log(f"received {n} messages on {len(channels)} topics; report in {args.out}")
    return 0


_STORE = {}


def stamp_of_raw(defs, ros_type, data):
    """The recorded message's stamp, decoded with rosbags from the file's bytes."""
    if "store" not in _STORE:
        store = get_typestore(Stores.EMPTY)
        store.register(defs)
        _STORE["store"] = store
    return stamp_of(_STORE["store"].deserialize_cdr(data, ros_type), stamp_path(defs, ros_type))


if __name__ == "__main__":
    sys.exit(main())
