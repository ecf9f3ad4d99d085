// The dashboard's map: a layer of a library map under the mission's
// current models (the layers endpoint's PNG heat map with its legend),
// start and goal picked on it, and the plan within a risk budget drawn
// over it with the cost-risk front of the paths tried. Redrawn on each
// model version.

// The PNG's cell size: as the server draws it (src/service/layer_images.rs,
// PNG_TARGET_SIDE and PNG_MAX_CELL_PX), whole pixels per cell.
const cellPixels = (rows, cols) => Math.min(16, Math.max(1, Math.floor(512 / Math.max(rows, cols))));
const SVG = "http://www.w3.org/2000/svg";

const $ = (id) => document.getElementById(id);
const view = { mission: null, map: null, picks: [], image: null, io: null };

function svg(tag, attrs = {}) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  return e;
}

/** Map coordinates of a click on the overlay. */
function mapPoint(event, map, overlay) {
  const box = overlay.getBoundingClientRect();
  const fx = (event.clientX - box.left) / box.width;
  const fy = (event.clientY - box.top) / box.height;
  return [map.origin_x + fx * map.cols * map.cell_size_m, map.origin_y - fy * map.rows * map.cell_size_m];
}

/** The overlay's pixel of a map point. */
function pixel([x, y], map, px) {
  return [((x - map.origin_x) / map.cell_size_m) * px, ((map.origin_y - y) / map.cell_size_m) * px];
}

function drawPicks(overlay, map, px) {
  overlay.querySelectorAll("circle.pick").forEach((c) => c.remove());
  view.picks.forEach((p, i) => {
    const [cx, cy] = pixel(p, map, px);
    overlay.append(svg("circle", { class: `pick ${i ? "goal" : "start"}`, cx, cy, r: 5 }));
  });
  $("map-hint").textContent = view.picks.length < 2
    ? `Click the map for the ${view.picks.length ? "goal" : "start"}.`
    : `start (${view.picks[0].map((v) => v.toFixed(1)).join(", ")}), goal (${view.picks[1].map((v) => v.toFixed(1)).join(", ")}): plan, or click again for a new start.`;
}

/** Fetches and shows the chosen layer as a PNG, with the overlay on its map part. */
async function drawLayer() {
  const { io } = view;
  const name = $("map-select").value;
  if (!view.mission || !name) return;
  const map = await io.api(`/v1/maps/${encodeURIComponent(name)}`);
  view.map = map;
  const layer = $("map-layer").value;
  const y = io.thresholds().y;
  const blob = await io.blob(`/v1/missions/${encodeURIComponent(view.mission)}/maps/${encodeURIComponent(name)}/layers/${layer}?format=png&y_threshold=${y}`);
  const px = cellPixels(map.rows, map.cols);
  const img = document.createElement("img");
  img.alt = `${layer} of map ${name}`;
  img.className = "layer";
  img.src = URL.createObjectURL(blob);
  img.dataset.layer = layer;
  if (view.image) URL.revokeObjectURL(view.image);
  view.image = img.src;
  const overlay = svg("svg", { class: "map-overlay", width: map.cols * px, height: map.rows * px, viewBox: `0 0 ${map.cols * px} ${map.rows * px}` });
  overlay.id = "map-overlay";
  overlay.addEventListener("click", (event) => {
    const p = mapPoint(event, map, overlay);
    view.picks = view.picks.length >= 2 ? [p] : [...view.picks, p];
    overlay.querySelectorAll("polyline.plan").forEach((l) => l.remove());
    drawPicks(overlay, map, px);
  });
  const holder = document.createElement("div");
  holder.className = "map-holder";
  holder.append(img, overlay);
  $("map-view").replaceChildren(holder);
  drawPicks(overlay, map, px);
}

/** Plans between the picks and draws the path and the front. */
async function drawPlan() {
  const { io, map } = view;
  if (!view.mission || !map) return;
  if (view.picks.length < 2) {
    $("plan-summary").textContent = "plan: click the map for a start and a goal first";
    return;
  }
  const body = {
    map: map.name,
    start: view.picks[0],
    goal: view.picks[1],
    speed_m_s: Number($("route-speed").value),
    y_threshold: io.thresholds().y,
    max_p_unsafe: Number($("plan-budget").value),
  };
  const summary = $("plan-summary");
  let plan;
  try {
    plan = await io.post(`/v1/missions/${encodeURIComponent(view.mission)}/plan`, body);
  } catch (e) {
    summary.textContent = `plan: ${e.message}`;
    delete summary.dataset.pRisk;
    return;
  }
  const px = cellPixels(map.rows, map.cols);
  const overlay = $("map-overlay");
  overlay.querySelectorAll("polyline.plan").forEach((l) => l.remove());
  const points = plan.path.coordinates.map((p) => pixel(p, map, px).join(",")).join(" ");
  const line = svg("polyline", { class: "plan", points });
  line.dataset.coordinates = plan.path.coordinates.flat().join(",");
  overlay.append(line);
  const e = plan.evaluation;
  summary.textContent = `${plan.within_budget ? "within" : "over"} the budget ${plan.max_p_unsafe}: ` +
    `joint P(some climb reaches slip ${e.y_threshold}) = ${e.p_risk.toPrecision(3)} ± ${e.p_safe.standard_error.toPrecision(2)}, ` +
    `median time ${Math.round(e.time_s.median)} s over ${plan.segments.length} legs; ${plan.front.length} paths tried.`;
  summary.dataset.pRisk = e.p_risk;
  summary.dataset.withinBudget = plan.within_budget;
  summary.dataset.request = JSON.stringify(body);
  // The mission's own slip model version (the other terrains are domains').
  summary.dataset.slipVersion = e.terrains.filter((t) => t.mission).map((t) => t.slip_version).join(",");
  const rows = plan.front.map((f) => io.h("tr", { class: f.within_budget ? "met" : "missed" },
    io.h("td", {}, f.mu.toPrecision(3)),
    io.h("td", {}, f.p_unsafe.toPrecision(3)),
    io.h("td", {}, f.independent_p_unsafe.toPrecision(3)),
    io.h("td", {}, f.cost === null ? "infinite" : Math.round(f.cost)),
    io.h("td", {}, f.within_budget ? "yes" : "no")));
  $("plan-front").replaceChildren(io.h("table", { class: "front", dataset: { count: plan.front.length } },
    io.h("thead", {}, io.h("tr", {}, io.h("th", {}, "mu (s/nat)"), io.h("th", {}, "joint P(unsafe)"),
      io.h("th", {}, "moves independent"), io.h("th", {}, "median time (s)"), io.h("th", {}, "meets budget"))),
    io.h("tbody", {}, ...rows)));
}

/**
 * The map section for mission `id`: `io` carries the page's API helpers;
 * the layer is drawn once the mission has a slip model (`ready`).
 */
export async function loadMaps(id, io, ready) {
  view.mission = id;
  view.io = io;
  view.map = null;
  const maps = await io.api("/v1/maps");
  const select = $("map-select");
  const kept = select.value;
  select.replaceChildren(...maps.map((m) => io.h("option", { value: m.name }, `${m.name} (${m.rows} x ${m.cols})`)));
  if (maps.some((m) => m.name === kept)) select.value = kept;
  $("map-section").hidden = maps.length === 0;
  if (maps.length && ready) await drawLayer();
}

/** Redraws the layer and the plan, if one was asked: a new model version. */
export async function refreshMap() {
  if (!view.mission || !$("map-select").value) return;
  await drawLayer();
  await drawPlan();
}

$("map-select").addEventListener("change", () => { view.picks = []; drawLayer().catch((e) => view.io.say(e.message)); });
$("map-layer").addEventListener("change", () => refreshMap().catch((e) => view.io.say(e.message)));
$("plan-form").addEventListener("submit", (event) => {
  event.preventDefault();
  drawPlan().catch((e) => view.io.say(e.message));
});
