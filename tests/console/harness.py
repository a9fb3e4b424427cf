"""What the console's browser scripts share: a daemon started on 127.0.0.1:0 in a
temp directory (and restarted on the same port), Debian's chromium driven by
Playwright (nothing downloaded: `executable_path=/usr/bin/chromium`), and a small
HTTP client for the API.

A daemon is started as .ci/schemathesis.sh and tests/nightly_page.sh start theirs:
a config in the work directory, `serve --bind 127.0.0.1:0`, the URL read from its
`stagecal serve: listening on http://...` (or `https://`) line.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import time
import urllib.error
import urllib.request

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path():
    for p in (os.environ.get("CONSOLE_BROWSER"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser")):
        if p and os.path.exists(p):
            return p
    raise SystemExit("console tests: FAILED: chromium is not installed (Debian: apt-get install chromium)")


class Daemon:
    """A `stagecal serve` in `work`, with its own recordings, store and reports."""

    def __init__(self, binary, work, token=None, preview_hz=None, extra="", cafile=None):
        self.binary = binary
        self.work = work
        self.token = token
        # The certificate an HTTPS daemon (`tls_cert` in `extra`) is trusted by.
        self.ssl = None
        if cafile:
            import ssl
            self.ssl = ssl.create_default_context(cafile=cafile)
        os.makedirs(work, exist_ok=True)
        self.config = os.path.join(work, "stagecal.toml")
        with open(self.config, "w") as f:
            f.write("[daemon]\n")
            f.write(f'recordings_dir = "{work}/recordings"\n')
            f.write(f'data_dir = "{work}/var"\n')
            f.write("max_sessions = 4\n")
            f.write("flush_interval_s = 0.25\n")
            if token:
                f.write(f'auth_token = "{token}"\n')
            f.write(f'[nightly]\nout_dir = "{work}/reports"\n')
            if preview_hz is not None:
                f.write(f"[console]\npreview_hz = {preview_hz}\n")
            f.write(extra)
        self.proc = None
        self.url = None
        self.log_path = os.path.join(work, "daemon.log")
        self.starts = 0

    def start(self, bind="127.0.0.1:0"):
        self.starts += 1
        log = open(self.log_path, "a")
        self.proc = subprocess.Popen(
            [self.binary, "serve", "--config", self.config, "--bind", bind],
            stdout=log, stderr=subprocess.STDOUT,
        )
        pidfile = os.environ.get("CONSOLE_PIDFILE")
        if pidfile:
            with open(pidfile, "a") as f:
                f.write(f"{self.proc.pid}\n")
        deadline = time.time() + 30
        pat = re.compile(r"^stagecal serve: listening on (https?:\S+)", re.M)
        while time.time() < deadline:
            text = open(self.log_path).read()
            found = pat.findall(text)
            if len(found) >= self.starts:
                self.url = found[-1]
                return self.url
            if self.proc.poll() is not None:
                raise RuntimeError("the daemon died at start:\n" + text[-3000:])
            time.sleep(0.1)
        raise RuntimeError("the daemon did not start:\n" + open(self.log_path).read()[-3000:])

    def port(self):
        return int(self.url.rsplit(":", 1)[1])

    def kill(self):
        """SIGKILL: the daemon dies as in a crash (its running sessions are recovered at the next start)."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def restart_same_port(self):
        port = self.port()
        deadline = time.time() + 20
        while True:
            try:
                return self.start(f"127.0.0.1:{port}")
            except RuntimeError:
                if time.time() > deadline:
                    raise
                self.starts -= 1  # a failed start printed no listening line
                time.sleep(0.5)

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        text = open(self.log_path).read() if os.path.exists(self.log_path) else ""
        if "panicked" in text:
            raise AssertionError("the daemon panicked:\n" + text[-3000:])

    # ---- the API
    def call(self, method, path, body=None, token=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        if token:
            req.add_header("Authorization", "Bearer " + token)
        try:
            with urllib.request.urlopen(req, timeout=30, context=self.ssl) as r:
                raw = r.read()
                return r.status, json.loads(raw) if raw[:1] in (b"{", b"[") else raw
        except urllib.error.HTTPError as e:
            raw = e.read()
            return e.code, json.loads(raw) if raw[:1] in (b"{", b"[") else raw

    def stream_twin(self, sid, preset):
        """Streams the twin's recording of `preset` (written by `stagecal simulate`) into
        the stream session `sid`, as a producer would; returns the status."""
        path = os.path.join(self.work, f"stream-{sid}.mcap")
        subprocess.run([self.binary, "simulate", "--preset", preset, "--sample-rate", "2048", "--out", path],
                       check=True, capture_output=True, timeout=120)
        with open(path, "rb") as f:
            data = f.read()
        req = urllib.request.Request(f"{self.url}/api/v1/sessions/{sid}/stream", data=data, method="POST")
        req.add_header("Content-Type", "application/x-mcap")
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.status
        except urllib.error.HTTPError as e:
            return e.code

    def wait_state(self, sid, states, timeout=120):
        deadline = time.time() + timeout
        while time.time() < deadline:
            s, v = self.call("GET", f"/api/v1/sessions/{sid}")
            if s == 200 and v["state"] in states:
                return v
            time.sleep(0.2)
        raise AssertionError(f"session {sid} not in {states} after {timeout} s")


def launch(pw):
    return pw.chromium.launch(executable_path=chromium_path(), headless=True, args=CHROMIUM_ARGS)


class ConsoleErrors:
    """Collects a page's console errors and uncaught exceptions."""

    def __init__(self, page, allow_network=False):
        self.errors = []
        self.allow_network = allow_network
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.errors.append(f"uncaught: {e}"))

    def _console(self, msg):
        if msg.type not in ("error", "warning"):
            return
        text = msg.text
        # Chromium logs every 4xx a fetch gets as a console error. The console asks
        # for these on purpose: 422 (the daemon's validation, shown next to the field)
        # and 401 (the cue to ask for the token). Any other status is an error.
        if re.match(r"^Failed to load resource: the server responded with a status of (422|401) ", text):
            return
        # While the daemon is down (the restart test) the browser reports the refused
        # connections of the event stream and the fetches: expected there, only there.
        if self.allow_network and ("ERR_CONNECTION_REFUSED" in text or "Failed to load resource" in text
                                   or "Failed to fetch" in text or "EventSource" in text):
            return
        self.errors.append(f"{msg.type}: {text}")

    def check(self, what):
        assert not self.errors, f"{what}: console errors:\n" + "\n".join(self.errors)
