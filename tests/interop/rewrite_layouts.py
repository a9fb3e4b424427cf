#!/usr/bin/env python3
"""Conformance of stagecal's reader with files written by another MCAP writer.

Rewrites each given recording with the Python `mcap` writer in every layout a lab's
tools produce: compression zstd, lz4 or none; chunks of 64 KiB or 1 MiB, or none;
messages in file order or every topic written in turn (chunks then overlap in time);
with a summary and indexes, or without. Then checks, with the stagecal binary:

- `replay --format json` of every indexed or in-order layout is the report of the
  original, number for number (the recording's path aside);
- `info --format json` calls every layout complete and lists its chunk compression;
- a file written topic by topic *without* indexes is refused with exit 2 and a message
  naming the log times (it cannot be put in order by streaming), never a silent
  empty report.

Usage: rewrite_layouts.py STAGECAL_BIN FILE.mcap...   (exit 0 when every layout passes)
Needs the Python packages mcap, zstandard and lz4.
"""
import json
import os
import subprocess
import sys
import tempfile
from collections import defaultdict

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer


def rewrite(src, dst, compression, chunk_size, by_topic, indexed):
    with open(src, "rb") as f:
        reader = make_reader(f)
        msgs = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=False)]
    if by_topic:
        groups = defaultdict(list)
        for item in msgs:
            groups[item[1].topic].append(item)
        # /session first (a v1 reader needs it first), then each topic in turn.
        order = sorted(groups, key=lambda t: (t != "/session", t))
        msgs = [item for topic in order for item in groups[topic]]
    with open(dst, "wb") as out:
        w = Writer(
            out,
            chunk_size=chunk_size or 1 << 20,
            compression=compression,
            use_chunking=chunk_size is not None,
            index_types=IndexType.ALL if indexed else IndexType.NONE,
            repeat_channels=indexed,
            repeat_schemas=indexed,
            use_statistics=indexed,
            use_summary_offsets=indexed,
        )
        w.start(profile="stagecal", library="python-mcap rewrite")
        schema_ids, channel_ids = {}, {}
        for schema, channel, m in msgs:
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = w.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channel_ids:
                channel_ids[channel.id] = w.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schema_ids.get(channel.schema_id, 0),
                    dict(channel.metadata),
                )
            w.add_message(
                channel_ids[channel.id],
                m.log_time,
                m.data,
                m.publish_time,
                m.sequence,
            )
        w.finish()


def run(binary, *args):
    return subprocess.run([binary, *args], capture_output=True, text=True)


def replay_json(binary, path, as_name):
    p = run(binary, "replay", "--format", "json", path)
    return p.returncode, p.stdout.replace(path, as_name), p.stderr


def main():
    binary, files = sys.argv[1], sys.argv[2:]
    layouts = []
    for comp, cname in [
        (CompressionType.ZSTD, "zstd"),
        (CompressionType.LZ4, "lz4"),
        (CompressionType.NONE, "none"),
    ]:
        for chunk in [64 << 10, 1 << 20]:
            for by_topic in [False, True]:
                layouts.append((comp, cname, chunk, by_topic, True))
    layouts.append((CompressionType.NONE, "none", None, False, True))
    layouts.append((CompressionType.ZSTD, "zstd", 64 << 10, False, False))
    failures, checked = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for src in files:
            code0, want, err0 = replay_json(binary, src, src)
            if code0 != 0:
                failures.append(f"{src}: the original replays with exit {code0}: {err0}")
                continue
            for comp, cname, chunk, by_topic, indexed in layouts:
                name = "{}-{}-{}-{}-{}.mcap".format(
                    os.path.basename(src)[:-5],
                    cname,
                    chunk or "unchunked",
                    "by-topic" if by_topic else "in-order",
                    "indexed" if indexed else "unindexed",
                )
                dst = os.path.join(tmp, name)
                rewrite(src, dst, comp, chunk, by_topic, indexed)
                code, got, err = replay_json(binary, dst, src)
                if code != 0 or got != want:
                    diff = next(
                        (
                            f"line {i + 1}: {a!r} != {b!r}"
                            for i, (a, b) in enumerate(
                                zip(got.splitlines(), want.splitlines())
                            )
                            if a != b
                        ),
                        "lengths differ",
                    )
                    failures.append(f"{name}: exit {code}, report differs ({diff}); {err.strip()}")
                info = run(binary, "info", "--format", "json", dst)
                if info.returncode != 0:
                    failures.append(f"{name}: info exit {info.returncode}: {info.stderr}")
                else:
                    facts = json.loads(info.stdout)[0]
                    if not facts["complete"]:
                        failures.append(f"{name}: info calls it incomplete: {facts['problem']}")
                    comp_facts = facts.get("compression")
                    if chunk is not None and indexed:
                        key = "" if cname == "none" else cname
                        if not comp_facts or list(comp_facts["chunks"]) != [key]:
                            failures.append(f"{name}: info lists chunks {comp_facts}")
                checked += 1
                print(f"ok   {name}" if not failures or not failures[-1].startswith(name) else f"FAIL {name}")
            # Topic by topic without indexes: a clear refusal, not an empty report.
            dst = os.path.join(tmp, "by-topic-unindexed.mcap")
            rewrite(src, dst, CompressionType.ZSTD, 64 << 10, True, False)
            p = run(binary, "replay", dst)
            if p.returncode != 2 or "more out of order" not in p.stderr or dst not in p.stderr:
                failures.append(
                    f"{src} by topic, unindexed: exit {p.returncode}, stderr {p.stderr.strip()!r}"
                )
            else:
                print(f"ok   {os.path.basename(src)} by topic, unindexed: refused ({p.stderr.strip()[:120]}...)")
            checked += 1
    for f in failures:
        print("FAIL", f, file=sys.stderr)
    print(f"rewrite_layouts: {checked} layouts checked, {len(failures)} failures")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
