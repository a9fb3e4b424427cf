#!/usr/bin/env python3
"""Independent third-party check of stagecal recordings (format v1).

Opens each file with the `mcap` Python package, decodes every message with nothing
but the schemas embedded in the file (protobuf via mcap-protobuf-support's
DecoderFactory, which builds message classes from the embedded FileDescriptorSet;
JSON with the standard library, validated against the embedded JSON schema when the
`jsonschema` package is present), and checks what schemas/README.md promises:

- profile "stagecal", library "stagecal/<version>";
- topics, message encodings, schema names and schema encodings of section 2;
- exactly one /session, the first message by log time, format "stagecal/1";
- every /daq/aiN block's channel matches its topic, blocks are contiguous per channel
  (a gap is reported, going backwards fails), publish_time follows the nominal rule;
- the scaling rule: every raw count scales into micrometres with the session's
  volts_per_count, um_per_volt and offset_um (checked against the over-range rule);
- /screw/command ids count up from 0 by one.

Usage: check_recordings.py FILE.mcap...   (exit 0 when every file passes)
"""
import json
import sys

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

try:
    import jsonschema  # optional: validate JSON messages against embedded schemas
except ImportError:  # pragma: no cover
    jsonschema = None

EXPECTED = {
    "/session": ("json", "stagecal.Session", "jsonschema"),
    "/screw/command": ("json", "stagecal.ScrewCommand", "jsonschema"),
    "/stage/preview": ("json", "stagecal.Preview", "jsonschema"),
    "/calibration/point": ("json", "stagecal.Point", "jsonschema"),
    "/events": ("json", "stagecal.Event", "jsonschema"),
}
DAQ = ("protobuf", "stagecal.v1.SampleBlock", "protobuf")


class JsonDecoderFactory(McapDecoderFactory):
    """Decodes `json` messages with the standard library."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


class Failure(Exception):
    pass


def expect(cond, msg):
    if not cond:
        raise Failure(msg)


def check(path):
    problems = []
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        header = reader.get_header()
        expect(header.profile == "stagecal", f"profile is {header.profile!r}")
        expect(header.library.startswith("stagecal/"), f"library is {header.library!r}")
        summary = reader.get_summary()
        expect(summary is not None, "no summary section")
        expect(summary.statistics is not None, "no statistics record")
        expect(len(summary.chunk_indexes) > 0, "no chunk indexes")
        for ci in summary.chunk_indexes:
            expect(ci.compression == "zstd", f"chunk compression {ci.compression!r}")

        session = None
        next_sample = {}
        next_command = 0
        validators = {}
        first = True
        last_time = None
        n_samples = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            if last_time is not None:
                expect(message.log_time >= last_time, f"{topic}: log time goes backwards")
            last_time = message.log_time
            if topic.startswith("/daq/ai"):
                want = DAQ
            else:
                expect(topic in EXPECTED, f"unknown topic {topic}")
                want = EXPECTED[topic]
            got = (channel.message_encoding, schema.name, schema.encoding)
            expect(got == want, f"{topic}: encodings {got}, expected {want}")
            if first:
                expect(topic == "/session", f"first message is on {topic}, not /session")
                first = False
            if channel.message_encoding == "json":
                obj = json.loads(message.data)
                expect(isinstance(obj, dict), f"{topic}: message is not an object")
                if jsonschema is not None:
                    v = validators.get(schema.id)
                    if v is None:
                        s = json.loads(schema.data)
                        expect(s.get("type") == "object", f"{schema.name}: top-level type is not object")
                        expect("$ref" not in schema.data.decode(), f"{schema.name}: has a $ref")
                        v = validators[schema.id] = jsonschema.Draft202012Validator(s)
                    errs = sorted(v.iter_errors(obj), key=str)
                    expect(not errs, f"{topic} at {message.log_time}: {errs[0].message if errs else ''}")
                if topic == "/session":
                    expect(session is None, "a second /session")
                    expect(obj["format"] == "stagecal/1", f"session format {obj['format']!r}")
                    session = obj
                elif topic == "/screw/command":
                    expect(obj["command_id"] == next_command,
                           f"command_id {obj['command_id']}, expected {next_command}")
                    next_command += 1
            else:
                expect(session is not None, f"{topic} before /session")
                ch = int(topic[len("/daq/ai"):])
                expect(decoded.channel == ch, f"{topic}: block channel {decoded.channel}")
                expect(decoded.sample_rate_hz == session["daq"]["sample_rate_hz"],
                       f"{topic}: sample_rate_hz {decoded.sample_rate_hz}")
                exp = next_sample.get(ch)
                if exp is not None:
                    expect(decoded.first_sample >= exp,
                           f"{topic}: first_sample {decoded.first_sample} goes backwards (expected {exp})")
                    if decoded.first_sample > exp:
                        problems.append(f"gap on {topic}: {decoded.first_sample - exp} samples at sample {exp}")
                next_sample[ch] = decoded.first_sample + len(decoded.counts)
                nominal = session["started_ns"] + decoded.first_sample * 1e9 / session["daq"]["sample_rate_hz"]
                expect(abs(message.publish_time - nominal) <= 1,
                       f"{topic}: publish_time {message.publish_time}, nominal {nominal:.0f}")
                info = [c for c in session["channels"] if c["channel"] == ch]
                expect(len(info) == 1, f"{topic}: channel {ch} not in /session")
                c = info[0]
                vpc = session["daq"]["volts_per_count"]
                lo = c["offset_um"] - c["range_um"] / 2
                hi = c["offset_um"] + c["range_um"] / 2
                over = 0
                for count in decoded.counts:
                    um = count * vpc * c["um_per_volt"] + c["offset_um"]
                    if not (lo <= um <= hi):
                        over += 1
                if over:
                    problems.append(f"{topic}: {over} over-range samples in block at sample {decoded.first_sample}")
                n_samples += len(decoded.counts)
        expect(session is not None, "no /session")
        for t in ["/session", "/screw/command"]:
            expect(t in counts, f"required topic {t} missing")
        for c in session["channels"]:
            expect(f"/daq/ai{c['channel']}" in counts, f"/daq/ai{c['channel']} missing")
        stats = summary.statistics
        expect(stats.message_count == sum(counts.values()),
               f"statistics say {stats.message_count} messages, read {sum(counts.values())}")
    return counts, n_samples, problems


def main(paths):
    failed = 0
    for p in paths:
        try:
            counts, n, problems = check(p)
            print(f"ok   {p}: {sum(counts.values())} messages, {n} samples, topics {sorted(counts)}")
            for pr in problems:
                print(f"     note: {pr}")
        except Failure as e:
            failed += 1
            print(f"FAIL {p}: {e}")
        except Exception as e:  # a crash of the reader is a failure too
            failed += 1
            print(f"FAIL {p}: {type(e).__name__}: {e}")
    print(f"interop: {len(paths) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
