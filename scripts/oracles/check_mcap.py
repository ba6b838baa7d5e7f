#!/usr/bin/env python3
"""Checks that an MCAP recording follows the rosbag2 convention of the ICD and decodes in ROS 2
tooling's own Python reader.

Usage: check_mcap.py FILE [--expect-topic TOPIC ...] [--expect-metadata NAME ...]

Checks: header profile `ros2`; a summary with statistics and chunk indexes, chunks compressed
with zstd and indexed; schemas encoded `ros2msg`; channels encoded `cdr`, each with
`offered_qos_profiles` and a `topic_type_hash` (RIHS01); EVERY message decodes with
mcap_ros2's DecoderFactory (CRCs validated); log times non-decreasing per topic (file order);
message counts agree with the summary's statistics; every expected topic has messages and every
expected metadata record is present. Prints a per-topic table; exits 1 listing every failure,
2 if the file cannot be read at all. Run it with ./.venv/bin/python (scripts/setup-python.sh).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import defaultdict

try:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
except ImportError as e:  # pragma: no cover - environment problem
    print(
        f"check_mcap: {e}; run scripts/setup-python.sh and use ./.venv/bin/python",
        file=sys.stderr,
    )
    sys.exit(2)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
COMPRESSION = "zstd"
QOS_KEY = "offered_qos_profiles"
HASH_KEY = "topic_type_hash"
HASH_RE = re.compile(r"^RIHS01_[0-9a-f]{64}$")
MAX_REPORTED = 20  # failures of one kind shown before summarising


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="the .mcap file")
    parser.add_argument(
        "--expect-topic",
        action="append",
        default=[],
        metavar="TOPIC",
        help="a topic that must be present with at least one message (repeatable)",
    )
    parser.add_argument(
        "--expect-metadata",
        action="append",
        default=[],
        metavar="NAME",
        help="a metadata record name that must be present, e.g. spacegrains (repeatable)",
    )
    args = parser.parse_args()

    failures: list[str] = []
    decode_failures: list[str] = []
    order_failures: list[str] = []

    try:
        stream = open(args.file, "rb")
    except OSError as e:
        print(f"check_mcap: cannot open {args.file}: {e}", file=sys.stderr)
        return 2

    with stream:
        try:
            reader = make_reader(stream, validate_crcs=True)
            header = reader.get_header()
            summary = reader.get_summary()
        except Exception as e:  # noqa: BLE001 - any reader error means an unreadable file
            print(
                f"check_mcap: {args.file} is not a readable MCAP: {type(e).__name__}: {e}",
                file=sys.stderr,
            )
            return 2

        if header.profile != PROFILE:
            failures.append(f"header profile is {header.profile!r}, expected {PROFILE!r}")
        if summary is None:
            print(
                f"check_mcap: {args.file} has no summary section (recording not finished?)",
                file=sys.stderr,
            )
            return 2

        for schema in summary.schemas.values():
            if schema.encoding != SCHEMA_ENCODING:
                failures.append(
                    f"schema {schema.name!r} has encoding {schema.encoding!r}, "
                    f"expected {SCHEMA_ENCODING!r}"
                )
        for channel in summary.channels.values():
            where = f"channel {channel.id} ({channel.topic})"
            if channel.message_encoding != MESSAGE_ENCODING:
                failures.append(
                    f"{where} has message encoding {channel.message_encoding!r}, "
                    f"expected {MESSAGE_ENCODING!r}"
                )
            if channel.schema_id == 0 or channel.schema_id not in summary.schemas:
                failures.append(f"{where} has no schema")
            if not channel.metadata.get(QOS_KEY, "").strip():
                failures.append(f"{where} lacks metadata {QOS_KEY!r}")
            type_hash = channel.metadata.get(HASH_KEY)
            if type_hash is None:
                failures.append(f"{where} lacks metadata {HASH_KEY!r}")
            elif not HASH_RE.match(type_hash):
                failures.append(f"{where} has {HASH_KEY} {type_hash!r}, not RIHS01_<64 hex>")

        stats = summary.statistics
        if stats is None:
            failures.append("summary has no statistics record")
        if stats is not None and stats.message_count > 0 and not summary.chunk_indexes:
            failures.append("messages are not chunked (no chunk indexes in the summary)")
        indexed_channels: set[int] = set()
        for index in summary.chunk_indexes:
            if index.compression != COMPRESSION:
                failures.append(
                    f"chunk at offset {index.chunk_start_offset} is compressed with "
                    f"{index.compression!r}, expected {COMPRESSION!r}"
                )
            indexed_channels.update(index.message_index_offsets)
        # A chunk may hold only schemas and channels; but every channel with messages must be
        # found through some chunk's message index.
        if stats is not None:
            for channel_id, count in stats.channel_message_counts.items():
                if count > 0 and channel_id not in indexed_channels:
                    failures.append(f"channel {channel_id} has messages but no message index")

        counts: dict[str, int] = defaultdict(int)
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        types: dict[str, str] = {}
        for channel in summary.channels.values():
            counts[channel.topic] += 0
            schema = summary.schemas.get(channel.schema_id)
            types[channel.topic] = schema.name if schema else "?"

        # File order, not log-time order, so that the monotonicity check sees what was written.
        # Decoding is done here per message so that one bad message does not hide the rest.
        decoder_factory = DecoderFactory()
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topic = channel.topic
                counts[topic] += 1
                try:
                    decoder = decoder_factory.decoder_for(channel.message_encoding, schema)
                    if decoder is None:
                        raise ValueError("no ROS 2 decoder for this channel/schema")
                    decoder(message.data)
                except Exception as e:  # noqa: BLE001 - report which message failed and why
                    decode_failures.append(
                        f"{topic}: message seq {message.sequence} at log time "
                        f"{message.log_time} does not decode: {type(e).__name__}: {e}"
                    )
                if topic in last and message.log_time < last[topic]:
                    order_failures.append(
                        f"{topic}: log time goes back from {last[topic]} to {message.log_time} "
                        f"(seq {message.sequence})"
                    )
                first.setdefault(topic, message.log_time)
                last[topic] = message.log_time
        except Exception as e:  # noqa: BLE001 - a broken chunk, bad CRC, ...
            failures.append(f"reading messages failed: {type(e).__name__}: {e}")

        if stats is not None:
            for channel_id, expected in stats.channel_message_counts.items():
                channel = summary.channels.get(channel_id)
                topic = channel.topic if channel else f"<channel {channel_id}>"
                if counts.get(topic, 0) != expected:
                    failures.append(
                        f"{topic}: {counts.get(topic, 0)} messages read, statistics say {expected}"
                    )
            if sum(counts.values()) != stats.message_count:
                failures.append(
                    f"{sum(counts.values())} messages read, statistics say {stats.message_count}"
                )

        for topic in args.expect_topic:
            if topic not in counts:
                failures.append(f"expected topic {topic} is not in the recording")
            elif counts[topic] == 0:
                failures.append(f"expected topic {topic} has no messages")

        metadata_names = {index.name for index in summary.metadata_indexes}
        for name in args.expect_metadata:
            if name not in metadata_names:
                failures.append(f"expected metadata record {name!r} is not in the recording")

    for group in (decode_failures, order_failures):
        failures.extend(group[:MAX_REPORTED])
        if len(group) > MAX_REPORTED:
            failures.append(f"... and {len(group) - MAX_REPORTED} more like the above")

    width = max([len("topic")] + [len(t) for t in counts])
    type_width = max([len("type")] + [len(t) for t in types.values()])
    print(f"{args.file}: profile {header.profile!r}, library {header.library!r}")
    print(f"{'topic':<{width}}  {'type':<{type_width}}  {'messages':>9}  first_ns..last_ns")
    for topic in sorted(counts):
        span = f"{first[topic]}..{last[topic]}" if topic in first else "-"
        print(f"{topic:<{width}}  {types.get(topic, '?'):<{type_width}}  {counts[topic]:>9}  {span}")
    print(f"{'total':<{width}}  {'':<{type_width}}  {sum(counts.values()):>9}")

    if failures:
        print(f"check_mcap: FAILED, {len(failures)} problem(s) in {args.file}:", file=sys.stderr)
        for failure in failures:
            print(f"  - {failure}", file=sys.stderr)
        return 1
    print(f"check_mcap: OK ({sum(counts.values())} messages decoded)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
