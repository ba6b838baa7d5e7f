#!/usr/bin/env python3
"""Decodes every housekeeping (TM[3,25]) and event (TM[5,x]) packet a PUS gateway run recorded,
with PyPI `space-packet-parser` 6.2.0 and nothing but the XTCE file (spacegrains.xtce.xml), and
checks each decoded value against the same quantity in the same MCAP recording, read with PyPI
`mcap` and `mcap-ros2-support` (sim_node/tests/pus_interop.rs).

- The XTCE file is valid against the XTCE 1.2 schema that space-packet-parser ships.
- Every HK and event packet on /spacegrains/pus/packets decodes, to the end of the packet.
- Housekeeping: each structure's values equal the fields of the topic messages it summarises
  whose stamp is the structure's sample_t_s (drive/state; piston/<p>/state; wall/<w>/force,
  the normal component; gravity; science), NaN where there is no sensor.
- Events: a protocol event is a protocol/events message (stamp, kind, step index); a regime
  change is two successive science messages with those regimes; a command rejected by the
  drive is a drive/ack refusal of that id at that time; one the gateway refused at acceptance
  is a TM[1,2] of that request ID and failure code (decoded with the XTCE file as well).

Prints one JSON line (oracle_common.finish) with the counts per structure and event.
"""

import argparse
import math
import os
import struct
import sys
from collections import defaultdict

from oracle_common import Checks, finish, log

NS = "/spacegrains"
STRUCTURE_OF_SID = {1: "drive", 2: "pistons", 3: "walls", 4: "gravity", 5: "science"}
WALLS = ["bottom", "top", "x_minus", "x_plus", "y_minus", "y_plus"]
AXIS = {"bottom": "z", "top": "z", "x_minus": "x", "x_plus": "x", "y_minus": "y", "y_plus": "y"}


def stamp_s(t):
    """A header stamp in seconds, as the gateway computes sample_t_s."""
    return float(t.sec) + float(t.nanosec) * 1e-9


def same(a, b):
    a, b = float(a), float(b)
    return (math.isnan(a) and math.isnan(b)) or a == b


def read_recording(path):
    """(messages by topic as (log_time_ns, decoded), raw downlink and uplink packets)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics = [f"{NS}/{t}" for t in ["drive/state", "gravity", "science", "protocol/events", "drive/ack", "pus/packets"]]
    topics += [f"{NS}/piston/{p}/state" for p in ["bottom", "top"]] + [f"{NS}/wall/{w}/force" for w in WALLS]
    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            by_topic[channel.topic].append((message.log_time, decoded))
    down = [bytes(m.data) for (_, m) in by_topic[f"{NS}/pus/packets"] if m.direction == 1]
    return by_topic, down


def index_by_stamp(msgs):
    return {stamp_s(m.header.stamp): m for (_, m) in msgs}


def expected_hk(name, t, by_stamp):
    """The values structure `name` must hold at sample time t, from the recording."""
    if name == "drive":
        d = by_stamp["drive/state"][t]
        fields = ["frequency_hz", "target_frequency_hz", "bottom_amplitude_m", "bottom_target_amplitude_m",
                  "bottom_phase_rad", "bottom_ramp_progress", "top_amplitude_m", "top_target_amplitude_m",
                  "top_phase_rad", "top_ramp_progress", "last_command_id"]
        return {f: getattr(d, f) for f in fields}
    if name == "pistons":
        out = {}
        for p in ["bottom", "top"]:
            s = by_stamp[f"piston/{p}/state"][t]
            for f in ["position_m", "velocity_m_s", "commanded_acceleration_m_s2", "grain_force_n", "injected_power_w"]:
                out[f"{p}_{f}"] = getattr(s, f)
        return out
    if name == "walls":
        out, mask = {}, 0
        for i, w in enumerate(WALLS):
            msgs = by_stamp.get(f"wall/{w}/force")
            key = f"{w}_force_{AXIS[w]}_n"
            if msgs:
                mask |= 1 << i
                out[key] = getattr(msgs[t].wrench.force, AXIS[w])
            else:
                out[key] = float("nan")
        out["sensor_mask"] = mask
        return out
    if name == "gravity":
        g = by_stamp["gravity"][t].accel.linear
        return {"gravity_x_m_s2": g.x, "gravity_y_m_s2": g.y, "gravity_z_m_s2": g.z}
    s = by_stamp["science"][t]
    fields = ["ks_statistic_z", "ks_statistic_xy", "ks_threshold", "regime", "granular_temperature_j",
              "cluster_z_m", "cluster_thickness_m", "packing_fraction"]
    return {f: getattr(s, f) for f in fields}


def check_hk(pkt, by_stamp, problems):
    name = STRUCTURE_OF_SID[int(pkt["SID"])]
    t = float(pkt[f"{name}_sample_t_s"])
    try:
        want = expected_hk(name, t, by_stamp)
    except KeyError as e:
        problems.append(f"HK {name} at {t}: no message in the recording with that stamp ({e})")
        return name
    for field, value in want.items():
        got = pkt[f"{name}_{field}"]
        if not same(got, value):
            problems.append(f"HK {name} at {t}: {field} decoded {got}, recorded {value}")
    return name


def check_event(pkt, by_topic, by_stamp, refusals, problems):
    eid = int(pkt["EVENT_ID"])
    if eid == 1:
        t = float(pkt["protocol_event_event_t_s"])
        e = by_stamp["protocol/events"].get(t)
        ok = e is not None and e.kind == int(pkt["protocol_event_kind"]) and e.step_index == int(pkt["protocol_event_step_index"])
        if not ok:
            problems.append(f"protocol event at {t}: not in the recording ({e})")
        return "protocol_event"
    if eid == 2:
        t = float(pkt["regime_change_sample_t_s"])
        science = [(stamp_s(m.header.stamp), m.regime) for (_, m) in by_topic[f"{NS}/science"]]
        i = next((k for k, (ts, _) in enumerate(science) if ts == t), None)
        ok = i is not None and i > 0 and science[i][1] == int(pkt["regime_change_to_regime"])
        ok = ok and science[i - 1][1] == int(pkt["regime_change_from_regime"])
        if not ok:
            problems.append(f"regime change at {t}: the recorded science regimes disagree")
        return "regime_change"
    source = int(pkt["command_rejected_source"])
    cid = int(pkt["command_rejected_command_id"])
    t_ns = round(float(pkt["command_rejected_rejected_t_s"]) * 1e9)
    if source == 2:
        acks = [(lt, a) for (lt, a) in by_topic[f"{NS}/drive/ack"] if a.id == cid and not a.accepted]
        if not any(abs(lt - t_ns) <= 1 for (lt, _) in acks):
            problems.append(f"rejected command {cid} at {t_ns} ns: no drive/ack refusal then ({[lt for lt, _ in acks]})")
    else:
        code = int(pkt["command_rejected_failure_code"])
        if (cid, code) not in refusals:
            problems.append(f"TC {cid:#010x} refused with code {code}: no TM[1,2] of it")
    return "command_rejected"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mcap")
    ap.add_argument("--xtce", required=True)
    args = ap.parse_args()
    import space_packet_parser
    from space_packet_parser.xtce import definitions, validation

    checks = Checks()
    xsd = os.path.join(os.path.dirname(space_packet_parser.__file__), "xtce", "schemas", "SpaceSystem.xsd")
    valid = validation.validate_xtce(
        args.xtce, level="schema", local_xsd=xsd, allow_schema_download=False, raise_on_error=False, print_results=False
    )
    checks.check("XTCE schema", bool(valid), f"{args.xtce} against space-packet-parser's XTCE 1.2 schema: {valid}")
    xtce = definitions.XtcePacketDefinition.from_xtce(args.xtce)
    by_topic, down = read_recording(args.mcap)
    by_stamp = {t[len(NS) + 1:]: index_by_stamp(m) for t, m in by_topic.items()
                if t.startswith(NS) and not t.endswith(("drive/ack", "pus/packets", "drive/command"))}
    problems = []
    counts = defaultdict(int)
    # Acceptance refusals (TM[1,2]), decoded with the XTCE file too: (request ID, code).
    refusals = set()
    decoded = []
    for raw in down:
        service = raw[7]
        if service not in (1, 3, 5):
            continue
        try:
            pkt = xtce.parse_bytes(raw)
        except Exception as e:  # noqa: BLE001 - any decoding error is a failed check
            problems.append(f"TM[{service},{raw[8]}] does not decode: {type(e).__name__}: {e}")
            continue
        if service == 1 and raw[8] == 2:
            req = (int(pkt["TC_PACKET_ID"]) << 16) | int(pkt["TC_SEQ_CTRL"])
            refusals.add((req, int(pkt["FAILURE_CODE"])))
        elif service in (3, 5):
            decoded.append((service, pkt))
    for service, pkt in decoded:
        kind = check_hk(pkt, by_stamp, problems) if service == 3 else check_event(pkt, by_topic, by_stamp, refusals, problems)
        counts[kind] += 1
    n = sum(1 for raw in down if raw[7] in (3, 5))
    checks.check("every HK and event packet decodes", len(decoded) == n and n > 0, f"{len(decoded)} of {n}")
    checks.check("decoded values equal the recording's", not problems, "; ".join(problems[:10]) or f"{dict(counts)}")
    for p in problems[:50]:
        log(p)
    return finish(checks, counts=dict(counts))


if __name__ == "__main__":
    sys.exit(main())
