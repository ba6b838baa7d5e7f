#!/usr/bin/env python3
"""DDS interop check of the twin with Eclipse Cyclone DDS (PyPI `cyclonedds`), acting as a
ROS 2 node would: DDS topics `rt/...`, type names `pkg::msg::dds_::Type_`, CDR decoded by
Cyclone's own IDL types defined below (nothing of the twin's code is used).

Run it inside the loopback-only namespace (scripts/ci/netns.sh) while `sim_node run --ros2` runs
(with SPACEGRAINS_DDS_SERVICE_MAPPING=cyclone for the service part). It:

1. receives /clock, the bottom piston's accelerometer, the bottom wall's force, camera a's
   image and drive/state, and checks what they decode to (units, sizes, monotonic clock);
2. sends a valid DriveCommand on drive/command and sees drive/ack accept it and drive/state's
   target amplitude follow it;
3. sends bad commands (NaN amplitude, amplitude beyond the envelope, unknown piston, a
   malformed payload) and sees each rejected with a reason;
4. calls the drive/set service (rmw_cyclonedds request/reply header) and checks the response;
5. optionally (--flood-s S --flood-rate R) sends R commands per second for S seconds (every
   tenth bad: beyond the envelope, NaN, unknown piston, infinite frequency, negative ramp, in
   turn) and checks the ack of each: valid ones accepted, bad ones rejected with a reason that
   names the faulty field. The commands are serialised by Cyclone beforehand and written with
   Cyclone's C writer, so the loop keeps 10 000/s on a loaded two-core machine.
Prints one JSON summary line; exit code 0 when every check held, 1 otherwise.
"""

import argparse
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.core import InstanceState, Policy, Qos, SampleState, ViewState
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, int64, sequence, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader, InvalidSample
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from oracle_common import (BAD_COMMANDS, Checks, check_drive_follows, check_flood, check_latencies,
                           check_rejections, check_telemetry, finish, flood_plan, flood_summary, malformed_acks,
                           send_paced, wait_for_acks)

# ---- ROS 2 types, as rosidl_generator_dds_idl names them -------------------------------------


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header
    orientation: Quaternion
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class DriveState(IdlStruct, typename="spacegrains_msgs::msg::dds_::DriveState_"):
    header: Header
    frequency_hz: float64
    target_frequency_hz: float64
    bottom_amplitude_m: float64
    bottom_target_amplitude_m: float64
    bottom_phase_rad: float64
    bottom_ramp_progress: float64
    top_amplitude_m: float64
    top_target_amplitude_m: float64
    top_phase_rad: float64
    top_ramp_progress: float64
    last_command_id: uint32


@dataclass
class DriveCommand(IdlStruct, typename="spacegrains_msgs::msg::dds_::DriveCommand_"):
    id: uint32
    piston: uint8
    amplitude_m: float64
    frequency_hz: float64
    phase_rad: float64
    ramp_s: float64


@dataclass
class Truncated(IdlStruct, typename="spacegrains_msgs::msg::dds_::DriveCommand_"):
    """Same DDS type name, two bytes of payload: a malformed DriveCommand."""

    id: uint8
    piston: uint8


@dataclass
class CommandAck(IdlStruct, typename="spacegrains_msgs::msg::dds_::CommandAck_"):
    id: uint32
    accepted: bool
    reason: str
    effective_time: Time


@dataclass
class SetDriveRequest(IdlStruct, typename="spacegrains_msgs::srv::dds_::SetDrive_Request_"):
    # rmw_cyclonedds request header: client GUID (lower 8 bytes) and sequence number.
    client_guid: uint64
    seq: int64
    id: uint32
    piston: uint8
    amplitude_m: float64
    frequency_hz: float64
    phase_rad: float64
    ramp_s: float64


@dataclass
class SetDriveResponse(IdlStruct, typename="spacegrains_msgs::srv::dds_::SetDrive_Response_"):
    client_guid: uint64
    seq: int64
    id: uint32
    accepted: bool
    reason: str
    effective_time: Time


# ---- helpers ---------------------------------------------------------------------------------


def qos(depth=10, transient=False):
    policies = [
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    policies.append(Policy.Durability.TransientLocal if transient else Policy.Durability.Volatile)
    return Qos(*policies)


def run_flood(args, cmd_w, ack_r, target_m, acks, ack_times, pump):
    """Sends args.flood_rate commands/s for args.flood_s s (oracle_common.flood_plan: every tenth
    bad) and checks the verdict of each ack. Returns the figures."""
    n = int(args.flood_s * args.flood_rate)
    commands, expect, kind = flood_plan(n, target_m)
    wire = []
    for fields in commands:
        ser = DriveCommand(**fields).serialize()
        wire.append(ser.ljust((len(ser) + 3) & ~3, b"\0"))  # as DataWriter.write pads it
    raw_acks = []  # (bytes, monotonic time taken)
    mask = SampleState.Any | ViewState.Any | InstanceState.Any

    def take_acks():
        got = ddspy_take(ack_r._ref, mask, 100000)
        if isinstance(got, int):
            raise RuntimeError(f"ddspy_take on drive/ack: {got}")
        now = time.monotonic()
        raw_acks.extend((data, now) for data, info in got if info.valid_data)

    write_errors = [0]

    def send(k):
        if ddspy_write(cmd_w._ref, wire[k]) < 0:
            write_errors[0] += 1

    pump()  # whatever arrived before
    # Everything due by now (R per second from t0), then the acks, then sleep to the next ms.
    t0, send_s, max_behind = send_paced(n, args.flood_rate, send, between=take_acks)
    # Until an ack per command has come (ids are checked after decoding) and 0.5 s more
    # brought nothing, or the time limit.
    wait_for_acks(raw_acks, n, args.flood_s, poll=take_acks)
    take_acks()
    t_decode = time.monotonic()
    for data, t in raw_acks:
        a = CommandAck.deserialize(data)
        acks.setdefault(a.id, []).append(a)
        ack_times.setdefault(a.id, t)
    decode_s = time.monotonic() - t_decode
    return flood_summary(n, t0, send_s, max_behind, expect, kind, acks, ack_times,
                         write_errors=write_errors[0], decode_s=round(decode_s, 3))


def run_stall(args):
    """Reliable readers of both cameras: report when each has a frame, then idle."""
    ns = args.namespace.rstrip("/")
    dp = DomainParticipant(args.domain)
    readers = {cam: DataReader(dp, Topic(dp, f"rt{ns}/camera/{cam}/image_raw", Image), qos=qos(depth=50))
               for cam in ("a", "b")}
    frames = {cam: 0 for cam in readers}
    deadline = time.monotonic() + args.timeout_s
    while time.monotonic() < deadline and not all(frames.values()):
        for cam, reader in readers.items():
            frames[cam] += sum(1 for s in reader.take(N=100) if not isinstance(s, InvalidSample))
        time.sleep(0.01)
    print(json.dumps({"ready": all(frames.values()), "frames": frames}), flush=True)
    if not all(frames.values()):
        return 1
    while True:
        time.sleep(1.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--namespace", default="/spacegrains")
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--timeout-s", type=float, default=60.0)
    ap.add_argument("--flood-s", type=float, default=0.0)
    ap.add_argument("--flood-rate", type=float, default=10000.0)
    ap.add_argument("--no-service", action="store_true")
    ap.add_argument("--target-amplitude-m", type=float, default=0.0031,
                    help="amplitude of the valid commands (use the protocol's own to change nothing)")
    ap.add_argument("--latency-commands", type=int, default=0,
                    help="send N valid commands one at a time and report command-to-ack latency")
    ap.add_argument("--stall", action="store_true",
                    help="subscribe (reliable) to both cameras' image_raw, print one JSON line once "
                         "a frame of each arrived, then stay idle: the test then stops this process "
                         "(SIGSTOP), a reliable reader that never acknowledges again")
    args = ap.parse_args()
    if args.stall:
        return run_stall(args)
    ns = args.namespace.rstrip("/")
    checks = Checks()
    deadline = time.monotonic() + args.timeout_s

    dp = DomainParticipant(args.domain)
    rd = lambda name, ty, **kw: DataReader(dp, Topic(dp, "rt" + name, ty), qos=qos(**kw))
    clock_r = rd("/clock", Clock, depth=1000)
    accel_r = rd(f"{ns}/piston/bottom/accel", Imu, depth=1000)
    force_r = rd(f"{ns}/wall/bottom/force", WrenchStamped, depth=1000)
    image_r = rd(f"{ns}/camera/a/image_raw", Image, depth=50)
    state_r = rd(f"{ns}/drive/state", DriveState, depth=1, transient=True)
    # Deep enough for every command of the flood and the rest: nothing is overwritten here.
    depth = max(100000, int(args.flood_s * args.flood_rate) + 10000)
    ack_r = rd(f"{ns}/drive/ack", CommandAck, depth=depth)
    cmd_w = DataWriter(dp, Topic(dp, f"rt{ns}/drive/command", DriveCommand), qos=qos(depth=depth))

    got = {"clock": [], "accel": [], "force": [], "image": [], "state": []}
    acks = {}
    ack_times = {}

    def pump():
        for key, reader in (("clock", clock_r), ("accel", accel_r), ("force", force_r),
                            ("image", image_r), ("state", state_r)):
            for s in reader.take(N=1000):
                if not isinstance(s, InvalidSample):
                    got[key].append(s)
        now = time.monotonic()
        for a in ack_r.take(N=100000):
            if isinstance(a, InvalidSample):
                continue
            acks.setdefault(a.id, []).append(a)
            ack_times.setdefault(a.id, now)

    # 1. telemetry
    while time.monotonic() < deadline and not all(len(v) >= 3 for k, v in got.items() if k != "state"):
        pump()
        time.sleep(0.01)
    pump()
    check_telemetry(checks, got["clock"], got["accel"], got["force"], got["image"])

    # 2. a valid command: the ack accepts it, drive/state's target follows.
    target_m = args.target_amplitude_m
    cmd_w.write(DriveCommand(id=101, piston=2, amplitude_m=target_m, frequency_hz=10.0,
                             phase_rad=float("nan"), ramp_s=0.01))
    t_sent = time.monotonic()
    while time.monotonic() < deadline and 101 not in acks:
        pump()
        time.sleep(0.005)
    a = acks.get(101, [None])[0]
    checks.check("valid command acknowledged", a is not None and a.accepted and a.reason == "",
                 f"ack {a} after {((ack_times.get(101, t_sent) - t_sent) * 1e3):.1f} ms")
    followed = None
    while time.monotonic() < deadline:
        pump()
        s = [x for x in got["state"] if x.last_command_id == 101]
        if s:
            followed = s[-1]
            break
        time.sleep(0.01)
    check_drive_follows(checks, followed, target_m)

    # 3. bad commands
    bad = {i: DriveCommand(**fields) for i, fields in BAD_COMMANDS.items()}
    for c in bad.values():
        cmd_w.write(c)
    # A malformed payload, from a second participant (its own type with the same DDS name).
    dp2 = DomainParticipant(args.domain)
    bad_w = DataWriter(dp2, Topic(dp2, f"rt{ns}/drive/command", Truncated), qos=qos())
    time.sleep(0.5)  # discovery of the second writer
    bad_w.write(Truncated(id=7, piston=2))
    while time.monotonic() < deadline and not (all(i in acks for i in bad) and malformed_acks(acks)):
        pump()
        time.sleep(0.005)
    check_rejections(checks, bad, acks)

    # 4. the service, rmw_cyclonedds mapping
    if not args.no_service:
        rq = DataWriter(dp, Topic(dp, f"rq{ns}/drive/setRequest", SetDriveRequest), qos=qos())
        rr = DataReader(dp, Topic(dp, f"rr{ns}/drive/setReply", SetDriveResponse), qos=qos())
        time.sleep(0.5)
        guid = 0x1122334455667788
        rq.write(SetDriveRequest(client_guid=guid, seq=1, id=201, piston=0, amplitude_m=target_m,
                                 frequency_hz=10.0, phase_rad=float("nan"), ramp_s=0.01))
        rq.write(SetDriveRequest(client_guid=guid, seq=2, id=202, piston=1, amplitude_m=0.5,
                                 frequency_hz=10.0, phase_rad=0.0, ramp_s=0.0))
        replies = {}
        while time.monotonic() < deadline and len(replies) < 2:
            for r in rr.take(N=10):
                if isinstance(r, InvalidSample):
                    continue
                replies[r.seq] = r
            pump()
            time.sleep(0.005)
        r1, r2 = replies.get(1), replies.get(2)
        checks.check("service accepts a valid request",
                     r1 is not None and r1.id == 201 and r1.accepted and r1.client_guid == guid,
                     f"{r1}")
        checks.check("service rejects an invalid request with the reason",
                     r2 is not None and r2.id == 202 and not r2.accepted and "amplitude" in r2.reason,
                     f"{r2}")
        # The replies travel on their own writer and may overtake the acks: wait for those too.
        while time.monotonic() < deadline and not (201 in acks and 202 in acks):
            pump()
            time.sleep(0.005)
        checks.check("service requests are acknowledged on drive/ack too",
                     201 in acks and 202 in acks, f"acks for {sorted(i for i in acks if i >= 200)}")

    # 5. latency: one command at a time
    latencies_ms = []
    for k in range(args.latency_commands):
        cid = 1000 + k
        t0 = time.monotonic()
        # The setting in force again, taking effect at once: a step of the drive would be a
        # jump of the pistons, and a ramp would queue behind the previous one.
        cmd_w.write(DriveCommand(id=cid, piston=2, amplitude_m=target_m, frequency_hz=10.0,
                                 phase_rad=float("nan"), ramp_s=0.0))
        while time.monotonic() < deadline and cid not in acks:
            pump()
            time.sleep(0.0002)
        if cid in acks:
            latencies_ms.append((ack_times[cid] - t0) * 1e3)
    if args.latency_commands:
        check_latencies(checks, latencies_ms, args.latency_commands)

    # 6. flood: R commands per second for S seconds, every tenth one bad (five kinds in turn).
    # Python cannot serialise 10 000 samples a second (Cyclone's IDL serialiser takes about
    # 60 us a sample here), so every command is serialised beforehand by Cyclone's own
    # serialiser and the paced loop hands the bytes to Cyclone's C writer (ddspy_write, a few
    # us). Acks are taken as bytes during the flood and decoded by Cyclone afterwards.
    flood = None
    if args.flood_s > 0:
        flood = run_flood(args, cmd_w, ack_r, target_m, acks, ack_times, pump)
        check_flood(checks, flood)

    pump()
    return finish(checks, received={k: len(v) for k, v in got.items()}, acks=len(acks), flood=flood,
                  latency_ms=latencies_ms)


if __name__ == "__main__":
    sys.exit(main())
