#!/usr/bin/env python3
"""nidaqmx_bridge: an NI USB-4432 with ECL202 sensors, streamed into stagecal.

The acquisition process a lab runs next to `stagecal serve`. It reads the device with
NI's official `nidaqmx` package (channels, input range, sample rate, IEPE off, DC
coupling, buffer size from a TOML file, see bridge.toml), turns each read into
format-v1 messages (a `/daq/aiN` SampleBlock per channel, raw ADC codes, the real
timestamps: log time = host clock when the read returned, publish time = nominal time
of its first sample), announces and records the program's screw commands
(`/screw/command`), and streams it all as MCAP into a stream session of the daemon:

    POST /api/v1/sessions                {"source": {"kind": "stream"}}   -> id
    POST /api/v1/sessions/{id}/stream    the MCAP stream, chunked

The daemon validates the stream as its reader validates a recording and runs the
same aligner, recorder and report as for its twin; it answers when the session ended
(200 and the session, or 4xx and the reason, which this script prints). The daemon
reads only as fast as its pipeline takes blocks, so a slow daemon slows this script
down (its socket blocks); the NI driver's buffer (`buffer_s`) holds the samples
meanwhile, and when it overflows the driver stops the task: the bridge then closes
the stream without its footer, and the session ends `interrupted` with everything
received before it recorded.

`--fake` replaces the device with a generator in Python (a stage that follows the
program: a smooth move after each command, cross coupling, sensor noise), so every
line of this script but the nidaqmx calls runs without hardware; `--speed` paces
the fake faster than real time (its clock is then the simulated one).

Needs the Python packages `mcap` and `protobuf`; `nidaqmx` only without `--fake`
(imported then, not before). See README.md next to this file.
"""
import argparse
import http.client
import json
import math
import os
import random
import sys
import time
import tomllib
import urllib.parse

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.writer import CompressionType, IndexType, Writer

ROLES = ("input", "x", "y", "z", "aux")
# The USB-4432: 102.4 kS/s at most; the twin's lowest useful rate is 1000 S/s.
RATE_HZ = (1000.0, 102400.0)
# A 24-bit code over +-10 V (the fake's; the device's comes from its scaling).
FAKE_VOLTS_PER_COUNT = 20.0 / 2**24


class ConfigError(Exception):
    pass


def load_config(path):
    """The TOML file, checked: an error names the file, the field, the value, the bound."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"{path}: {e}") from e

    def get(section, key, kind, default=None, bound=None):
        table = doc.get(section, {})
        v = table.get(key, default)
        field = f"{path}: {section}.{key}"
        if v is None:
            raise ConfigError(f"{field} is missing")
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, kind) or isinstance(v, bool) and kind is not bool:
            raise ConfigError(f"{field} = {v!r}: must be a {kind.__name__}")
        if bound is not None:
            lo, hi = bound
            if not (lo <= v <= hi):
                raise ConfigError(f"{field} = {v}: must be from {lo} to {hi}")
        return v

    c = {
        "url": get("daemon", "url", str, "http://127.0.0.1:8080"),
        "token": doc.get("daemon", {}).get("token"),
        "device": get("device", "name", str, "Dev1"),
        "model": get("device", "model", str, "NI USB-4432"),
        "serial": get("device", "serial", str, ""),
        "rate": get("device", "sample_rate_hz", float, None, RATE_HZ),
        "read_s": get("device", "read_s", float, 0.1, (0.01, 1.0)),
        "buffer_s": get("device", "buffer_s", float, 2.0, (0.1, 60.0)),
        "iepe": get("device", "iepe", bool, False),
        "coupling": get("device", "coupling", str, "DC"),
        "stage_id": get("session", "stage_id", str, "FPS-01"),
        "axis": get("session", "axis", str, "x"),
        "pitch_um": get("session", "pitch_um", float, 200.0, (1e-3, 1e4)),
        "program": get("program", "name", str, "program"),
        "direction": get("program", "direction", str, "up"),
        "lead_s": get("program", "lead_s", float, 0.5, (0.0, 3600.0)),
        "interval_s": get("program", "interval_s", float, 1.0, (0.05, 3600.0)),
        "tail_s": get("program", "tail_s", float, 1.0, (0.0, 3600.0)),
    }
    if c["axis"] not in ("x", "y"):
        raise ConfigError(f"{path}: session.axis = {c['axis']!r}: must be x or y")
    if c["direction"] not in ("up", "down"):
        raise ConfigError(f"{path}: program.direction = {c['direction']!r}: must be up or down")
    if c["coupling"] not in ("DC", "AC"):
        raise ConfigError(f"{path}: device.coupling = {c['coupling']!r}: must be DC or AC")
    targets = doc.get("program", {}).get("targets_deg")
    if not isinstance(targets, list) or not targets or not all(
        isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) for t in targets
    ):
        raise ConfigError(f"{path}: program.targets_deg must be a list of 1 or more angles, degrees")
    c["targets"] = [float(t) for t in targets]
    chans = doc.get("channels")
    if not isinstance(chans, list) or not 1 <= len(chans) <= 5:
        raise ConfigError(f"{path}: channels: give 1 to 5 [[channels]] tables (the USB-4432 has 4 inputs)")
    out = []
    for i, ch in enumerate(chans):
        where = f"{path}: channels[{i}]"
        for key in ("channel", "role", "um_per_volt", "offset_um", "range_um"):
            if key not in ch:
                raise ConfigError(f"{where}.{key} is missing")
        if not isinstance(ch["channel"], int) or not 0 <= ch["channel"] <= 31:
            raise ConfigError(f"{where}.channel = {ch['channel']!r}: must be an integer from 0 to 31")
        if ch["role"] not in ROLES:
            raise ConfigError(f"{where}.role = {ch['role']!r}: must be one of {', '.join(ROLES)}")
        for key in ("um_per_volt", "offset_um", "range_um", "range_v"):
            v = ch.get(key, 10.0)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ConfigError(f"{where}.{key} = {v!r}: must be a number")
        if ch["range_um"] <= 0:
            raise ConfigError(f"{where}.range_um = {ch['range_um']}: must be positive")
        out.append(
            {
                "channel": ch["channel"],
                "role": ch["role"],
                "sensor": str(ch.get("sensor", "ECL202")),
                "range_v": float(ch.get("range_v", 10.0)),
                "um_per_volt": float(ch["um_per_volt"]),
                "offset_um": float(ch["offset_um"]),
                "range_um": float(ch["range_um"]),
            }
        )
    if len({ch["channel"] for ch in out}) != len(out):
        raise ConfigError(f"{path}: channels: an analog input is listed twice")
    if [ch["role"] for ch in out].count("input") != 1:
        raise ConfigError(f"{path}: channels: exactly one channel has role = \"input\"")
    c["channels"] = out
    return c


def sample_block_type():
    """The SampleBlock message class and its FileDescriptorSet, built without protoc
    from the same fields as schemas/stagecal/v1/sample_block.proto."""
    F = descriptor_pb2.FieldDescriptorProto
    fdp = descriptor_pb2.FileDescriptorProto(
        name="stagecal/v1/sample_block.proto", package="stagecal.v1", syntax="proto3"
    )
    m = fdp.message_type.add(name="SampleBlock")
    m.field.add(name="channel", number=1, type=F.TYPE_UINT32, label=F.LABEL_OPTIONAL)
    m.field.add(name="first_sample", number=2, type=F.TYPE_UINT64, label=F.LABEL_OPTIONAL)
    m.field.add(name="sample_rate_hz", number=3, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL)
    m.field.add(name="counts", number=4, type=F.TYPE_SFIXED32, label=F.LABEL_REPEATED)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("stagecal.v1.SampleBlock"))
    return cls, descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


def json_schema(name):
    """A topic's JSON schema: the repository's file when this script sits in it, else a
    stub naming it (the daemon records its own schemas either way)."""
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "..", "..", "schemas", name)
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return json.dumps({"$comment": f"stagecal format v1, schemas/{name}"}).encode()


class Program:
    """The program's screw commands: times (s from sample 0) and targets."""

    def __init__(self, c):
        self.c = c
        self.times = [c["lead_s"] + i * c["interval_s"] for i in range(len(c["targets"]))]
        self.duration_s = self.times[-1] + c["tail_s"]

    def planned(self):
        um = [t / 360.0 * self.c["pitch_um"] for t in self.c["targets"]]
        return {
            "commands": len(um),
            "input_from_um": min(um),
            "input_to_um": max(um),
            "duration_s": self.duration_s,
        }


class FakeDevice:
    """A stage following the program, sampled as raw codes: the input moves smoothly to
    each target (0.3 s, 50 ms after the command), the platform follows at a ratio with
    cross coupling, every sensor has 4 nm of noise."""

    MOVE_S, DELAY_S, NOISE_UM = 0.3, 0.05, 0.004
    RATIO = {"input": 1.0, "x": 0.315, "y": 0.011, "z": 0.023, "aux": 0.0}

    def __init__(self, c, program, seed):
        self.c, self.p = c, program
        self.rng = random.Random(seed)
        self.volts_per_count = FAKE_VOLTS_PER_COUNT
        self.serial = "FAKE-4432"
        self.n = 0
        um = [t / 360.0 * c["pitch_um"] for t in c["targets"]]
        self.moves = list(zip(program.times, um))
        # The stage rests 30 um short of the first target, as a screw turned to the
        # program's start from its rest does (a daemon sees that first move).
        self.start_um = um[0] - 30.0

    def input_um(self, t):
        pos = self.start_um
        for tc, target in self.moves:
            s = (t - tc - self.DELAY_S) / self.MOVE_S
            if s <= 0:
                break
            s = min(s, 1.0)
            pos = pos + (target - pos) * (3 * s * s - 2 * s * s * s)
        return pos

    def read(self, n):
        fs = self.c["rate"]
        out = [[] for _ in self.c["channels"]]
        gauss = self.rng.gauss
        for k in range(self.n, self.n + n):
            u = self.input_um(k / fs) - self.start_um
            for ch, buf in zip(self.c["channels"], out):
                base = self.start_um if ch["role"] == "input" else ch["offset_um"]
                um = base + self.RATIO[ch["role"]] * u + gauss(0.0, self.NOISE_UM)
                code = round((um - ch["offset_um"]) / (ch["um_per_volt"] * self.volts_per_count))
                buf.append(max(-(2**31), min(2**31 - 1, code)))
        self.n += n
        return out

    def close(self):
        pass


class NiDevice:
    """The USB-4432 through nidaqmx (imported here, so --fake never needs it).

    NOT TESTED on hardware here (no NI driver on the build machine): the calls follow
    the nidaqmx 1.x documentation."""

    def __init__(self, c):
        import nidaqmx  # noqa: PLC0415 - only with a device
        from nidaqmx.constants import AcquisitionType, Coupling, ExcitationSource
        from nidaqmx.stream_readers import AnalogUnscaledReader

        self.c = c
        self.task = nidaqmx.Task()
        for ch in c["channels"]:
            ai = self.task.ai_channels.add_ai_voltage_chan(
                f"{c['device']}/ai{ch['channel']}",
                min_val=-ch["range_v"],
                max_val=ch["range_v"],
            )
            ai.ai_coupling = Coupling.DC if c["coupling"] == "DC" else Coupling.AC
            # IEPE off: the ECL202 drives a voltage, it needs no current excitation.
            ai.ai_excit_src = ExcitationSource.NONE if not c["iepe"] else ExcitationSource.INTERNAL
        buffer = int(c["rate"] * c["buffer_s"])
        self.task.timing.cfg_samp_clk_timing(
            c["rate"], sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=buffer
        )
        self.task.in_stream.input_buf_size = buffer
        coeffs = self.task.ai_channels[0].ai_dev_scaling_coeff
        self.volts_per_count = float(coeffs[1])
        dev = nidaqmx.system.Device(c["device"])
        self.serial = c["serial"] or f"{dev.dev_serial_num:X}"
        self.reader = AnalogUnscaledReader(self.task.in_stream)
        self.np = __import__("numpy")
        self.task.start()

    def read(self, n):
        data = self.np.zeros((len(self.c["channels"]), n), dtype=self.np.int32)
        self.reader.read_int32(data, number_of_samples_per_channel=n, timeout=10.0)
        return [row.tolist() for row in data]

    def close(self):
        self.task.close()


class ChunkedPost:
    """A file-like sink for the MCAP writer: bytes gathered, sent as one HTTP chunk per
    `send()`, over one `POST` whose answer `finish()` returns."""

    def __init__(self, url, path, token):
        u = urllib.parse.urlsplit(url)
        if u.scheme != "http" or not u.hostname:
            raise ConfigError(f"daemon url {url!r}: only http://HOST:PORT is supported")
        self.conn = http.client.HTTPConnection(u.hostname, u.port or 80, timeout=120)
        self.conn.putrequest("POST", u.path.rstrip("/") + path)
        self.conn.putheader("Content-Type", "application/x-mcap")
        self.conn.putheader("Transfer-Encoding", "chunked")
        if token:
            self.conn.putheader("Authorization", f"Bearer {token}")
        self.conn.endheaders()
        self.buf = bytearray()
        self.pos = 0
        self.sent = 0

    def write(self, b):
        self.buf += b
        self.pos += len(b)
        return len(b)

    def tell(self):
        return self.pos

    def flush(self):
        pass

    def send(self):
        if self.buf:
            self.conn.send(b"%x\r\n" % len(self.buf) + bytes(self.buf) + b"\r\n")
            self.sent += len(self.buf)
            self.buf.clear()

    def finish(self, footer=True):
        """Ends the body (or, footer=False, stops mid-stream) and returns (status, body)."""
        if footer:
            self.send()
            self.conn.send(b"0\r\n\r\n")
        r = self.conn.getresponse()
        return r.status, r.read()


def request(url, path, body, token):
    u = urllib.parse.urlsplit(url)
    conn = http.client.HTTPConnection(u.hostname, u.port or 80, timeout=30)
    headers = {"Content-Type": "application/json"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    conn.request("POST", u.path.rstrip("/") + path, json.dumps(body), headers)
    r = conn.getresponse()
    return r.status, r.read()


def message(body):
    try:
        return json.loads(body)["error"]["message"]
    except (ValueError, KeyError, TypeError):
        return body.decode("utf-8", "replace").strip()


def run(c, args):
    program = Program(c)
    status, body = request(c["url"], "/api/v1/sessions", {"source": {"kind": "stream"}}, args.token)
    if status != 201:
        print(f"{c['url']}: the daemon refused a stream session: {status}: {message(body)}", file=sys.stderr)
        return 2
    session_id = json.loads(body)["id"]
    device = FakeDevice(c, program, args.seed) if args.fake else NiDevice(c)
    started_ns = time.time_ns()
    wall0 = time.monotonic()
    fs = c["rate"]
    session = {
        "format": "stagecal/1",
        "session_id": session_id,
        "started_ns": started_ns,
        "stage": {"id": c["stage_id"]},
        "axis": c["axis"],
        "program": {"name": c["program"], "planned": program.planned()},
        "screw": {"pitch_um": c["pitch_um"]},
        "daq": {
            "model": c["model"],
            "serial": device.serial,
            "simulated": bool(args.fake),
            "sample_rate_hz": fs,
            "volts_per_count": device.volts_per_count,
        },
        "channels": [
            {k: ch[k] for k in ("channel", "role", "sensor", "um_per_volt", "offset_um", "range_um")}
            for ch in c["channels"]
        ],
    }
    block_cls, fds = sample_block_type()
    post = ChunkedPost(c["url"], f"/api/v1/sessions/{session_id}/stream", args.token)
    w = Writer(post, use_chunking=False, compression=CompressionType.NONE, index_types=IndexType.NONE)
    w.start(profile="stagecal", library="stagecal nidaqmx_bridge")
    s_session = w.register_schema("stagecal.Session", "jsonschema", json_schema("session.schema.json"))
    s_command = w.register_schema("stagecal.ScrewCommand", "jsonschema", json_schema("screw_command.schema.json"))
    s_block = w.register_schema("stagecal.v1.SampleBlock", "protobuf", fds)
    ch_session = w.register_channel("/session", "json", s_session)
    ch_command = w.register_channel("/screw/command", "json", s_command)
    ch_daq = {ch["channel"]: w.register_channel(f"/daq/ai{ch['channel']}", "protobuf", s_block) for ch in c["channels"]}
    w.add_message(ch_session, started_ns, json.dumps(session).encode(), started_ns)
    post.send()

    def nominal_ns(k):
        return started_ns + round(k * 1e9 / fs)

    per_read = max(1, round(fs * c["read_s"]))
    total = math.ceil(program.duration_s * fs)
    first, next_cmd, seq = 0, 0, 0
    footer = True
    try:
        while first < total:
            n = min(per_read, total - first)
            if args.fake:
                # The fake's clock: the read returns when its last sample was taken.
                due = (first + n) / fs / args.speed
                time.sleep(max(0.0, wall0 + due - time.monotonic()))
            counts = device.read(n)
            log_time = time.time_ns() if not args.fake else nominal_ns(first + n) + 1_000_000
            # The commands due by the end of this read, announced and recorded first.
            while next_cmd < len(program.times) and program.times[next_cmd] * fs < first + n:
                t = nominal_ns(round(program.times[next_cmd] * fs)) if args.fake else time.time_ns()
                target = c["targets"][next_cmd]
                cmd = {"command_id": next_cmd, "axis": c["axis"], "target_deg": target, "direction": c["direction"], "cycle": 0}
                if not args.fake:
                    print(f"turn the {c['axis']} screw to {target}° ({c['direction']})", file=sys.stderr)
                w.add_message(ch_command, t, json.dumps(cmd).encode(), t, next_cmd)
                next_cmd += 1
            for ch, data in zip(c["channels"], counts):
                b = block_cls(channel=ch["channel"], first_sample=first, sample_rate_hz=fs, counts=data)
                w.add_message(ch_daq[ch["channel"]], log_time, b.SerializeToString(), nominal_ns(first), seq)
            seq += 1
            post.send()
            first += n
    except (BrokenPipeError, ConnectionResetError) as e:
        # The daemon answered before the end (it refused the stream): read why.
        print(f"the daemon stopped reading the stream: {e}", file=sys.stderr)
        footer = False
    except KeyboardInterrupt:
        print("interrupted: closing the stream without its end (the session ends interrupted)", file=sys.stderr)
        post.conn.close()
        device.close()
        return 130
    finally:
        device.close()
    if footer:
        w.finish()
    try:
        status, body = post.finish(footer)
    except (OSError, http.client.HTTPException) as e:
        print(f"{c['url']}: session {session_id}: no answer from the daemon: {e}", file=sys.stderr)
        return 1
    if status != 200:
        print(f"{c['url']}: session {session_id}: the daemon ended the stream: {status}: {message(body)}", file=sys.stderr)
        return 2
    view = json.loads(body)
    p = view.get("progress") or {}
    print(
        f"{view['state']} {session_id}: {p.get('points')} points, {p.get('samples')} samples, "
        f"{p.get('elapsed_s', 0):.1f} s of data; recording {view.get('recording')}"
    )
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "bridge.toml"))
    ap.add_argument("--to", help="the daemon's URL (overrides daemon.url)")
    ap.add_argument("--token", help="the daemon's auth_token (else daemon.token, else STAGECAL_TOKEN)")
    ap.add_argument("--fake", action="store_true", help="a generator in Python instead of the device")
    ap.add_argument("--speed", type=float, default=1.0, help="--fake only: pace, times real time (0.1 to 1000)")
    ap.add_argument("--seed", type=int, default=1, help="--fake only: the noise's seed")
    ap.add_argument("--sample-rate", type=float, help="overrides device.sample_rate_hz")
    args = ap.parse_args()
    try:
        c = load_config(args.config)
    except ConfigError as e:
        print(e, file=sys.stderr)
        return 2
    if args.to:
        c["url"] = args.to
    if args.sample_rate is not None:
        lo, hi = RATE_HZ
        if not lo <= args.sample_rate <= hi:
            print(f"--sample-rate {args.sample_rate}: must be from {lo} to {hi} Hz", file=sys.stderr)
            return 2
        c["rate"] = args.sample_rate
    if not (0.1 <= args.speed <= 1000.0) or (args.speed != 1.0 and not args.fake):
        print(f"--speed {args.speed}: must be from 0.1 to 1000, and only with --fake", file=sys.stderr)
        return 2
    args.token = args.token or c["token"] or os.environ.get("STAGECAL_TOKEN")
    try:
        return run(c, args)
    except ConfigError as e:
        print(e, file=sys.stderr)
        return 2
    except ConnectionRefusedError as e:
        print(f"{c['url']}: cannot connect: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
