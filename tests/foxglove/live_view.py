#!/usr/bin/env python3
"""A Foxglove WebSocket client (Python `websockets`, subprotocol foxglove.sdk.v1) against a
running `stagecal serve`: it watches one live session the way the Foxglove app does and
checks what it saw.

    live_view.py HTTP_URL WS_URL RECORDINGS_DIR

It connects (a fast subscriber, and a slow one that stops reading once subscribed),
starts a program session at speed 20 over HTTP, subscribes to every channel the session
advertises (its raw /daq/aiN blocks included), decodes every message with the schema the
advertisement carries (protobuf: the FileDescriptorSet, base64; JSON: the JSON Schema,
each message validated against it), and once the session's channels are unadvertised
(its end) checks:
- the session topics are those of the recording, with its schema names and encodings;
- the /calibration/point messages equal the points of the session's stored report;
- every message received is, byte for byte and with the same log time, a message of the
  session's recording on the same topic (so the live view and the file look the same);
- each /daq/aiN stream is contiguous from its first block received (nothing lost for the
  fast subscriber), and the session lost no sample though the slow subscriber lagged.

Any failure exits 1 with what differed.
"""

import base64
import json
import socket
import struct
import sys
import threading
import time
import urllib.request
import warnings

import jsonschema
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
# websockets 17 asks for `with connect(...)`; these clients live for the whole script.
warnings.filterwarnings("ignore", category=DeprecationWarning)
RECORDED = {"/session", "/screw/command", "/stage/preview", "/calibration/point", "/events"}


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def http(method, url, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read() or b"null")


class Channel:
    """One advertised channel and its decoder, built from the advertisement alone."""

    def __init__(self, ad):
        self.ad = ad
        self.topic = ad["topic"]
        enc, senc = ad["encoding"], ad.get("schemaEncoding")
        if enc == "protobuf":
            if senc != "protobuf":
                fail(f"{self.topic}: protobuf messages with schema encoding {senc!r}")
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ad["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in fds.file:
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(ad["schemaName"]))
            self.decode = cls.FromString
        elif enc == "json":
            if senc != "jsonschema":
                fail(f"{self.topic}: json messages with schema encoding {senc!r}")
            validator = jsonschema.Draft202012Validator(json.loads(ad["schema"]))

            def decode(data, v=validator, topic=self.topic):
                obj = json.loads(data)
                errors = list(v.iter_errors(obj))
                if errors:
                    fail(f"{topic}: a message does not match its advertised schema: {errors[0].message}")
                return obj

            self.decode = decode
        else:
            fail(f"{self.topic}: unexpected message encoding {enc!r}")

    def name(self, prefix):
        return self.topic[len(prefix):]


class Viewer:
    """A Foxglove client: reads advertisements, subscribes to one session's channels."""

    def __init__(self, url, slow=False):
        sock = None
        if slow:
            # A small receive buffer: a reader that stops reading fills it at once, and
            # the server's outbox for it soon after.
            host, port = url.removeprefix("ws://").rsplit(":", 1)
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect((host, int(port)))
        self.ws = connect(url, sock=sock, subprotocols=[SUBPROTOCOL], max_size=None,
                          open_timeout=10, max_queue=4 if slow else 1024)
        if self.ws.subprotocol != SUBPROTOCOL:
            fail(f"negotiated subprotocol {self.ws.subprotocol!r}, expected {SUBPROTOCOL}")
        self.slow = slow
        # Subscribes as channels come (the slow one subscribes once, by hand: a client
        # that is not reading could not take the answers to more).
        self.auto = not slow
        self.session_id = None
        self.channels = {}      # channel id -> Channel (all advertised)
        self.subs = {}          # subscription id -> Channel
        self.ended = set()      # unadvertised channel ids of the session
        self.raw = []           # (subscription id, log_time, data), decoded at the end
        self.received = []      # (channel, log_time, data, decoded)
        self.next_sub = 1

    def mine(self, ch):
        return ch.ad.get("metadata", {}).get("session_id") == self.session_id

    def subscribe_pending(self):
        todo = [cid for cid, ch in self.channels.items()
                if self.mine(ch) and cid not in {c.ad["id"] for c in self.subs.values()}]
        if not todo:
            return 0
        subs = []
        for cid in todo:
            subs.append({"id": self.next_sub, "channelId": cid})
            self.subs[self.next_sub] = self.channels[cid]
            self.next_sub += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return len(todo)

    def handle(self, msg):
        if isinstance(msg, str):
            m = json.loads(msg)
            op = m.get("op")
            if op == "advertise":
                for ad in m["channels"]:
                    self.channels[ad["id"]] = Channel(ad)
                if self.session_id is not None and self.auto:
                    self.subscribe_pending()
            elif op == "unadvertise":
                for cid in m["channelIds"]:
                    ch = self.channels.get(cid)
                    if ch is not None and self.mine(ch):
                        self.ended.add(cid)
            elif op == "status" and m.get("message", "").startswith("Unknown channel ID: "):
                # The SDK queues an advertisement before it registers the channel for
                # the client: a subscription sent back at once can arrive in between.
                # Subscribe again.
                cid = int(m["message"].rsplit(" ", 1)[1])
                self.subs = {k: c for k, c in self.subs.items() if c.ad["id"] != cid}
                if self.auto:
                    time.sleep(0.05)
                    self.subscribe_pending()
            elif op == "status" and m.get("level", 0) >= 2:
                fail(f"the server reports an error: {m.get('message')}")
            return
        if msg[0] != 1:
            return
        # Kept as it came: decoding waits until the session ended, so this subscriber
        # reads as fast as the socket delivers.
        sub, log_time = struct.unpack_from("<IQ", msg, 1)
        self.raw.append((sub, log_time, bytes(msg[13:])))

    def decode_all(self):
        for sub, log_time, data in self.raw:
            ch = self.subs.get(sub)
            if ch is None:
                fail(f"a message for unknown subscription {sub}")
            self.received.append((ch, log_time, data, ch.decode(data)))

    def done(self):
        mine = [cid for cid, ch in self.channels.items() if self.mine(ch)]
        return bool(mine) and all(cid in self.ended for cid in mine)

    def run_until_done(self, deadline):
        while not self.done():
            if time.monotonic() > deadline:
                fail("the session's channels were not unadvertised in time (the session did not end?)")
            try:
                self.handle(self.ws.recv(timeout=1))
            except TimeoutError:
                pass

    def start(self, session_id):
        self.session_id = session_id
        if self.auto:
            self.subscribe_pending()


def main():
    if len(sys.argv) != 4:
        fail("usage: live_view.py HTTP_URL WS_URL RECORDINGS_DIR")
    base, ws_url, recordings = sys.argv[1:]
    fast = Viewer(ws_url)
    slow = Viewer(ws_url, slow=True)
    for v in (fast, slow):
        first = json.loads(v.ws.recv(timeout=10))
        if first.get("op") != "serverInfo":
            fail(f"first message is {first.get('op')!r}, expected serverInfo")
    body = {
        "kind": "program",
        # 30 targets: about 4000 messages, more than the slow subscriber's outbox and
        # socket hold.
        "source": {"kind": "sim", "preset": "paper-x", "seed": 17, "speed": 20,
                   "targets_um": [10 + 330 * i / 29 for i in range(30)]},
        "record": True,
    }
    t0 = time.monotonic()
    created = http("POST", f"{base}/api/v1/sessions", body)
    sid = created["id"]
    fast.start(sid)
    slow.start(sid)
    # The slow subscriber reads its advertisements, subscribes (a moment after them, out
    # of the SDK's race above), then stops reading: its outbox in the daemon fills while
    # the session runs.
    until = time.monotonic() + 10
    while len([c for c in slow.channels.values() if slow.mine(c)]) < 6:
        if time.monotonic() > until:
            fail("the slow subscriber saw no channel of the session")
        try:
            slow.handle(slow.ws.recv(timeout=0.5))
        except TimeoutError:
            pass
    time.sleep(0.2)
    slow.subscribe_pending()
    fast.run_until_done(time.monotonic() + 240)
    elapsed = time.monotonic() - t0
    fast.decode_all()
    # The slow subscriber reads what it was left: less than all (it was dropped from).
    while True:
        try:
            slow.handle(slow.ws.recv(timeout=2))
        except TimeoutError:
            break
    if not 0 < len(slow.raw) < len(fast.raw):
        fail(f"the slow subscriber got {len(slow.raw)} messages, the fast one {len(fast.raw)}: "
             "it was not dropped from")

    # The session as stored.
    for _ in range(100):
        view = http("GET", f"{base}/api/v1/sessions/{sid}")
        if view["state"] != "running" and view.get("report"):
            break
        time.sleep(0.1)
    if view["state"] != "finished":
        fail(f"session {sid} ended {view['state']}: {view.get('error')}")
    progress = view.get("progress") or {}
    if progress.get("dropped_samples", 0) != 0:
        fail(f"the session lost {progress['dropped_samples']} samples with a slow subscriber")
    report_points = view["report"]["runs"][0]["points"]

    # Topics: the session's, each with the recording's schema name and encodings.
    prefix = ""
    mine = [ch for ch in fast.channels.values() if fast.mine(ch)]
    sess = [ch for ch in mine if ch.topic.endswith("/session") and ch.topic != "/session"]
    if sess:
        prefix = sess[0].topic[: -len("/session")]
    names = {ch.name(prefix) for ch in mine}
    if not RECORDED <= names or not any(n.startswith("/daq/ai") for n in names):
        fail(f"advertised topics {sorted(names)}: expected {sorted(RECORDED)} and /daq/aiN")

    by_topic = {}
    for ch, log_time, data, obj in fast.received:
        by_topic.setdefault(ch.name(prefix), []).append((log_time, data, obj))
    # Points captured before the subscription are sent first on subscribing; one logged
    # while the subscription was being made may come twice (the same message). In
    # log-time order, as a plot shows them.
    seen = {}
    for log_time, data, obj in by_topic.get("/calibration/point", []):
        seen[(log_time, data)] = obj
    points = [seen[k] for k in sorted(seen)]
    if points != report_points:
        fail(f"{len(points)} points received, the stored report has {len(report_points)}; "
             f"first difference: {next((p, q) for p, q in zip(points + [None] * 99, report_points + [None] * 99) if p != q)}")
    if not by_topic.get("/session"):
        fail("no /session message (it is sent again to each new subscriber)")
    if by_topic["/session"][0][2]["session_id"] != sid:
        fail("the /session header is another session's")

    # Byte for byte and log time for log time, the recording's messages.
    recorded = {}
    with open(f"{recordings}/{sid}.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            recorded.setdefault(channel.topic, set()).add((message.log_time, bytes(message.data)))
            for ch in mine:
                if ch.name(prefix) == channel.topic:
                    if (ch.ad["schemaName"], ch.ad["encoding"], ch.ad.get("schemaEncoding")) != (
                            schema.name, channel.message_encoding, schema.encoding):
                        fail(f"{channel.topic}: advertised {ch.ad['schemaName']}/{ch.ad['encoding']}, "
                             f"recorded {schema.name}/{channel.message_encoding}")
    total = 0
    for topic, msgs in by_topic.items():
        for log_time, data, _ in msgs:
            total += 1
            if (log_time, data) not in recorded.get(topic, ()):
                fail(f"{topic}: a message at log time {log_time} is not in the recording as received")

    # Raw blocks: contiguous from the first received, per channel.
    blocks = 0
    for topic, msgs in by_topic.items():
        if not topic.startswith("/daq/ai"):
            continue
        nxt = None
        for log_time, _, b in msgs:
            if nxt is not None and b.first_sample != nxt:
                fail(f"{topic}: block at sample {b.first_sample}, expected {nxt}: the fast subscriber lost blocks")
            nxt = b.first_sample + len(b.counts)
            blocks += 1
    if blocks == 0:
        fail("no raw /daq/aiN block received while subscribed")
    slow.ws.close()
    fast.ws.close()
    print(f"foxglove live view: session {sid} (prefix {prefix or '(none)'}) in {elapsed:.1f} s: "
          f"{total} messages decoded on {len(by_topic)} topics, {len(points)} points equal to the "
          f"stored report, {blocks} raw blocks contiguous; a slow subscriber got {len(slow.raw)} "
          f"and the session lost no sample")


if __name__ == "__main__":
    main()
