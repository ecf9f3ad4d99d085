// travd's small SVG charting: line charts with bands, points, threshold
// lines and shaded zones, and horizontal bar charts. No dependencies; every
// mark carries its numbers as data-* attributes so tests and tooltips can
// read exactly what was drawn.

const SVG = "http://www.w3.org/2000/svg";

/** An SVG element with attributes. */
export function el(name, attrs = {}, text) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) {
    if (v !== undefined && v !== null) e.setAttribute(k, String(v));
  }
  if (text !== undefined) e.textContent = text;
  return e;
}

/** About `count` round tick values covering [lo, hi]. */
export function ticks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) {
    out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  }
  return out;
}

function extent(values, pad = 0.05) {
  const finite = values.filter(Number.isFinite);
  if (finite.length === 0) return [0, 1];
  let lo = Math.min(...finite);
  let hi = Math.max(...finite);
  if (hi === lo) { lo -= 0.5; hi += 0.5; }
  const span = hi - lo;
  return [lo - span * pad, hi + span * pad];
}

function fmt(v) {
  const a = Math.abs(v);
  if (a === 0) return "0";
  if (a >= 1000) return v.toFixed(0);
  if (a >= 10) return v.toFixed(1).replace(/\.0$/, "");
  return String(Number(v.toPrecision(3)));
}

/**
 * A line chart. `spec`: { width, height, title, xLabel, yLabel, x: [lo, hi],
 * y: [lo, hi] (optional), layers: [...] } where a layer is one of
 *   { type: "band", x, lo, hi, cls, data }     filled area between lo and hi
 *   { type: "line", x, y, cls, data }          polyline
 *   { type: "points", x, y, cls, data }        circles
 *   { type: "hline", y, cls, label }           horizontal line
 *   { type: "hzone", y0, y1, cls, label }      shaded horizontal zone
 *   { type: "xzone", x0, x1, cls }             shaded vertical zone
 * `data` is copied to data-* attributes of the layer's element.
 */
export function lineChart(spec) {
  const width = spec.width || 460;
  const height = spec.height || 280;
  const m = { top: 12, right: 14, bottom: 40, left: 56 };
  const [x0, x1] = spec.x;
  const yValues = [];
  for (const l of spec.layers) {
    if (l.type === "band") yValues.push(...l.lo, ...l.hi);
    if (l.type === "line" || l.type === "points") yValues.push(...l.y);
    if (l.type === "hline") yValues.push(l.y);
  }
  const [y0, y1] = spec.y || extent(yValues);
  const px = (x) => m.left + ((x - x0) / (x1 - x0)) * (width - m.left - m.right);
  const py = (y) => height - m.bottom - ((y - y0) / (y1 - y0)) * (height - m.top - m.bottom);
  const clampY = (y) => Math.min(Math.max(y, y0), y1);
  const svg = el("svg", {
    width, height, viewBox: `0 0 ${width} ${height}`, role: "img",
    "aria-label": spec.title || "chart", class: spec.cls || "chart",
  });
  const clipId = `clip-${Math.random().toString(36).slice(2)}`;
  const defs = el("defs");
  const clip = el("clipPath", { id: clipId });
  clip.append(el("rect", { x: m.left, y: m.top, width: width - m.left - m.right, height: height - m.top - m.bottom }));
  defs.append(clip);
  svg.append(defs);
  const grid = el("g", { class: "grid" });
  const axis = el("g", { class: "axis" });
  for (const t of ticks(x0, x1, 6)) {
    grid.append(el("line", { class: "gridline", x1: px(t), x2: px(t), y1: m.top, y2: height - m.bottom }));
    axis.append(el("text", { x: px(t), y: height - m.bottom + 14, "text-anchor": "middle" }, fmt(t)));
  }
  for (const t of ticks(y0, y1, 5)) {
    grid.append(el("line", { class: "gridline", x1: m.left, x2: width - m.right, y1: py(t), y2: py(t) }));
    axis.append(el("text", { x: m.left - 6, y: py(t) + 4, "text-anchor": "end" }, fmt(t)));
  }
  axis.append(el("line", { x1: m.left, x2: width - m.right, y1: height - m.bottom, y2: height - m.bottom }));
  axis.append(el("line", { x1: m.left, x2: m.left, y1: m.top, y2: height - m.bottom }));
  if (spec.xLabel) axis.append(el("text", { x: (m.left + width - m.right) / 2, y: height - 6, "text-anchor": "middle" }, spec.xLabel));
  if (spec.yLabel) {
    axis.append(el("text", {
      x: 12, y: (m.top + height - m.bottom) / 2, "text-anchor": "middle",
      transform: `rotate(-90 12 ${(m.top + height - m.bottom) / 2})`,
    }, spec.yLabel));
  }
  svg.append(grid);
  const plot = el("g", { "clip-path": `url(#${clipId})` });
  const labels = el("g", { class: "legend" });
  for (const l of spec.layers) {
    const data = {};
    for (const [k, v] of Object.entries(l.data || {})) data[`data-${k}`] = v;
    if (l.type === "hzone") {
      const top = py(clampY(Math.max(l.y0, l.y1)));
      const bottom = py(clampY(Math.min(l.y0, l.y1)));
      plot.append(el("rect", { class: l.cls, x: m.left, y: top, width: width - m.left - m.right, height: Math.max(0, bottom - top), ...data }));
      if (l.label) labels.append(el("text", { x: width - m.right - 4, y: top + 12, "text-anchor": "end" }, l.label));
    } else if (l.type === "xzone") {
      plot.append(el("rect", { class: l.cls, x: px(l.x0), y: m.top, width: Math.max(0, px(l.x1) - px(l.x0)), height: height - m.top - m.bottom, ...data }));
    } else if (l.type === "band") {
      const upper = l.x.map((x, i) => `${px(x)},${py(l.hi[i])}`);
      const lower = l.x.map((x, i) => `${px(x)},${py(l.lo[i])}`).reverse();
      plot.append(el("path", { class: l.cls || "band", d: `M${upper.join("L")}L${lower.join("L")}Z`, ...data }));
    } else if (l.type === "line") {
      const d = l.x.map((x, i) => `${i ? "L" : "M"}${px(x)},${py(l.y[i])}`).join("");
      plot.append(el("path", { class: l.cls || "mean", d, ...data }));
    } else if (l.type === "points") {
      const g = el("g", { class: l.cls || "samples", ...data });
      l.x.forEach((x, i) => g.append(el("circle", { class: "sample", cx: px(x), cy: py(l.y[i]), r: 3 })));
      plot.append(g);
    } else if (l.type === "hline") {
      plot.append(el("line", { class: l.cls || "threshold", x1: m.left, x2: width - m.right, y1: py(l.y), y2: py(l.y), ...data }));
      if (l.label) labels.append(el("text", { x: m.left + 4, y: py(l.y) - 4 }, l.label));
    }
  }
  svg.append(plot, axis, labels);
  return svg;
}

/**
 * Horizontal bars on [0, max]. `spec`: { width, title, max, items: [{ label,
 * value, cls, data }], marker: { value, label } }.
 */
export function barChart(spec) {
  const width = spec.width || 460;
  const row = 22;
  const m = { top: spec.marker ? 18 : 8, right: 56, bottom: 26, left: 150 };
  const height = m.top + m.bottom + row * Math.max(spec.items.length, 1);
  const max = spec.max || Math.max(1e-12, ...spec.items.map((i) => i.value));
  const px = (v) => m.left + (Math.max(0, v) / max) * (width - m.left - m.right);
  const svg = el("svg", { width, height, viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": spec.title || "bars" });
  const axis = el("g", { class: "axis" });
  for (const t of ticks(0, max, 4)) {
    svg.append(el("line", { class: "gridline", x1: px(t), x2: px(t), y1: m.top, y2: height - m.bottom }));
    axis.append(el("text", { x: px(t), y: height - m.bottom + 14, "text-anchor": "middle" }, fmt(t)));
  }
  spec.items.forEach((item, i) => {
    const y = m.top + i * row;
    const data = {};
    for (const [k, v] of Object.entries(item.data || {})) data[`data-${k}`] = v;
    svg.append(el("text", { x: m.left - 6, y: y + row / 2 + 4, "text-anchor": "end" }, item.label));
    svg.append(el("rect", { class: item.cls, x: m.left, y: y + 3, width: Math.max(0, px(item.value) - m.left), height: row - 6, ...data }));
    svg.append(el("text", { class: "bar-value", x: px(item.value) + 4, y: y + row / 2 + 4 }, item.value.toFixed(3)));
  });
  if (spec.marker) {
    svg.append(el("line", { class: "threshold", x1: px(spec.marker.value), x2: px(spec.marker.value), y1: m.top, y2: height - m.bottom }));
    axis.append(el("text", { x: px(spec.marker.value), y: 12, "text-anchor": "middle" }, spec.marker.label));
  }
  svg.append(axis);
  return svg;
}
