#!/usr/bin/env python3
"""Ground side of the PUS gateway tests (sim_node/tests/pus_interop.rs): PyPI `tmtccmd` 8.2.0
(its UDP and TCP clients) with PyPI `spacepackets` 0.28 (PUS-C TC builder, TM parser, ST[1]
verificator) operate the running twin as a payload over CCSDS Space Packets.

Nothing here comes from the twin's code: the packet layouts (APID, function IDs, housekeeping
structures, failure codes) are written from docs/pus.md.

Checks: a ping (TC[17,1] -> TM[1,1], TM[1,3], TM[17,2], TM[1,7]); a good SET_DRIVE (acceptance,
start and completion success, and housekeeping SID 1 follows it); every kind of bad packet
(CRC, length, APID, service, subtype, application data, function, SID) gets TM[1,2] with its
failure code and a reason naming the field; drive commands the drive refuses get TM[1,4] with
the field's code and the drive's reason; a new housekeeping interval takes effect; STOP_DRIVE;
a time-tagged SET_DRIVE (TC[11,4]) is released at its on-board time.

Prints one JSON line (oracle_common.finish) with the checks, the drive refusals (command id,
code, reason), the scheduled command's release time, and every packet sent and received (hex),
which the Rust test compares with the recording.
"""

import argparse
import math
import struct
import sys
import time

from oracle_common import Checks, finish, log

from spacepackets.ccsds.spacepacket import PacketId, PacketType
from spacepackets.ecss import PusTc, PusTm
from spacepackets.ecss.pus_1_verification import Service1Tm, UnpackParams
from spacepackets.ecss.pus_verificator import PusVerificator, StatusField
from spacepackets.ecss.req_id import RequestId
from tmtccmd.com.tcp import TcpSpacepacketsClient
from tmtccmd.com.tcpip_utils import EthAddr
from tmtccmd.com.udp import UdpClient
from tmtccmd.pus.s11_tc_sched import create_time_tagged_cmd

APID = 0x064
STAMP_LEN = 6
FN_SET_DRIVE = 1
FN_STOP_DRIVE = 2
# Failure codes (docs/pus.md, "Failure codes").
CODES = {
    "crc": 1,
    "length": 2,
    "apid": 3,
    "service": 4,
    "subtype": 5,
    "app_data": 6,
    "function": 8,
    "sid": 9,
    "piston": 0x101,
    "amplitude": 0x102,
    "frequency": 0x103,
    "ramp": 0x105,
}
# Housekeeping structures (docs/pus.md, "Housekeeping"): big-endian, after the SID (u16).
HK_FORMATS = {
    1: ">d10dI",
    2: ">d10d",
    3: ">dB6d",
    4: ">d3d",
    5: ">d3dB4d",
}
HK_NAMES = {
    1: ["sample_t_s", "frequency_hz", "target_frequency_hz", "bottom_amplitude_m",
        "bottom_target_amplitude_m", "bottom_phase_rad", "bottom_ramp_progress", "top_amplitude_m",
        "top_target_amplitude_m", "top_phase_rad", "top_ramp_progress", "last_command_id"],
}


def cuc_s(stamp):
    """On-board time of a 6-byte CUC stamp (4 octets of seconds, 2 of fraction), seconds."""
    secs, frac = struct.unpack(">IH", bytes(stamp))
    return secs + frac / 65536.0


def cuc_stamp(t_s):
    """The 6-byte CUC stamp of t_s seconds since the mission epoch."""
    secs = int(math.floor(t_s))
    frac = int(round((t_s - secs) * 65536.0))
    if frac == 65536:
        secs, frac = secs + 1, 0
    return struct.pack(">IH", secs, frac)


def set_drive_args(cmd_id, piston, amplitude_m, frequency_hz, phase_rad, ramp_s):
    return struct.pack(">HIBdddd", FN_SET_DRIVE, cmd_id, piston, amplitude_m, frequency_hz, phase_rad, ramp_s)


class Ground:
    """A ground station: sends TCs through a tmtccmd client, files every TM it receives."""

    def __init__(self, com):
        self.com = com
        self.seq = 0
        self.verif = PusVerificator()
        self.reports = {}  # RequestId -> [Service1Tm]
        self.pongs = []
        self.hk = []  # (onboard_s, sid, values)
        self.events = []  # (onboard_s, subtype, raw source data)
        self.sent = []
        self.received = []
        self.onboard_s = 0.0
        self.tcp = isinstance(com, TcpSpacepacketsClient)
        # tmtccmd's UDP receive() returns once no datagram came for this long.
        self.poll_s = 0.01

    def tc(self, service, subservice, app_data=b"", apid=APID):
        self.seq = (self.seq + 1) & 0x3FFF
        return PusTc(service=service, subservice=subservice, apid=apid, app_data=app_data, seq_count=self.seq)

    def send(self, tc, raw=None):
        """Sends `tc` (or `raw`, bytes standing for it) and tracks its verification."""
        self.verif.add_tc(tc)
        data = bytes(tc.pack()) if raw is None else bytes(raw)
        self.sent.append(data.hex())
        self.com.send(data)
        return RequestId.from_sp_header(tc.sp_header)

    def pump(self, timeout_s):
        if self.tcp:
            # Its receive() does not wait: the TCP thread fills a queue.
            time.sleep(timeout_s)
        for raw in self.com.receive(timeout_s):
            self.file(bytes(raw))

    def file(self, raw):
        self.received.append(raw.hex())
        tm = PusTm.unpack(raw, timestamp_len=STAMP_LEN)
        self.onboard_s = max(self.onboard_s, cuc_s(tm.timestamp))
        if tm.service == 1:
            s1 = Service1Tm.unpack(raw, UnpackParams(timestamp_len=STAMP_LEN, bytes_err_code=2))
            self.verif.add_tm(s1)
            self.reports.setdefault(s1.tc_req_id, []).append(s1)
        elif tm.service == 17 and tm.subservice == 2:
            self.pongs.append(cuc_s(tm.timestamp))
        elif tm.service == 3 and tm.subservice == 25:
            sid = struct.unpack(">H", tm.source_data[:2])[0]
            values = struct.unpack(HK_FORMATS[sid], tm.source_data[2:])
            self.hk.append((cuc_s(tm.timestamp), sid, values))
        elif tm.service == 5:
            self.events.append((cuc_s(tm.timestamp), tm.subservice, bytes(tm.source_data)))

    def wait(self, done, timeout_s):
        t_end = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > t_end:
                return False
            self.pump(self.poll_s)
        return True

    def status(self, req):
        return self.verif.verif_dict.get(req)

    def finished(self, req):
        st = self.status(req)
        return st is not None and st.all_verifs_recvd or (st is not None and st.completed != StatusField.UNSET)

    def failure(self, req):
        """(subtype, code, reason) of the first failure report of `req`, or None."""
        for r in self.reports.get(req, []):
            if r.subservice % 2 == 0:
                notice = r.failure_notice
                return r.subservice, notice.code.val, notice.data.decode("utf-8", "replace")
        return None


def connect(ground, tries_s):
    """Pings until the twin answers (it binds its socket before its first step)."""
    t_end = time.monotonic() + tries_s
    while time.monotonic() < t_end:
        req = ground.send(ground.tc(17, 1))
        if ground.wait(lambda: ground.finished(req), 0.5):
            return req
    return None


def check_ping(ground, checks, req):
    st = ground.status(req)
    ok = (
        st is not None
        and st.accepted == StatusField.SUCCESS
        and st.started == StatusField.SUCCESS
        and st.completed == StatusField.SUCCESS
        and len(ground.pongs) >= 1
    )
    checks.check("ping", ok, f"TC[17,1] -> TM[1,1], TM[1,3], TM[17,2], TM[1,7]: {st}, {len(ground.pongs)} pong(s)")


def hk_latest(ground, sid, after_s):
    rows = [v for (t, s, v) in ground.hk if s == sid and t >= after_s]
    return rows[-1] if rows else None


def check_good_drive(ground, checks):
    args = set_drive_args(101, 2, 0.003, 12.0, float("nan"), 0.05)
    req = ground.send(ground.tc(8, 1, args))
    ok = ground.wait(lambda: ground.status(req).completed != StatusField.UNSET, 5.0)
    st = ground.status(req)
    success = ok and (st.accepted, st.started, st.completed) == (StatusField.SUCCESS,) * 3
    checks.check("good drive verified", success, f"SET_DRIVE id 101: {st}")
    t0 = ground.onboard_s

    def follows():
        v = hk_latest(ground, 1, t0)
        return v is not None and v[11] == 101 and v[4] == 0.003 and v[8] == 0.003 and v[2] == 12.0

    follows_ok = ground.wait(follows, 5.0)
    v = hk_latest(ground, 1, t0)
    detail = dict(zip(HK_NAMES[1], v)) if v else None
    checks.check("drive follows in housekeeping", follows_ok, f"SID 1 after the command: {detail}")


def bad_packets(ground):
    """(name, tc, raw bytes, expected code, a word the reason must hold)."""
    out = []
    ping = ground.tc(17, 1)
    raw = bytearray(ping.pack())
    raw[-1] ^= 0xFF
    out.append(("crc", ping, raw, "crc"))
    ping = ground.tc(17, 1)
    if ground.tcp:
        # On a stream a packet is as long as its length field says: one beyond the largest TC.
        raw = bytearray(ping.pack())
        raw[4:6] = struct.pack(">H", 5000 - 7)
        out.append(("length", ping, bytes(raw) + bytes(5000 - len(raw)), "length"))
    else:
        out.append(("length", ping, bytes(ping.pack()) + b"\x00", "length"))
    other = ground.tc(17, 1, apid=APID + 1)
    out.append(("apid", other, None, "apid"))
    out.append(("service", ground.tc(99, 1), None, "service"))
    out.append(("subtype", ground.tc(17, 9), None, "subtype"))
    out.append(("app_data", ground.tc(8, 1, struct.pack(">HI", FN_SET_DRIVE, 5)), None, "application data"))
    out.append(("function", ground.tc(8, 1, struct.pack(">H", 9)), None, "function_id"))
    out.append(("sid", ground.tc(3, 31, struct.pack(">BHI", 1, 42, 100)), None, "sid"))
    return out


def check_bad_packets(ground, checks):
    for name, tc, raw, word in bad_packets(ground):
        req = ground.send(tc, raw)
        ground.wait(lambda: ground.failure(req) is not None, 3.0)
        f = ground.failure(req)
        ok = f is not None and f[0] == 2 and f[1] == CODES[name] and word in f[2]
        checks.check(f"acceptance failure: {name}", ok, f"TM[1,{f[0] if f else '-'}] {f}")


def check_refused_drives(ground, checks):
    cases = [
        ("amplitude", 111, set_drive_args(111, 2, float("nan"), 12.0, 0.0, 0.05), "amplitude_m"),
        ("piston", 112, set_drive_args(112, 7, 0.001, 12.0, 0.0, 0.05), "piston = 7"),
        ("frequency", 113, set_drive_args(113, 2, 0.001, 1e6, 0.0, 0.05), "frequency_hz"),
        ("ramp", 114, set_drive_args(114, 2, 0.001, 12.0, 0.0, 1e-4), "ramp_s"),
    ]
    refusals = []
    for name, cmd_id, args, word in cases:
        req = ground.send(ground.tc(8, 1, args))
        ground.wait(lambda: ground.failure(req) is not None, 3.0)
        f = ground.failure(req)
        st = ground.status(req)
        ok = f is not None and st.accepted == StatusField.SUCCESS and f[0] == 4 and f[1] == CODES[name] and word in f[2]
        checks.check(f"start failure: {name}", ok, f"accepted {st.accepted if st else None}, TM[1,4] {f}")
        if f is not None:
            refusals.append({"id": cmd_id, "code": f[1], "reason": f[2]})
    return refusals


def check_hk_interval(ground, checks):
    req = ground.send(ground.tc(3, 31, struct.pack(">BHI", 1, 1, 10)))
    ground.wait(lambda: ground.finished(req), 3.0)
    t0 = ground.onboard_s
    ground.wait(lambda: len([1 for (t, s, _) in ground.hk if s == 1 and t > t0]) >= 20, 5.0)
    times = [t for (t, s, _) in ground.hk if s == 1 and t > t0][:20]
    gaps = sorted(b - a for a, b in zip(times, times[1:]))
    median = gaps[len(gaps) // 2] if gaps else None
    ok = median is not None and abs(median - 0.010) < 0.002
    checks.check("housekeeping interval set by TC[3,31]", ok, f"SID 1 every {median} s after asking for 10 ms")
    req = ground.send(ground.tc(3, 31, struct.pack(">BHI", 1, 1, 100)))
    ground.wait(lambda: ground.finished(req), 3.0)


def check_stop(ground, checks):
    req = ground.send(ground.tc(8, 1, struct.pack(">HId", FN_STOP_DRIVE, 102, 0.0)))
    ground.wait(lambda: ground.status(req).completed != StatusField.UNSET, 5.0)
    st = ground.status(req)
    t0 = ground.onboard_s
    stopped = ground.wait(
        lambda: (v := hk_latest(ground, 1, t0)) is not None and v[11] == 102 and v[4] == 0.0 and v[8] == 0.0, 5.0
    )
    ok = stopped and st.completed == StatusField.SUCCESS
    checks.check("stop drive", ok, f"STOP_DRIVE id 102: {st}, SID 1 {hk_latest(ground, 1, t0)}")


def check_time_tagged(ground, checks, delay_s):
    inner = ground.tc(8, 1, set_drive_args(103, 2, 0.002, 12.0, float("nan"), 0.05))
    release_s = round((ground.onboard_s + delay_s) * 65536.0) / 65536.0
    outer = create_time_tagged_cmd(cuc_stamp(release_s), inner, apid=APID, seq_count=(ground.seq + 1) & 0x3FFF)
    ground.seq += 1
    req = ground.send(outer)
    ground.verif.add_tc(inner)
    inner_req = RequestId.from_sp_header(inner.sp_header)
    ground.wait(lambda: ground.finished(req), 3.0)
    st = ground.status(req)
    checks.check("TC[11,4] inserted", st.completed == StatusField.SUCCESS, f"{st}")
    released = ground.wait(lambda: ground.status(inner_req).completed != StatusField.UNSET, delay_s + 5.0)
    ist = ground.status(inner_req)
    accepted_at = [cuc_s(r.pus_tm.timestamp) for r in ground.reports.get(inner_req, []) if r.subservice == 1]
    ok = released and ist.completed == StatusField.SUCCESS and accepted_at and abs(accepted_at[0] - release_s) <= 0.001
    checks.check(
        "time-tagged command released at its on-board time",
        ok,
        f"release at {release_s:.6f} s, TM[1,1] of the released TC at {accepted_at}, {ist}",
    )
    return {"id": 103, "release_t_s": release_s}


def client(args):
    """tmtccmd's UDP client, or its TCP client (Space Packets back to back, found by their packet
    IDs), connected once the twin listens."""
    if args.framing == "udp":
        com = UdpClient("pus-udp", EthAddr("127.0.0.1", args.port))
        com.open()
        return com
    ids = [PacketId(PacketType.TM, True, APID)]
    t_end = time.monotonic() + args.connect_s
    while True:
        com = TcpSpacepacketsClient("pus-tcp", ids, 0.001, EthAddr("127.0.0.1", args.port))
        try:
            com.open()
            return com
        except ConnectionRefusedError:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--framing", choices=["udp", "tcp"], default="udp")
    ap.add_argument("--connect-s", type=float, default=30.0)
    ap.add_argument("--only-ping", action="store_true")
    args = ap.parse_args()
    checks = Checks()
    com = client(args)
    ground = Ground(com)
    extra = {}
    req = connect(ground, args.connect_s)
    if not checks.check("twin answers", req is not None, f"port {args.port} over {args.framing}"):
        return finish(checks, sent=ground.sent, received=ground.received)
    check_ping(ground, checks, req)
    if not args.only_ping:
        check_good_drive(ground, checks)
        check_bad_packets(ground, checks)
        extra["refusals"] = check_refused_drives(ground, checks)
        check_hk_interval(ground, checks)
        check_stop(ground, checks)
        extra["scheduled"] = check_time_tagged(ground, checks, 0.3)
    ground.pump(0.2)
    com.close()
    hk_sids = sorted({s for (_, s, _) in ground.hk})
    events = len(ground.events)
    return finish(checks, sent=ground.sent, received=ground.received, hk_sids=hk_sids, events=events, **extra)


if __name__ == "__main__":
    sys.exit(main())
