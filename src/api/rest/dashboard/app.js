// The travd dashboard: reads the REST API, draws SVG, and follows the
// mission's server-sent events so new samples and model versions appear
// without a reload.

import { lineChart, barChart } from "./chart.js";
import { loadMaps, refreshMap } from "./map.js";

// Past the library's steepest traverses (about 30 degrees), so that the
// extrapolated run of each curve shows, shaded.
const PITCH = { from: 0, to: 40, step: 0.5 };
const UNITS = { slip: "slip ratio", power: "power (W)" };
const SAMPLE_FIELD = { slip: "slip", power: "power_w" };
const TOKEN_KEY = "travd-token";

const $ = (id) => document.getElementById(id);
const state = { mission: null, record: null, follow: null, timers: new Map() };

function h(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "dataset") Object.assign(e.dataset, v);
    else if (v !== undefined && v !== null) e.setAttribute(k, String(v));
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function say(text) { $("message").textContent = text || ""; }

function headers() {
  const token = sessionStorage.getItem(TOKEN_KEY);
  return token ? { Authorization: `Bearer ${token}` } : {};
}

class NotReady extends Error {}

/** GET a JSON resource; 401 asks for a token, 409 means "not fitted yet". */
async function api(path) {
  const r = await fetch(path, { headers: headers() });
  if (r.status === 401 || r.status === 403) {
    $("token-form").hidden = false;
    throw new Error(r.status === 401 ? "this travd needs an API token" : "the token may not read this");
  }
  if (r.status === 409) throw new NotReady(path);
  if (!r.ok) {
    const problem = await r.json().catch(() => ({}));
    throw new Error(problem.detail || `${path}: HTTP ${r.status}`);
  }
  return r.json();
}

/** POST a JSON body; errors as `api` reports them. */
async function post(path, body) {
  const r = await fetch(path, {
    method: "POST",
    headers: { ...headers(), "content-type": "application/json" },
    body: JSON.stringify(body),
  });
  if (r.status === 409) throw new NotReady(path);
  if (!r.ok) {
    const problem = await r.json().catch(() => ({}));
    throw new Error(problem.detail || `${path}: HTTP ${r.status}`);
  }
  return r.json();
}

/** GET an image (with the token, which an <img> cannot send) as a Blob. */
async function blob(path) {
  const r = await fetch(path, { headers: headers() });
  if (r.status === 409) throw new NotReady(path);
  if (!r.ok) {
    const problem = await r.json().catch(() => ({}));
    throw new Error(problem.detail || `${path}: HTTP ${r.status}`);
  }
  return r.blob();
}

/** What the map section borrows from the page. */
const io = { api, post, blob, h, say, thresholds: () => thresholds() };

const curveQuery = (index, extra = "") =>
  `index=${index}&from=${PITCH.from}&to=${PITCH.to}&step=${PITCH.step}${extra}`;

function figure(caption, svg, attrs = {}) {
  return h("figure", attrs, h("figcaption", {}, caption), svg);
}

// ---- the source library ------------------------------------------------

async function referenceFigure(domain, index) {
  const holder = h("div", { class: "reference", dataset: { domain, index } });
  const draw = async () => {
    try {
      // The status first: asking for a curve before the first fit is a 409.
      const view = await api(`/v1/domains/${encodeURIComponent(domain)}/models/${index}`);
      if (!view.model) throw new NotReady(domain);
      const c = await api(`/v1/domains/${encodeURIComponent(domain)}/curve?${curveQuery(index)}`);
      const x = c.points.map((p) => p.x[0]);
      const mean = c.points.map((p) => p.mean);
      const lo = c.points.map((p) => p.mean - 2 * p.sd);
      const hi = c.points.map((p) => p.mean + 2 * p.sd);
      const svg = lineChart({
        width: 300, height: 190, x: [PITCH.from, PITCH.to], xLabel: "pitch (deg)", yLabel: UNITS[index],
        title: `${domain} ${index} reference`,
        layers: [
          { type: "band", x, lo, hi, cls: "band", data: { domain, index } },
          { type: "line", x, y: mean, cls: "mean", data: { domain, index, x: x.join(","), mean: mean.join(","), version: c.data_version } },
        ],
      });
      holder.replaceChildren(figure(`${domain}: ${index} (mean, 2 sd)`, svg));
    } catch (e) {
      if (e instanceof NotReady) {
        holder.replaceChildren(h("p", { class: "muted" }, `${domain} ${index}: reference being fitted`));
        // Only a fit in progress is polled; everything else is event driven.
        setTimeout(draw, 3000);
      } else {
        holder.replaceChildren(h("p", {}, `${domain} ${index}: ${e.message}`));
      }
    }
  };
  await draw();
  return holder;
}

async function loadLibrary() {
  const domains = await api("/v1/domains");
  const rows = domains.map((d) =>
    h("tr", { dataset: { domain: d.name } },
      h("td", {}, d.name), h("td", { class: "n-samples" }, d.n_samples), h("td", {}, d.n_anchors),
      h("td", {}, d.data_version), h("td", {}, d.description)));
  $("library-table").replaceChildren(
    h("table", { id: "library" },
      h("thead", {}, h("tr", {}, h("th", {}, "surface"), h("th", {}, "samples"), h("th", {}, "anchors"),
        h("th", {}, "data version"), h("th", {}, "description"))),
      h("tbody", {}, ...rows)));
  const figures = await Promise.all(
    domains.flatMap((d) => ["slip", "power"].map((index) => referenceFigure(d.name, index))));
  $("library-charts").replaceChildren(...figures);
}

// ---- a mission -----------------------------------------------------------

function thresholds() {
  const y = Number($("y-threshold").value);
  const p = Number($("p-threshold").value);
  return { y: Number.isFinite(y) ? y : 0.6, p: Number.isFinite(p) && p >= 0 && p <= 1 ? p : 0.5 };
}

function slot(id, cls) {
  let e = document.getElementById(id);
  if (!e) {
    e = h("div", { id, class: cls || "" });
  }
  return e;
}

async function loadSummary(id) {
  const [record, samples] = await Promise.all([
    api(`/v1/missions/${encodeURIComponent(id)}`),
    // One page of up to 10,000 samples is drawn; the count is the total.
    api(`/v1/missions/${encodeURIComponent(id)}/samples?limit=10000`),
  ]);
  state.record = record;
  state.samples = samples.samples;
  const versions = Object.keys(record.indices).map((index) =>
    h("span", { id: `version-${index}`, class: "version", dataset: { index } }, `${index}: …`));
  $("mission-summary").replaceChildren(
    h("p", {},
      h("strong", {}, record.name), ` (${record.id}), on `, record.sources.join(", "), "; inputs ",
      h("span", { id: "mission-features" }, record.features.join(", ")), ". ",
      h("span", { id: "sample-count", dataset: { count: samples.total } }, samples.total),
      " in-situ samples. Models: ", ...versions.flatMap((v, i) => (i ? [", ", v] : [v]))));
}

async function loadIndex(id, index) {
  const model = await api(`/v1/missions/${encodeURIComponent(id)}/models/${index}`);
  const badge = $(`version-${index}`);
  if (badge) {
    badge.textContent = `${index} v${model.version} ${model.status}, trained on ${model.trained_on}`;
    badge.dataset.version = model.version;
    badge.dataset.status = model.status;
    badge.className = `version status-${model.status}`;
  }
  const charts = $("mission-charts");
  const bars = $("mission-bars");
  const curveSlot = slot(`curve-${index}`, "curve");
  const riskSlot = slot("risk-slip", "curve");
  const barSlot = slot(`bars-${index}`, "bars");
  const historySlot = slot(`history-${index}`, "history");
  if (!curveSlot.isConnected) charts.append(curveSlot);
  if (index === "slip" && !riskSlot.isConnected) charts.append(riskSlot);
  if (!barSlot.isConnected) bars.append(barSlot);
  if (!historySlot.isConnected) $("mission-history").append(historySlot);
  drawHistory(historySlot, index, model);
  if (model.version === 0 || !model.model) {
    const why = model.error ? `: ${model.error}` : "";
    curveSlot.replaceChildren(h("p", {}, `${index}: no model yet (${model.status}${why})`));
    barSlot.replaceChildren();
    if (index === "slip") riskSlot.replaceChildren();
    return;
  }
  drawBars(barSlot, index, model.model);
  const t = thresholds();
  const curve = await api(`/v1/missions/${encodeURIComponent(id)}/curve?${curveQuery(index, index === "slip" ? `&y_threshold=${t.y}` : "")}`);
  const advice = index === "slip"
    ? await post(`/v1/missions/${encodeURIComponent(id)}/next-samples`, NEXT_SAMPLES).catch(() => null)
    : null;
  drawCurve(curveSlot, index, curve, advice);
  if (index === "slip") drawRisk(riskSlot, curve, t);
}

// What the slip chart asks the sampling advisor: the three most
// informative safe slopes of 0-12 degrees, with the default bound and
// inputs of interest.
const NEXT_SAMPLES = { index: "slip", candidate_slopes: { from: 0, to: 12, step: 0.5 }, count: 3 };

// The suggestions as a layer of the curve's chart: each drawn on the
// curve's mean at its slope (the grid point nearest it).
function suggestionLayer(curve, x, advice) {
  const picks = advice.suggestions;
  const nearest = (p) => x.reduce((best, v, i) => (Math.abs(v - p) < Math.abs(x[best] - p) ? i : best), 0);
  return {
    type: "points",
    x: picks.map((s) => s.x[0]),
    y: picks.map((s) => curve.points[nearest(s.x[0])].mean),
    cls: "suggested",
    data: {
      "model-version": advice.model_version,
      x: picks.map((s) => s.x[0]).join(","),
      score: picks.map((s) => s.score).join(","),
    },
  };
}

function drawCurve(holder, index, curve, advice) {
  const x = curve.points.map((p) => p.x[0]);
  const mean = curve.points.map((p) => p.mean);
  const lo = curve.points.map((p) => p.interval95[0]);
  const hi = curve.points.map((p) => p.interval95[1]);
  const field = SAMPLE_FIELD[index];
  const measured = (state.samples || []).filter((s) => s[field] !== undefined && s[field] !== null);
  const svg = lineChart({
    width: 440, height: 280, x: [PITCH.from, PITCH.to], xLabel: "pitch (deg)", yLabel: UNITS[index],
    title: `${index} prediction`,
    layers: [
      ...extrapolatedZones(curve, x),
      { type: "band", x, lo, hi, cls: "band", data: { index, lower: lo.join(","), upper: hi.join(",") } },
      { type: "line", x, y: mean, cls: "mean", data: { index, "model-version": curve.model_version, x: x.join(","), mean: mean.join(",") } },
      { type: "points", x: measured.map((s) => s.pitch_deg), y: measured.map((s) => s[field]), cls: "samples", data: { index, count: measured.length } },
      ...(advice ? [suggestionLayer(curve, x, advice)] : []),
    ],
  });
  const held = ((state.record && state.record.features) || []).filter((f) => f !== "pitch_deg");
  const at = held.length ? ` at ${held.map((f) => `${f} = 0`).join(", ")}` : "";
  const shaded = curve.extrapolated.length ? "; shaded: no data surrounds it (extrapolated)" : "";
  const next = advice && advice.suggestions.length
    ? `; rings: where to sample next (${advice.suggestions.map((s) => `${s.x[0]} deg, score ${s.score.toFixed(2)}`).join("; ")})`
    : "";
  holder.replaceChildren(figure(`${index}: mixture mean and 95% interval${at}, v${curve.model_version}; dots: in-situ samples${shaded}${next}`, svg));
}

// One shaded zone per run of consecutive extrapolated grid points, from the
// run's first pitch to its last.
function extrapolatedZones(curve, x) {
  const zones = [];
  let start = null;
  curve.extrapolated.forEach((i, k) => {
    if (start === null) start = i;
    const next = curve.extrapolated[k + 1];
    if (next !== i + 1) {
      zones.push({ type: "xzone", x0: x[start], x1: x[i], cls: "zone-extrapolated", data: { from: x[start], to: x[i] } });
      start = null;
    }
  });
  return zones;
}

function drawRisk(holder, curve, t) {
  const x = curve.points.map((p) => p.x[0]);
  const p = curve.points.map((q) => q.p_risk);
  const layers = [
    { type: "hzone", y0: t.p, y1: 1, cls: "zone-high", label: "High" },
    { type: "hzone", y0: 0, y1: t.p, cls: "zone-low", label: "Low" },
  ];
  // Shade the slopes classified High.
  let start = null;
  x.forEach((xi, i) => {
    const high = p[i] >= t.p;
    if (high && start === null) start = xi;
    if ((!high || i === x.length - 1) && start !== null) {
      layers.push({ type: "xzone", x0: start, x1: high ? xi : x[i - 1], cls: "zone-high", data: { from: start } });
      start = null;
    }
  });
  layers.push(
    { type: "hline", y: t.p, cls: "threshold", label: `p_th = ${t.p}`, data: { "p-threshold": t.p } },
    { type: "line", x, y: p, cls: "mean", data: { index: "risk", "model-version": curve.model_version, x: x.join(","), p: p.join(",") } });
  const svg = lineChart({
    width: 440, height: 280, x: [PITCH.from, PITCH.to], y: [0, 1], xLabel: "pitch (deg)",
    yLabel: `P(slip >= ${curve.y_threshold})`, title: "risk", layers,
  });
  holder.replaceChildren(figure(`risk: P(slip >= ${curve.y_threshold}) along the slope, High where >= p_th`, svg));
}

/**
 * One bar per source. A method with one component per source (paper,
 * refined) shows its lam; a method that spreads a source over several lam
 * (marginal, stacking) shows the weight-averaged lam, the posterior mean.
 * A source with no weight keeps the lam of its single component, or none.
 */
export function perSource(components) {
  const sources = new Map();
  for (const c of components) {
    const s = sources.get(c.source) || { source: c.source, weight: 0, weighted: 0, lambdas: [] };
    s.weight += c.weight;
    s.weighted += c.weight * c.lambda;
    s.lambdas.push(c.lambda);
    sources.set(c.source, s);
  }
  return [...sources.values()].map((s) => ({
    source: s.source,
    weight: s.weight,
    components: s.lambdas.length,
    lambda: s.weight > 0 ? s.weighted / s.weight : s.lambdas.length === 1 ? s.lambdas[0] : null,
  }));
}

/** A share in [0, 1] as a percentage with one decimal. */
function percent(share) {
  return `${(100 * share).toFixed(1)}%`;
}

function drawBars(holder, index, exported) {
  const sources = perSource(exported.components || []);
  const items = (kind) => sources.filter((s) => s[kind] !== null).map((s) => ({
    label: s.source,
    value: s[kind],
    cls: `bar-${kind}${kind === "lambda" && s.lambda < exported.lambda_threshold ? " bar-off" : ""}`,
    data: { index, source: s.source, value: s[kind], components: s.components },
  }));
  const spread = sources.some((s) => s.components > 1);
  // The weight the mixture gives "no source is similar" (0 when guarded).
  const dissimilar = exported.dissimilar_weight || 0;
  // The weight on target noise grown beyond the mission's samples (0: none).
  const grown = exported.grown_noise_weight || 0;
  const grownText = grown > 0 ? `; noise grown beyond the samples: ${percent(grown)}` : "";
  const what = spread ? "posterior mean lam per source" : "lam per source";
  holder.replaceChildren(
    figure(`${index}: ${what} (${exported.method}; dashed: lam_th)`,
      barChart({ max: 1, items: items("lambda"), marker: { value: exported.lambda_threshold, label: `lam_th ${exported.lambda_threshold}` } }),
      { class: "lambda-bars", "data-index": index }),
    figure(`${index}: mixture weight per source; no similar source (lam < lam_th): ${percent(dissimilar)}${grownText}`,
      barChart({ max: 1, items: items("weight") }),
      { class: "weight-bars", "data-index": index, "data-dissimilar": dissimilar, "data-grown-noise": grown }));
}

function drawHistory(holder, index, model) {
  const rows = model.history.slice().reverse().map((v) =>
    h("tr", { dataset: { version: v.version, index } },
      h("td", {}, `v${v.version}`),
      h("td", {}, new Date(v.trained_at).toLocaleString()),
      h("td", {}, v.trained_on),
      h("td", {}, v.objective.toFixed(3))));
  holder.replaceChildren(
    h("h4", {}, index),
    h("table", { class: "history", dataset: { index } },
      h("thead", {}, h("tr", {}, h("th", {}, "version"), h("th", {}, "trained"), h("th", {}, "samples"), h("th", {}, "objective (CV log-lik)"))),
      h("tbody", {}, ...rows)));
}

async function loadMission(id) {
  state.mission = id;
  $("mission-charts").replaceChildren();
  $("mission-bars").replaceChildren();
  $("mission-history").replaceChildren();
  await loadSummary(id);
  // Slots in a fixed order, whichever index answers first.
  for (const index of Object.keys(state.record.indices)) {
    $("mission-charts").append(slot(`curve-${index}`, "curve"));
    if (index === "slip") $("mission-charts").append(slot("risk-slip", "curve"));
    $("mission-bars").append(slot(`bars-${index}`, "bars"));
    $("mission-history").append(slot(`history-${index}`, "history"));
  }
  await Promise.all(Object.keys(state.record.indices).map((index) => loadIndex(id, index)));
  await loadRoute(id);
  // A layer before the first slip model would be refused (409).
  const slip = $("version-slip");
  const ready = Boolean(slip && slip.dataset.version && slip.dataset.version !== "0");
  await loadMaps(id, io, ready).catch((e) => say(`map: ${e.message}`));
}

/** Coalesces bursts of events into one refresh per kind. */
function soon(key, action) {
  clearTimeout(state.timers.get(key));
  state.timers.set(key, setTimeout(() => action().catch((e) => say(e.message)), 200));
}

// ---- a route ----------------------------------------------------------------

/** "40@6, 30@12" as segments; a bad entry is named. */
export function parseSegments(text) {
  return text.split(",").map((part, i) => {
    const [length, pitch] = part.split("@").map((v) => Number(v.trim()));
    if (!(length > 0) || !Number.isFinite(pitch)) {
      throw new Error(`route segment ${i + 1} ("${part.trim()}"): write length@pitch, e.g. 40@6`);
    }
    return { length_m: length, pitch_deg: pitch };
  });
}

/**
 * The route the form describes, at the page's slip threshold; a mission
 * that models roll or roughness gets them at 0 (a straight climb on a
 * smooth bed), as its curves are drawn.
 */
export function routeRequest() {
  const features = (state.record && state.record.features) || ["pitch_deg"];
  const level = Object.fromEntries(features.filter((f) => f !== "pitch_deg").map((f) => [f, 0]));
  return {
    speed_m_s: Number($("route-speed").value),
    y_threshold: thresholds().y,
    segments: parseSegments($("route-segments").value).map((s) => ({ ...s, ...level })),
  };
}

/** Each segment's value held over its length, for a step profile. */
function steps(ends, values) {
  const x = [];
  const y = [];
  values.forEach((v, j) => {
    x.push(j ? ends[j - 1] : 0, ends[j]);
    y.push(v, v);
  });
  return { x, y };
}

const show = (v, digits = 3) => (v === null || v === undefined ? "infinite" : Number(v.toPrecision(digits)));

async function loadRoute(id) {
  const holder = $("route-charts");
  const summary = $("route-summary");
  const slip = $("version-slip");
  if (!slip || slip.dataset.version === undefined || slip.dataset.version === "0") {
    holder.replaceChildren();
    summary.textContent = "route: no slip model yet";
    return;
  }
  let answer;
  try {
    answer = await post(`/v1/missions/${encodeURIComponent(id)}/route`, routeRequest());
  } catch (e) {
    holder.replaceChildren();
    summary.textContent = e instanceof NotReady ? "route: no slip model yet" : `route: ${e.message}`;
    return;
  }
  const segs = answer.segments;
  const ends = [];
  segs.reduce((d, s) => { ends.push(d + s.length_m); return d + s.length_m; }, 0);
  const total = ends[ends.length - 1];
  const t = thresholds();
  const riskSvg = lineChart({
    width: 440, height: 260, x: [0, total], y: [0, 1], xLabel: "distance along the route (m)",
    yLabel: `P(slip >= ${answer.y_threshold})`, title: "route risk",
    layers: [
      { type: "hline", y: t.p, cls: "threshold", label: `p_th = ${t.p}` },
      { type: "line", ...steps(ends, segs.map((s) => s.p_risk)), cls: "mean",
        data: { index: "route-risk", p: segs.map((s) => s.p_risk).join(","), ends: ends.join(",") } },
    ],
  });
  const charts = [figure(`risk per segment; the whole route: P(some climb reaches ${answer.y_threshold}) = ${show(answer.p_risk)}`, riskSvg, { id: "route-risk" })];
  const energy = segs.map((s) => s.energy_j);
  if (energy.every((e) => e && e.lower !== null && e.upper !== null && e.median !== null)) {
    const lo = steps(ends, energy.map((e) => e.lower / 1000));
    const hi = steps(ends, energy.map((e) => e.upper / 1000));
    const energySvg = lineChart({
      width: 440, height: 260, x: [0, total], xLabel: "distance along the route (m)", yLabel: "energy (kJ)",
      title: "route energy",
      layers: [
        { type: "band", x: lo.x, lo: lo.y, hi: hi.y, cls: "band" },
        { type: "line", ...steps(ends, energy.map((e) => e.median / 1000)), cls: "mean",
          data: { index: "route-energy", median: energy.map((e) => e.median).join(",") } },
      ],
    });
    charts.push(figure("energy per segment: median and 95% interval", energySvg, { id: "route-energy" }));
  }
  holder.replaceChildren(...charts);
  const riskiest = answer.riskiest_segment;
  summary.textContent = `${segs.length} segments, ${total} m: safe (no climb reaching slip ${answer.y_threshold}) with probability ` +
    `${show(answer.p_safe.p)} ± ${show(answer.p_safe.standard_error, 2)} from the joint predictive; stuck ${show(answer.p_stuck.p)}; ` +
    `time ${show(answer.time_s.median)} s [${show(answer.time_s.lower)}, ${show(answer.time_s.upper)}]` +
    (answer.energy_j ? `; energy ${show(answer.energy_j.median / 1000)} kJ` : "") +
    (riskiest !== null && riskiest !== undefined ? `; riskiest: segment ${riskiest + 1}` : "") + ".";
  summary.dataset.pRisk = answer.p_risk;
}

// ---- live updates: server-sent events over fetch (so the token is sent) --

function setLive(on) {
  const live = $("live");
  live.textContent = on ? "live" : "reconnecting";
  live.className = `live ${on ? "on" : "off"}`;
}

function onEvent(id, name, data) {
  if (id !== state.mission) return;
  if (name === "samples") {
    soon("samples", async () => {
      await loadSummary(id);
      await Promise.all(Object.keys(state.record.indices).map((index) => loadIndex(id, index)));
    });
  } else if (name === "model") {
    // The route uses both indices' models: redrawn once this one is shown.
    soon(`model-${data.index}`, async () => {
      await loadIndex(id, data.index);
      await loadRoute(id);
      await refreshMap();
    });
  } else if (name === "resync") {
    soon("all", () => loadMission(id));
  }
}

async function follow(id) {
  if (state.follow) state.follow.abort();
  const control = new AbortController();
  state.follow = control;
  let wait = 500;
  let first = true;
  while (!control.signal.aborted) {
    try {
      const r = await fetch(`/v1/missions/${encodeURIComponent(id)}/events`, { headers: headers(), signal: control.signal });
      if (!r.ok) throw new Error(`events: HTTP ${r.status}`);
      const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
      let buffer = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += value;
        let end;
        while ((end = buffer.indexOf("\n\n")) >= 0) {
          const block = buffer.slice(0, end);
          buffer = buffer.slice(end + 2);
          let name = "message";
          let data = "";
          for (const line of block.split("\n")) {
            if (line.startsWith("event:")) name = line.slice(6).trim();
            else if (line.startsWith("data:")) data += line.slice(5).trim();
          }
          if (name === "ready") {
            setLive(true);
            wait = 500;
            // Changes made while disconnected are read now.
            if (!first) onEvent(id, "resync", {});
            first = false;
          } else if (data) {
            onEvent(id, name, JSON.parse(data));
          }
        }
      }
    } catch (e) {
      if (control.signal.aborted) return;
    }
    setLive(false);
    await new Promise((r) => setTimeout(r, wait));
    wait = Math.min(wait * 2, 10000);
  }
}

// ---- start -----------------------------------------------------------------

async function chooseMission(id) {
  const url = new URL(location.href);
  url.searchParams.set("mission", id);
  history.replaceState(null, "", url);
  await loadMission(id);
  follow(id);
}

async function start() {
  say("");
  const missions = await api("/v1/missions");
  const select = $("mission-select");
  select.replaceChildren(...missions.map((m) => h("option", { value: m.id }, `${m.id}: ${m.name}`)));
  const wanted = new URLSearchParams(location.search).get("mission");
  const id = missions.some((m) => m.id === wanted) ? wanted : missions[0] && missions[0].id;
  const library = loadLibrary().catch((e) => say(e.message));
  if (id) {
    select.value = id;
    await chooseMission(id);
  } else {
    $("mission-summary").replaceChildren(h("p", {}, "No mission yet: create one with POST /v1/missions."));
  }
  await library;
  document.body.dataset.loaded = "true";
}

$("mission-select").addEventListener("change", (e) => chooseMission(e.target.value).catch((err) => say(err.message)));
for (const input of ["y-threshold", "p-threshold"]) {
  $(input).addEventListener("change", () => {
    if (state.mission) soon("model-slip", () => loadIndex(state.mission, "slip"));
  });
}
$("route-form").addEventListener("submit", (e) => {
  e.preventDefault();
  if (state.mission) loadRoute(state.mission).catch((err) => say(err.message));
});
$("token-form").addEventListener("submit", (e) => {
  e.preventDefault();
  sessionStorage.setItem(TOKEN_KEY, $("token").value);
  $("token-form").hidden = true;
  start().catch((err) => say(err.message));
});
start().catch((e) => say(e.message));
