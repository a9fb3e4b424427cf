"""The operator console in a real browser (Debian's chromium, driven by Playwright
for Python), against a live daemon on 127.0.0.1:0:

- bad_form_value: a speed of 0 and a seed that is not a number show the daemon's own
  422 messages next to the fields they name, and nothing is started;
- program_session: a program session at speed 20 started from the form; points appear
  on screen one by one; at `finished` the points table, Table 1 and the ratio with its
  CI on screen equal GET /api/v1/sessions/{id}'s report;
- interactive_keyboard: an interactive session created and run to three points with
  the keyboard only (Tab, arrows, typing, Enter), then stopped with the keyboard;
- restart: the daemon is killed (SIGKILL) mid-session and started again on the same
  port; the page says it lost the connection, reconnects, and shows the session
  `interrupted` with the points recovered from its recording;
- auth: with an auth_token, starting a session asks for the token once (a dialog),
  then sends it as the bearer token;
- every page: no console errors and no uncaught exceptions (while the daemon is down
  in `restart`, the refused connections the browser logs are expected and allowed).

Usage: python3 tests/console/test_console.py BIN WORKDIR
"""

import math
import os
import re
import sys
import time

from playwright.sync_api import sync_playwright, expect

sys.path.insert(0, os.path.dirname(__file__))
from harness import ConsoleErrors, Daemon, launch  # noqa: E402

TIMEOUT_MS = 90_000


def close(screen_text, value, decimals, what):
    """A number shown with `decimals` equals the report's value to its last digit."""
    if value is None:
        assert screen_text == "-", f"{what}: {screen_text!r} on screen, null in the report"
        return
    shown = float(screen_text)
    assert math.isclose(shown, value, abs_tol=0.5 * 10 ** -decimals + 1e-12), \
        f"{what}: {screen_text} on screen, {value} in the report"


def bad_form_value(browser, d):
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    page.fill("#f-speed", "0")
    page.click("#start")
    err = page.locator("#err-speed")
    expect(err).to_be_visible()
    status, body = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-x", "speed": 0}, "record": True})
    assert status == 422, status
    assert err.inner_text() == body["error"]["message"], (err.inner_text(), body)
    assert "source.speed" in err.inner_text()
    assert page.get_attribute("#f-speed", "aria-invalid") == "true"
    assert page.locator("#err-form").is_hidden()
    # A seed that is not a number: the daemon's JSON error, next to the seed.
    page.fill("#f-speed", "20")
    page.fill("#f-seed", "minus one")
    page.click("#start")
    expect(page.locator("#err-seed")).to_be_visible()
    status, body = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-x", "speed": 20, "seed": "minus one"}, "record": True})
    assert status == 422
    assert page.locator("#err-seed").inner_text() == body["error"]["message"]
    assert page.locator("#err-speed").is_hidden(), "the speed's error is cleared"
    status, v = d.call("GET", "/api/v1/sessions")
    assert v["sessions"] == [], "nothing was started"
    errs.check("bad_form_value")
    page.close()


def read_table(page):
    rows = page.locator("#points tbody tr")
    return [[c.inner_text() for c in rows.nth(i).locator("td").all()] for i in range(rows.count())]


def program_session(browser, d):
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    page.check("input[name=kind][value=program]")
    page.select_option("#f-preset", "paper-x")
    page.fill("#f-seed", "7")
    page.fill("#f-speed", "20")
    page.click("#start")
    page.wait_for_url(re.compile(r"/console/session\.html\?id="), timeout=TIMEOUT_MS)
    sid = page.evaluate("new URLSearchParams(location.search).get('id')")
    # Watch the points appear: the count on screen, sampled while it runs.
    seen = set()
    deadline = time.time() + 90
    while time.time() < deadline:
        seen.add(page.locator("#points tbody tr").count())
        if page.evaluate("document.body.dataset.ended") == "finished":
            break
        time.sleep(0.03)
    assert page.evaluate("document.body.dataset.ended") == "finished", "the page did not show the end"
    growing = sorted(n for n in seen if 0 < n < 32)
    assert len(growing) >= 3, f"points did not appear one by one: counts seen {sorted(seen)}"
    expect(page.locator("#state")).to_have_text("finished")
    assert page.evaluate("window.__stagecal.previews") > 0, "no preview event reached the page"
    # Wait for the last refresh, then compare everything on screen to the API's report.
    status, v = d.call("GET", f"/api/v1/sessions/{sid}")
    assert status == 200 and v["state"] == "finished"
    run = v["report"]["runs"][0]
    expect(page.locator("#points tbody tr")).to_have_count(len(run["points"]))
    table = read_table(page)
    assert len(table) == len(run["points"]) == 32
    for i, (row, p) in enumerate(zip(table, run["points"])):
        assert row[0] == str(i + 1)
        assert row[1] == p["direction"]
        for col, key in [(2, "commanded_input_um"), (3, "input_um"), (4, "x_um"), (5, "y_um"), (6, "z_um"), (7, "settle_s")]:
            close(row[col], p[key], 3, f"point {i + 1} {key}")
    # Table 1: both sub-tables, every role.
    assert page.locator("#table-title").inner_text().startswith("Table 1")
    subs = page.locator("table.paper")
    assert subs.count() == 2
    for t, (fields, dec) in enumerate([(["mean_um", "sd_um", "se_um"], 5), (["min_um", "max_um", "range_um"], 2)]):
        for role in ["x", "y", "z"]:
            cells = subs.nth(t).locator(f"tr[data-role={role}] td").all()
            assert len(cells) == 3
            for c, f in zip(cells, fields):
                close(c.inner_text(), run["errors"][role][f], dec, f"Table 1 {role} {f}")
    ratio = page.locator("dd[data-k='Reduction ratio (least squares)']").inner_text()
    m = re.match(r"^(\S+) \(95 % CI (\S+) to (\S+)\)$", ratio)
    assert m, ratio
    close(m.group(1), run["ratio"]["slope"], 5, "slope")
    close(m.group(2), run["ratio"]["slope_ci95"][0], 5, "CI low")
    close(m.group(3), run["ratio"]["slope_ci95"][1], 5, "CI high")
    strokes = page.locator("dd[data-k='Strokes']").inner_text()
    m = re.match(r"^input (\S+) µm, output (\S+) µm$", strokes)
    assert m, strokes
    close(m.group(1), run["stroke_um"]["input"], 2, "input stroke")
    close(m.group(2), run["stroke_um"]["output"], 2, "output stroke")
    # The links of a finished session.
    links = page.locator("#links a").evaluate_all("els => els.map(e => e.getAttribute('href'))")
    assert f"/api/v1/sessions/{sid}" in links
    assert f"/api/v1/recordings/{sid}.mcap/report" in links
    errs.check("program_session")
    page.close()
    return sid


def focus_by_tab(page, selector, limit=40):
    """Presses Tab until `selector` has the focus (the keyboard only)."""
    for _ in range(limit):
        if page.evaluate("s => document.activeElement === document.querySelector(s)", selector):
            return
        page.keyboard.press("Tab")
    raise AssertionError(f"{selector} not reached with Tab")


def interactive_keyboard(browser, d):
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    focus_by_tab(page, "input[name=kind][value=program]")
    page.keyboard.press("ArrowRight")  # the radio group: interactive
    assert page.is_checked("input[name=kind][value=interactive]")
    focus_by_tab(page, "#f-speed")
    page.keyboard.press("Control+A")
    page.keyboard.type("20")
    focus_by_tab(page, "#start")
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(r"/console/session\.html\?id="), timeout=TIMEOUT_MS)
    sid = page.evaluate("new URLSearchParams(location.search).get('id')")
    expect(page.locator("#next-card")).to_be_visible()
    expect(page.locator("#next-step")).to_contain_text("Step 1 of 32: turn the x screw to 0.0°")
    for n in (1, 2, 3):
        expect(page.locator("#post")).to_be_enabled()
        page.keyboard.press("Enter")
        expect(page.locator("#points tbody tr")).to_have_count(n, timeout=TIMEOUT_MS)
        expect(page.locator("#next-step")).to_contain_text(f"Step {n + 1} of 32")
    expect(page.locator("#plan-summary")).to_have_text("Plan: 32 targets, 29 left")
    focus_by_tab(page, "#stop")
    page.keyboard.press("Enter")
    expect(page.locator("body")).to_have_attribute("data-ended", "stopped", timeout=TIMEOUT_MS)
    status, v = d.call("GET", f"/api/v1/sessions/{sid}")
    assert v["state"] == "stopped" and len(v["report"]["runs"][0]["points"]) == 3, v["state"]
    expect(page.locator("#points tbody tr")).to_have_count(3)
    errs.check("interactive_keyboard")
    page.close()


def restart(browser, d):
    status, v = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-x", "speed": 2}})
    assert status == 201, v
    sid = v["id"]
    page = browser.new_page()
    errs = ConsoleErrors(page, allow_network=True)
    page.goto(f"{d.url}/console/session.html?id={sid}")
    deadline = time.time() + 90
    while page.locator("#points tbody tr").count() < 4:
        assert time.time() < deadline, "no 4 points on screen"
        time.sleep(0.1)
    time.sleep(0.6)  # past a flush (0.25 s), so the recovered recording holds points
    d.kill()
    expect(page.locator("#connection")).to_contain_text("the daemon does not answer", timeout=20_000)
    live = page.locator("#points tbody tr").count()
    assert live >= 4, "what was on screen stays while the daemon is down"
    d.restart_same_port()
    expect(page.locator("body")).to_have_attribute("data-ended", "interrupted", timeout=TIMEOUT_MS)
    expect(page.locator("#state")).to_have_text("interrupted")
    expect(page.locator("#banner")).to_be_visible()
    status, v = d.call("GET", f"/api/v1/sessions/{sid}")
    assert v["state"] == "interrupted"
    n = len(v["report"]["runs"][0]["points"]) if v["report"] else 0
    assert n >= 1, "the recovered session has points"
    expect(page.locator("#points tbody tr")).to_have_count(n)
    errs.check("restart")
    page.close()


def auth(browser, binary, work):
    d = Daemon(binary, os.path.join(work, "auth"), token="console-secret")
    d.start()
    try:
        page = browser.new_page()
        errs = ConsoleErrors(page)
        page.goto(d.url + "/")
        # Speed 2: the paper-x program then runs for about 90 s, so the stop below
        # lands while it runs. At speed 50 it ran 3.5 s, and on a loaded CI machine the
        # session finished before the click (CI at stop 26: "finished", not "stopped").
        page.fill("#f-speed", "2")
        page.click("#start")
        dlg = page.locator("#token-dialog")
        expect(dlg).to_be_visible()
        expect(page.locator("#token-why")).to_contain_text("Authorization")
        page.fill("#token-input", "console-secret")
        page.keyboard.press("Enter")
        page.wait_for_url(re.compile(r"/console/session\.html\?id="), timeout=TIMEOUT_MS)
        assert page.evaluate("sessionStorage.getItem('stagecal.token')") == "console-secret"
        # The stop is sent with the kept token: no second question.
        expect(page.locator("#stop")).to_be_visible()
        page.click("#stop")
        expect(page.locator("body")).to_have_attribute("data-ended", "stopped", timeout=TIMEOUT_MS)
        assert dlg.is_hidden()
        errs.check("auth")
        page.close()
    finally:
        d.stop()


def main():
    binary, work = sys.argv[1], sys.argv[2]
    tests = [("bad_form_value", bad_form_value), ("program_session", program_session),
             ("interactive_keyboard", interactive_keyboard), ("restart", restart)]
    only = os.environ.get("CONSOLE_ONLY")
    failed = []
    with sync_playwright() as pw:
        browser = launch(pw)
        for name, f in tests + [("auth", None)]:
            if only and name not in only.split(","):
                continue
            t0 = time.time()
            d = None
            try:
                if f is None:
                    auth(browser, binary, work)
                else:
                    d = Daemon(binary, os.path.join(work, name))
                    d.start()
                    f(browser, d)
                print(f"console: {name}: ok ({time.time() - t0:.1f} s)", flush=True)
            except Exception as e:  # noqa: BLE001 (reported, and the run fails)
                failed.append(name)
                print(f"console: {name}: FAILED: {type(e).__name__}: {e}", flush=True)
                if d:
                    print(open(d.log_path).read()[-2000:])
            finally:
                if d:
                    try:
                        d.stop()
                    except AssertionError as e:
                        failed.append(name + " (daemon)")
                        print(f"console: {name}: FAILED: {e}")
        browser.close()
    if failed:
        print("console: FAILED: " + ", ".join(failed))
        sys.exit(1)
    print("console: all browser tests passed")


if __name__ == "__main__":
    main()
