// The live session page (`session.html?id=ID`), also the view of a recording's
// report (`session.html?recording=NAME.mcap`). It follows the session's event
// stream: `preview` events draw the live trace and the state of the command in hand,
// `point` events add a point at once (then the session is fetched again for its
// report: the table, the ratio and its CI, the strokes, the warnings), `state` ends
// it. The stream sends no ids (no Last-Event-ID replay); after a drop or a daemon
// restart the page fetches GET /api/v1/sessions/{id}, whose report holds every point
// captured so far, so nothing on screen is lost, and shows the state it is in then.
"use strict";

(() => {
  const { api, message, num, el, time, programOf, axisOf, getConfig } = SC;
  const params = new URLSearchParams(location.search);
  const id = params.get("id");
  const recording = params.get("recording");
  // While a session runs the trace follows its last 30 s of data; once it ended it
  // shows all of it. Past TRACE_MAX events every other one is dropped (the whole span
  // stays, at half the resolution): a session of hours stays a few MB.
  const TRACE_FOLLOW_S = 30;
  const TRACE_MAX = 100000;
  // Okabe-Ito colours (readable with the common colour-vision deficiencies), and a
  // dash pattern per series so that colour is never the only cue.
  const COLOURS = { input: "#000000", x: "#D55E00", y: "#0072B2", z: "#009E73", line: "#CC79A7" };

  const state = {
    cfg: null,
    view: null,
    points: [], // as on screen
    report: null,
    es: null,
    retry: 1000,
    ended: false,
    posted: 0, // commands posted from this page (interactive)
    lastPhase: null,
    lastCommand: null,
    resolved: new Set(), // commands (by their number for people) captured or dropped
  };
  // What the browser tests read: each point's arrival and on-screen times (ms since
  // the epoch), and the count of preview events.
  window.__stagecal = { points: [], previews: 0 };

  // The trace as received (absolute, µm); drawn relative to `origin` (the run's first
  // point, from the preview events), or before the first point to the first reading.
  const trace = { t: [], input: [], x: [], y: [], z: [] };
  const traceRef = { origin: null, first: null };
  // Three panels, each on its own scale: the input with the run's output, the other
  // platform axis, z (y and z sit at the same stand-off and would hide each other).
  const traceCharts = {};
  let pointsChart = null;
  const linear = uPlot.paths.linear();

  function $(i) {
    return document.getElementById(i);
  }

  // A command's number as people read it: the first is 1, as the steps ("Step 1 of
  // 32"), the points table and the daemon's warnings count; the wire's command_id
  // counts from 0.
  function commandNo(commandId) {
    return commandId + 1;
  }

  function setConnection(text) {
    $("connection").textContent = text;
  }

  function run() {
    const r = state.report;
    return r && r.runs && r.runs[0];
  }

  function axis() {
    const ru = run();
    if (ru) return ru.axis;
    return state.view ? axisOf(state.view, state.cfg.presets) : "x";
  }

  // ---------------------------------------------------------------- charts

  function chartWidth(node) {
    return Math.max(320, Math.min(node.clientWidth || 560, 900) - 8);
  }

  // The trace panels of the run's axis: [panel id, the roles it draws].
  function tracePanels() {
    const other = axis() === "y" ? "x" : "y";
    const out = axis() === "y" ? "y" : "x";
    return [
      ["trace", ["input", out]],
      ["trace-cross", [other]],
      ["trace-z", ["z"]],
    ];
  }

  function makeTrace() {
    const dash = { input: [], x: [10, 4], y: [2, 3], z: [8, 3, 2, 3] };
    for (const [node, roles] of tracePanels()) {
      const el = $(node);
      traceCharts[node] = {
        roles,
        chart: new uPlot(
          {
            width: chartWidth(el),
            height: node === "trace" ? 220 : 130,
            scales: { x: { time: false } },
            cursor: { sync: { key: "trace" } },
            axes: [{ label: "data time (s)" }, { label: "µm, relative" }],
            series: [{ label: "t (s)" }].concat(
              roles.map((n) => ({
                label: n === "input" ? "input (µm)" : n + " (µm)",
                stroke: COLOURS[n],
                width: 1.5,
                dash: dash[n],
                points: { show: false },
              }))
            ),
            legend: { live: false },
          },
          [[]].concat(roles.map(() => [])),
          el
        ),
      };
    }
  }

  function makePoints() {
    const node = $("points-chart");
    pointsChart = new uPlot(
      {
        width: chartWidth(node),
        height: 300,
        scales: { x: { time: false } },
        axes: [{ label: "input (µm)" }, { label: "output (µm)" }],
        series: [
          { label: "input (µm)" },
          // Up and down approaches: filled and hollow markers of two colours, each
          // direction's points joined in input order when the run has both (the two
          // branches of a bidirectional run), scattered when it has one.
          {
            label: "up (approach from below)",
            stroke: COLOURS.x,
            width: 1,
            spanGaps: true,
            paths: () => null,
            points: { show: true, size: 8, stroke: COLOURS.x, fill: COLOURS.x, width: 2 },
          },
          {
            label: "down (approach from above)",
            stroke: COLOURS.y,
            width: 1,
            dash: [4, 3],
            spanGaps: true,
            paths: () => null,
            points: { show: true, size: 10, stroke: COLOURS.y, fill: "#ffffff", width: 2 },
          },
          {
            label: "least-squares line",
            stroke: COLOURS.line,
            width: 2,
            dash: [6, 4],
            points: { show: false },
            spanGaps: true,
          },
        ],
        legend: { live: false },
      },
      [[], [], [], []],
      node
    );
  }

  function outputKey() {
    return axis() === "y" ? "y_um" : "x_um";
  }

  function drawPoints() {
    if (!pointsChart) return;
    const key = outputKey();
    const pts = state.points.slice().sort((a, b) => a.input_um - b.input_um);
    const xs = pts.map((p) => p.input_um);
    const up = pts.map((p) => (p.direction === "down" ? null : p[key]));
    const down = pts.map((p) => (p.direction === "down" ? p[key] : null));
    const both = up.some((v) => v !== null) && down.some((v) => v !== null);
    const series = pointsChart.series;
    for (const i of [1, 2]) series[i].paths = both ? linear : () => null;
    const ratio = run() && run().stats_ratio;
    const line = xs.map(() => null);
    if (ratio && typeof ratio.slope === "number" && xs.length >= 2) {
      line[0] = ratio.intercept_um + ratio.slope * xs[0];
      line[xs.length - 1] = ratio.intercept_um + ratio.slope * xs[xs.length - 1];
    }
    pointsChart.setData([xs, up, down, line]);
    window.__stagecal.pointSeries = { up: up.filter((v) => v !== null).length, down: down.filter((v) => v !== null).length, joined: both };
    const label =
      xs.length === 0
        ? "captured points: none yet"
        : `captured points: ${xs.length}, input ${num(Math.min(...xs), 1)} to ${num(Math.max(...xs), 1)} µm, ` +
          (ratio && typeof ratio.slope === "number"
            ? `least-squares slope ${num(ratio.slope, 5)}`
            : "no line yet");
    $("points-chart").setAttribute("aria-label", label);
  }

  let traceDirty = false;
  let lastTraceLabel = 0;
  // The zero the trace is drawn on: the first point's readings once there is one,
  // else the first reading of the trace.
  function traceZero() {
    return traceRef.origin || traceRef.first || {};
  }

  // The trace of `role` relative to the zero (null where it has no value).
  function relative(role) {
    const z = traceZero()[role + "_um"];
    const zero = typeof z === "number" ? z : null;
    return trace[role].map((v) => (v === null || zero === null ? null : v - zero));
  }

  function renderOffset() {
    const z = traceZero();
    const v = (k) => num(z[k + "_um"], 3);
    const readings = `input ${v("input")} µm, x ${v("x")} µm, y ${v("y")} µm, z ${v("z")} µm`;
    $("trace-offset").textContent = traceRef.origin
      ? `Relative to the first captured point, as the points and tables are; its absolute readings: ${readings}.`
      : traceRef.first
        ? `No point captured yet: relative to the first reading (absolute ${readings}); once the first point is captured, relative to it.`
        : "";
  }

  function drawTrace() {
    traceDirty = false;
    if (!trace.t.length) return;
    if (!Object.keys(traceCharts).length) makeTrace();
    const n = trace.t.length;
    // Running: the last TRACE_FOLLOW_S s; ended: the whole session.
    const span = state.ended ? null : { min: Math.max(trace.t[0], trace.t[n - 1] - TRACE_FOLLOW_S), max: trace.t[n - 1] };
    const rel = { input: relative("input"), x: relative("x"), y: relative("y"), z: relative("z") };
    for (const { roles, chart } of Object.values(traceCharts)) {
      chart.batch(() => {
        chart.setData([trace.t].concat(roles.map((r) => rel[r])), !span);
        if (span && span.max > span.min) chart.setScale("x", span);
      });
    }
    renderOffset();
    const now = Date.now();
    if (now - lastTraceLabel > 1000 || state.ended) {
      lastTraceLabel = now;
      const i = n - 1;
      const v = (r) => (rel[r][i] === null ? "-" : num(rel[r][i], 2));
      $("trace").setAttribute(
        "aria-label",
        `trace at ${num(trace.t[i], 1)} s, relative: input ${v("input")} µm, x ${v("x")}, y ${v("y")}, z ${v("z")} µm`
      );
    }
    const main = traceCharts.trace.chart;
    window.__stagecal.trace = {
      events: n,
      from_s: trace.t[0],
      to_s: trace.t[n - 1],
      origin: traceRef.origin,
      ended: state.ended,
      shown: () => [main.scales.x.min, main.scales.x.max],
      panels: Object.fromEntries(Object.entries(traceCharts).map(([k, c]) => [k, c.roles])),
      input: rel.input.slice(),
    };
  }

  // ---------------------------------------------------------------- rendering

  function src0() {
    return (state.view && state.view.source) || {};
  }

  function renderHeader() {
    const v = state.view;
    if (!v) return;
    document.title = "stagecal: " + v.id;
    $("title").textContent = v.id;
    const st = $("state");
    st.textContent = v.state;
    st.className = "state state-" + v.state;
    // A run from the twin says so where a printout of this page would be read.
    const ru = run();
    const twin = ru && ru.identity ? ru.identity.simulated === true : src0().kind === "sim";
    $("twin").hidden = !twin;
    const src = v.source || {};
    $("meta").textContent =
      (src.kind === "stream"
        ? ` ${v.kind} session · streamed by its producer · ` +
          (programOf(v.program) ? `program ${programOf(v.program)}` : "no /session header yet") +
          ` · ${axis()} axis`
        : ` ${v.kind} session · preset ${src.preset || "-"} · ${axis()} axis · speed ${src.speed ?? "-"}×`) +
      (src.seed !== undefined ? ` · seed ${src.seed}` : "") +
      ` · started ${time(v.created_ns)}`;
    // Operator and notes as typed (textContent: never markup), the notes' line
    // breaks kept by the element's `white-space: pre-line`.
    const people = [v.operator ? `Operator: ${v.operator}` : "", v.notes ? `Notes: ${v.notes}` : ""].filter(Boolean);
    $("people").hidden = people.length === 0;
    $("people").textContent = people.join("\n");
    const p = v.progress;
    const pts = state.points.length;
    $("progress").textContent = p
      ? `${pts}${p.planned ? " of " + p.planned : ""} points · ${num(p.elapsed_s, 1)} s of data · ${p.dropped_samples} samples dropped · ${p.viewer_drops} viewer events dropped`
      : `${pts} points`;
    const running = v.state === "running";
    $("warn-h").textContent = running ? "Warnings (of the report so far)" : "Warnings";
    $("stop").hidden = !running;
    $("print").hidden = running;
    $("command-card").hidden = !running;
    $("next-card").hidden = !(running && v.kind === "interactive");
    if (!running) {
      $("window").hidden = true;
    }
  }

  function renderPointsTable() {
    const tbody = document.querySelector("#points tbody");
    tbody.replaceChildren(
      ...state.points.map((p, i) =>
        el(
          "tr",
          {},
          el("td", { class: "n", text: i + 1 }),
          el("td", { text: p.direction || "-" }),
          el("td", { class: "n", text: num(p.commanded_input_um, 3) }),
          el("td", { class: "n", text: num(p.input_um, 3) }),
          el("td", { class: "n", text: num(p.x_um, 3) }),
          el("td", { class: "n", text: num(p.y_um, 3) }),
          el("td", { class: "n", text: num(p.z_um, 3) }),
          el("td", { class: "n", text: num(p.settle_s, 3) })
        )
      )
    );
  }

  // A number for the tables: "-0.00000" shows as "0.00000".
  function tnum(v, d) {
    const s = num(v, d);
    return /^-0\.?0*$/.test(s) ? s.slice(1) : s;
  }

  // A value with its expanded uncertainty, both to U's second significant digit:
  // "0.24710 ± 0.00035". Null when the budget has no finite U.
  function withU(b, unit) {
    if (!b || typeof b.expanded !== "number" || !isFinite(b.expanded) || typeof b.value !== "number") return null;
    const d = b.expanded > 0 ? Math.min(9, Math.max(0, 1 - Math.floor(Math.log10(b.expanded)))) : 5;
    return `${tnum(b.value, d)} ± ${tnum(b.expanded, d)}${unit}`;
  }

  // The budget's coverage: "k = 2.03, 95 %" (U = k · u_c at a 95 % coverage probability).
  function coverage(b) {
    return `k = ${num(b.coverage_factor, 2)}, 95 %`;
  }

  function renderResults() {
    const ru = run();
    const summary = $("summary");
    const tables = $("tables");
    const warnings = $("warnings");
    if (!ru) {
      summary.replaceChildren(el("dt", { text: "Points" }), el("dd", { text: "none yet" }));
      tables.replaceChildren();
      warnings.replaceChildren();
      return;
    }
    const r = ru.stats_ratio || {};
    const s = ru.stroke_um || {};
    const ci = r.slope_ci95;
    const cc = ru.cross_coupling_percent || {};
    // The headline is the GUM expanded uncertainty U of the budget (every input
    // quantity, the instruments' errors included); the regression CI counts the
    // scatter about the line alone, and is shown second, by its name.
    const un = ru.uncertainty || {};
    const ub = un.ratio;
    const us = un.stroke_um || {};
    const strokeU = (k) => {
      const b = us[k];
      const t = withU(b, " µm");
      return t ? `${t} (${coverage(b)})` : `${tnum(s[k], 2)} µm (U not available)`;
    };
    const items = [
      ["Points", String(ru.points.length)],
      [
        "Reduction ratio",
        withU(ub, "")
          ? `${withU(ub, "")} (${coverage(ub)})`
          : typeof r.slope === "number"
            ? `${tnum(r.slope, 5)} (U needs 3 points)`
            : "needs 2 points",
      ],
      [
        "Regression CI of the slope",
        ci ? `95 % CI ${tnum(ci[0], 5)} to ${tnum(ci[1], 5)} (the scatter about the line alone; the interval to quote is ± U above)` : "needs 3 points",
      ],
      ["Intercept", typeof r.intercept_um === "number" ? tnum(r.intercept_um, 3) + " µm" : "-"],
      ["R²", tnum(r.r_squared, 6)],
      ["Endpoint ratio", tnum(r.endpoint, 5)],
      ["Strokes", `input ${strokeU("input")}; output ${strokeU("output")}`],
      [
        "Cross-coupling",
        Object.keys(cc)
          .map((k) => `${k} ${tnum(cc[k], 3)} %`)
          .join(", ") || "-",
      ],
    ];
    if (ru.coverage) {
      const c = ru.coverage;
      items.push([
        "Coverage",
        // A running session's coverage is progress; the verdict comes at its end.
        (c.complete ? "complete" : c.in_progress && !(c.reasons || []).length ? "in progress" : "partial") +
          (c.planned && c.planned.commands ? ` (${c.points} of ${c.planned.commands} points)` : ` (${c.points} points)`),
      ]);
    }
    summary.replaceChildren(
      ...items.flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { "data-k": k, text: v })])
    );
    const roles = ru.axis === "y" ? ["y", "x", "z"] : ["x", "y", "z"];
    const e = ru.errors || {};
    const few = roles.some((k) => e[k] && e[k].n <= 2);
    const cell = (k, f, d) => el("td", { class: "n", text: e[k] ? tnum(few && (f === "sd_um" || f === "se_um") ? null : e[k][f], d) : "-" });
    const sub = (cols, fields, d) =>
      el(
        "table",
        { class: "paper" },
        el("thead", {}, el("tr", {}, el("th", { scope: "col", text: "Axis" }), ...cols.map((c) => el("th", { scope: "col", class: "n", text: c + " (µm)" })))),
        el("tbody", {}, ...roles.map((k) => el("tr", { "data-role": k }, el("th", { scope: "row", text: k }), ...fields.map((f) => cell(k, f, d)))))
      );
    const n = ru.axis === "y" ? 2 : 1;
    tables.replaceChildren(
      el("h3", { id: "table-title", text: `Table ${n}  Measured results in direction of ${ru.axis}-axis` }),
      el("p", { class: "hint", text: "Residuals from each axis's least-squares line on the input; their mean is zero by construction." }),
      sub(["Mean", "Standard deviation", "SE of mean"], ["mean_um", "sd_um", "se_um"], 5),
      sub(["Min", "Max", "Range"], ["min_um", "max_um", "range_um"], 2)
    );
    const ws = (ru.warnings || []).concat((state.report.warnings || []).filter((w) => !(ru.warnings || []).includes(w)));
    warnings.replaceChildren(...(ws.length ? ws.map((w) => el("li", { text: w })) : [el("li", { class: "none", text: "none" })]));
  }

  function renderLinks() {
    const ul = $("links");
    const items = [];
    if (id) items.push(el("li", {}, el("a", { href: "/api/v1/sessions/" + encodeURIComponent(id), text: "the session (JSON)" })));
    const rec = (state.view && state.view.recording) || recording;
    if (rec) {
      const ended = !state.view || state.view.state !== "running";
      items.push(
        el(
          "li",
          {},
          "recording ",
          el("code", { text: rec }),
          ended ? " · " : " (being written)",
          ended ? el("a", { href: "/api/v1/recordings/" + encodeURIComponent(rec) + "/report", text: "its report (JSON, replay analysis)" }) : null,
          ended && id ? " · " : null,
          ended && id ? el("a", { href: "/console/session.html?recording=" + encodeURIComponent(rec), text: "its report here" }) : null,
          ended ? " · " : null,
          ended ? el("a", { href: "/api/v1/recordings/" + encodeURIComponent(rec), download: rec, text: "download the recording (MCAP)" }) : null
        )
      );
    } else if (state.view) {
      items.push(el("li", { text: "not recorded" }));
    }
    ul.replaceChildren(...items);
  }

  // The report's run, with its flattened stats under stats_ratio for the charts.
  function takeReport(report) {
    state.report = report || null;
    const ru = run();
    if (ru) {
      ru.stats_ratio = ru.ratio;
      state.points = ru.points.slice();
    }
  }

  function renderAll() {
    renderHeader();
    renderResults();
    renderPointsTable();
    renderLinks();
    renderNext();
    drawPoints();
  }

  // ---------------------------------------------------------------- interactive

  function plan() {
    const src = (state.view && state.view.source) || {};
    const p = state.cfg.presets.find((p) => p.name === src.preset);
    return p ? p.plan : [];
  }

  // Commands posted so far: what the report counts, or this page's count.
  function commandsDone() {
    const ru = run();
    const fromReport = ru && ru.coverage ? ru.coverage.commands : state.points.length;
    return Math.max(fromReport || 0, state.posted);
  }

  function renderNext() {
    const v = state.view;
    if (!v || v.kind !== "interactive") return;
    const steps = plan();
    const done = commandsDone();
    const ol = $("plan");
    ol.replaceChildren(
      ...steps.map((s, i) =>
        el("li", { class: i < done ? "done" : i === done ? "current" : "" }, `${num(s.target_deg, 1)}° (input ${num(s.input_um, 2)} µm)` + (i < done ? " — posted" : ""))
      )
    );
    $("plan-summary").textContent = `Plan: ${steps.length} targets, ${Math.max(0, steps.length - done)} left`;
    const next = steps[done];
    const btn = $("post");
    if (next) {
      $("next-step").textContent = `Step ${done + 1} of ${steps.length}: turn the ${axis()} screw to ${num(next.target_deg, 1)}°, increasing the angle (approach from below)`;
      btn.disabled = v.state !== "running";
    } else {
      $("next-step").textContent = `All ${steps.length} steps of the plan are posted: stop the session to finalize it.`;
      btn.disabled = true;
    }
  }

  async function postNext() {
    const v = state.view;
    if (!v || v.kind !== "interactive" || v.state !== "running") return;
    const steps = plan();
    const done = commandsDone();
    const next = steps[done];
    if (!next) return;
    const btn = $("post");
    btn.disabled = true;
    $("post-error").hidden = true;
    const r = await api("POST", `/api/v1/sessions/${encodeURIComponent(id)}/commands`, {
      axis: axis(),
      target_deg: next.target_deg,
      direction: "up",
    });
    if (r.status === 202) {
      state.posted = done + 1;
      const cid = r.body.command.command_id;
      state.lastCommand = cid;
      // A fast session can capture (or drop) the point before this answer arrives
      // (its event came first on the stream): "posted" must not cover either.
      if (!state.resolved.has(commandNo(cid))) {
        setCommand("moving", `command ${commandNo(cid)}: to ${num(next.target_deg, 1)}°, posted`);
      }
    } else {
      $("post-error").textContent = message(r);
      $("post-error").hidden = false;
    }
    renderNext();
  }

  // ---------------------------------------------------------------- command state

  function setCommand(phase, text, fraction) {
    for (const li of document.querySelectorAll("#phases li")) {
      li.classList.toggle("on", li.dataset.phase === phase);
    }
    if (phase !== state.lastPhase || phase === "dropped") {
      $("command").textContent = text;
      state.lastPhase = phase;
    }
    const w = $("window");
    if (phase === "capturing" && typeof fraction === "number") {
      w.hidden = false;
      w.value = fraction;
      $("command").textContent = text;
    } else {
      w.hidden = true;
    }
  }

  function onActivity(a) {
    const cap = state.cfg.capture;
    if (!a) return; // between commands: the last captured/dropped message stays
    state.lastCommand = a.command_id;
    if (a.phase === "moving") setCommand("moving", `command ${commandNo(a.command_id)}: moving`);
    else if (a.phase === "settling")
      setCommand("settling", `command ${commandNo(a.command_id)}: settling (output within a band of at least ${cap.band_um} µm for ${cap.dwell_s} s)`);
    else
      setCommand(
        "capturing",
        `command ${commandNo(a.command_id)}: capturing, window ${Math.round(100 * a.window_fraction)} % of ${cap.window_s} s (band ${num(a.band_um, 3)} µm)`,
        a.window_fraction
      );
  }

  // ---------------------------------------------------------------- the stream

  function onPreview(d) {
    window.__stagecal.previews++;
    const p = d.preview;
    if (!traceRef.first) traceRef.first = p;
    if (d.origin_um) traceRef.origin = d.origin_um;
    trace.t.push(d.t_s);
    trace.input.push(p.input_um ?? null);
    trace.x.push(p.x_um ?? null);
    trace.y.push(p.y_um ?? null);
    trace.z.push(p.z_um ?? null);
    if (trace.t.length > TRACE_MAX) for (const k of Object.keys(trace)) trace[k] = trace[k].filter((_, i) => i % 2 === 0);
    if (!traceDirty) {
      traceDirty = true;
      requestAnimationFrame(drawTrace);
    }
    onActivity(d.command);
  }

  function onPoint(d) {
    const recv = Date.now();
    state.points.push(d.point);
    state.resolved.add(commandNo(d.point.command_id));
    drawPoints();
    renderPointsTable();
    renderHeader();
    renderNext();
    setCommand("captured", `command ${commandNo(d.point.command_id)}: captured at input ${num(d.point.input_um, 3)} µm`);
    const n = state.points.length;
    requestAnimationFrame(() => window.__stagecal.points.push({ n, recv, shown: Date.now() }));
    refresh(); // the report: table, ratio, strokes
  }

  function onWarning(d) {
    if (/no point/.test(d.message)) {
      const m = /^command (\d+)\b/.exec(d.message);
      if (m) state.resolved.add(Number(m[1]));
      setCommand("dropped", "dropped: " + d.message);
    }
    const li = el("li", { text: d.message });
    const ul = $("warnings");
    const none = ul.querySelector(".none");
    if (none) none.remove();
    ul.append(li);
  }

  // Fetches the session again (its report: the table, the ratio, the strokes). The
  // daemon sends a point's event just before its report has it: a report with fewer
  // points than are on screen is asked for again shortly, not shown.
  let refreshing = null;
  let again = false;
  async function refresh() {
    if (refreshing) {
      again = true;
      return refreshing;
    }
    refreshing = (async () => {
      let tries = 0;
      do {
        again = false;
        let r;
        try {
          r = await api("GET", "/api/v1/sessions/" + encodeURIComponent(id));
        } catch {
          break;
        }
        if (r.status !== 200) break;
        const ru = r.body.report && r.body.report.runs && r.body.report.runs[0];
        const n = ru ? ru.points.length : 0;
        if (r.body.state === "running" && n < state.points.length && tries++ < 20) {
          again = true;
          await new Promise((ok) => setTimeout(ok, 50));
          continue;
        }
        state.view = r.body;
        takeReport(r.body.report);
        renderAll();
      } while (again);
    })();
    try {
      await refreshing;
    } finally {
      refreshing = null;
    }
  }

  function openStream() {
    if (state.es) state.es.close();
    const es = new EventSource("/api/v1/sessions/" + encodeURIComponent(id) + "/events");
    state.es = es;
    es.addEventListener("open", () => {
      state.retry = 1000;
      setConnection("live: following the session's events");
    });
    es.addEventListener("session", (e) => {
      state.view = JSON.parse(e.data);
      takeReport(state.view.report);
      renderAll();
    });
    es.addEventListener("preview", (e) => onPreview(JSON.parse(e.data)));
    es.addEventListener("point", (e) => onPoint(JSON.parse(e.data)));
    es.addEventListener("progress", (e) => {
      if (state.view) {
        state.view.progress = JSON.parse(e.data).progress;
        renderHeader();
      }
    });
    es.addEventListener("warning", (e) => onWarning(JSON.parse(e.data)));
    es.addEventListener("state", (e) => {
      es.close();
      state.es = null;
      const s = JSON.parse(e.data).state;
      if (state.view) state.view.state = s;
      setConnection("the session ended: " + s);
      finish();
    });
    es.addEventListener("error", () => {
      // A drop (the browser retries by itself) or an answer that is not a stream
      // (409: not running in this daemon, after a restart). Either way: close, fetch
      // the session, follow it again if it still runs.
      if (state.ended || state.es !== es) return;
      es.close();
      state.es = null;
      reconnect();
    });
  }

  async function reconnect() {
    setConnection("connection lost: reconnecting…");
    let r;
    try {
      r = await api("GET", "/api/v1/sessions/" + encodeURIComponent(id));
    } catch {
      r = null;
    }
    if (!r || r.status >= 500) {
      const wait = state.retry;
      state.retry = Math.min(state.retry * 2, 8000);
      setConnection(`the daemon does not answer: retrying in ${Math.round(wait / 1000)} s (what was captured stays on screen)`);
      setTimeout(reconnect, wait);
      return;
    }
    if (r.status !== 200) {
      setConnection(message(r));
      return;
    }
    state.view = r.body;
    takeReport(r.body.report);
    renderAll();
    if (r.body.state === "running") {
      setTimeout(openStream, 200);
    } else {
      if (r.body.state === "interrupted") {
        const b = $("banner");
        b.textContent =
          "The daemon stopped while this session ran: it is interrupted. What was captured up to its recording's last flush was recovered and is shown below." +
          (r.body.error ? " (" + r.body.error + ")" : "");
        b.hidden = false;
      }
      setConnection("the session is " + r.body.state + " (fetched again after the connection was lost)");
      finish();
    }
  }

  async function finish() {
    state.ended = true;
    // Opened after the end: no trace was seen, so none is shown.
    if (!trace.t.length) $("trace-fig").hidden = true;
    else drawTrace();
    await refresh();
    $("command-card").hidden = true;
    $("next-card").hidden = true;
    document.body.dataset.ended = (state.view && state.view.state) || "ended";
  }

  async function stop() {
    $("stop").disabled = true;
    const r = await api("POST", `/api/v1/sessions/${encodeURIComponent(id)}/stop`);
    $("stop").disabled = false;
    if (r.status !== 200) {
      setConnection("stop: " + message(r));
    }
  }

  // ---------------------------------------------------------------- start

  async function main() {
    state.cfg = await getConfig();
    makePoints();
    $("stop").addEventListener("click", stop);
    $("print").addEventListener("click", () => window.print());
    $("post").addEventListener("click", postNext);
    document.addEventListener("keydown", (e) => {
      if (e.key !== "Enter" || e.repeat || e.altKey || e.ctrlKey || e.metaKey) return;
      const t = e.target;
      if (t && t.closest && t.closest("button, a, input, select, textarea, summary, dialog")) return;
      e.preventDefault();
      postNext();
    });
    if (recording) {
      $("trace-fig").hidden = true;
      $("title").textContent = recording;
      const r = await api("GET", "/api/v1/recordings/" + encodeURIComponent(recording) + "/report");
      if (r.status !== 200) {
        setConnection(message(r));
        return;
      }
      takeReport(r.body);
      $("state").textContent = "recording";
      $("meta").textContent = ` replay analysis of ${recording}`;
      $("print").hidden = false;
      renderResults();
      renderPointsTable();
      renderLinks();
      drawPoints();
      document.body.dataset.ended = "recording";
      return;
    }
    if (!id) {
      setConnection("no session given: open a session from the sessions page");
      return;
    }
    const r = await api("GET", "/api/v1/sessions/" + encodeURIComponent(id));
    if (r.status !== 200) {
      setConnection(message(r));
      return;
    }
    state.view = r.body;
    takeReport(r.body.report);
    renderAll();
    if (r.body.state === "running") openStream();
    else finish();
  }

  main();
})();
