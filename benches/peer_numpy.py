#!/usr/bin/env python3
"""The numpy peer of `stagecal replay` (issue 13, section 2).

An independent implementation, with the `mcap` Python package and numpy only (no
stagecal code), of what `stagecal replay` computes for one recording WITHOUT the
dynamics (ring-down fit): the calibration points and the run statistics (ratio with its
95 % CI, strokes, residual errors, cross-coupling). `stagecal bench replay` runs it to
say how much faster stagecal is, so it is written to be fast where numpy allows: the
samples are decoded with `np.frombuffer`, scaled and range-checked block by block, and
the per-command state machine of the aligner is evaluated by vectorized searches over
each command's rows (moving averages by cumulative sums, the dwell's max/min by the van
Herk/Gil-Werman sliding extrema, the capture window's drift by running extrema), with a
Python loop only over commands, restarts and clock arrivals.

    python3 benches/peer_numpy.py FILE.mcap [--json] [--repeat N]
        [--streaming-clock] [--smoothing-s S --band-um U ... (replay's capture flags)]
    python3 benches/peer_numpy.py --selftest

`--json` prints one object: seconds (the best of --repeat runs, default 3, of the work
from opening the file to the statistics), samples (counts decoded), points (each with
command_id, input_um, x_um, y_um, z_um, samples, first_sample, settle_s, ...), ratio,
stroke_um, errors, cross_coupling_percent, with the keys of report JSON v1.

The rules followed, and where they come from in the Rust (src/align/*, src/analysis/run.rs,
src/report/mod.rs):

* Reading: every message in log-time order; `/session` (JSON) first; `/daq/aiN`
  protobuf `stagecal.v1.SampleBlock` (channel 1, first_sample 2, sample_rate_hz 3,
  counts 4 packed sfixed32); `/screw/command` (JSON). Blocks of channels not in the
  session, and empty blocks, are ignored. A block starting after the channel's expected
  next sample leaves gap rows; rows are processed only up to the shortest channel.
* Scaling `um = counts * volts_per_count * um_per_volt + offset_um`; a row is bad
  (gap or over range) when any session channel is missing or outside
  `[offset - range/2, offset + range/2]`.
* Clock (src/align/clock.rs): the lower convex hull of (last sample, arrival log time),
  one point per index (the earliest), earlier indices after later ones ignored, the
  edge spanning the mean index, the nominal rate beyond MAX_PPM. DELIBERATE DIFFERENCE:
  a batch tool has the whole file, so the peer uses the final fit over all arrivals for
  every row; stagecal, streaming, uses the fit over the arrivals seen when it processes
  the row. A command early in a file, where the streaming fit has few points, may
  therefore become active some samples apart (the first command of the paper-x
  recordings: 10-17 samples at 10.24 kS/s, 172 at 102.4 kS/s), and since points are
  relative to the first, every point moves by that window's mean difference (<= 1e-4
  um). A command never becomes active on a row that stagecal had processed before it
  read the command (that part is streaming-exact). `--streaming-clock` (verification
  only, slower) gives each row the fit stagecal had when it processed the row, and
  then the points are stagecal's, window for window.
* Commands (src/align/mod.rs `row`): a command becomes active at the first row whose
  host time reaches its log time, closing the active one; the smoothing ring, dwell,
  noise estimate start afresh; a long move (>= 10 um commanded change, with an input
  sensor) must show a quarter of its change on the input first.
* Settle (src/align/settle.rs): moving average of `smoothing_s` of the output under
  test; the dwell is `dwell_s` of smoothed values, all after the command (the first
  candidate row is command + dwell + smoothing); band = max(band_um, noise_factor *
  sqrt(mean of squared first differences / 2) / sqrt(smoothing samples)); settled at the
  first row whose dwell range <= band; a bad row restarts the search; timeout_s.
* Capture (src/align/capture.rs): the window starts on the row after the settle row;
  the search restarts when the smoothed output's range since the window start exceeds
  the band; the point is final `guard_s` after a full window, when the window is steady
  on every channel (`unsteady`: the means of consecutive smoothing chunks span no more
  than each channel's band), else the search restarts after it; the next command cuts
  the window at its log time minus guard_s, and below min_window_s there is no point; a
  window touching a bad row gives no point. Means over the window; SDs n-1.
* Points relative to the first point (src/report/mod.rs); statistics as
  src/analysis/run.rs: OLS of the output under test on input_um with
  slope +- t(0.975, n-2) * s_e / sqrt(Sxx), intercept, R^2 = 1 - SSE/SST, endpoint =
  output stroke / input stroke, strokes max - min, residuals of each platform axis on
  its own line (mean, SD n-1, SE, min, max, range), cross-coupling
  100 |slope_j| / |slope|.

Not covered: a truncated or damaged file is an error here (stagecal makes a partial
report from what it read), as is a malformed message (stagecal skips it with a
warning); events, coverage, resolution and dynamics are not computed.

Exit status: 0 done; 1 the recording cannot be used (a message naming the file, the
topic, the field); 2 numpy or mcap missing.
"""

import argparse
import json
import math
import sys
import time

try:
    import numpy as np
    from mcap.reader import make_reader
except ImportError as e:  # pragma: no cover - exercised by the bench without them
    print(f"peer_numpy: needs the Python packages numpy and mcap ({e})", file=sys.stderr)
    sys.exit(2)


# CaptureConfig::default() in src/align/config.rs; the command-line flags of the same
# names as `stagecal replay`'s override them (for checking the rules, not the bench).
CAPTURE_DEFAULTS = {
    "smoothing_s": 0.01,
    "band_um": 0.05,
    "band_noise_factor": 8.0,
    "dwell_s": 0.15,
    "window_s": 0.3,
    "min_window_s": 0.1,
    "guard_s": 0.02,
    "timeout_s": 10.0,
}
# src/align/settle.rs
MOTION_CHECK_UM = 10.0
MOTION_FRACTION = 0.25
# src/align/clock.rs
MAX_PPM = 2000.0

SLOTS = ("input", "x", "y", "z")


class RecordingError(Exception):
    """The recording cannot be used; the message names the file, topic and field."""


def round_half_away(x):
    """Rust's f64::round for x >= 0."""
    return math.floor(x + 0.5)


# ---------------------------------------------------------------------------
# Student t quantile (no scipy): bisection on the regularized incomplete beta.
# P(|T| > t) = I_{df/(df+t^2)}(df/2, 1/2). Checked against table values:
# t(0.975; 1) = 12.7062, 2 = 4.3027, 4 = 2.7764, 10 = 2.2281, 30 = 2.0423,
# 120 = 1.9799 (see `--selftest`).
# ---------------------------------------------------------------------------

def _betacf(a, b, x):
    """Continued fraction of the incomplete beta (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    return h


def betainc(a, b, x):
    """Regularized incomplete beta I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbeta = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    front = math.exp(a * math.log(x) + b * math.log1p(-x) + lbeta)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_975(df):
    """97.5 % quantile of Student's t with df degrees of freedom (None for df < 1)."""
    if df < 1:
        return None
    target = 0.05  # two-sided tail

    def tail(t):
        return betainc(df / 2.0, 0.5, df / (df + t * t))

    lo, hi = 0.0, 2.0
    while tail(hi) > target:
        lo, hi = hi, hi * 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if tail(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------

def _varint(buf, i, end):
    shift, val = 0, 0
    while True:
        if i >= end or shift > 63:
            raise ValueError("truncated varint")
        b = buf[i]
        i += 1
        val |= (b & 0x7F) << shift
        if b < 0x80:
            return val, i
        shift += 7


def parse_sample_block(data):
    """(channel, first_sample, counts int32 array) of a SampleBlock, without copying
    a packed counts field."""
    i, end = 0, len(data)
    channel, first = 0, 0
    parts = []
    while i < end:
        tag, i = _varint(data, i, end)
        field, wt = tag >> 3, tag & 7
        if wt == 0:
            v, i = _varint(data, i, end)
            if field == 1:
                channel = v & 0xFFFFFFFF
            elif field == 2:
                first = v
        elif wt == 1:
            i += 8
        elif wt == 2:
            n, i = _varint(data, i, end)
            if i + n > end:
                raise ValueError(f"field {field} runs past the message end")
            if field == 4:
                if n % 4:
                    raise ValueError(f"packed counts of {n} bytes, not a multiple of 4")
                parts.append(np.frombuffer(data, dtype="<i4", count=n // 4, offset=i))
            i += n
        elif wt == 5:
            if field == 4:  # an unpacked element (legal on the wire)
                parts.append(np.frombuffer(data, dtype="<i4", count=1, offset=i))
            i += 4
        else:
            raise ValueError(f"wire type {wt} of field {field}")
        if i > end:
            raise ValueError("a field runs past the message end")
    if not parts:
        counts = np.empty(0, dtype="<i4")
    elif len(parts) == 1:
        counts = parts[0]
    else:
        counts = np.concatenate(parts)
    return channel, first, counts


def _field(obj, path, what):
    cur = obj
    for p in path.split("."):
        if not isinstance(cur, dict) or p not in cur:
            raise RecordingError(f"{what}: missing field `{path}`")
        cur = cur[p]
    return cur


class Clock:
    """Port of ClockModel (src/align/clock.rs): the streaming lower-envelope model. The
    peer pushes every arrival and reads the final fit."""

    def __init__(self, fs):
        self.nominal = 1e9 / fs
        self.origin = None
        self.hull = []
        self.sum_k = 0.0
        self.n = 0
        self.last_k = None

    def push(self, last, log_time):
        if self.last_k == last:
            k0, l0 = self.origin
            y = float(log_time) - float(l0)
            if self.hull and (float(last) - float(k0)) == self.hull[-1][0] and y < self.hull[-1][1]:
                p = self.hull.pop()
                self.sum_k -= p[0]
                self.n -= 1
            else:
                return
        elif self.last_k is not None and last < self.last_k:
            return
        self.last_k = last
        if self.origin is None:
            self.origin = (last, log_time)
        k0, l0 = self.origin
        p = (float(last) - float(k0), float(log_time) - float(l0))
        h = self.hull
        while len(h) >= 2:
            a, b = h[-2], h[-1]
            cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
            if cross <= 0.0:
                h.pop()
            else:
                break
        h.append(p)
        self.sum_k += p[0]
        self.n += 1

    def fit(self):
        """(C, b, k0f): host_time(k) = C + b * (float(k) - k0f), with C = l0 + a, the same
        f64 operations as ClockModel::host_time."""
        nominal, h = self.nominal, self.hull

        def fallback():
            return min(l - nominal * k for k, l in h), nominal

        if len(h) < 2:
            a, b = fallback()
        else:
            kbar = self.sum_k / self.n
            i = 0
            while i < len(h) and h[i][0] < kbar:
                i += 1
            i = min(max(i, 1), len(h) - 1)
            p, q = h[i - 1], h[i]
            b = (q[1] - p[1]) / (q[0] - p[0])
            if not math.isfinite(b) or abs(b / nominal - 1.0) * 1e6 > MAX_PPM:
                a, b = fallback()
            else:
                a = p[1] - b * p[0]
        k0, l0 = self.origin
        return float(l0) + a, b, float(k0)


def read_recording(path, streaming_clock=False):
    """Decodes the recording: session, per-channel scaled arrays, commands (with the
    first row they can activate on), the clock, and the number of counts decoded. With
    `streaming_clock`, also the fit in force when each range of rows became ready
    (what stagecal's streaming aligner uses): a list of (row_from, row_to, fit)."""
    session = None
    chan_of = {}  # session channel number -> index
    pieces = []  # per channel: list of (queue position, counts)
    qend, nxt = [], []
    clock = None
    commands = []
    n_counts = 0
    kinds = {}
    segments, ready = [], 0
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            it = reader.iter_messages(log_time_order=True)
            for _schema, channel, msg in it:
                kind = kinds.get(channel.id)
                if kind is None:
                    t = channel.topic
                    kind = ("block" if t.startswith("/daq/ai") else
                            "session" if t == "/session" else
                            "command" if t == "/screw/command" else "other")
                    kinds[channel.id] = kind
                if kind == "block":
                    if session is None:
                        continue
                    try:
                        ch, first, counts = parse_sample_block(msg.data)
                    except ValueError as e:
                        raise RecordingError(
                            f"{path}: {channel.topic} at log time {msg.log_time}: "
                            f"SampleBlock: {e}") from None
                    n_counts += len(counts)
                    ci = chan_of.get(ch)
                    if ci is None or len(counts) == 0:
                        continue
                    clock.push(first + len(counts) - 1, msg.log_time)
                    if nxt[ci] is None:
                        pos = first
                    else:
                        pos = qend[ci] + max(0, first - nxt[ci])
                    pieces[ci].append((pos, counts))
                    qend[ci] = pos + len(counts)
                    nxt[ci] = first + len(counts)
                    if streaming_clock:
                        r = min((q if nx is not None else 0) for q, nx in zip(qend, nxt))
                        if r > ready:
                            segments.append((ready, r, clock.fit()))
                            ready = r
                elif kind == "command":
                    if session is None:
                        continue
                    what = f"{path}: /screw/command at log time {msg.log_time}"
                    try:
                        c = json.loads(msg.data)
                    except ValueError as e:
                        raise RecordingError(f"{what}: not JSON ({e})") from None
                    cmd = {
                        "command_id": int(_field(c, "command_id", what)),
                        "axis": _field(c, "axis", what),
                        "target_deg": float(_field(c, "target_deg", what)),
                        "direction": c.get("direction"),
                        "cycle": c.get("cycle"),
                        "log_time": msg.log_time,
                        # Rows processed so far (all channels delivered): stagecal
                        # cannot activate the command on any of them.
                        "min_row": min((q if nx is not None else 0)
                                       for q, nx in zip(qend, nxt)) if qend else 0,
                    }
                    if cmd["axis"] not in ("x", "y"):
                        raise RecordingError(f"{what}: axis {cmd['axis']!r} is not x or y")
                    commands.append(cmd)
                elif kind == "session" and session is None:
                    what = f"{path}: /session at log time {msg.log_time}"
                    try:
                        session = json.loads(msg.data)
                    except ValueError as e:
                        raise RecordingError(f"{what}: not JSON ({e})") from None
                    fs = float(_field(session, "daq.sample_rate_hz", what))
                    _field(session, "daq.volts_per_count", what)
                    _field(session, "screw.pitch_um", what)
                    if _field(session, "axis", what) not in ("x", "y"):
                        raise RecordingError(f"{what}: axis {session['axis']!r} is not x or y")
                    if not (fs > 0 and math.isfinite(fs)):
                        raise RecordingError(f"{what}: daq.sample_rate_hz = {fs}: must be > 0")
                    chans = _field(session, "channels", what)
                    for c in chans:
                        for k in ("channel", "role", "um_per_volt", "offset_um", "range_um"):
                            _field(c, k, what + " channels[]")
                        chan_of.setdefault(int(c["channel"]), len(chan_of))
                    pieces = [[] for _ in chan_of]
                    qend = [0] * len(chan_of)
                    nxt = [None] * len(chan_of)
                    clock = Clock(fs)
        except RecordingError:
            raise
        except Exception as e:  # the mcap reader's own errors (not MCAP, damaged)
            raise RecordingError(f"{path}: cannot read as MCAP: {e}") from None
    if session is None:
        raise RecordingError(f"{path}: no /session message in the recording")
    return session, chan_of, pieces, qend, nxt, commands, clock, n_counts, segments


# ---------------------------------------------------------------------------
# Vector helpers
# ---------------------------------------------------------------------------

def sliding_max(x, w):
    """max(x[i:i+w]) for i in 0..len(x)-w (van Herk / Gil-Werman, O(n))."""
    n = len(x)
    nb = -(-n // w)
    pad = nb * w - n
    xp = np.concatenate([x, np.full(pad, -np.inf)]).reshape(nb, w) if pad else x.reshape(nb, w)
    pre = np.maximum.accumulate(xp, axis=1).ravel()
    suf = np.maximum.accumulate(xp[:, ::-1], axis=1)[:, ::-1].ravel()
    return np.maximum(suf[: n - w + 1], pre[w - 1: n])


def moving_average(v, j0, j1, m):
    """s(j) = mean(v[j-m+1 .. j]) for j in [j0, j1)."""
    seg = v[j0 - m + 1: j1]
    ref = seg[0]
    cs = np.empty(len(seg) + 1)
    cs[0] = 0.0
    np.cumsum(seg - ref, out=cs[1:])
    return (cs[m:] - cs[:-m]) / m + ref


# ---------------------------------------------------------------------------
# The aligner, per command
# ---------------------------------------------------------------------------

class Aligner:
    def __init__(self, session, chan_of, pieces, qend, nxt, clock, cfg, segments=None):
        self.cfg = cfg
        fs = float(session["daq"]["sample_rate_hz"])
        self.fs = fs

        def n(s):
            return max(int(round_half_away(s * fs)), 1)

        self.m, self.D, self.W = n(cfg["smoothing_s"]), n(cfg["dwell_s"]), n(cfg["window_s"])
        self.minW = n(cfg["min_window_s"])
        vpc = float(session["daq"]["volts_per_count"])
        chans = {}
        for c in session["channels"]:
            chans.setdefault(int(c["channel"]), c)
        # Rows processed: those every session channel has delivered.
        N = min((q if nx is not None else 0) for q, nx in zip(qend, nxt)) if qend else 0
        self.N = N
        self.V = [None] * 4
        # Scaled block by block into one array per role (no int32 concatenation, no
        # full-length temporaries); the range check is a min/max of each block while it
        # is in cache, and a mask only for a block that fails it.
        bad_parts = []
        for ch, ci in chan_of.items():
            info = chans[ch]
            scale = vpc * float(info["um_per_volt"])
            off = float(info["offset_um"])
            lo = off - float(info["range_um"]) / 2.0
            hi = off + float(info["range_um"]) / 2.0
            keep = info["role"] in SLOTS
            v = np.empty(N) if keep else None
            covered = 0
            for pos, c in pieces[ci]:
                if pos >= N:
                    break
                if pos > covered:  # samples missing: gap rows
                    bad_parts.append(np.arange(covered, pos))
                    if keep:
                        v[covered:pos] = -np.inf
                end = min(pos + len(c), N)
                dst = v[pos:end] if keep else np.empty(end - pos)
                np.multiply(c[: end - pos], scale, out=dst)
                dst += off
                if not (dst.min() >= lo and dst.max() <= hi):
                    bad_parts.append(pos + np.flatnonzero(~((dst >= lo) & (dst <= hi))))
                covered = end
            if keep:
                self.V[SLOTS.index(info["role"])] = v
        self.bad_rows = (np.unique(np.concatenate(bad_parts)) if bad_parts
                         else np.empty(0, dtype=np.int64))
        self.present = [v is not None for v in self.V]
        self.C, self.b, self.k0f = clock.fit() if clock.origin is not None else (0.0, 1e9 / fs, 0.0)
        self.pitch = float(session["screw"]["pitch_um"])
        # Verification mode: the host time of each row from the fit stagecal had when
        # it processed the row, materialized (rows are processed as they become ready).
        self.T = self.B = None
        if segments is not None:
            self.T = np.empty(N)
            self.B = np.empty(N)
            for r0, r1, (C, b, k0f) in segments:
                r1 = min(r1, N)
                if r0 < r1:
                    self.T[r0:r1] = C + b * (np.arange(r0, r1, dtype=np.float64) - k0f)
                    self.B[r0:r1] = b

    # -- clock ------------------------------------------------------------------
    def t(self, k):
        if self.T is not None:
            return float(self.T[k]) if k < self.N else math.inf
        return self.C + self.b * (float(k) - self.k0f)

    def guard(self, k):
        """Rows of `guard_s` at the clock's rate (at row k, for the streaming clock)."""
        b = self.b if self.B is None else float(self.B[min(k, self.N - 1)])
        return int(round_half_away(self.cfg["guard_s"] * 1e9 / max(b, 1.0)))

    def first_row(self, pred, guess_from_ns, k_min):
        """The first row k >= k_min with pred(t(k)) true (pred monotone in k for the
        batch clock; scanned in order for the streaming one; N when none)."""
        if self.T is not None:
            k, step = k_min, 4096
            while k < self.N:
                hit = pred(self.T[k: k + step])
                i = int(np.argmax(hit))
                if hit[i]:
                    return k + i
                k += step
                step *= 2
            return max(self.N, k_min)
        k = int(math.floor((guess_from_ns - self.C) / self.b + self.k0f)) if self.b > 0 else k_min
        k = max(k, k_min)
        while k > k_min and pred(self.t(k - 1)):
            k -= 1
        while not pred(self.t(k)):
            k += 1
        return k

    def next_bad(self, k):
        i = np.searchsorted(self.bad_rows, k)
        return int(self.bad_rows[i]) if i < len(self.bad_rows) else 1 << 62

    # -- checks -----------------------------------------------------------------
    def unsteady(self, a0, a1):
        L = a1 - a0
        m = self.m
        nc = L // m
        if nc < 2:
            return False
        for v in self.V:
            if v is None:
                continue
            x = v[a0:a1]
            means = x[: nc * m].reshape(nc, m).sum(axis=1) / m
            span = means.max() - means.min()
            d = np.diff(x)
            sigma = math.sqrt(float((d * d).sum()) / (2.0 * (L - 1)))
            band = max(self.cfg["band_um"], self.cfg["band_noise_factor"] * sigma / math.sqrt(m))
            if span > band:
                return True
        return False

    def find_settle(self, st, p, lim):
        """The settle row in the clean settling rows [p, lim), or None; updates the
        motion check and dwell_from in `st`."""
        m, D = self.m, self.D
        out = self.V[st["slot"]]
        r0 = max(p, st["ring_start"] + m - 1)
        if r0 >= lim:
            return None
        mo = st["motion"]
        if mo is not None:
            inp = self.V[0]
            if mo[0] is None:
                mo[0] = inp[r0]
            moved = np.abs(inp[r0:lim] - mo[0]) >= mo[1]
            i = int(np.argmax(moved))
            if not moved[i]:
                return None
            st["motion"] = None
            st["dwell_from"] = max(st["dwell_from"], r0 + i + D)
        c0 = max(st["dwell_from"], r0)
        step = max(2 * D, 8192)
        ds0 = st["diff_start"] + 1
        while c0 < lim:
            c1 = min(lim, c0 + step)
            j0 = c0 - D + 1
            assert j0 >= st["ring_start"] + m - 1
            sm = moving_average(out, j0, c1, m)
            rng = sliding_max(sm, D) + sliding_max(-sm, D)
            ds = max(ds0, j0)
            d = np.diff(out[ds - 1: c1])
            cd = np.empty(len(d) + 1)
            cd[0] = 0.0
            np.cumsum(d * d, out=cd[1:])
            k = np.arange(c0, c1)
            lo_j = np.maximum(ds, k - D + 1)
            count = k - lo_j + 1
            ssum = cd[k - ds + 1] - cd[lo_j - ds]
            sigma = np.sqrt(ssum / np.maximum(count, 1) / 2.0)
            band = np.maximum(self.cfg["band_um"], self.cfg["band_noise_factor"] * sigma / math.sqrt(m))
            ok = rng <= band
            i = int(np.argmax(ok))
            if ok[i]:
                return c0 + i, float(band[i])
            c0 = c1
            step *= 2
        return None

    def run_command(self, cmd, k0, kend, next_tc, motion_need):
        """Resolves one command active from row k0 until row kend (the next command's
        activation, or the end of the rows): the point's window (first row, length) or
        None."""
        m, D, W = self.m, self.D, self.W
        tcf = float(cmd["log_time"])
        timeout_ns = self.cfg["timeout_s"] * 1e9
        kto = self.first_row(lambda t: (t - tcf) > timeout_ns, tcf + timeout_ns, k0)
        st = {
            "slot": SLOTS.index(cmd["axis"]),
            "ring_start": k0,
            "diff_start": k0,
            "dwell_from": k0 + D + m,
            "motion": [None, motion_need] if motion_need is not None else None,
        }
        p = k0
        while True:
            # Settling from row p.
            found = None
            while found is None:
                if p >= kend or p >= kto:
                    return None  # not settled before the next command / the end / timeout
                kb = self.next_bad(p)
                lim = min(kend, kto, kb)
                found = self.find_settle(st, p, lim)
                if found is None:
                    if kb < min(kend, kto):
                        # A gap or over-range row: the search starts again after it.
                        st.update(ring_start=kb + 1, diff_start=kb + 1, dwell_from=kb + 1 + D + m)
                        p = kb + 1
                    else:
                        p = lim
            ks, band = found
            # Capturing from the next row.
            start = ks + 1
            wend = min(start + W, kend)
            kb = self.next_bad(start)
            spoiled = kb < wend
            xlim = min(wend, kb)
            if xlim > start:
                sm = moving_average(self.V[st["slot"]], start, xlim, m)
                ex = (np.maximum.accumulate(sm) - np.minimum.accumulate(sm)) > band
                i = int(np.argmax(ex))
                if ex[i]:
                    # Still moving: settle again from the row after, the ring intact.
                    kx = start + i
                    st.update(diff_start=kx + 1, dwell_from=kx + D)
                    p = kx + 1
                    continue
            ke = start + W + self.guard(start + W) - 1
            if ke < kend:
                if spoiled:
                    return None
                if self.unsteady(start, start + W):
                    st.update(ring_start=ke + 1, diff_start=ke + 1, dwell_from=ke + 1 + D + m)
                    p = ke + 1
                    continue
                return start, W
            # Closed by the next command (or the end of the data).
            pushed = max(0, kend - start)
            if next_tc is not None:
                limit = float(next_tc) - self.cfg["guard_s"] * 1e9
                kl = self.first_row(lambda t: t > limit, limit, start)
                keep = min(kl - start, pushed, W)
            else:
                keep = min(pushed, W)
            if not spoiled and keep >= self.minW and self.unsteady(start, start + keep):
                return None
            if keep < self.minW or spoiled:
                return None
            return start, keep

    def run(self, commands):
        """Captured points (absolute means), in command order."""
        acts = []
        k_prev = 0
        for c in commands:
            tcf = float(c["log_time"])
            k = self.first_row(lambda t: tcf <= t, tcf, max(c["min_row"], k_prev))
            if k >= self.N:
                break  # this one and the later ones never become active
            acts.append((c, k))
            k_prev = k
        points = []
        prev_commanded = 0.0
        for i, (c, k0) in enumerate(acts):
            kend, next_tc = (acts[i + 1][1], acts[i + 1][0]["log_time"]) if i + 1 < len(acts) else (self.N, None)
            commanded = c["target_deg"] / 360.0 * self.pitch
            change = commanded - prev_commanded
            prev_commanded = commanded
            slot = SLOTS.index(c["axis"])
            if not self.present[slot]:
                continue  # no sensor for the axis: no point
            need = abs(change) * MOTION_FRACTION if (self.present[0] and abs(change) >= MOTION_CHECK_UM) else None
            w = self.run_command(c, k0, kend, next_tc, need)
            if w is None:
                continue
            a0, n = w
            mean, sd = [None] * 4, [None] * 4
            for s, v in enumerate(self.V):
                if v is None:
                    continue
                x = v[a0: a0 + n]
                mu = float(x.mean())
                mean[s] = mu
                if n > 1:
                    dx = x - mu
                    sd[s] = math.sqrt(float((dx * dx).sum()) / (n - 1))
            points.append({
                "command": c, "commanded_um": commanded, "first_sample": a0, "samples": n,
                "mean": mean, "sd": sd,
                "settle_s": max((self.t(a0) - float(c["log_time"])) * 1e-9, 0.0),
            })
        return points


# ---------------------------------------------------------------------------
# Statistics (src/analysis/run.rs)
# ---------------------------------------------------------------------------

def ols(x, y):
    n = len(x)
    if n < 2:
        return None
    mx, my = x.mean(), y.mean()
    dx, dy = x - mx, y - my
    sxx, sxy, syy = float((dx * dx).sum()), float((dx * dy).sum()), float((dy * dy).sum())
    if not sxx > 0.0:
        return None
    b = sxy / sxx
    sse = max(syy - sxy * sxy / sxx, 0.0)
    return {"n": n, "slope": b, "intercept": float(my - b * mx), "sxx": sxx, "syy": syy,
            "sse": sse, "resid": dy - b * dx}


def analyze(axis, rel):
    """rel: dict role -> np.array of point values (None when a point lacks it)."""
    out = {"x": "x", "y": "y"}[axis]
    inp = rel["input"]
    fits = {r: (ols(inp, rel[r]) if inp is not None and rel[r] is not None else None)
            for r in ("x", "y", "z")}
    main = fits[out]
    ratio = {"slope": None, "slope_ci95": None, "intercept_um": None, "r_squared": None, "endpoint": None}
    if main is not None:
        ratio["slope"] = main["slope"]
        ratio["intercept_um"] = main["intercept"]
        n = main["n"]
        if n >= 3:
            half = t_975(n - 2) * math.sqrt(main["sse"] / (n - 2)) / math.sqrt(main["sxx"])
            ratio["slope_ci95"] = [main["slope"] - half, main["slope"] + half]
        if main["syy"] > 0:
            ratio["r_squared"] = 1.0 - main["sse"] / main["syy"]

    def stroke(v):
        return float(v.max() - v.min()) if v is not None and len(v) else None

    s_in, s_out = stroke(inp), stroke(rel[out])
    if s_in is not None and s_out is not None and s_in != 0.0:
        ratio["endpoint"] = s_out / s_in
    errors = {}
    for r in ("x", "y", "z"):
        f = fits[r]
        if f is None or f["n"] < 2:
            errors[r] = None
            continue
        e = f["resid"]
        n = len(e)
        sd = float(e.std(ddof=1))
        errors[r] = {"n": n, "mean_um": float(e.mean()), "sd_um": sd, "se_um": sd / math.sqrt(n),
                     "min_um": float(e.min()), "max_um": float(e.max()),
                     "range_um": float(e.max() - e.min())}
    cross = {}
    for r in ("x", "y", "z"):
        if r == out:
            continue
        f = fits[r]
        cross[r] = (100.0 * abs(f["slope"]) / abs(main["slope"])
                    if f is not None and main is not None and main["slope"] != 0.0 else None)
    return {"ratio": ratio, "stroke_um": {"input": s_in, "output": s_out},
            "errors": errors, "cross_coupling_percent": cross}


def replay(path, cfg=CAPTURE_DEFAULTS, streaming_clock=False):
    session, chan_of, pieces, qend, nxt, commands, clock, n_counts, segments = read_recording(
        path, streaming_clock)
    al = Aligner(session, chan_of, pieces, qend, nxt, clock, cfg,
                 segments if streaming_clock else None)
    captured = al.run(commands)
    has_input = al.present[0]
    first = captured[0] if captured else None
    pts = []
    for p in captured:
        rel = [None if (p["mean"][s] is None or first["mean"][s] is None) else p["mean"][s] - first["mean"][s]
               for s in range(4)]
        commanded = p["commanded_um"] - first["commanded_um"]
        c = p["command"]
        pts.append({
            "command_id": c["command_id"], "direction": c["direction"], "cycle": c["cycle"],
            "commanded_input_um": commanded,
            "input_um": (rel[0] if rel[0] is not None else float("nan")) if has_input else commanded,
            "x_um": rel[1], "y_um": rel[2], "z_um": rel[3],
            "samples": p["samples"], "first_sample": p["first_sample"], "settle_s": p["settle_s"],
            "noise_sd_um": {r: sd for r, sd in zip(SLOTS, p["sd"]) if sd is not None},
        })
    col = {}
    for key, role in (("input_um", "input"), ("x_um", "x"), ("y_um", "y"), ("z_um", "z")):
        vals = [q[key] for q in pts]
        col[role] = (np.array(vals, dtype=float)
                     if vals and all(v is not None and math.isfinite(v) for v in vals) else None)
    stats = analyze(session["axis"], col)
    return {"samples": n_counts, "points": pts, **stats}


def _selftest():
    table = {1: 12.7062047, 2: 4.3026527, 4: 2.7764451, 10: 2.2281389, 30: 2.0422725, 120: 1.9799304}
    worst = 0.0
    for df, want in table.items():
        got = t_975(df)
        worst = max(worst, abs(got - want))
        print(f"t(0.975, {df}) = {got:.7f} (table {want})")
    x = np.random.default_rng(1).normal(size=1000)
    for w in (1, 7, 100):
        ref = np.array([x[i:i + w].max() for i in range(len(x) - w + 1)])
        assert np.array_equal(sliding_max(x, w), ref), w
    ok = worst < 5e-7
    print("selftest", "ok" if ok else "FAILED", f"(worst t difference {worst:.1e})")
    return 0 if ok else 1


def main(argv):
    ap = argparse.ArgumentParser(description="numpy peer of `stagecal replay` (points and statistics, no dynamics)")
    ap.add_argument("file", nargs="?")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--repeat", type=int, default=3, help="runs; the time is the best (default 3)")
    ap.add_argument("--streaming-clock", action="store_true",
                    help="verification: each row's host time from the clock fit stagecal's streaming "
                         "aligner had when it processed the row, instead of the final fit")
    for key, default in CAPTURE_DEFAULTS.items():
        ap.add_argument("--" + key.replace("_", "-"), type=float, default=default, dest=key,
                        help=f"capture.{key} (default {default})")
    ap.add_argument("--selftest", action="store_true", help="check the t quantile and the sliding max")
    args = ap.parse_args(argv)
    if args.selftest:
        return _selftest()
    if not args.file:
        ap.error("FILE.mcap is required")
    cfg = {key: getattr(args, key) for key in CAPTURE_DEFAULTS}
    bad = [k for k, v in cfg.items() if not (math.isfinite(v) and (v >= 0 if k in ("band_noise_factor", "guard_s") else v > 0))]
    if bad or cfg["min_window_s"] > cfg["window_s"]:
        what = f"{bad[0]} = {cfg[bad[0]]}: out of range" if bad else "min_window_s must not exceed window_s"
        print(f"peer_numpy: capture.{what}", file=sys.stderr)
        return 1
    best, res = None, None
    try:
        for _ in range(max(args.repeat, 1)):
            t0 = time.perf_counter()
            res = replay(args.file, cfg, args.streaming_clock)
            dt = time.perf_counter() - t0
            best = dt if best is None else min(best, dt)
    except (RecordingError, OSError) as e:
        print(f"peer_numpy: {e}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"seconds": best, **res}))
    else:
        r = res["ratio"]
        ci = r["slope_ci95"]
        print(f"{args.file}: {len(res['points'])} points from {res['samples']} samples")
        if r["slope"] is not None:
            print(f"ratio {r['slope']:.6f}" + (f" [{ci[0]:.6f}, {ci[1]:.6f}]" if ci else "")
                  + f", R^2 {r['r_squared']}, strokes in {res['stroke_um']['input']:.3f} um,"
                  f" out {res['stroke_um']['output']:.3f} um")
        print(f"time {best:.3f} s (best of {max(args.repeat, 1)}),"
              f" {res['samples'] / best / 1e6:.1f} M samples/s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
