#!/usr/bin/env python3
"""stagecal replay against an independent implementation: benches/peer_numpy.py.

The peer is written from the rules in src/align/ and src/analysis/run.rs in Python with
numpy, sharing no code with stagecal. With `--streaming-clock` (each row's host time from
the clock fit the streaming aligner had at that row) it must find the same points: the
same commands, the same number of samples, the same means (to 1e-9 µm: the sums are
formed in another order) and the same ratio, strokes and residual statistics (to 1e-9
relative). A formula or window error on either side shows here, since nothing is shared.

    python3 tests/interop/compare_peer.py STAGECAL_BIN FILE.mcap ...
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

PEER = Path(__file__).resolve().parents[2] / "benches" / "peer_numpy.py"
POINT_KEYS = ("input_um", "x_um", "y_um", "z_um")


def close(a, b, rel=1e-9, abs_=1e-9):
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= max(abs_, rel * max(abs(a), abs(b)))


def compare(bin_, path):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "r.json"
        r = subprocess.run([bin_, "replay", "--format", "json", "--out", str(out), path],
                           capture_output=True, text=True)
        if r.returncode not in (0, 3):
            return [f"stagecal replay exited {r.returncode}: {r.stderr.strip()}"]
        ours = json.loads(out.read_text())["runs"][0]
    p = subprocess.run([sys.executable, str(PEER), path, "--json", "--repeat", "1",
                        "--streaming-clock"], capture_output=True, text=True)
    if p.returncode != 0:
        return [f"peer exited {p.returncode}: {p.stderr.strip()}"]
    peer = json.loads(p.stdout)
    bad = []
    if len(ours["points"]) != len(peer["points"]):
        bad.append(f"{len(ours['points'])} points, the peer {len(peer['points'])}")
    for a, b in zip(ours["points"], peer["points"]):
        cid = a["command_id"]
        if (cid, a["samples"]) != (b["command_id"], b["samples"]):
            bad.append(f"command {cid}: {a['samples']} samples; the peer: command "
                       f"{b['command_id']}, {b['samples']}")
            continue
        for k in POINT_KEYS:
            if not close(a.get(k), b.get(k)):
                bad.append(f"command {cid} {k}: {a.get(k)!r} vs the peer's {b.get(k)!r}")
    for k in ("slope", "intercept_um", "r_squared", "endpoint"):
        if not close(ours["ratio"][k], peer["ratio"][k]):
            bad.append(f"ratio.{k}: {ours['ratio'][k]!r} vs the peer's {peer['ratio'][k]!r}")
    for lo_hi in (0, 1):
        a, b = ours["ratio"]["slope_ci95"], peer["ratio"]["slope_ci95"]
        if not close(a[lo_hi], b[lo_hi], rel=1e-7):
            bad.append(f"ratio.slope_ci95[{lo_hi}]: {a[lo_hi]!r} vs the peer's {b[lo_hi]!r}")
    for k in ("input", "output"):
        if not close(ours["stroke_um"][k], peer["stroke_um"][k]):
            bad.append(f"stroke_um.{k}: {ours['stroke_um'][k]!r} vs {peer['stroke_um'][k]!r}")
    for axis, e in ours["errors"].items():
        f = peer["errors"].get(axis)
        if (e is None) != (f is None):
            bad.append(f"errors.{axis}: {e!r} vs the peer's {f!r}")
            continue
        for k in ("n", "sd_um", "se_um", "min_um", "max_um", "range_um"):
            if e is not None and not close(e[k], f[k]):
                bad.append(f"errors.{axis}.{k}: {e[k]!r} vs the peer's {f[k]!r}")
    return bad


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    bin_, files = sys.argv[1], sys.argv[2:]
    failed = 0
    for f in files:
        bad = compare(bin_, f)
        print(f"{f}: {'same points and statistics' if not bad else 'DIFFERENT'}")
        for b in bad[:20]:
            print(f"  {b}")
        failed += bool(bad)
    if failed:
        sys.exit(f"compare_peer: {failed} of {len(files)} recordings differ from the peer")


if __name__ == "__main__":
    main()
