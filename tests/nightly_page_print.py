#!/usr/bin/env python3
"""The nightly page of a night of several runs, on screen and printed, in Chromium
through Playwright (for tests/nightly_page.sh).

    nightly_page_print.py PAGE RUNS PDF_OUT

Fails (exit 1, naming what is wrong) unless:
- the overview comes first: the needs-attention box, the summary, Table 3 and the
  trends, in that order, all before the first run, and the budgets' appendix last;
- the page has RUNS runs, each a <details> closed on screen, in the order they were
  made (the "Started:" line of each);
- printed (print media, an A4 page's width), every run is open and its tables and
  figures are shown, and no run is taller than one A4 page;
- Chromium's A4 PDF of the page has at most MAX_PAGES pages.
It prints the page's height on screen and the number of printed pages.
"""

import pathlib
import re
import sys
from datetime import datetime

from playwright.sync_api import sync_playwright

# Printed, the budgets appendix holds each budget's result line (the rows stay on
# screen and in report.md), so a 9-run night fits 15 A4 pages.
MAX_PAGES = 15
# @page of the page's CSS: A4 with 12 mm margins, at 96 px per inch.
PX_PER_MM = 96 / 25.4
CONTENT_W = round((210 - 24) * PX_PER_MM)
CONTENT_H = (297 - 24) * PX_PER_MM


def pdf_pages(pdf: bytes) -> int:
    # Every page object is `/Type /Page` (the tree's nodes are `/Type /Pages`).
    return len(re.findall(rb"/Type\s*/Page(?![a-z])", pdf))


def main():
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    page_path, runs, pdf_out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    problems = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        errors = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        # A relative path makes no file URL: the caller may pass either.
        page.goto(pathlib.Path(page_path).resolve().as_uri())
        height = page.evaluate("document.documentElement.scrollHeight")
        problems += [f"console error: {e}" for e in errors]

        order = ["attention", "summary", "table3", "trends", "runs", "budgets"]
        tops = page.evaluate(
            """ids => ids.map(id => { const e = document.getElementById(id);
                   return e ? e.getBoundingClientRect().top + window.scrollY : null; })""",
            order,
        )
        for name, top in zip(order, tops):
            if top is None:
                problems.append(f"no #{name}")
        present = [(t, n) for n, t in zip(order, tops) if t is not None]
        if [n for _, n in sorted(present)] != [n for _, n in present]:
            problems.append(f"sections out of order: {sorted(present)}")
        first_run = page.evaluate(
            "(() => { const r = document.querySelector('details.run');"
            " return r ? r.getBoundingClientRect().top + window.scrollY : null; })()"
        )
        for name, top in zip(order[:4], tops[:4]):
            if top is not None and first_run is not None and top >= first_run:
                problems.append(f"#{name} is not before the first run")

        details = page.query_selector_all("details.run")
        if len(details) != runs:
            problems.append(f"{len(details)} runs on the page, expected {runs}")
        started = []
        for d in details:
            if d.get_attribute("open") is not None:
                problems.append(f"{d.get_attribute('id')} is open on screen")
            text = d.text_content()
            m = re.search(r"Started:\s*(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3}) UTC", text)
            if not m:
                problems.append(f"{d.get_attribute('id')}: no Started line")
                continue
            started.append(datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S.%f"))
        if started != sorted(started):
            problems.append(f"runs not in time order: {[s.isoformat() for s in started]}")

        # Printed: at an A4 page's content width, every run open, at most a page tall.
        page.set_viewport_size({"width": CONTENT_W, "height": round(CONTENT_H)})
        page.emulate_media(media="print")
        for d in details:
            rid = d.get_attribute("id")
            box = d.bounding_box()
            shown = d.evaluate(
                """d => [...d.querySelectorAll('table, figure')].filter(
                       e => e.getBoundingClientRect().height > 0).length"""
            )
            if shown < 3:
                problems.append(f"{rid}: printed, only {shown} tables and figures are shown")
            if box is None or box["height"] > CONTENT_H:
                problems.append(
                    f"{rid}: printed {box and round(box['height'])} px tall, "
                    f"more than an A4 page ({round(CONTENT_H)} px)"
                )
        pdf = page.pdf(format="A4", path=pdf_out, prefer_css_page_size=True)
        pages = pdf_pages(pdf)
        browser.close()
    print(f"nightly_page_print: {runs} runs: {height} px tall on screen (1200 px wide), "
          f"{pages} A4 pages printed ({pdf_out})")
    if pages > MAX_PAGES:
        problems.append(f"{pages} printed A4 pages, more than {MAX_PAGES}")
    if pages < runs + 1:
        problems.append(f"{pages} printed pages for {runs} runs: a run is not on a page of its own")
    for m in problems:
        print(f"nightly_page_print: {m}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
