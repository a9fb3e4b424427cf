// The sessions page: the new-session form (the daemon's validation errors shown next
// to the field they name), the sessions, recordings and nightly reports.
"use strict";

(() => {
  const { api, message, el, time, axisOf, pointsOf, getConfig } = SC;
  const FIELDS = ["kind", "preset", "axis", "seed", "speed", "record"];
  let presets = [];

  function clearErrors() {
    for (const f of ["form", ...FIELDS]) {
      const p = document.getElementById("err-" + f);
      p.hidden = true;
      p.textContent = "";
    }
    for (const i of document.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
  }

  // The field a daemon message names: "source.speed = 0: ..." -> speed.
  function fieldOf(msg) {
    const m = /^(?:request body: )?(?:source\.)?([a-z_]+)\b/.exec(msg);
    return m && FIELDS.includes(m[1]) && /^(?:source\.)?[a-z_]+( =|:)/.test(msg) ? m[1] : null;
  }

  function showError(field, msg) {
    const p = document.getElementById("err-" + (field || "form"));
    p.textContent = msg;
    p.hidden = false;
    const input = field && document.querySelector(`#new-session [name="${field}"]`);
    if (input) {
      input.setAttribute("aria-invalid", "true");
      input.focus();
    }
  }

  // A typed number as JSON: the number, or the text as typed (the daemon then says
  // what is wrong with it); empty: absent.
  function numberOrText(v) {
    const t = v.trim();
    if (t === "") return undefined;
    const n = Number(t);
    return Number.isFinite(n) ? n : t;
  }

  async function submit(e) {
    e.preventDefault();
    clearErrors();
    const f = e.target;
    const source = { kind: "sim", preset: f.preset.value };
    const speed = numberOrText(f.speed.value);
    const seed = numberOrText(f.seed.value);
    const typed = [];
    if (speed !== undefined) {
      source.speed = speed;
      if (typeof speed === "string") typed.push("speed");
    }
    if (seed !== undefined) {
      source.seed = seed;
      if (typeof seed === "string") typed.push("seed");
    }
    if (f.axis.value) source.axis = f.axis.value;
    const body = { kind: f.kind.value, source, record: f.record.checked };
    const button = document.getElementById("start");
    button.disabled = true;
    try {
      const r = await api("POST", "/api/v1/sessions", body);
      if (r.status === 201) {
        location.href = "/console/session.html?id=" + encodeURIComponent(r.body.id);
        return;
      }
      const msg = message(r);
      // A message that names no field (a JSON type error) belongs to the one field
      // sent as text, if there is one.
      let field = fieldOf(msg);
      if (!field && typed.length === 1 && r.status === 422) field = typed[0];
      showError(field, msg);
    } catch (err) {
      showError(null, "the daemon did not answer: " + err.message);
    } finally {
      button.disabled = false;
    }
  }

  function stateBadge(state) {
    return el("span", { class: "state state-" + state, text: state });
  }

  async function loadSessions() {
    const status = document.getElementById("sessions-status");
    let r;
    try {
      r = await api("GET", "/api/v1/sessions");
    } catch (err) {
      status.textContent = "the daemon does not answer (" + err.message + "); retrying";
      return;
    }
    if (r.status !== 200) {
      status.textContent = message(r);
      return;
    }
    const list = r.body.sessions.slice().sort((a, b) => b.created_ns - a.created_ns);
    const running = list.filter((s) => s.state === "running").length;
    status.textContent = `${list.length} session(s), ${running} running`;
    const tbody = document.querySelector("#sessions tbody");
    tbody.replaceChildren(
      ...list.map((s) =>
        el(
          "tr",
          { "data-id": s.id },
          el("td", {}, el("a", { href: "/console/session.html?id=" + encodeURIComponent(s.id), text: s.id })),
          el("td", { text: s.kind }),
          el("td", {}, stateBadge(s.state)),
          el("td", { text: (s.source && (s.source.kind === "stream" ? "stream" : s.source.preset)) || "-" }),
          el("td", { text: axisOf(s, presets) }),
          el("td", { class: "n", text: pointsOf(s) }),
          el("td", { class: "n", text: s.progress ? s.progress.dropped_samples : "-" }),
          el("td", { text: time(s.created_ns) })
        )
      )
    );
    if (!list.length) tbody.append(el("tr", {}, el("td", { colspan: 8, text: "No sessions yet: start one above." })));
  }

  async function loadRecordings() {
    let r;
    try {
      r = await api("GET", "/api/v1/recordings");
    } catch {
      return;
    }
    if (r.status !== 200) return;
    const tbody = document.querySelector("#recordings tbody");
    tbody.replaceChildren(
      ...r.body.recordings.map((x) =>
        el(
          "tr",
          {},
          el("td", { text: x.name }),
          el("td", { class: "n", text: (x.bytes / 1e6).toFixed(2) + " MB" }),
          el("td", { text: x.complete ? "yes" : "no (being written or truncated)" }),
          el(
            "td",
            {},
            x.complete
              ? el("a", { href: "/console/session.html?recording=" + encodeURIComponent(x.name), text: "view" })
              : "-",
            x.complete ? " · " : null,
            x.complete
              ? el("a", { href: "/api/v1/recordings/" + encodeURIComponent(x.name) + "/report", text: "JSON" })
              : null
          )
        )
      )
    );
    if (!r.body.recordings.length) tbody.append(el("tr", {}, el("td", { colspan: 4, text: "No recordings." })));
  }

  async function loadReports() {
    let r;
    try {
      r = await api("GET", "/api/v1/reports");
    } catch {
      return;
    }
    const ul = document.getElementById("reports");
    if (r.status !== 200) {
      ul.replaceChildren(el("li", { text: message(r) }));
      return;
    }
    const list = r.body.reports.slice().sort((a, b) => (a.date < b.date ? 1 : -1));
    ul.replaceChildren(
      ...list.map((x) =>
        el(
          "li",
          {},
          el("a", { href: "/api/v1/reports/" + x.date + "/", text: x.date }),
          " ",
          el("span", { class: "hint", text: "(" + x.files.join(", ") + ")" })
        )
      )
    );
    if (!list.length) ul.append(el("li", { text: "No nightly reports yet." + (r.body.running ? " One is being made." : "") }));
  }

  async function main() {
    const cfg = await getConfig();
    presets = cfg.presets;
    document.getElementById("daemon-meta").textContent = "stagecal " + cfg.version;
    const sel = document.getElementById("f-preset");
    sel.replaceChildren(
      ...presets.map((p) => el("option", { value: p.name, text: `${p.name} (${p.axis} axis, ${p.plan.length} targets)` }))
    );
    document.getElementById("new-session").addEventListener("submit", submit);
    await Promise.all([loadSessions(), loadRecordings(), loadReports()]);
    setInterval(loadSessions, 2000);
    setInterval(loadRecordings, 10000);
    setInterval(loadReports, 30000);
  }

  main();
})();
