// stagecal operator console: two recordings' runs side by side, from
// GET /api/v1/compare?a=&b= (the daemon computes every figure; this page formats).
"use strict";

(() => {
  const { api, message, num, el } = SC;
  const $ = (id) => document.getElementById(id);
  const q = new URLSearchParams(location.search);
  const a = q.get("a");
  const b = q.get("b");

  const FIGURES = [
    ["Reduction ratio", "ratio", 5, ""],
    ["Input stroke", "stroke_input_um", 2, " µm"],
    ["Output stroke", "stroke_output_um", 2, " µm"],
  ];

  function fail(text) {
    $("banner").hidden = false;
    $("banner").textContent = text;
    document.body.dataset.loaded = "error";
  }

  async function load() {
    if (!a || !b) return fail("Pick two recordings on the recordings list (a and b).");
    $("which").textContent = `a: ${a} · b: ${b}`;
    let r;
    try {
      r = await api("GET", `/api/v1/compare?a=${encodeURIComponent(a)}&b=${encodeURIComponent(b)}`);
    } catch (e) {
      return fail(String(e));
    }
    if (r.status !== 200) return fail(message(r));
    const { comparison: c, a: ra, b: rb, warnings } = r.body;
    const about = (name, run) => {
      const twin = run.identity && run.identity.simulated ? ", SIMULATED (physics twin)" : "";
      const partial = run.coverage && !run.coverage.complete ? ", PARTIAL" : "";
      return `${name} (${run.axis} axis, ${run.points.length} points${partial}${twin})`;
    };
    $("which").textContent = `a: ${about(a, ra)} · b: ${about(b, rb)}`;
    if ((warnings || []).length) {
      $("banner").hidden = false;
      $("banner").replaceChildren(el("strong", { text: "Read with care: " }), ...warnings.map((w) => el("span", { class: "warning", text: w + " " })));
    }
    $("figures").querySelector("tbody").replaceChildren(
      ...FIGURES.map(([label, key, d, unit]) => {
        const f = c[key];
        if (!f) return el("tr", { "data-k": key }, el("th", { scope: "row", text: label }), el("td", { colspan: 6, text: "not in both runs (no budget)" }));
        const agree = f.normalised_error === null ? "-" : Math.abs(f.normalised_error) <= 1 ? "yes" : "no";
        return el(
          "tr",
          { "data-k": key },
          el("th", { scope: "row", text: label }),
          el("td", { class: "n", text: `${num(f.a, d)} ± ${num(f.expanded_a, d)}${unit}` }),
          el("td", { class: "n", text: `${num(f.b, d)} ± ${num(f.expanded_b, d)}${unit}` }),
          el("td", { class: "n", text: `${num(f.difference, d)} ± ${num(f.expanded, d)}${unit}` }),
          el("td", { class: "n", text: num(f.coverage_factor, 3) }),
          el("td", { class: "n", text: f.normalised_error === null ? "-" : num(f.normalised_error, 2) }),
          el("td", { text: agree })
        );
      })
    );
    $("sd").querySelector("tbody").replaceChildren(
      ...["x", "y", "z"].map((k) => {
        const s = c.sd_um[k];
        return el(
          "tr",
          { "data-role": k },
          el("th", { scope: "row", text: k }),
          el("td", { class: "n", text: s ? num(s.a, 5) : "-" }),
          el("td", { class: "n", text: s ? num(s.b, 5) : "-" }),
          el("td", { class: "n", text: s ? num(s.difference, 5) : "-" })
        );
      })
    );
    document.body.dataset.loaded = "yes";
  }

  load();
})();
