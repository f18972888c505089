// Figure 1 for one Alice: per goal, arrows proportional to p(a|s,g) over each cell
// coloured by the API's measure (KL[π_g‖π_0] or log2 p(s|g)/p(s), bits; red negative,
// blue positive, clamped at ±1 as the report's palette is). Cells holding nothing.
import { el } from "./app.js";

const SVG = "http://www.w3.org/2000/svg";
const CELL = 56;
const DX = [0, 1, 0, -1], DY = [-1, 0, 1, 0];

function svg(tag, attrs = {}) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

function colour(v) {
  const t = Math.max(-1, Math.min(1, v));
  const mix = (a, b) => Math.round(255 + (b - 255) * Math.abs(t));
  return t >= 0 ? `rgb(${mix(0, 31)},${mix(0, 119)},${mix(0, 180)})` : `rgb(${mix(0, 214)},${mix(0, 39)},${mix(0, 40)})`;
}

function goalPanel(p, goal) {
  const w = p.width, h = p.height, walls = new Set(p.view.walls), goals = new Set(p.goals);
  const root = svg("svg", { width: w * CELL, height: h * CELL, viewBox: `0 0 ${w * CELL} ${h * CELL}`, class: "policy-map", "data-goal": goal });
  const defs = svg("defs");
  const marker = svg("marker", { id: `head-${goal}`, viewBox: "0 0 10 10", refX: 8, refY: 5, markerWidth: 5, markerHeight: 5, orient: "auto" });
  marker.append(svg("path", { d: "M0,0 L10,5 L0,10 z", fill: "#111" }));
  defs.append(marker);
  root.append(defs);
  for (let s = 0; s < w * h; ++s) {
    const x = (s % w) * CELL, y = Math.floor(s / w) * CELL;
    const rect = svg("rect", { x, y, width: CELL, height: CELL, stroke: "#ccc",
      fill: walls.has(s) ? "#333" : colour(p.view.heat[goal][s]) });
    const tip = svg("title");
    tip.textContent = walls.has(s) ? "wall" : `${p.view.measure}: ${p.view.heat[goal][s].toFixed(3)}`;
    rect.append(tip);
    root.append(rect);
    if (goals.has(s)) {
      const label = svg("text", { x: x + CELL / 2, y: y + CELL / 2 + 5, "text-anchor": "middle", "font-size": 14,
        "font-weight": s === p.goals[goal] ? 700 : 400 });
      label.textContent = s === p.goals[goal] ? "G" : "g";
      root.append(label);
      continue;
    }
    if (walls.has(s)) continue;
    for (let a = 0; a < 4; ++a) {
      const prob = p.pi[goal][s][a];
      if (prob <= 0.02) continue;
      const cx = x + CELL / 2, cy = y + CELL / 2, len = 0.45 * CELL * prob;
      root.append(svg("line", { x1: cx, y1: cy, x2: cx + DX[a] * len, y2: cy + DY[a] * len, stroke: "#111",
        "stroke-width": 1.8, "marker-end": `url(#head-${goal})`, class: "arrow", "data-cell": s, "data-action": p.actions[a] }));
    }
  }
  return el("figure", {}, root, el("figcaption", { text: `goal ${goal} (cell ${p.goals[goal]})` }));
}

export function drawPolicy(container, p) {
  container.append(el("p", { class: "hint", text: `Arrows ∝ p(a|s,g) (above 2%); colour: ${p.view.measure}.` }),
    el("div", { class: "policy" }, ...p.goals.map((_, g) => goalPanel(p, g))));
}
