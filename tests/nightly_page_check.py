#!/usr/bin/env python3
"""What a reader checks on the nightly page, on the DOM that headless Chromium
rendered (`chromium --dump-dom`), for tests/nightly_page.sh.

    nightly_page_check.py DOM_FILE RECORDING_NAME...

Fails (exit 1, naming what is missing) unless:
- the sections summary, workspace, table3 and trends are there;
- every <table> has a header row and at least one body row, and no body row is all
  empty cells (the continuation tables of Tables 1-3 have no caption of their own);
- the tables a reader looks for are there: the summary of the runs, Table 1 (x runs),
  Table 2 (y runs), Table 3, the control limits;
- every <figure> has a non-empty <figcaption> and an inline <svg> that draws something
  (at least one path, polyline, line, circle or rect beyond the frame, and text);
- for every recording, its two figures (output against input, positioning errors);
- the five trend charts (ratio x and y, SD x and y, workspace).
Only the Python standard library.
"""

import sys
from html.parser import HTMLParser

DRAWN = {"path", "polyline", "polygon", "line", "circle", "rect", "ellipse"}


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.sections = []
        self.tables = []  # dicts: caption, head_rows, body_rows (lists of cell texts)
        self.figures = []  # dicts: caption, svg_drawn, svg_text
        self.stack = []
        self._text = None  # where character data goes: a list to append to

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.stack.append(tag)
        if tag == "section" and "id" in a:
            self.sections.append(a["id"])
        elif tag == "table":
            self.tables.append({"caption": "", "head_rows": 0, "body_rows": []})
        elif tag == "caption" and self.tables:
            self._text = ["caption"]
        elif tag == "tr" and self.tables:
            in_head = "thead" in self.stack
            if in_head:
                self.tables[-1]["head_rows"] += 1
            else:
                self.tables[-1]["body_rows"].append([])
        elif tag in ("td", "th") and self.tables and "tbody" in self.stack:
            if self.tables[-1]["body_rows"]:
                self.tables[-1]["body_rows"][-1].append("")
        elif tag == "figure":
            self.figures.append({"caption": "", "svg": False, "drawn": 0, "svg_text": 0})
        elif tag == "figcaption" and self.figures:
            self._text = ["figcaption"]
        elif tag == "svg" and self.figures and "figure" in self.stack:
            self.figures[-1]["svg"] = True
        elif tag in DRAWN and self.figures and "svg" in self.stack:
            self.figures[-1]["drawn"] += 1

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        self.handle_endtag(tag)

    def handle_endtag(self, tag):
        if tag in ("caption", "figcaption"):
            self._text = None
        # Pop to the matching tag (HTML allows unclosed <p>, <li>, …).
        if tag in self.stack:
            while self.stack:
                if self.stack.pop() == tag:
                    break

    def handle_data(self, data):
        if self._text == ["caption"] and self.tables:
            self.tables[-1]["caption"] += data
        elif self._text == ["figcaption"] and self.figures:
            self.figures[-1]["caption"] += data
        if self.tables and "tbody" in self.stack and self.stack[-1] in ("td", "th", "span", "strong", "em", "a", "code"):
            rows = self.tables[-1]["body_rows"]
            if rows and rows[-1]:
                rows[-1][-1] += data.strip()
        if self.figures and "svg" in self.stack and self.stack[-1] in ("text", "tspan") and data.strip():
            self.figures[-1]["svg_text"] += 1


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    dom, recordings = sys.argv[1], sys.argv[2:]
    p = Page()
    p.feed(open(dom, encoding="utf-8").read())
    problems = []
    for s in ("summary", "workspace", "table3", "trends"):
        if s not in p.sections:
            problems.append(f"no section #{s} (sections: {p.sections})")
    if not p.tables:
        problems.append("no table at all")
    for i, t in enumerate(p.tables):
        name = f"table {i + 1} ({t['caption'].strip()[:60]!r})"
        if t["head_rows"] < 1:
            problems.append(f"{name} has no header row")
        if not t["body_rows"]:
            problems.append(f"{name} has no body row")
        for j, row in enumerate(t["body_rows"]):
            if not any(c for c in row):
                problems.append(f"{name} body row {j + 1} is empty")
    captions = [t["caption"] for t in p.tables]
    for want in ("Every run of the period", "Table 1.", "Table 2.", "Table 3.",
                 "Control limits of the trends"):
        if not any(want in c for c in captions):
            problems.append(f"no table captioned {want!r}")
    if not p.figures:
        problems.append("no figure at all")
    for i, f in enumerate(p.figures):
        name = f"figure {i + 1} ({f['caption'].strip()[:60]!r})"
        if not f["caption"].strip():
            problems.append(f"figure {i + 1} has no caption")
        if not f["svg"]:
            problems.append(f"{name} has no inline svg")
        # A frame is one rect; a chart draws more than that, and labels its axes.
        elif f["drawn"] < 2 or f["svg_text"] < 1:
            problems.append(f"{name}: the svg draws nothing ({f['drawn']} shapes, {f['svg_text']} labels)")
    fcaps = [f["caption"] for f in p.figures]
    for r in recordings:
        for what in ("output displacement", "positioning errors"):
            if not any(r in c and what in c for c in fcaps):
                problems.append(f"no figure of {r}: {what}")
    for what in ("Reduction ratio, x runs", "Reduction ratio, y runs",
                 "Positioning-error SD, x runs", "Positioning-error SD, y runs",
                 "Workspace area"):
        if not any(what in c for c in fcaps):
            problems.append(f"no trend chart {what!r}")
    if problems:
        for m in problems:
            print(f"nightly_page_check: {m}", file=sys.stderr)
        return 1
    print(f"nightly_page_check: {len(p.tables)} tables and {len(p.figures)} figures, all present and non-empty")
    return 0


if __name__ == "__main__":
    sys.exit(main())
