"""The operator console in a real browser (Debian's chromium, driven by Playwright
for Python), against a live daemon on 127.0.0.1:0:

- bad_form_value: seeds and speeds the daemon would refuse (-3, "abc", 0, ...) are
  refused in the page, each next to its field, with nothing sent; what only the daemon
  can refuse (a preset it lacks) is shown next to the field its 422's `error.field`
  names, in the daemon's words; nothing is started;
- program_session: a program session at speed 5 started from the form; points appear
  on screen one by one; at `finished` the points table, Table 1 and the ratio with its
  CI on screen equal GET /api/v1/sessions/{id}'s report; the live trace is relative to
  the first point (its absolute readings stated), y and z in panels of their own, and
  the whole session once it ended;
- bidirectional_points: a bidirectional run's up and down points are two series with
  distinct markers, each direction's points joined;
- interactive_keyboard: an interactive session created and run to three points with
  the keyboard only (Tab, arrows, typing, Enter), then stopped with the keyboard;
- restart: the daemon is killed (SIGKILL) mid-session and started again on the same
  port; the page says it lost the connection, reconnects, and shows the session
  `interrupted` with the points recovered from its recording;
- auth: with an auth_token, starting a session asks for the token once (a dialog),
  then sends it as the bearer token;
- sign_off_over_https: the console over HTTPS with users; a draft certificate is
  signed from its page by an approver (an operator's token refused, naming the role),
  and the row shows the issued certificate as the API serves it;
- lists_and_times: the sessions and recordings tables are newest first as the API
  lists them, with the dates of each (the recordings' start and modification time),
  every time in UTC and labelled so, equal to the API's ns formatted in UTC; a stream
  session's row names its producer's program, not "stream" alone;
- every page: no console errors and no uncaught exceptions (while the daemon is down
  in `restart`, the refused connections the browser logs are expected and allowed).

Usage: python3 tests/console/test_console.py BIN WORKDIR
"""

import math
import os
import re
import socket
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
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    page.goto(d.url + "/")
    expect(page.locator("#f-preset option")).not_to_have_count(0)
    # Checked in the page: a seed of -3 and a speed of "abc", each next to its field,
    # the first focused, nothing sent.
    page.fill("#f-seed", "-3")
    page.fill("#f-speed", "abc")
    page.click("#start")
    expect(page.locator("#err-seed")).to_be_visible()
    expect(page.locator("#err-speed")).to_be_visible()
    assert "-3" in page.locator("#err-seed").inner_text() and "whole number" in page.locator("#err-seed").inner_text()
    assert "abc" in page.locator("#err-speed").inner_text() and "0.1 to 1000" in page.locator("#err-speed").inner_text()
    assert page.get_attribute("#f-seed", "aria-invalid") == "true"
    assert page.get_attribute("#f-speed", "aria-invalid") == "true"
    assert page.evaluate("document.activeElement.id") == "f-seed"
    assert page.locator("#err-form").is_hidden()
    for bad in ["0", "1e9", "-1", "1,5", "0x10"]:
        page.fill("#f-seed", "")
        page.fill("#f-speed", bad)
        page.click("#start")
        expect(page.locator("#err-speed")).to_be_visible()
        assert page.locator("#err-seed").is_hidden(), "the seed's error is cleared"
    for bad in ["1.5", "seven", "18446744073709551615", "9007199254740992"]:
        page.fill("#f-speed", "20")
        page.fill("#f-seed", bad)
        page.click("#start")
        expect(page.locator("#err-seed")).to_be_visible()
        assert page.locator("#err-speed").is_hidden()
    assert posts == [], f"the page sent what it refused: {posts}"
    # What only the daemon can refuse, placed by its error's `field`: a preset this
    # daemon does not have (a page left open across a daemon upgrade).
    page.fill("#f-seed", "7")
    page.fill("#f-speed", "20")
    page.evaluate("""() => { const o = document.createElement('option'); o.value = 'paper-z';
        o.textContent = 'paper-z'; document.querySelector('#f-preset').append(o); }""")
    page.select_option("#f-preset", "paper-z")
    page.click("#start")
    err = page.locator("#err-preset")
    expect(err).to_be_visible()
    status, body = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-z", "speed": 20, "seed": 7}, "record": True})
    assert status == 422 and body["error"]["field"] == "source.preset", body
    assert err.inner_text() == body["error"]["message"], (err.inner_text(), body)
    assert page.get_attribute("#f-preset", "aria-invalid") == "true"
    assert page.locator("#err-form").is_hidden() and page.locator("#err-seed").is_hidden()
    assert len(posts) == 1, posts
    status, v = d.call("GET", "/api/v1/sessions")
    assert v["sessions"] == [], "nothing was started"
    errs.check("bad_form_value")
    page.close()


def operator_notes(browser, d):
    """The form's operator and notes: a tab in the operator is the daemon's 422, shown
    next to the field its `field` names; once fixed, the session page shows both as
    typed (markup as text, the notes' line break kept), and the header carries them
    into the session's report."""
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    expect(page.locator("#f-preset option")).not_to_have_count(0)
    page.select_option("#f-preset", "paper-resolution-x")
    page.fill("#f-speed", "1000")
    page.fill("#f-operator", "A.\tMeier")
    notes = "Re-clamped FPS-01\nroom <b>20.4</b> °C"
    page.fill("#f-notes", notes)
    page.click("#start")
    err = page.locator("#err-operator")
    expect(err).to_be_visible()
    assert "control character" in err.inner_text(), err.inner_text()
    assert page.get_attribute("#f-operator", "aria-invalid") == "true"
    assert page.locator("#err-form").is_hidden() and page.locator("#err-notes").is_hidden()
    status, v = d.call("GET", "/api/v1/sessions")
    assert v["sessions"] == [], "nothing was started"
    page.fill("#f-operator", "  A. Meier ")
    page.click("#start")
    page.wait_for_url(re.compile(r"/console/session\.html\?id="), timeout=TIMEOUT_MS)
    sid = page.evaluate("new URLSearchParams(location.search).get('id')")
    people = page.locator("#people")
    expect(people).to_be_visible()
    assert people.inner_text() == "Operator: A. Meier\nNotes: " + notes, repr(people.inner_text())
    assert page.locator("#people b").count() == 0, "the notes' markup became elements"
    deadline = time.time() + 120
    while page.evaluate("document.body.dataset.ended") != "finished" and time.time() < deadline:
        time.sleep(0.2)
    status, v = d.call("GET", "/api/v1/sessions/" + sid)
    assert v["state"] == "finished", v["state"]
    assert status == 200 and (v["operator"], v["notes"]) == ("A. Meier", notes), v
    run = v["report"]["runs"][0]
    assert (run["operator"], run["notes"]) == ("A. Meier", notes), run
    errs.check("operator_notes")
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
    # Speed 5: the page joins a few seconds of data in, and the trace it sees spans
    # more than the 30 s it follows while running (at 20 a loaded machine joined at 16 s
    # of a 43 s run).
    page.fill("#f-speed", "5")
    page.click("#start")
    page.wait_for_url(re.compile(r"/console/session\.html\?id="), timeout=TIMEOUT_MS)
    sid = page.evaluate("new URLSearchParams(location.search).get('id')")
    # Watch the points appear: the count on screen, sampled while it runs.
    seen = set()
    # And what the coverage line says meanwhile: progress, never a "partial" verdict.
    said = set()
    deadline = time.time() + 90
    while time.time() < deadline:
        seen.add(page.locator("#points tbody tr").count())
        if page.evaluate("document.body.dataset.ended") == "finished":
            break
        said.add(page.evaluate("(document.querySelector(\"dd[data-k='Coverage']\") || {}).textContent || ''").split(" (")[0])
        time.sleep(0.03)
    assert page.evaluate("document.body.dataset.ended") == "finished", "the page did not show the end"
    assert "in progress" in said, f"coverage while running: {said}"
    assert "partial" not in said, f"a running session read as partial: {said}"
    expect(page.locator("dd[data-k='Coverage']")).to_contain_text("complete (32 of 32 points)")
    growing = sorted(n for n in seen if 0 < n < 32)
    assert len(growing) >= 3, f"points did not appear one by one: counts seen {sorted(seen)}"
    expect(page.locator("#state")).to_have_text("finished")
    # A twin's session says so on the page (and so on its printout).
    expect(page.locator("#twin")).to_be_visible()
    expect(page.locator("#twin")).to_have_text("SIMULATED (physics twin), not a measurement")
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
    # The headline: ratio ± U (k, 95 %) of the budget; the regression CI second, named.
    u = run["uncertainty"]
    ratio = page.locator("dd[data-k='Reduction ratio']").inner_text()
    m = re.match(r"^(\S+) ± (\S+) \(k = (\S+), 95 %\)$", ratio)
    assert m, ratio
    dec = len(m.group(2).split(".")[1])
    close(m.group(1), u["ratio"]["value"], dec, "ratio")
    close(m.group(2), u["ratio"]["expanded"], dec, "U of the ratio")
    close(m.group(3), u["ratio"]["coverage_factor"], 2, "k of the ratio")
    close(m.group(1), run["ratio"]["slope"], dec, "the budget's ratio is the slope")
    ci = page.locator("dd[data-k='Regression CI of the slope']").inner_text()
    m = re.match(r"^95 % CI (\S+) to (\S+) \(the scatter about the line alone", ci)
    assert m, ci
    close(m.group(1), run["ratio"]["slope_ci95"][0], 5, "CI low")
    close(m.group(2), run["ratio"]["slope_ci95"][1], 5, "CI high")
    strokes = page.locator("dd[data-k='Strokes']").inner_text()
    m = re.match(r"^input (\S+) ± (\S+) µm \(k = (\S+), 95 %\); output (\S+) ± (\S+) µm \(k = (\S+), 95 %\)$", strokes)
    assert m, strokes
    for g, role in [(1, "input"), (4, "output")]:
        b = u["stroke_um"][role]
        dec = len(m.group(g + 1).split(".")[1])
        close(m.group(g), b["value"], dec, f"{role} stroke")
        close(m.group(g), run["stroke_um"][role], dec, f"{role} stroke is the report's")
        close(m.group(g + 1), b["expanded"], dec, f"U of the {role} stroke")
        close(m.group(g + 2), b["coverage_factor"], 2, f"k of the {role} stroke")
    # The live trace: relative to the first point (its absolute readings stated), the
    # whole session once it ended, y and z each in a panel of its own.
    expect(page.locator("#trace-offset")).to_contain_text("Relative to the first captured point")
    tr = page.evaluate("(() => { const t = window.__stagecal.trace; return {...t, shown: t.shown()}; })()")
    assert tr["ended"] and tr["origin"] is not None, tr
    offset = page.locator("#trace-offset").inner_text()
    m = re.search(r"input (\S+) µm", offset)
    close(m.group(1), tr["origin"]["input_um"], 3, "the stated offset")
    assert tr["origin"]["input_um"] > 20, f"the offset is the absolute reading: {tr['origin']}"
    # The page opened after the session began (at speed 5, a few points in): the trace
    # holds the later targets. Relative, it passes through the last point's input; drawn
    # absolute it would be off by the offset (tens of µm).
    inputs = [v for v in tr["input"] if v is not None]
    last = run["points"][-1]["input_um"]
    near = min(abs(v - last) for v in inputs)
    assert near < 1, f"the trace is relative to the first point: nearest {near} µm from the last point's input {last}"
    assert max(inputs) < run["stroke_um"]["input"] + 5, (max(inputs), run["stroke_um"])
    assert tr["to_s"] - tr["from_s"] > 30, f"a session longer than 30 s: {tr}"
    lo, hi = tr["shown"]
    assert lo <= tr["from_s"] + 1e-9 and hi >= tr["to_s"] - 1e-9, f"the whole session is shown once it ended: {tr['shown']} of {tr['from_s']}..{tr['to_s']}"
    assert tr["panels"] == {"trace": ["input", "x"], "trace-cross": ["y"], "trace-z": ["z"]}, tr["panels"]
    # The links of a finished session.
    links = page.locator("#links a").evaluate_all("els => els.map(e => e.getAttribute('href'))")
    assert f"/api/v1/sessions/{sid}" in links
    assert f"/api/v1/recordings/{sid}.mcap/report" in links
    errs.check("program_session")
    page.close()
    return sid


def bidirectional_points(browser, d):
    """Up and down points of a bidirectional run: two series of distinct markers, each
    direction's points joined (the two branches)."""
    status, v = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "bidirectional-x", "speed": 200}})
    assert status == 201, v
    sid = v["id"]
    v = d.wait_state(sid, ["finished"], timeout=180)
    pts = v["report"]["runs"][0]["points"]
    ups = sum(1 for p in pts if p["direction"] == "up")
    downs = sum(1 for p in pts if p["direction"] == "down")
    assert ups and downs, (ups, downs)
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(f"{d.url}/console/session.html?id={sid}")
    expect(page.locator("body")).to_have_attribute("data-ended", "finished", timeout=TIMEOUT_MS)
    expect(page.locator("#points tbody tr")).to_have_count(len(pts))
    s = page.evaluate("window.__stagecal.pointSeries")
    assert s == {"up": ups, "down": downs, "joined": True}, (s, ups, downs)
    legend = page.locator("#points-chart .u-legend").inner_text()
    assert "up (approach from below)" in legend and "down (approach from above)" in legend, legend
    errs.check("bidirectional_points")
    page.close()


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
        # One numbering for people: step n's command is "command n", its point row "n".
        expect(page.locator("#command")).to_contain_text(f"command {n}: captured")
        assert page.locator("#points tbody tr").nth(n - 1).locator("td").first.inner_text() == str(n)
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


def utc(ns):
    """The console's form of a time: UTC, to the second, the zone named."""
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(ns // 1_000_000_000))


def lists_and_times(browser, d):
    ids = []
    for seed in (1, 2):
        status, v = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 100, "seed": seed}})
        assert status == 201, v
        d.wait_state(v["id"], ("finished",))
        ids.append(v["id"])
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    expect(page.locator("#sessions tbody tr[data-id]")).to_have_count(2, timeout=TIMEOUT_MS)
    expect(page.locator("#recordings tbody tr[data-name]")).to_have_count(2, timeout=TIMEOUT_MS)
    heads = page.locator("#sessions thead th").all_inner_texts()
    assert "Started (UTC)" in heads, heads
    rheads = page.locator("#recordings thead th").all_inner_texts()
    assert "Started (UTC)" in rheads and "Modified (UTC)" in rheads, rheads
    _, sessions = d.call("GET", "/api/v1/sessions")
    rows = page.locator("#sessions tbody tr[data-id]")
    shown = [rows.nth(i).get_attribute("data-id") for i in range(rows.count())]
    assert shown == [ids[1], ids[0]] == [s["id"] for s in sessions["sessions"]], shown
    col = heads.index("Started (UTC)")
    for i, s in enumerate(sessions["sessions"]):
        cell = rows.nth(i).locator("td").nth(col).inner_text()
        assert cell == utc(s["created_ns"]), (cell, s["created_ns"])
        # The id's stamp is the same UTC second as the time shown.
        stamp = s["id"][:18]
        assert cell.replace("-", "").replace(":", "").replace(" ", "T", 1).startswith(stamp[:-1].replace("-", "")), (cell, stamp)
    _, recs = d.call("GET", "/api/v1/recordings")
    rrows = page.locator("#recordings tbody tr[data-name]")
    assert [rrows.nth(i).get_attribute("data-name") for i in range(rrows.count())] == [r["name"] for r in recs["recordings"]] == [i + ".mcap" for i in ids[::-1]]
    for i, r in enumerate(recs["recordings"]):
        cells = rrows.nth(i).locator("td").all_inner_texts()
        assert cells[rheads.index("Started (UTC)")] == utc(r["started_ns"]), (cells, r)
        assert cells[rheads.index("Modified (UTC)")] == utc(r["modified_ns"]), (cells, r)
        assert cells[rheads.index("Program")] == "paper-resolution-x, 21 commands planned", cells
    # The session page's "started" is the same UTC time.
    page.goto(f"{d.url}/console/session.html?id={ids[0]}")
    expect(page.locator("#meta")).to_contain_text("started " + utc(sessions["sessions"][1]["created_ns"]), timeout=TIMEOUT_MS)
    # A stream session: its producer's program once its header arrived.
    status, v = d.call("POST", "/api/v1/sessions", {"source": {"kind": "stream"}})
    assert status == 201, v
    page.goto(d.url + "/")
    row = page.locator(f'#sessions tbody tr[data-id="{v["id"]}"]')
    expect(row).to_contain_text("stream (no header yet)", timeout=TIMEOUT_MS)
    d.stream_twin(v["id"], "paper-resolution-x")
    expect(row).to_contain_text("stream: paper-resolution-x, 21 commands planned", timeout=TIMEOUT_MS)
    page.goto(f"{d.url}/console/session.html?id={v['id']}")
    expect(page.locator("#meta")).to_contain_text("program paper-resolution-x, 21 commands planned", timeout=TIMEOUT_MS)
    errs.check("lists_and_times")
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


def sign_off_over_https(browser, binary, work):
    """The console over HTTPS (a certificate made here with openssl), with users: a
    draft certificate of a twin run is listed; Sign asks for a token (401), then, given
    an operator's, for one with the approver role (the 403 naming it), and with an
    approver's issues it: the row shows the signer, the role typed and the time, and
    the PDF it links is the issued one the API serves."""
    import subprocess
    at = os.path.join(work, "sign")
    os.makedirs(at, exist_ok=True)
    cert, key = os.path.join(at, "cert.pem"), os.path.join(at, "key.pem")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-days", "2", "-subj", "/CN=stagecal console test",
                    "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost",
                    "-keyout", key, "-out", cert], check=True, capture_output=True, timeout=60)
    # The shipped register, its certificates due a year from today (so that a run made
    # now is within them on any day this test runs).
    import datetime
    shipped = os.path.join(os.path.dirname(__file__), "..", "..", "deploy", "assets.toml")
    due = (datetime.date.today() + datetime.timedelta(days=365)).isoformat()
    register = os.path.join(at, "assets.toml")
    with open(register, "w") as f:
        f.write(re.sub(r"(?m)^due = \d{4}-\d{2}-\d{2}$", f"due = {due}", open(shipped).read()))
    d = Daemon(binary, at, cafile=cert, extra=f'[assets]\nfile = "{register}"\n')
    # The TLS keys belong to [daemon], which the harness writes first.
    text = open(d.config).read().replace("[daemon]\n", f'[daemon]\ntls_cert = "{cert}"\ntls_key = "{key}"\n', 1)
    open(d.config, "w").write(text)
    users = {}
    for name, role in (("Olga Operator", "operator"), ("Ada Approver", "approver")):
        out = subprocess.run([binary, "users", "add", name, "--role", role, "--config", d.config],
                             check=True, capture_output=True, text=True, timeout=30)
        users[role] = out.stdout.strip()
    d.start()
    try:
        assert d.url.startswith("https://"), d.url
        s, v = d.call("POST", "/api/v1/sessions", {"source": {
            "kind": "sim", "preset": "paper-resolution-x", "speed": 1000, "sample_rate_hz": 2048,
            "instruments": {"input": "ECL202-EX-0001", "x": "ECL202-EX-0002",
                            "y": "ECL202-EX-0003", "z": "ECL202-EX-0004"}}}, token=users["operator"])
        assert s == 201, (s, v)
        view = d.wait_state(v["id"], ("finished",))
        name = view["recording"]
        deadline = time.time() + 60
        while True:
            s, v = d.call("POST", "/api/v1/certificates", {"recordings": [name], "number": "WEB-1"},
                          token=users["operator"])
            if s == 201 or time.time() > deadline:
                break
            time.sleep(0.5)
        assert s == 201, (s, v)
        context = browser.new_context(ignore_https_errors=True)
        page = context.new_page()
        errs = ConsoleErrors(page)
        page.goto(d.url + "/")
        row = page.locator('#certificates tr[data-number="WEB-1"]')
        expect(row).to_have_attribute("data-state", "draft", timeout=TIMEOUT_MS)
        expect(row.locator("td").nth(2)).to_have_text("Olga Operator")
        page.fill("#signer-role", "Head of laboratory")
        row.locator("button.sign").click()
        dlg = page.locator("#token-dialog")
        expect(dlg).to_be_visible()
        page.fill("#token-input", users["operator"])
        page.keyboard.press("Enter")
        expect(dlg).to_be_visible()
        expect(page.locator("#token-why")).to_contain_text("needs the approver role")
        page.fill("#token-input", users["approver"])
        page.keyboard.press("Enter")
        expect(row).to_have_attribute("data-state", "issued", timeout=TIMEOUT_MS)
        cells = row.locator("td")
        expect(cells.nth(3)).to_have_text("Ada Approver")
        expect(cells.nth(4)).to_have_text("Head of laboratory")
        expect(cells.nth(5)).to_contain_text("UTC")
        expect(page.locator("#cert-status")).to_be_hidden()
        s, listed = d.call("GET", "/api/v1/certificates")
        c = [x for x in listed["certificates"] if x["number"] == "WEB-1"][0]
        assert c["state"] == "issued" and c["signed_by"] == "Ada Approver", c
        s, pdf = d.call("GET", "/api/v1/certificates/WEB-1")
        assert s == 200 and pdf[:5] == b"%PDF-" and b"DRAFT" not in pdf, (s, pdf[:40])
        import hashlib
        assert hashlib.sha256(pdf).hexdigest() == c["pdf_sha256"]
        # The row's link is that PDF.
        href = row.locator("a").get_attribute("href")
        assert href == "/api/v1/certificates/WEB-1", href
        # The operator's 403 is an answer Chromium logs as a failed load: asked for.
        errs.errors = [e for e in errs.errors if "status of 403" not in e]
        errs.check("sign_off_over_https")
        context.close()
    finally:
        d.stop()


def central_unreachable(browser, binary, work):
    # A station whose central store does not answer: the header says so (never the
    # URL's password), and once a session has finished, how many rows wait.
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    extra = f'[station]\nid = "console-1"\n[store]\nurl = "postgres://lab:console-pw@127.0.0.1:{port}/results"\n'
    d = Daemon(binary, os.path.join(work, "central"), extra=extra)
    d.start()
    try:
        page = browser.new_page()
        errs = ConsoleErrors(page)
        page.goto(d.url + "/")
        line = page.locator("#store-health")
        expect(line).to_contain_text("Central store unreachable", timeout=TIMEOUT_MS)
        assert "console-pw" not in line.inner_text()
        # A central store: the fleet view is linked (and says why it cannot be made).
        expect(page.locator("#fleet-link")).to_be_visible()
        status, v = d.call("GET", "/fleet")
        assert status == 503, (status, v)
        status, v = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-resolution-x", "speed": 100, "seed": 5, "sample_rate_hz": 2048}})
        assert status == 201, v
        d.wait_state(v["id"], ("finished",))
        expect(line).to_contain_text("row(s) waiting to be sent", timeout=TIMEOUT_MS)
        errs.check("central_unreachable")
        page.close()
    finally:
        d.stop()


def compare_runs(browser, d):
    # Two finished program sessions of different seeds; picked on the recordings list
    # as a and b, compared on their own page: every cell is the API's figure.
    names = []
    for seed in (3, 4):
        status, v = d.call("POST", "/api/v1/sessions", {"kind": "program", "source": {"kind": "sim", "preset": "paper-x", "speed": 100, "seed": seed, "sample_rate_hz": 2048}})
        assert status == 201, v
        d.wait_state(v["id"], ("finished",))
        names.append(v["id"] + ".mcap")
    page = browser.new_page()
    errs = ConsoleErrors(page)
    page.goto(d.url + "/")
    expect(page.locator("#recordings tbody tr[data-name]")).to_have_count(2, timeout=TIMEOUT_MS)
    # Nothing picked: the button says what to do and stays on the page.
    page.click("#compare")
    expect(page.locator("#compare-hint")).to_contain_text("Pick a recording")
    page.check(f"#recordings tr[data-name='{names[0]}'] input[name=cmp-a]")
    page.check(f"#recordings tr[data-name='{names[1]}'] input[name=cmp-b]")
    # The picks survive the list's refresh (every few seconds).
    time.sleep(6)
    assert page.is_checked(f"#recordings tr[data-name='{names[0]}'] input[name=cmp-a]")
    page.click("#compare")
    page.wait_for_url(re.compile(r"/console/compare\.html\?a="), timeout=TIMEOUT_MS)
    expect(page.locator("body[data-loaded=yes]")).to_have_count(1, timeout=TIMEOUT_MS)
    status, v = d.call("GET", f"/api/v1/compare?a={names[0]}&b={names[1]}")
    assert status == 200, v
    # Both are twin runs of one axis, whole: said so, and nothing to warn of.
    expect(page.locator("#which")).to_contain_text("SIMULATED (physics twin)")
    assert v["warnings"] == [], v["warnings"]
    assert page.locator("#banner").is_hidden()
    c = v["comparison"]
    for key, dec in (("ratio", 5), ("stroke_input_um", 2), ("stroke_output_um", 2)):
        f = c[key]
        cells = page.locator(f"#figures tr[data-k={key}] td").all_inner_texts()
        assert len(cells) == 6, cells
        unit = " µm" if dec == 2 else ""
        assert cells[0] == f"{f['a']:.{dec}f} ± {f['expanded_a']:.{dec}f}{unit}", (cells, f)
        assert cells[1] == f"{f['b']:.{dec}f} ± {f['expanded_b']:.{dec}f}{unit}", (cells, f)
        assert cells[2] == f"{f['difference']:.{dec}f} ± {f['expanded']:.{dec}f}{unit}", (cells, f)
        assert cells[3] == f"{f['coverage_factor']:.3f}", (cells, f)
        assert cells[4] == f"{f['normalised_error']:.2f}", (cells, f)
        assert cells[5] == ("yes" if abs(f["normalised_error"]) <= 1 else "no"), (cells, f)
    for role in ("x", "y", "z"):
        cells = page.locator(f"#sd tr[data-role={role}] td").all_inner_texts()
        s = c["sd_um"][role]
        assert cells == [f"{s['a']:.5f}", f"{s['b']:.5f}", f"{s['difference']:.5f}"], (role, cells, s)
    errs.check("compare")
    # A name that is no recording (its 404 is the one console error expected): the
    # page says the daemon's sentence, naming the parameter.
    page.goto(d.url + f"/console/compare.html?a={names[0]}&b=nope.mcap")
    expect(page.locator("#banner")).to_contain_text("b: no recording")


def main():
    binary, work = sys.argv[1], sys.argv[2]
    tests = [("bad_form_value", bad_form_value), ("operator_notes", operator_notes),
             ("program_session", program_session),
             ("interactive_keyboard", interactive_keyboard), ("restart", restart),
             ("bidirectional_points", bidirectional_points),
             ("lists_and_times", lists_and_times), ("compare_runs", compare_runs)]
    only = os.environ.get("CONSOLE_ONLY")
    failed = []
    with sync_playwright() as pw:
        browser = launch(pw)
        for name, f in tests + [("auth", None), ("central_unreachable", None), ("sign_off_over_https", None)]:
            if only and name not in only.split(","):
                continue
            t0 = time.time()
            d = None
            try:
                if f is None:
                    {"auth": auth, "central_unreachable": central_unreachable,
                     "sign_off_over_https": sign_off_over_https}[name](browser, binary, work)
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
