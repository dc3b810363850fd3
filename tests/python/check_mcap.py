"""Checks a teleop session recording with the standard Python MCAP reader.

    check_mcap.py FILE EXPECTED_JSON [--cut]

EXPECTED_JSON: {"topic": count, ...} as the Rust side read them.

Without --cut the file must be complete: the seeking reader opens it through its
summary section; every channel is JSON with a JSON Schema, every schema parses,
every message decodes and carries its schema's required fields, and the counts
per topic agree three ways (the summary's statistics, the messages read, the
expected ones).

With --cut (a file a killed site left behind: no summary, maybe a chunk cut
short) the non-seeking reader reads from the start until the file ends; the
messages read must match the expected counts exactly (every complete chunk,
nothing of a cut one).

Prints one JSON line with what it saw; exits 1 naming what was wrong.
"""

import json
import sys
from collections import Counter

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

TOPICS = {
    "/teleop/session",
    "/teleop/io",
    "/teleop/state",
    "/teleop/datagram/tx",
    "/teleop/datagram/rx",
    "/teleop/event",
    "/teleop/recorder",
}


def fail(msg):
    print(f"check_mcap: {msg}", file=sys.stderr)
    sys.exit(1)


def check_message(topic, schema, data, n):
    try:
        doc = json.loads(data)
    except ValueError as e:
        fail(f"{topic} message {n} is not JSON: {e}")
    if not isinstance(doc, dict):
        fail(f"{topic} message {n} is not an object")
    for key in schema.get("required", []):
        if key not in doc:
            fail(f"{topic} message {n} lacks required field {key!r}")
    for key, spec in schema.get("properties", {}).items():
        if key in doc and "enum" in spec and doc[key] not in spec["enum"]:
            fail(f"{topic} message {n}: {key} = {doc[key]!r} not in {spec['enum']}")
    return doc


def main():
    if len(sys.argv) < 3:
        fail("usage: check_mcap.py FILE EXPECTED_JSON [--cut]")
    path, expected = sys.argv[1], json.loads(sys.argv[2])
    cut = "--cut" in sys.argv[3:]
    counts = Counter()
    schemas = {}
    seen = {"first_io_tick": None, "last_io_tick": None, "roles": set()}

    def take(schema, channel, message):
        if channel.topic not in TOPICS:
            fail(f"unknown topic {channel.topic}")
        if channel.message_encoding != "json":
            fail(f"{channel.topic}: message encoding {channel.message_encoding!r}, not json")
        if schema is None or schema.encoding != "jsonschema":
            fail(f"{channel.topic}: schema encoding is not jsonschema")
        if schema.id not in schemas:
            try:
                schemas[schema.id] = json.loads(schema.data)
            except ValueError as e:
                fail(f"schema {schema.name} does not parse: {e}")
        n = counts[channel.topic]
        doc = check_message(channel.topic, schemas[schema.id], message.data, n)
        counts[channel.topic] += 1
        if channel.topic == "/teleop/io":
            if seen["last_io_tick"] is not None and doc["tick"] != seen["last_io_tick"] + 1:
                fail(f"/teleop/io ticks jump from {seen['last_io_tick']} to {doc['tick']}")
            if seen["first_io_tick"] is None:
                seen["first_io_tick"] = doc["tick"]
            seen["last_io_tick"] = doc["tick"]
        if channel.topic == "/teleop/session":
            seen["roles"].add(doc["role"])

    with open(path, "rb") as f:
        if cut:
            reader = NonSeekingReader(f, validate_crcs=True)
            stopped = None
            try:
                # In file order: sorting by log time would read everything first.
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    take(schema, channel, message)
            except (McapError, EOFError, ValueError) as e:
                stopped = f"{type(e).__name__}: {e}"
        else:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                fail("no summary section with statistics")
            stats = summary.statistics
            for schema, channel, message in reader.iter_messages():
                take(schema, channel, message)
            by_topic = Counter()
            for cid, c in stats.channel_message_counts.items():
                by_topic[summary.channels[cid].topic] += c
            if by_topic != counts:
                fail(f"summary statistics {dict(by_topic)} differ from messages read {dict(counts)}")
            if stats.message_count != sum(counts.values()):
                fail(f"summary message_count {stats.message_count} != {sum(counts.values())}")
            if stats.chunk_count < 1:
                fail("no chunk")
            stopped = None
    if dict(counts) != expected:
        fail(f"counts {dict(counts)} differ from the expected {expected}")
    if len(seen["roles"]) != 1:
        fail(f"session roles {seen['roles']}")
    print(
        json.dumps(
            {
                "counts": dict(counts),
                "first_io_tick": seen["first_io_tick"],
                "last_io_tick": seen["last_io_tick"],
                "role": next(iter(seen["roles"])),
                "cut": stopped,
            }
        )
    )


if __name__ == "__main__":
    main()
