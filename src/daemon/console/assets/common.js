// stagecal operator console: what both pages share. The API client (the bearer
// token asked for once, only when a POST answers 401 or a 403 naming the role it
// needs, kept in sessionStorage),
// number formatting, and small DOM helpers. No framework: the pages are static HTML
// served from the daemon's binary; these scripts fill them from /api/v1.
"use strict";

const SC = (() => {
  const TOKEN_KEY = "stagecal.token";

  // The token dialog (<dialog id="token-dialog"> in each page): resolves with the
  // token typed, or null when cancelled.
  function askToken(message) {
    const dlg = document.getElementById("token-dialog");
    const input = document.getElementById("token-input");
    const why = document.getElementById("token-why");
    why.textContent = message || "";
    input.value = "";
    return new Promise((resolve) => {
      const form = dlg.querySelector("form");
      const done = (v) => {
        form.removeEventListener("submit", onSubmit);
        dlg.removeEventListener("cancel", onCancel);
        if (dlg.open) dlg.close();
        resolve(v);
      };
      const onSubmit = (e) => {
        e.preventDefault();
        done(e.submitter && e.submitter.value === "cancel" ? null : input.value);
      };
      const onCancel = () => done(null);
      form.addEventListener("submit", onSubmit);
      dlg.addEventListener("cancel", onCancel);
      dlg.showModal();
      input.focus();
    });
  }

  // One API call. Resolves with {status, body} (body parsed when JSON); a POST
  // answered 401 asks for the token and is sent again with it (until cancelled).
  async function api(method, path, body) {
    for (;;) {
      const headers = {};
      const token = sessionStorage.getItem(TOKEN_KEY);
      if (token) headers["Authorization"] = "Bearer " + token;
      if (body !== undefined) headers["Content-Type"] = "application/json";
      const res = await fetch(path, {
        method,
        headers,
        body: body === undefined ? undefined : JSON.stringify(body),
        cache: "no-store",
      });
      const type = res.headers.get("content-type") || "";
      const data = type.startsWith("application/json") ? await res.json() : await res.text();
      // A 403 that names a role (or a person) the token lacks asks for another token,
      // as a 401 does; a cross-site 403 does not.
      const roleRefused =
        res.status === 403 &&
        data && data.error && /needs the \w+ role|needs a named user/.test(data.error.message);
      if ((res.status === 401 || roleRefused) && method !== "GET") {
        sessionStorage.removeItem(TOKEN_KEY);
        const msg = data && data.error ? data.error.message : "the daemon needs its token";
        const t = await askToken(msg);
        if (t === null) return { status: res.status, body: data };
        sessionStorage.setItem(TOKEN_KEY, t);
        continue;
      }
      return { status: res.status, body: data };
    }
  }

  // The error message of an API answer.
  function message(r) {
    if (r.body && r.body.error && r.body.error.message) return r.body.error.message;
    return "HTTP " + r.status;
  }

  // A number with `d` decimals, or "-" when absent.
  function num(v, d) {
    return typeof v === "number" && isFinite(v) ? v.toFixed(d) : "-";
  }

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null) continue;
      if (k === "class") e.className = v;
      else if (k === "text") e.textContent = v;
      else e.setAttribute(k, v);
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return e;
  }

  // A time in ns since the epoch, in UTC as the session ids are, with its zone named:
  // "YYYY-MM-DD HH:MM:SS UTC". Every time the console shows goes through it, so that
  // no page shows a local time beside a UTC id.
  function time(ns) {
    if (typeof ns !== "number" || !isFinite(ns)) return "-";
    const d = new Date(ns / 1e6);
    if (isNaN(d.getTime())) return "-";
    const p = (n) => String(n).padStart(2, "0");
    return `${d.getUTCFullYear()}-${p(d.getUTCMonth() + 1)}-${p(d.getUTCDate())} ${p(d.getUTCHours())}:${p(d.getUTCMinutes())}:${p(d.getUTCSeconds())} UTC`;
  }

  // The program a view's header names ("paper-x, 32 commands planned"), or null.
  function programOf(program) {
    if (!program || typeof program.name !== "string") return null;
    const planned = program.planned && typeof program.planned.commands === "number" ? program.planned.commands : null;
    return planned === null ? program.name : `${program.name}, ${planned} commands planned`;
  }

  // What a session ran: a twin session its preset; a stream session the program of
  // its producer's /session header once it arrived.
  function ranOf(view) {
    const src = view.source || {};
    if (src.kind === "stream") {
      const p = programOf(view.program);
      return p ? "stream: " + p : "stream (no header yet)";
    }
    return src.preset || "-";
  }

  // The axis of a session view: its request's, else its report's, else its preset's.
  function axisOf(view, presets) {
    const src = view.source || {};
    if (src.axis) return src.axis;
    const run = view.report && view.report.runs && view.report.runs[0];
    if (run && run.axis) return run.axis;
    const p = (presets || []).find((p) => p.name === src.preset);
    return p ? p.axis : "-";
  }

  // Points captured: the live progress, else the stored report's.
  function pointsOf(view) {
    if (view.progress) return view.progress.points;
    const run = view.report && view.report.runs && view.report.runs[0];
    return run ? run.points.length : 0;
  }

  let config = null;
  async function getConfig() {
    if (!config) {
      const r = await fetch("/console/config.json", { cache: "no-store" });
      config = await r.json();
    }
    return config;
  }

  return { api, message, num, el, time, programOf, ranOf, axisOf, pointsOf, getConfig };
})();
