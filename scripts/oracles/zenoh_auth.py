#!/usr/bin/env python3
"""Clients of the twin's Zenoh command authority (config/zenoh-peer-tls-loopback.json5), with the
PyPI `eclipse-zenoh` client: which identities can open a session, watch the telemetry, put a
DriveCommand and call SetDrive.

Run by bridge/tests/zenoh_auth.rs inside a private network namespace (loopback only):

    zenoh_auth.py SPEC.json

SPEC.json (written by the Rust test):

    {"endpoint": "tls/127.0.0.1:PORT", "telemetry_s": 10, "query_timeout_s": 2,
     "command_key": KEY, "set_key": KEY,
     "identities": [{"name": N, "endpoint": optional override, "ca": PEM path or null,
                     "cert": PEM path or null, "key": PEM path or null,
                     "command_hex": CDR, "request_hex": CDR}, ...]}

For each identity in turn the script opens a client session (mutual TLS with that certificate
when one is given; multicast scouting off), subscribes to `**` and waits for one sample, puts
the DriveCommand 10 times (50 ms apart), sends the SetDrive query once and counts the replies,
then closes the session. The payloads are opaque here: the Rust side encoded them and decodes
what reaches the twin. It prints one line `RESULT <json>`:

    {"<name>": {"connected": bool, "error": str, "telemetry": n, "puts": n,
                "replies": n, "reply_errors": n}, ...}

and exits 0: the verdicts are the Rust test's (what the twin received, what came back here).
"""

import json
import sys
import threading
import time

from oracle_common import log, zenoh_config

PUTS = 10
PUT_GAP_S = 0.05


def session_for(identity, endpoint):
    import zenoh

    conf = zenoh_config("client", connect=[identity.get("endpoint") or endpoint])
    if identity.get("cert"):
        tls = {
            "root_ca_certificate": identity["ca"],
            "enable_mtls": True,
            "connect_private_key": identity["key"],
            "connect_certificate": identity["cert"],
            "verify_name_on_connect": True,
        }
        for name, value in tls.items():
            conf.insert_json5(f"transport/link/tls/{name}", json.dumps(value))
    return zenoh.open(conf)


def exercise(identity, spec):
    out = {"connected": False, "error": "", "telemetry": 0, "puts": 0, "replies": 0, "reply_errors": 0}
    try:
        session = session_for(identity, spec["endpoint"])
    except Exception as e:  # noqa: BLE001 - a refused session is the expected outcome for some
        out["error"] = str(e)
        log(f"{identity['name']}: no session: {e}")
        return out
    out["connected"] = True
    heard = threading.Event()
    count = [0]

    def on_sample(_sample):
        count[0] += 1
        heard.set()

    sub = session.declare_subscriber("**", on_sample)
    heard.wait(spec["telemetry_s"])
    command = bytes.fromhex(identity["command_hex"])
    for _ in range(PUTS):
        session.put(spec["command_key"], command)
        out["puts"] += 1
        time.sleep(PUT_GAP_S)
    request = bytes.fromhex(identity["request_hex"])
    for reply in session.get(spec["set_key"], payload=request, timeout=spec["query_timeout_s"]):
        if reply.ok is not None:
            out["replies"] += 1
        else:
            out["reply_errors"] += 1
    out["telemetry"] = count[0]
    sub.undeclare()
    session.close()
    log(f"{identity['name']}: {out}")
    return out


def main():
    spec = json.load(open(sys.argv[1]))
    result = {i["name"]: exercise(i, spec) for i in spec["identities"]}
    print("RESULT " + json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
