"""The console's figures, measured in Debian's chromium (Playwright) against a daemon
of its own (not a test: it prints numbers, and fails only if it cannot measure):

- page weight: the bytes of every response a page loads (HTML, CSS, scripts, the
  generated config.json, the API JSON it fetches at load); the event stream excluded;
- capture to screen: for each point of a speed-1 program session, the time from the
  `point` event leaving the daemon (its arrival at a Python SSE reader on the same
  machine, the same clock) to the page having drawn it (the animation frame after
  the point was added to the chart and the table: `window.__stagecal.points`);
- browser CPU: the CPU time of every chromium process of this run (/proc, utime +
  stime) over 30 s of a full-rate session (speed 1: 10240 S/s on 4 channels in real
  time, previews at the configured rate), as a percentage of one core; and the same
  page idle (the session finished) for comparison.

Usage: python3 tests/console/measure.py BIN WORKDIR [PREVIEW_HZ]
"""

import os
import statistics
import sys
import threading
import time
import urllib.request

from playwright.sync_api import sync_playwright, expect

sys.path.insert(0, os.path.dirname(__file__))
from harness import ConsoleErrors, Daemon, launch  # noqa: E402


def chromium_pids():
    """The chromium processes Playwright started for this run (its profile dir)."""
    pids = []
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            cmd = open(f"/proc/{p}/cmdline", "rb").read().decode(errors="replace")
        except OSError:
            continue
        if "playwright_chromiumdev_profile" in cmd and "chromium" in cmd:
            pids.append(int(p))
    return pids


def cpu_ticks(pids):
    total = 0
    for p in pids:
        try:
            f = open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()
            total += int(f[11]) + int(f[12])  # utime, stime
        except OSError:
            pass
    return total


def cpu_percent(seconds):
    tck = os.sysconf("SC_CLK_TCK")
    pids = chromium_pids()
    a = cpu_ticks(pids)
    t0 = time.time()
    time.sleep(seconds)
    pids2 = set(pids) | set(chromium_pids())
    b = cpu_ticks(pids2)
    return 100.0 * (b - a) / tck / (time.time() - t0), len(pids2)


def sse_point_times(url, out, stop):
    """Arrival time (time.time()) of each `point` event of the stream at `url`."""
    with urllib.request.urlopen(url, timeout=120) as r:
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line == "event: point":
                out.append(time.time())
            if line == "event: state" or stop.is_set():
                return


def main():
    binary, work = sys.argv[1], sys.argv[2]
    hz = float(sys.argv[3]) if len(sys.argv) > 3 else None
    d = Daemon(binary, work, preview_hz=hz)
    d.start()
    try:
        with sync_playwright() as pw:
            browser = launch(pw)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            errs = ConsoleErrors(page)
            weights = {}

            def weigh(name, url, ready):
                sizes = []

                def on_response(res):
                    if "text/event-stream" in (res.headers.get("content-type") or ""):
                        return
                    try:
                        sizes.append((res.url, len(res.body())))
                    except Exception:  # noqa: BLE001 (a response without a body)
                        pass

                page.on("response", on_response)
                page.goto(url)
                ready()
                page.wait_for_load_state("networkidle")
                page.remove_listener("response", on_response)
                weights[name] = sizes

            s, v = d.call("POST", "/api/v1/sessions", {"source": {"kind": "sim", "preset": "paper-x", "seed": 1, "speed": 1}})
            assert s == 201, v
            sid = v["id"]
            times, stop = [], threading.Event()
            reader = threading.Thread(target=sse_point_times, args=(f"{d.url}/api/v1/sessions/{sid}/events", times, stop), daemon=True)
            reader.start()
            weigh("sessions page (/)", d.url + "/", lambda: expect(page.locator("#sessions tbody tr")).to_have_count(1))
            weigh("live session page", f"{d.url}/console/session.html?id={sid}", lambda: expect(page.locator("#state")).to_have_text("running"))
            time.sleep(5)
            busy, n = cpu_percent(30)
            expect(page.locator("body")).to_have_attribute("data-ended", "finished", timeout=120_000)
            idle, _ = cpu_percent(10)
            shown = page.evaluate("window.__stagecal.points")
            previews = page.evaluate("window.__stagecal.previews")
            reader.join(10)
            errs.check("measure")
            browser.close()
    finally:
        d.stop()
    for name, sizes in weights.items():
        static = sum(b for u, b in sizes if "/api/" not in u)
        api = sum(b for u, b in sizes if "/api/" in u)
        print(f"page weight, {name}: {static} bytes = {static / 1024:.1f} KiB of files "
              f"({len([1 for u, _ in sizes if '/api/' not in u])} files), plus {api / 1024:.1f} KiB of API JSON at load")
        for u, b in sizes:
            print(f"    {b:8d}  {u.split('/', 3)[-1]}")
    # Pair the page's points (n = count on screen) with the reader's arrivals
    # (the page drew a point only after it arrived, on its own connection).
    lat = []
    for p in shown:
        k = p["n"] - 1
        if k < len(times):
            lat.append(p["shown"] / 1000.0 - times[k])
    if not lat:
        raise SystemExit("measure: no point latency could be paired")
    lat_ms = sorted(1000 * x for x in lat)
    print(f"capture to screen, {len(lat_ms)} points of a speed-1 session: median {statistics.median(lat_ms):.1f} ms, "
          f"p90 {lat_ms[int(0.9 * (len(lat_ms) - 1))]:.1f} ms, max {lat_ms[-1]:.1f} ms "
          f"(SSE reader arrival to the page's next animation frame after drawing)")
    print(f"browser CPU over 30 s of a full-rate session (speed 1, preview {hz or 20} Hz, {previews} previews received): "
          f"{busy:.1f} % of one core ({n} chromium processes); idle after it finished: {idle:.1f} %")


if __name__ == "__main__":
    main()
