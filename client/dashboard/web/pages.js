// The dashboard's pages. Numbers come from the API as `tells results` and `tells report`
// compute them; a page only arranges and formats them.
import { api, download, duration, el, num, showBanner, stream } from "./app.js";
import { curvesChart, figure2, figure3, figure4 } from "./charts.js";
import { drawPolicy } from "./policy.js";

function progressBar(s) {
  const c = s.counts, total = Math.max(1, c.total);
  const part = (cls, n) => {
    const span = el("span", { class: cls, title: `${cls} ${n}` });
    span.style.width = `${(100 * n) / total}%`;  // CSSOM: the policy allows no style attributes
    return span;
  };
  return el("div", { class: "bar", role: "progressbar", "aria-valuenow": Math.round(100 * s.progress) },
    part("done", c.done), part("running", c.running), part("failed", c.failed + c.cancelled),
    part("pending", c.pending + c.blocked));
}

function countsText(s) {
  const c = s.counts;
  return `${c.done}/${c.total} done, ${c.running} running, ${c.pending + c.blocked} pending` +
    (c.failed ? `, ${c.failed} failed` : "") + (c.cancelled ? `, ${c.cancelled} cancelled` : "");
}

function sweepRow(s, onCancel) {
  return el("tr", { "data-sweep": s.id },
    el("td", { text: s.id }),
    el("td", { class: "text" }, el("a", { href: `#/sweeps/${s.id}`, text: s.name })),
    el("td", { class: `text state-${s.state}`, text: s.state }),
    el("td", { text: s.priority }),
    el("td", { class: "text" }, progressBar(s)),
    el("td", { class: "text counts", text: countsText(s) }),
    el("td", { text: s.state === "running" ? duration(s.eta_seconds) : "" }),
    el("td", {}, s.state === "running" ? el("button", { type: "button", text: "Cancel", onclick: () => onCancel(s) }) : ""));
}

async function cancel(s) {
  if (!confirm(`Cancel sweep ${s.id} (${s.name})? Running jobs stop.`)) return;
  await api(`/sweeps/${s.id}/cancel`, { method: "POST", headers: { "X-Tells": "1" } });
}

export async function sweepsPage(main, signal) {
  const body = el("tbody");
  main.append(el("h1", { text: "Sweeps" }),
    el("div", { class: "scroll" }, el("table", { id: "sweeps" },
      el("thead", {}, el("tr", {}, ...["id", "name", "state", "priority", "progress", "jobs", "ETA", ""]
        .map((h) => el("th", { text: h })))), body)),
    el("p", { class: "hint", text: "Updates live. To compare sweeps side by side, open #/compare/ID,ID." }));
  const show = (sweeps) => body.replaceChildren(...sweeps.map((s) => sweepRow(s, (x) => cancel(x).catch(() => {}))));
  show(await api("/sweeps"));
  // The stream says when the coordinator goes away (an "error" event) and comes back.
  stream("/events", (name, data) => {
    if (name === "sweeps") {
      show(data);
      showBanner("");
    } else if (data.error) {
      showBanner(data.error);
    }
  }, signal).then(() => { throw new Error("closed"); }).catch((e) => {
    if (!signal.aborted) showBanner("The dashboard does not answer: is `tells dashboard` still running? Reload to retry.");
  });
}

// A sortable table of objects: columns [{key, title, get(row) -> value}].
function sortableTable(rows, columns, id) {
  const body = el("tbody");
  let sortKey = null, asc = true;
  const render = () => {
    const sorted = [...rows];
    if (sortKey !== null) {
      const col = columns.find((c) => c.key === sortKey);
      sorted.sort((a, b) => {
        const x = col.get(a), y = col.get(b);
        const r = typeof x === "number" && typeof y === "number" ? x - y : String(x ?? "").localeCompare(String(y ?? ""));
        return asc ? r : -r;
      });
    }
    body.replaceChildren(...sorted.map((r) => el("tr", {}, ...columns.map((c) => {
      const v = c.get(r);
      const cell = el("td", { class: typeof v === "number" ? "" : "text", "data-key": c.key });
      if (c.link) cell.append(el("a", { href: c.link(r), text: c.show ? c.show(r) : v }));
      else cell.textContent = c.show ? c.show(r) : (typeof v === "number" ? num(v) : (v ?? ""));
      if (typeof v === "number") cell.dataset.value = String(v);
      return cell;
    }))));
  };
  const heads = columns.map((c) => el("th", { text: c.title, onclick: (e) => {
    asc = sortKey === c.key ? !asc : true;
    sortKey = c.key;
    for (const h of heads) h.className = "";
    e.target.className = asc ? "sorted-asc" : "sorted-desc";
    render();
  } }));
  render();
  return el("div", { class: "scroll" }, el("table", { id }, el("thead", {}, el("tr", {}, ...heads)), body));
}

// The metrics a results table shows unless asked for all of them.
const MAIN_METRICS = ["i_action_bits", "i_state_bits", "exact_reward", "exact_length", "exact_master_key_rate",
  "normalized_length", "alice_beats_bob", "bob_beats_or_ties", "bob_best_normalized_length",
  "bob_mean_normalized_length", "bob_best_alice_beats_bob", "bob_mean_alice_beats_bob", "bob_mean_bob_beats_or_ties",
  "observer_steps_to_90", "bayes_normalized_length", "oracle_normalized_length", "bob_over_bayes"];

function groupsColumns(groups, all) {
  const keys = [], metrics = [];
  for (const g of groups) {
    for (const [k, v] of Object.entries(g)) {
      const list = v !== null && typeof v === "object" ? metrics : keys;
      if (k !== "n" && !list.includes(k)) list.push(k);
    }
  }
  const shown = all ? metrics : MAIN_METRICS.filter((m) => metrics.includes(m));
  return [...keys.map((k) => ({ key: k, title: k, get: (g) => g[k] })),
    { key: "n", title: "n", get: (g) => g.n },
    ...shown.map((m) => ({ key: m, title: m, get: (g) => (g[m] ? g[m].mean : null),
      show: (g) => (g[m] ? `${num(g[m].mean)} ± ${num(g[m].std)}` : "") }))];
}

// The grouped results (one role at a time): the fields grouped by, n, then mean ± std
// of each metric.
function groupsTable(groups, id = "groups") {
  if (!groups.length) return el("p", { class: "muted", text: "No finished jobs yet." });
  const roles = [...new Set(groups.map((g) => g.role))];
  const role = el("select", { class: "role" }, ...roles.map((r) => el("option", { value: r, text: r })));
  const all = el("input", { type: "checkbox", class: "all-metrics" });
  const box = el("div");
  const draw = () => {
    const rows = groups.filter((g) => g.role === role.value);
    box.replaceChildren(sortableTable(rows, groupsColumns(rows, all.checked), id));
  };
  role.addEventListener("change", draw);
  all.addEventListener("change", draw);
  draw();
  return el("div", {}, el("div", { class: "toolbar" }, el("label", {}, "Role: ", role),
    el("label", {}, all, " all metrics")), box);
}

function claimsList(claims) {
  if (!claims.length) return el("p", { class: "muted", text: "No claim can be checked on these sweeps yet." });
  const kind = (v) => (v === "reproduced" || v === "holds" ? "good" : v === "not reproduced" || v === "does not hold" ? "bad" : "unknown");
  return el("ul", { class: "claims" }, ...claims.map((c) => el("li", {},
    c.beyond_paper ? el("span", { class: "muted", text: "beyond the paper: " }) : "",
    c.statement + ": ", el("span", { class: `verdict ${kind(c.verdict)}`, text: c.verdict }),
    c.detail ? el("span", { class: "muted", text: ` (${c.detail})` }) : "")));
}

async function reportSection(main, sweeps) {
  const box = el("section", {}, el("h2", { text: "The paper's claims" }), el("p", { class: "muted", text: "Checking…" }));
  main.append(box);
  const r = await api(`/report?sweeps=${sweeps.map(encodeURIComponent).join(",")}`);
  box.replaceChildren(el("h2", { text: "The paper's claims" }), claimsList(r.claims));
  if (r.figure2.length) main.append(el("h2", { text: "Figure 2: Bob against each Alice" }), figure2(r.figure2));
  if (r.figure3.lines.length) main.append(el("h2", { text: "Figure 3: key and door" }), figure3(r.figure3));
  const observed = r.figure4.filter((p) => p.lines.length);
  if (observed.length) {
    main.append(el("h2", { text: "Beyond the paper: what an ideal observer reads from Alice" }),
      el("p", { class: "hint", text: "From each Alice's frozen policy: the exact posterior of an observer who knows it (docs/model.md). The observer's metrics and the untrained Bayes and oracle Bobs are in the results table (observer_*, bayes_*, oracle_*)." }),
      figure4(observed));
  }
}

function jobsTable(sweep, rows) {
  const alices = rows.filter((r) => r.role === "alice");
  return sortableTable(alices, [
    { key: "job", title: "job", get: (r) => r.job, link: (r) => `#/sweeps/${sweep}/alices/${r.job}` },
    { key: "regularizer", title: "regularizer", get: (r) => r.regularizer },
    { key: "beta", title: "beta", get: (r) => r.beta },
    { key: "seed", title: "seed", get: (r) => r.seed },
    { key: "state", title: "state", get: (r) => r.state },
    ...["i_action_bits", "i_state_bits", "exact_length", "bob_best_normalized_length", "bob_mean_normalized_length"]
      .map((m) => ({ key: m, title: m, get: (r) => r.metrics[m] ?? null }))], "alices");
}

export async function sweepPage(main, sweep, signal) {
  const s = await api(`/sweeps/${encodeURIComponent(sweep)}`);
  const status = el("div", { class: "toolbar" });
  const showStatus = (x) => status.replaceChildren(el("span", { class: `state-${x.state}`, text: x.state }),
    progressBar(x), el("span", { class: "counts", text: countsText(x) }),
    x.state === "running" ? el("span", { text: "ETA " + duration(x.eta_seconds) }) : "");
  showStatus(s);
  const ref = encodeURIComponent(s.id);
  main.append(el("h1", { text: `Sweep ${s.id}: ${s.name}` }), status,
    el("div", { class: "toolbar" },
      el("button", { type: "button", text: "Download CSV", onclick: () => download(`/sweeps/${ref}/results?format=csv`, `sweep-${s.id}.csv`) }),
      el("button", { type: "button", text: "Download JSON", onclick: () => download(`/sweeps/${ref}/results`, `sweep-${s.id}.json`) }),
      el("a", { href: `#/compare/${s.id}`, text: "Compare with other sweeps" })));
  stream(`/sweeps/${ref}/events`, (name, data) => { if (name === "sweep") showStatus(data); }, signal).catch(() => {});
  main.append(el("h2", { text: "Results by group" }),
    el("p", { class: "hint", text: "Mean ± std over seeds (finished jobs); bob_best_* is each Alice's best Bob, bob_mean_* the mean over her Bobs. Click a column to sort." }),
    groupsTable(await api(`/sweeps/${ref}/results?group_by=auto`)));
  main.append(el("h2", { text: "Alices" }), jobsTable(s.id, await api(`/sweeps/${ref}/results`)));
  await reportSection(main, [String(s.id)]);
}

export async function comparePage(main, sweeps) {
  const list = sweeps.filter((x) => x);
  main.append(el("h1", { text: `Sweeps ${list.join(", ")} side by side` }),
    el("p", { class: "hint", text: "One report over all of them, as `tells report` makes it; then each sweep's results." }));
  if (!list.length) {
    main.append(el("p", { text: "Give sweep ids in the address: #/compare/1,2" }));
    return;
  }
  await reportSection(main, list);
  main.append(el("h2", { text: "Results by group" }));
  for (const id of list) {
    const groups = await api(`/sweeps/${encodeURIComponent(id)}/results?group_by=auto`);
    main.append(el("h3", { text: `Sweep ${id}` }), groupsTable(groups, `groups-${id}`));
  }
}

function metricsTable(row) {
  return sortableTable(Object.entries(row.metrics).map(([k, v]) => ({ k, v })),
    [{ key: "k", title: "metric", get: (r) => r.k }, { key: "v", title: "value", get: (r) => r.v }], "metrics");
}

export async function alicePage(main, sweep, job) {
  const ref = encodeURIComponent(sweep);
  const r = await api(`/sweeps/${ref}/jobs/${encodeURIComponent(job)}`);
  const a = r.job;
  main.append(el("h1", { text: `Alice ${a.job}: ${a.regularizer} β=${a.beta}, seed ${a.seed}` }),
    el("p", {}, el("a", { href: `#/sweeps/${r.sweep.id}`, text: `sweep ${r.sweep.id} (${r.sweep.name})` }), ` · ${a.game} · ${a.state}`));
  if (a.role !== "alice") {
    main.append(el("p", { text: `Job ${a.job} is a ${a.role}, of Alice ${a.alice_job}.` }), metricsTable(a));
    return;
  }
  const policy = el("section", {}, el("h2", { text: "Her policy per goal (Figure 1)" }));
  main.append(policy);
  if (a.state === "done") drawPolicy(policy, await api(`/sweeps/${ref}/jobs/${a.job}/policy`));
  main.append(el("h2", { text: "Learning curves" }));
  if (a.state === "done") main.append(curvesChart(await api(`/jobs/${a.job}/curves`)));
  main.append(el("h2", { text: "Her metrics" }), metricsTable(a));
  main.append(el("h2", { text: `Her Bobs (${r.bobs.length})` }), sortableTable(r.bobs, [
    { key: "job", title: "job", get: (b) => b.job }, { key: "seed", title: "seed", get: (b) => b.seed },
    { key: "state", title: "state", get: (b) => b.state },
    ...["normalized_length", "alice_beats_bob", "bob_beats_or_ties"].map((m) => ({ key: m, title: m, get: (b) => b.metrics[m] ?? null }))], "bobs"));
  if (r.observers.length) main.append(el("h2", { text: "Her ideal observer" }), metricsTable(r.observers[0]));
}

export async function workersPage(main, signal) {
  main.append(el("h1", { text: "Workers" }));
  const box = el("div");
  main.append(box);
  const show = async () => {
    const workers = await api("/workers");
    box.replaceChildren(sortableTable(workers, [
      { key: "name", title: "name", get: (w) => w.name || w.id }, { key: "id", title: "id", get: (w) => w.id },
      { key: "state", title: "state", get: (w) => w.state }, { key: "slots", title: "slots", get: (w) => w.slots },
      { key: "running", title: "running", get: (w) => w.running }, { key: "completed", title: "completed", get: (w) => w.completed },
      { key: "last", title: "last heartbeat", get: (w) => w.last_seen_unix_ms, show: (w) => new Date(w.last_seen_unix_ms).toLocaleString() },
      { key: "why", title: "quarantined because", get: (w) => w.quarantine_reason }], "workers"));
  };
  await show();
  const timer = setInterval(() => show().catch(() => {}), 2000);
  signal.addEventListener("abort", () => clearInterval(timer));
}
