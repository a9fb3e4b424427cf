// The sessions page: the new-session form (its values checked here before anything is
// sent; what the daemon still refuses is shown next to the field its `error.field`
// names), the sessions, recordings and nightly reports.
"use strict";

(() => {
  const { api, message, num, el, time, programOf, ranOf, axisOf, pointsOf, getConfig } = SC;
  const FIELDS = ["kind", "preset", "axis", "seed", "speed", "operator", "notes", "record"];
  // The largest seed a page sends exactly: a JSON number past 2^53 - 1 reaches the
  // daemon as another integer than the one typed.
  const SEED_MAX = Number.MAX_SAFE_INTEGER;
  let presets = [];
  let speedRange = { min: 0.1, max: 1000 };

  function clearErrors() {
    for (const f of ["form", ...FIELDS]) {
      const p = document.getElementById("err-" + f);
      p.hidden = true;
      p.textContent = "";
    }
    for (const i of document.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
  }

  // The form field of a daemon error's `field` (a path in the request body:
  // "source.speed" -> speed, "kind" -> kind); null for one the form has no input for.
  function formField(path) {
    if (typeof path !== "string") return null;
    const name = path.replace(/^source\./, "");
    return FIELDS.includes(name) ? name : null;
  }

  function showError(field, msg, focus) {
    const p = document.getElementById("err-" + (field || "form"));
    p.textContent = msg;
    p.hidden = false;
    const input = field && document.querySelector(`#new-session [name="${field}"]`);
    if (input) {
      input.setAttribute("aria-invalid", "true");
      if (focus) input.focus();
    }
  }

  // The typed seed: absent when empty, else a whole number 0 to SEED_MAX, or the
  // sentence that says why not.
  function checkSeed(v) {
    const t = v.trim();
    if (t === "") return { value: undefined };
    const why = `seed "${t}" is not a whole number from 0 to ${SEED_MAX}: leave it empty for the preset's seed`;
    if (!/^[0-9]+$/.test(t)) return { error: why };
    const n = Number(t);
    return Number.isSafeInteger(n) ? { value: n } : { error: why };
  }

  // The typed speed: absent when empty (the daemon's 1, real time), else a number in
  // the daemon's range (config.json), or the sentence that says why not.
  function checkSpeed(v) {
    const t = v.trim();
    const range = `from ${speedRange.min} to ${speedRange.max} (times real time)`;
    if (t === "") return { value: undefined };
    const n = /^[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?$/.test(t) ? Number(t) : NaN;
    if (!Number.isFinite(n)) return { error: `speed "${t}" is not a number: give the pace ${range}` };
    if (n < speedRange.min || n > speedRange.max) return { error: `speed = ${t}: must be ${range}` };
    return { value: n };
  }

  async function submit(e) {
    e.preventDefault();
    clearErrors();
    const f = e.target;
    const source = { kind: "sim", preset: f.preset.value };
    const checked = { seed: checkSeed(f.seed.value), speed: checkSpeed(f.speed.value) };
    const bad = Object.keys(checked).filter((k) => checked[k].error);
    if (bad.length) {
      // Nothing is sent: each message next to its field, the first one focused.
      const order = FIELDS.filter((k) => bad.includes(k));
      order.forEach((k, i) => showError(k, checked[k].error, i === 0));
      return;
    }
    if (checked.speed.value !== undefined) source.speed = checked.speed.value;
    if (checked.seed.value !== undefined) source.seed = checked.seed.value;
    if (f.axis.value) source.axis = f.axis.value;
    const body = { kind: f.kind.value, source, record: f.record.checked };
    // Blank is no operator (the daemon says so too); the daemon checks the rest.
    if (f.operator.value.trim()) body.operator = f.operator.value;
    if (f.notes.value.trim()) body.notes = f.notes.value;
    const button = document.getElementById("start");
    button.disabled = true;
    try {
      const r = await api("POST", "/api/v1/sessions", body);
      if (r.status === 201) {
        location.href = "/console/session.html?id=" + encodeURIComponent(r.body.id);
        return;
      }
      const field = r.body && r.body.error ? formField(r.body.error.field) : null;
      showError(field, message(r), true);
    } catch (err) {
      showError(null, "the daemon did not answer: " + err.message, false);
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
          el("td", { text: ranOf(s) }),
          el("td", { text: axisOf(s, presets) }),
          el("td", { class: "n", text: pointsOf(s) }),
          el("td", { class: "n", text: s.progress ? s.progress.dropped_samples : "-" }),
          el("td", { text: time(s.created_ns) })
        )
      )
    );
    if (!list.length) tbody.append(el("tr", {}, el("td", { colspan: 8, text: "No sessions yet: start one above." })));
  }

  // The two recordings picked for a comparison, kept across the list's refreshes.
  const picked = { a: null, b: null };

  function compareNow() {
    if (!picked.a || !picked.b) {
      document.getElementById("compare-hint").textContent = "Pick a recording as a and one as b first (the Compare column).";
      return;
    }
    location.href = "/console/compare.html?a=" + encodeURIComponent(picked.a) + "&b=" + encodeURIComponent(picked.b);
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
    // The daemon lists them newest first (by the header's start, else the file's time).
    tbody.replaceChildren(
      ...r.body.recordings.map((x) =>
        el(
          "tr",
          { "data-name": x.name },
          el("td", { text: x.name }),
          el("td", { class: "when", text: time(x.started_ns) }),
          el("td", { text: programOf(x.program) || "-" }),
          el("td", { class: "when", text: time(x.modified_ns) }),
          el("td", { class: "n", text: (x.bytes / 1e6).toFixed(2) + " MB" }),
          el("td", { text: x.complete ? "yes" : "no (being written or truncated)" }),
          el(
            "td",
            { class: "pick" },
            x.complete ? el("label", {}, el("input", { type: "radio", name: "cmp-a", value: x.name, checked: picked.a === x.name ? "" : null, "aria-label": "compare as run a: " + x.name }), " a") : "-",
            x.complete ? " " : null,
            x.complete ? el("label", {}, el("input", { type: "radio", name: "cmp-b", value: x.name, checked: picked.b === x.name ? "" : null, "aria-label": "compare as run b: " + x.name }), " b") : null
          ),
          el(
            "td",
            {},
            x.complete
              ? el("a", { href: "/console/session.html?recording=" + encodeURIComponent(x.name), text: "view" })
              : "-",
            x.complete ? " · " : null,
            x.complete
              ? el("a", { href: "/api/v1/recordings/" + encodeURIComponent(x.name) + "/report", text: "JSON" })
              : null,
            x.complete ? " · " : null,
            x.complete
              ? el("a", { href: "/api/v1/recordings/" + encodeURIComponent(x.name), download: x.name, text: "download (MCAP)" })
              : null
          )
        )
      )
    );
    if (!r.body.recordings.length) tbody.append(el("tr", {}, el("td", { colspan: 8, text: "No recordings." })));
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

  // The certificates: drafts with a Sign button (an approver's token; the role typed
  // above is printed beside their name), issued ones as they stay.
  async function loadCertificates() {
    let r;
    try {
      r = await api("GET", "/api/v1/certificates");
    } catch {
      return;
    }
    const tbody = document.querySelector("#certificates tbody");
    if (r.status !== 200) {
      tbody.replaceChildren(el("tr", {}, el("td", { colspan: 9, text: message(r) })));
      return;
    }
    const rows = r.body.certificates.map((c) => {
      const pdf = "/api/v1/certificates/" + encodeURIComponent(c.number);
      const sign =
        c.state === "draft"
          ? el("button", { type: "button", class: "sign", "data-number": c.number, "data-sha": c.pdf_sha256, text: "Sign " + c.number })
          : el("span", { class: "hint", text: "issued" });
      return el(
        "tr",
        { "data-number": c.number, "data-state": c.state },
        el("td", { text: c.number }),
        el("td", { text: c.state }),
        el("td", { text: c.drafted_by || "-" }),
        el("td", { text: c.signed_by || "-" }),
        el("td", { text: c.signer_role || "-" }),
        el("td", { text: c.signed_ns == null ? "-" : time(c.signed_ns) }),
        el("td", { text: c.recordings.map((x) => x.name).join(", ") }),
        el("td", {}, el("a", { href: pdf, text: "PDF" })),
        el("td", {}, sign)
      );
    });
    tbody.replaceChildren(...rows);
    if (!rows.length) tbody.append(el("tr", {}, el("td", { colspan: 9, text: "No certificates." })));
  }

  async function signCertificate(e) {
    const b = e.target.closest("button.sign");
    if (!b) return;
    const status = document.getElementById("cert-status");
    status.hidden = true;
    b.disabled = true;
    const number = b.getAttribute("data-number");
    const role = document.getElementById("signer-role").value;
    let r;
    try {
      // The draft listed is the one signed: drafted again since, the daemon refuses.
      r = await api("POST", "/api/v1/certificates/" + encodeURIComponent(number) + "/sign", {
        signer_role: role,
        draft_sha256: b.getAttribute("data-sha"),
      });
    } finally {
      b.disabled = false;
    }
    if (r.status !== 200) {
      status.textContent = "Not signed: " + message(r);
      status.hidden = false;
    }
    await loadCertificates();
  }

  // The results store's health, from /healthz: said only when something waits or is
  // wrong (a central store unreachable, rows in the outbox, the station's own store
  // unusable), so a healthy station's header stays as it was.
  async function loadHealth() {
    const line = document.getElementById("store-health");
    let r;
    try {
      r = await api("GET", "/healthz");
    } catch (e) {
      line.textContent = "The daemon does not answer.";
      line.hidden = false;
      return;
    }
    const b = r.body || {};
    const c = b.central;
    const a = b.archive;
    // The fleet view is there when the store is central.
    document.getElementById("fleet-link").hidden = !c;
    const said = [];
    if (b.store) said.push("Results store unusable: " + b.store);
    if (a) {
      if (a.error) said.push("Archive uploads failing: " + a.error);
      if (a.pending) {
        said.push(`${a.pending} recording(s) waiting for the archive, the oldest ${num(a.oldest_pending_age_s, 0)} s old`);
      }
    }
    if (c) {
      const waiting = typeof c.outbox_depth === "number" ? c.outbox_depth : null;
      if (c.error) said.push("Central store unreachable: " + c.error);
      if (waiting) {
        said.push(`${waiting} row(s) waiting to be sent, the oldest ${num(c.outbox_oldest_age_s, 0)} s old`);
      }
    }
    line.textContent = said.join(". ") + (said.length ? "." : "");
    line.hidden = said.length === 0;
  }

  async function main() {
    const cfg = await getConfig();
    presets = cfg.presets;
    if (cfg.speed) speedRange = cfg.speed;
    document.getElementById("daemon-meta").textContent = "stagecal " + cfg.version;
    const sel = document.getElementById("f-preset");
    sel.replaceChildren(
      ...presets.map((p) => el("option", { value: p.name, text: `${p.name} (${p.axis} axis, ${p.plan.length} targets)` }))
    );
    document.getElementById("new-session").addEventListener("submit", submit);
    document.querySelector("#recordings tbody").addEventListener("change", (e) => {
      if (e.target.name === "cmp-a") picked.a = e.target.value;
      if (e.target.name === "cmp-b") picked.b = e.target.value;
    });
    document.getElementById("compare").addEventListener("click", compareNow);
    document.querySelector("#certificates tbody").addEventListener("click", signCertificate);
    await Promise.all([loadSessions(), loadRecordings(), loadReports(), loadCertificates(), loadHealth()]);
    setInterval(loadHealth, 5000);
    setInterval(loadSessions, 2000);
    setInterval(loadRecordings, 10000);
    setInterval(loadReports, 30000);
    setInterval(loadCertificates, 10000);
  }

  main();
})();
