// Interactive figures drawn by uPlot (bundled from npm): zoom by dragging, values on
// hover, double-click to reset. The series come computed from the API.
import { el } from "./app.js";

function chart(title, width, height, series, data, opts = {}) {
  const box = el("div", { class: "chart" }, el("h3", { text: title }));
  const plot = new uPlot({
    width, height,
    scales: { x: { time: false }, y: opts.log ? { distr: 3, log: 10 } : {} },
    axes: [{ label: opts.xlabel || "" }, { label: opts.ylabel || "", size: 60 }],
    legend: { live: true },
    series: [{ label: opts.xlabel || "step" }, ...series],
  }, data, box);
  box.plot = plot;
  return box;
}

// Series on x grids, joined onto one (uPlot's shape: [x, y1, y2, ...]).
function join(lines) {
  const xs = [...new Set(lines.flatMap((l) => l.step))].sort((a, b) => a - b);
  const index = new Map(xs.map((x, i) => [x, i]));
  return [xs, ...lines.map((l) => {
    const y = new Array(xs.length).fill(null);
    l.step.forEach((x, i) => { y[index.get(x)] = l.value[i]; });
    return y;
  })];
}

// Figure 2: per panel, Bob's normalized length (log) and the % of episodes Alice beats
// him over his training: each Alice's best Bob, or the mean over her Bobs.
export function figure2(panels) {
  const box = el("div");
  const charts = el("div", { class: "charts" });
  const which = el("select", { id: "fig2-which" },
    el("option", { value: "best", text: "best of N Bobs" }), el("option", { value: "mean", text: "mean over Bobs" }));
  const draw = () => {
    const w = which.value;
    charts.replaceChildren(...panels.flatMap((p) => [
      ["normalized_length", "Bob steps per reward / Alice's", true],
      ["alice_beats_bob", "% episodes Alice beats Bob", false]].map(([metric, ylabel, log]) => {
      const series = p.alices.map((a) => ({ label: `${a.label} (Alice ${a.alice})`, stroke: a.color, width: 1.2, spanGaps: true }));
      const data = [p.step, ...p.alices.map((a) => a[w][metric])];  // the panel's lines share its grid
      return chart(`${p.name}: ${ylabel}`, 560, 300, series, data, { log, xlabel: "Bob's training steps", ylabel });
    })));
  };
  which.addEventListener("change", draw);
  box.append(el("div", { class: "toolbar" }, el("label", {}, "Bobs: ", which)), charts);
  draw();
  return box;
}

// Figure 3: master-key share over Alice's training per group, and Bob's beats-or-ties
// rate per group (master-key Alices apart) as points with their std.
export function figure3(fig) {
  const lines = fig.lines.map((l) => ({ step: l.step, value: l.master }));
  const left = chart("Episodes in which Alice takes the master key (%)", 620, 320,
    fig.lines.map((l) => ({ label: l.label, stroke: l.color, width: 2, dash: l.dashed ? [6, 4] : undefined })),
    join(lines), { xlabel: "Alice's training steps", ylabel: "%" });
  const xs = fig.bars.map((_, i) => i);
  const right = chart("Bob beats or ties Alice (% of episodes, mean over Bobs)", 620, 320, [
    { label: "mean", stroke: "#555", width: 0, points: { show: true, size: 10, fill: "#555" } },
    { label: "mean + std", stroke: "#999", width: 0, points: { show: true, size: 5 } },
    { label: "mean − std", stroke: "#999", width: 0, points: { show: true, size: 5 } }],
  [xs, fig.bars.map((b) => b.mean), fig.bars.map((b) => b.mean + b.std), fig.bars.map((b) => b.mean - b.std)],
  { xlabel: "group", ylabel: "%" });
  const legend = el("ol", { start: 0, class: "hint" }, ...fig.bars.map((b) => el("li", { text: `${b.label} (n=${b.n})` })));
  return el("div", { class: "charts" }, left, el("div", {}, right, legend));
}

// An Alice's learning curves: one chart, a series per curve (tick to show).
export function curvesChart(curves) {
  const names = Object.keys(curves).filter((k) => k !== "step");
  if (!curves.step || !names.length) return el("p", { class: "muted", text: "No curves." });
  const colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"];
  return chart("Over her training", 900, 320,
    names.map((n, i) => ({ label: n, stroke: colors[i % colors.length], width: 1.5, show: i < 3 })),
    [curves.step, ...names.map((n) => curves[n])], { xlabel: "Alice's training steps" });
}

// Figure 4: what an ideal observer reads from Alice over her first steps, per group:
// p(true goal) and I(G; her moves), mean over Alices with ± std as thin lines.
export function figure4(panels) {
  const charts = panels.flatMap((p) => [["p_true", "p(true goal | her moves)"], ["bits", "I(G; her moves), bits"]]
    .map(([what, ylabel]) => {
      const series = [], data = [[...p.lines[0][what].mean.keys()]];
      for (const l of p.lines) {
        const { mean, std } = l[what];
        series.push({ label: `${l.label} (${l.alices} Alices)`, stroke: l.color, width: 2 },
          { label: "+std", stroke: l.color, width: 0.6, dash: [3, 3] },
          { label: "−std", stroke: l.color, width: 0.6, dash: [3, 3] });
        data.push(mean, mean.map((m, i) => m + std[i]), mean.map((m, i) => m - std[i]));
      }
      return chart(`${p.name}: ${ylabel}`, 560, 300, series, data, { xlabel: "Alice's steps observed", ylabel });
    }));
  return el("div", { class: "charts" }, ...charts);
}
