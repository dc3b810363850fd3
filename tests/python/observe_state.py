#!/usr/bin/env python3
"""A third-party observer of a teleop cell, written from the README alone.

    observe_state.py ENDPOINT CELL [--mode client|peer] [--seconds S] [--site slave|master]

Opens a Zenoh session (eclipse-zenoh, the Python binding of the Zenoh the sites
use) connected to ENDPOINT (e.g. tcp/127.0.0.1:7447), subscribes to
`teleop/<CELL>/state` (or `teleop/<CELL>/state/master` with --site master),
waits up to --wait seconds for the first sample and then collects samples for
--seconds. Every sample is decoded as the JSON state document of the README
and every documented field is checked: its type, its range, and what must hold
from one sample to the next. Prints one JSON line summarizing what it saw and
exits 0; on no sample, or on any missing or wrong field, prints what was wrong
on stderr and exits 1.
"""

import argparse
import json
import math
import re
import sys
import threading
import time

import zenoh

MODES = {"waiting_for_start", "following", "clutched", "holding", "estopped", "force_limited"}
LINKS = {"connecting", "engaged", "degraded", "lost"}
PACKETS = ("sent", "received", "accepted", "lost", "refused")
VECTORS = ("pose", "force", "tracking_error")
DOCUMENTED = {
    "site", "cell", "tick", "t_ns", "mode", "link", "session", "estop", "rtt_ms",
    "since_packet_ms", "packets", "loss", "buffer_fill", "port_energy_j",
    "passivity_margin_j", "pose", "force", "tracking_error", "contact",
    "deadline_misses",
}
SESSION = re.compile(r"^[0-9a-fA-F]{16}$")


class Invalid(Exception):
    pass


def is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def is_num(v):
    return (isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(v))


def need(doc, key, check, what):
    if key not in doc:
        raise Invalid(f"field {key!r} is missing")
    v = doc[key]
    if not check(v):
        raise Invalid(f"field {key!r} = {v!r}: expected {what}")
    return v


def validate(doc, site, cell):
    """Checks one state document on its own; returns it."""
    if not isinstance(doc, dict):
        raise Invalid(f"the document is a {type(doc).__name__}, not a JSON object")
    need(doc, "site", lambda v: v == site, f"{site!r}")
    need(doc, "cell", lambda v: v == cell, f"{cell!r}")
    need(doc, "tick", lambda v: is_int(v) and v >= 0, "an integer >= 0")
    need(doc, "t_ns", lambda v: is_int(v) and v > 0, "an integer > 0 (CLOCK_MONOTONIC, ns)")
    need(doc, "mode", lambda v: v in MODES, f"one of {sorted(MODES)}")
    need(doc, "link", lambda v: v in LINKS, f"one of {sorted(LINKS)}")
    need(doc, "session", lambda v: isinstance(v, str) and SESSION.match(v),
         "16 hex digits")
    need(doc, "estop", lambda v: isinstance(v, bool), "a bool")
    need(doc, "rtt_ms", lambda v: is_num(v) and v >= 0, "a number >= 0")
    need(doc, "since_packet_ms", lambda v: v is None or (is_num(v) and v >= 0),
         "null or a number >= 0")
    p = need(doc, "packets", lambda v: isinstance(v, dict), "an object")
    for k in PACKETS:
        need(p, k, lambda v: is_int(v) and v >= 0, "an integer >= 0 (in packets)")
    if p["accepted"] + p["refused"] > p["received"]:
        raise Invalid(f"packets {p}: accepted + refused > received")
    loss = need(doc, "loss", lambda v: is_num(v) and 0.0 <= v <= 1.0, "a number in [0, 1]")
    denom = p["lost"] + p["accepted"]
    want = p["lost"] / denom if denom else 0.0
    if abs(loss - want) > 1e-9:
        raise Invalid(f"loss {loss} is not lost / (lost + accepted) = {want}")
    need(doc, "buffer_fill", lambda v: is_num(v) and 0.0 <= v <= 1.0, "a number in [0, 1]")
    need(doc, "port_energy_j", is_num, "a finite number")
    need(doc, "passivity_margin_j", lambda v: v is None or is_num(v), "null or a finite number")
    for k in VECTORS:
        need(doc, k, lambda v: isinstance(v, list) and len(v) == 6 and all(map(is_num, v)),
             "an array of 6 finite numbers")
    need(doc, "contact", lambda v: isinstance(v, bool), "a bool")
    need(doc, "deadline_misses", lambda v: is_int(v) and v >= 0, "an integer >= 0")
    return doc


def validate_sequence(prev, doc):
    """What must hold between consecutive samples of one publisher."""
    if doc["tick"] <= prev["tick"]:
        raise Invalid(f"tick did not advance: {prev['tick']} then {doc['tick']} "
                      "(each sample is a newer tick)")
    if doc["t_ns"] < prev["t_ns"]:
        raise Invalid(f"t_ns went back from {prev['t_ns']} to {doc['t_ns']}")
    if doc["deadline_misses"] < prev["deadline_misses"]:
        raise Invalid(f"deadline_misses went back from {prev['deadline_misses']} "
                      f"to {doc['deadline_misses']}")
    if doc["session"] == prev["session"]:
        for k in PACKETS:
            if doc["packets"][k] < prev["packets"][k]:
                raise Invalid(f"packets.{k} went back from {prev['packets'][k]} to "
                              f"{doc['packets'][k]} in session {doc['session']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("endpoint", help="a Zenoh endpoint of the cell, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("cell", help="the cell ([site] cell)")
    ap.add_argument("--mode", choices=("client", "peer"), default="client")
    ap.add_argument("--site", choices=("slave", "master"), default="slave")
    ap.add_argument("--seconds", type=float, default=3.0,
                    help="how long to collect after the first sample [3]")
    ap.add_argument("--wait", type=float, default=10.0,
                    help="how long to wait for the first sample [10]")
    args = ap.parse_args()

    def fail(msg):
        print(f"observe_state: {msg}", file=sys.stderr)
        sys.exit(1)

    key = f"teleop/{args.cell}/state" + ("/master" if args.site == "master" else "")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(args.mode))
    conf.insert_json5("connect/endpoints", json.dumps([args.endpoint]))
    # Explicit endpoints only, as the sites: no multicast, no gossip.
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "5000")
    conf.insert_json5("connect/exit_on_failure", "true")
    if args.mode == "peer":
        conf.insert_json5("listen/endpoints", "[]")

    received = []  # (arrival CLOCK_MONOTONIC ns, key, encoding, payload bytes)
    lock = threading.Lock()
    first = threading.Event()

    def on_sample(s):
        item = (time.monotonic_ns(), str(s.key_expr), str(s.encoding), s.payload.to_bytes())
        with lock:
            received.append(item)
        first.set()

    try:
        session = zenoh.open(conf)
    except Exception as e:  # zenoh.ZError: the endpoint did not answer
        fail(f"cannot open a Zenoh {args.mode} session to {args.endpoint}: {e}")
    try:
        sub = session.declare_subscriber(key, on_sample)
        if not first.wait(args.wait):
            fail(f"no sample on {key} within {args.wait} s (connected to {args.endpoint} "
                 f"as a {args.mode})")
        time.sleep(args.seconds)
        sub.undeclare()
    finally:
        session.close()
    with lock:
        samples = list(received)

    docs, errors = [], []
    prev = None
    for i, (arrival, k, enc, payload) in enumerate(samples):
        try:
            if k != key:
                raise Invalid(f"key {k!r}, expected {key!r}")
            if not enc.startswith("application/json"):
                raise Invalid(f"encoding {enc!r}, expected application/json")
            try:
                doc = json.loads(payload.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as e:
                raise Invalid(f"not JSON ({e}): {payload[:200]!r}")
            validate(doc, args.site, args.cell)
            if prev is not None:
                validate_sequence(prev, doc)
            prev = doc
            docs.append((arrival, doc))
        except Invalid as e:
            errors.append(f"sample {i}: {e}")
    if errors:
        more = f" (and {len(errors) - 10} more)" if len(errors) > 10 else ""
        fail(f"{len(errors)} of {len(samples)} samples on {key} are wrong{more}:\n  "
             + "\n  ".join(errors[:10]))

    (a0, d0), (a1, d1) = docs[0], docs[-1]
    span_s = (a1 - a0) / 1e9
    count = lambda field: {v: sum(1 for _, d in docs if d[field] == v)
                           for v in sorted({d[field] for _, d in docs})}
    ticks = [d["tick"] for _, d in docs]
    # Arrival minus the sender's t_ns: a delay only when both run on one host.
    delays = sorted((a - d["t_ns"]) / 1e6 for a, d in docs)
    extra = sorted({k for _, d in docs for k in d} - DOCUMENTED)
    summary = {
        "ok": True,
        "key": key,
        "zenoh": zenoh.__dict__.get("__version__") or _dist_version(),
        "mode": args.mode,
        "samples": len(docs),
        "span_s": round(span_s, 6),
        "rate_hz": round((len(docs) - 1) / span_s, 3) if span_s > 0 else None,
        "repeated_ticks": sum(1 for a, b in zip(ticks, ticks[1:]) if a == b),
        "links": count("link"),
        "modes": count("mode"),
        "sessions": sorted({d["session"] for _, d in docs}),
        "contact_samples": sum(1 for _, d in docs if d["contact"]),
        "estop_samples": sum(1 for _, d in docs if d["estop"]),
        "extra_fields": extra,
        "same_host_delay_ms": {"median": round(delays[len(delays) // 2], 3),
                               "max": round(delays[-1], 3)},
        "first": {"arrival_ns": a0, "tick": d0["tick"], "t_ns": d0["t_ns"],
                  "packets": d0["packets"], "deadline_misses": d0["deadline_misses"]},
        "last": {"arrival_ns": a1, "tick": d1["tick"], "t_ns": d1["t_ns"],
                 "packets": d1["packets"], "link": d1["link"], "mode": d1["mode"],
                 "session": d1["session"], "estop": d1["estop"], "loss": d1["loss"],
                 "rtt_ms": d1["rtt_ms"], "since_packet_ms": d1["since_packet_ms"],
                 "deadline_misses": d1["deadline_misses"],
                 "port_energy_j": d1["port_energy_j"]},
    }
    print(json.dumps(summary), flush=True)


def _dist_version():
    try:
        from importlib.metadata import version
        return version("eclipse-zenoh")
    except Exception:
        return None


if __name__ == "__main__":
    main()
