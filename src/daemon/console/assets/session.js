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
  const { api, message, num, el, time, axisOf, getConfig } = SC;
  const params = new URLSearchParams(location.search);
  const id = params.get("id");
  const recording = params.get("recording");
  const TRACE_EVENTS = 600; // 30 s at the default 20 Hz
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
  };
  // What the browser tests read: each point's arrival and on-screen times (ms since
  // the epoch), and the count of preview events.
  window.__stagecal = { points: [], previews: 0 };

  const trace = { t: [], input: [], x: [], y: [], z: [] };
  let traceChart = null;
  let pointsChart = null;

  function $(i) {
    return document.getElementById(i);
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

  function makeTrace() {
    const node = $("trace");
    const dash = [[], [10, 4], [2, 3], [8, 3, 2, 3]];
    const names = ["input", "x", "y", "z"];
    traceChart = new uPlot(
      {
        width: chartWidth(node),
        height: 260,
        scales: { x: { time: false } },
        axes: [{ label: "data time (s)" }, { label: "µm" }],
        series: [{ label: "t (s)" }].concat(
          names.map((n, i) => ({
            label: n === "input" ? "input (µm)" : n + " (µm)",
            stroke: COLOURS[n],
            width: 1.5,
            dash: dash[i],
            points: { show: false },
          }))
        ),
        legend: { live: false },
      },
      [[], [], [], [], []],
      node
    );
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
          {
            label: "captured point",
            stroke: COLOURS.x,
            width: 0,
            paths: () => null,
            points: { show: true, size: 8, stroke: COLOURS.x, fill: "#ffffff", width: 2 },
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
      [[], [], []],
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
    const ys = pts.map((p) => p[key]);
    const ratio = run() && run().stats_ratio;
    const line = xs.map(() => null);
    if (ratio && typeof ratio.slope === "number" && xs.length >= 2) {
      line[0] = ratio.intercept_um + ratio.slope * xs[0];
      line[xs.length - 1] = ratio.intercept_um + ratio.slope * xs[xs.length - 1];
    }
    pointsChart.setData([xs, ys, line]);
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
  function drawTrace() {
    traceDirty = false;
    if (!traceChart) return;
    traceChart.setData([trace.t, trace.input, trace.x, trace.y, trace.z]);
    const now = Date.now();
    if (now - lastTraceLabel > 1000 && trace.t.length) {
      lastTraceLabel = now;
      const i = trace.t.length - 1;
      const v = (a) => (a[i] === null ? "-" : num(a[i], 2));
      $("trace").setAttribute(
        "aria-label",
        `live trace at ${num(trace.t[i], 1)} s: input ${v(trace.input)} µm, x ${v(trace.x)}, y ${v(trace.y)}, z ${v(trace.z)} µm`
      );
    }
  }

  // ---------------------------------------------------------------- rendering

  function renderHeader() {
    const v = state.view;
    if (!v) return;
    document.title = "stagecal: " + v.id;
    $("title").textContent = v.id;
    const st = $("state");
    st.textContent = v.state;
    st.className = "state state-" + v.state;
    const src = v.source || {};
    $("meta").textContent =
      (src.kind === "stream"
        ? ` ${v.kind} session · streamed by its producer · ${axis()} axis`
        : ` ${v.kind} session · preset ${src.preset || "-"} · ${axis()} axis · speed ${src.speed ?? "-"}×`) +
      (src.seed !== undefined ? ` · seed ${src.seed}` : "") +
      ` · started ${time(v.created_ns)}`;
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
    const items = [
      ["Points", String(ru.points.length)],
      [
        "Reduction ratio (least squares)",
        typeof r.slope === "number"
          ? `${tnum(r.slope, 5)}` + (ci ? ` (95 % CI ${tnum(ci[0], 5)} to ${tnum(ci[1], 5)})` : " (CI needs 3 points)")
          : "needs 2 points",
      ],
      ["Intercept", typeof r.intercept_um === "number" ? tnum(r.intercept_um, 3) + " µm" : "-"],
      ["R²", tnum(r.r_squared, 6)],
      ["Endpoint ratio", tnum(r.endpoint, 5)],
      ["Strokes", `input ${tnum(s.input, 2)} µm, output ${tnum(s.output, 2)} µm`],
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
        (c.complete ? "complete" : "partial") +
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
          ended && id ? el("a", { href: "/console/session.html?recording=" + encodeURIComponent(rec), text: "its report here" }) : null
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
      state.lastCommand = r.body.command.command_id;
      setCommand("moving", `command ${r.body.command.command_id}: to ${num(next.target_deg, 1)}°, posted`);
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
    if (a.phase === "moving") setCommand("moving", `command ${a.command_id}: moving`);
    else if (a.phase === "settling")
      setCommand("settling", `command ${a.command_id}: settling (output within a band of at least ${cap.band_um} µm for ${cap.dwell_s} s)`);
    else
      setCommand(
        "capturing",
        `command ${a.command_id}: capturing, window ${Math.round(100 * a.window_fraction)} % of ${cap.window_s} s (band ${num(a.band_um, 3)} µm)`,
        a.window_fraction
      );
  }

  // ---------------------------------------------------------------- the stream

  function onPreview(d) {
    window.__stagecal.previews++;
    const p = d.preview;
    trace.t.push(d.t_s);
    trace.input.push(p.input_um ?? null);
    trace.x.push(p.x_um ?? null);
    trace.y.push(p.y_um ?? null);
    trace.z.push(p.z_um ?? null);
    if (trace.t.length > TRACE_EVENTS) for (const k of Object.keys(trace)) trace[k].shift();
    if (!traceDirty) {
      traceDirty = true;
      requestAnimationFrame(drawTrace);
    }
    onActivity(d.command);
  }

  function onPoint(d) {
    const recv = Date.now();
    state.points.push(d.point);
    drawPoints();
    renderPointsTable();
    renderHeader();
    renderNext();
    setCommand("captured", `command ${d.point.command_id}: captured at input ${num(d.point.input_um, 3)} µm`);
    const n = state.points.length;
    requestAnimationFrame(() => window.__stagecal.points.push({ n, recv, shown: Date.now() }));
    refresh(); // the report: table, ratio, strokes
  }

  function onWarning(d) {
    if (/no point/.test(d.message)) setCommand("dropped", "dropped: " + d.message);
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
    makeTrace();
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
