"""Writes a PNG of each page of the operator console (Debian's chromium, Playwright),
against a daemon of its own on 127.0.0.1:0, and fails on a console error:

  sessions.png             the sessions page: sessions, recordings, the form
  form-error.png           the form with the daemon's message next to the speed
  session-live.png         a program session at speed 1, mid-way: trace, points, table
  session-interactive.png  an interactive session after two points: the next step
  session-finished.png     a finished program session
  session-print.png        the same, as printed (print media)
  recording.png            a recording's report (replay analysis)

Usage: python3 tests/console/screenshots.py BIN WORKDIR OUT_DIR
"""

import os
import re
import sys
import time

from playwright.sync_api import sync_playwright, expect

sys.path.insert(0, os.path.dirname(__file__))
from harness import ConsoleErrors, Daemon, launch  # noqa: E402


def main():
    binary, work, out = sys.argv[1], sys.argv[2], sys.argv[3]
    os.makedirs(out, exist_ok=True)
    d = Daemon(binary, work)
    d.start()
    written = []

    def shot(page, name, full=True):
        path = os.path.join(out, name)
        page.screenshot(path=path, full_page=full)
        written.append(path)

    try:
        with sync_playwright() as pw:
            browser = launch(pw)
            ctx = browser.new_context(viewport={"width": 1280, "height": 900})
            page = ctx.new_page()
            errs = ConsoleErrors(page)
            # A finished program session (speed 20) and its recording.
            s, v = d.call("POST", "/api/v1/sessions", {"source": {"kind": "sim", "preset": "paper-x", "seed": 3, "speed": 20}})
            assert s == 201, v
            finished = v["id"]
            fv = d.wait_state(finished, {"finished"})
            n_finished = len(fv["report"]["runs"][0]["points"])
            # An interactive session with two points, from the page.
            s, v = d.call("POST", "/api/v1/sessions", {"kind": "interactive", "source": {"kind": "sim", "preset": "paper-x", "speed": 10}})
            inter = v["id"]
            page.goto(f"{d.url}/console/session.html?id={inter}")
            for n in (1, 2):
                expect(page.locator("#post")).to_be_enabled()
                page.keyboard.press("Enter")
                expect(page.locator("#points tbody tr")).to_have_count(n, timeout=60_000)
            page.keyboard.press("Enter")  # the third move under way
            time.sleep(0.4)
            shot(page, "session-interactive.png")
            # A program session at speed 1, mid-way.
            s, v = d.call("POST", "/api/v1/sessions", {"source": {"kind": "sim", "preset": "paper-y", "seed": 5, "speed": 1}})
            live = v["id"]
            page.goto(f"{d.url}/console/session.html?id={live}")
            deadline = time.time() + 60
            while page.locator("#points tbody tr").count() < 8 and time.time() < deadline:
                time.sleep(0.2)
            shot(page, "session-live.png")
            # The sessions page, with both running.
            page.goto(d.url + "/")
            expect(page.locator("#sessions tbody tr")).to_have_count(3)
            shot(page, "sessions.png")
            page.fill("#f-speed", "5000")
            page.click("#start")
            expect(page.locator("#err-speed")).to_be_visible()
            shot(page, "form-error.png", full=False)
            page.goto(f"{d.url}/console/session.html?id={finished}")
            expect(page.locator("body")).to_have_attribute("data-ended", "finished")
            expect(page.locator("#points tbody tr")).to_have_count(n_finished)
            shot(page, "session-finished.png")
            page.emulate_media(media="print")
            shot(page, "session-print.png")
            page.emulate_media(media="screen")
            page.goto(f"{d.url}/console/session.html?recording={finished}.mcap")
            expect(page.locator("body")).to_have_attribute("data-ended", "recording")
            shot(page, "recording.png")
            errs.check("screenshots")
            for sid in (inter, live):
                d.call("POST", f"/api/v1/sessions/{sid}/stop")
            browser.close()
    finally:
        d.stop()
    for p in written:
        print(f"screenshot: {p} ({os.path.getsize(p)} bytes)")


if __name__ == "__main__":
    main()
