// The farmer's UI: plain JavaScript against the REST API (/api/v1); Leaflet and Geoman
// vendored, no tiles. Each part keeps to its own section: log in, map, fields (draw, edit,
// import, orthophoto), the job form (with its live preview), jobs (live and results).
"use strict";

const API = "/api/v1";
const $ = (id) => document.getElementById(id);
let token = sessionStorage.getItem("agbot-token");
let map, fieldLayer, orthoLayer, planLayer, weedLayer, vehicleLayer, directionLayer, legend;
let fields = [];
let jobs = [];
let currentJob = null;
const live = new Map(); // each running or paused job's stream and vehicle: { events, marker, line, vehicle }
let trail = null; // the selected job's entry of `live` (or an empty one)
let progress = null; // the selected job's last progress (see showProgress)
let health = null;
let draft = null; // the field being drawn or edited: { layer, fieldId }
let abLine = null; // the AB line that fixes the sowing direction, when one is set
let pick = null; // a map-click mode: "edge" or "ab"
let abPoints = [];
let photos = new Map(); // sample_id -> photo of the current job
let weedMap = null;
let previewSeq = 0;
let previewTimer = null;
let photoTimer = null;
// lanes blue, crop rows green, turns and transits brown, samples red, way-points grey
const PLAN_COLOURS = {
  lane: "#2f6fd0", crop_row: "#3c8c3c", sample: "#c00000", waypoint: "#555555",
  boundary: "#1d3b1d", headland: "#8a5a00", cropped_area: "#3c8c3c",
};
const TRAIL_MAX = 20000; // points kept of a vehicle's trail

async function api(path, { method = "GET", body, form } = {}) {
  const headers = token ? { Authorization: `Bearer ${token}` } : {};
  let payload;
  if (form) payload = form;
  else if (body !== undefined) { headers["Content-Type"] = "application/json"; payload = JSON.stringify(body); }
  const r = await fetch(API + path, { method, headers, body: payload });
  if (r.status === 401 && path !== "/auth/token") { logout(); throw new Error("please log in again"); }
  if (r.status === 204) return null;
  const data = (r.headers.get("content-type") || "").includes("json") ? await r.json() : await r.blob();
  if (!r.ok) { const e = new Error(message(data)); e.status = r.status; e.detail = data.detail; throw e; }
  return data;
}

// an event handler's failure is shown, never left as an unhandled rejection
function safe(fn, where = "detail-error") {
  return (...args) => Promise.resolve(fn(...args)).catch((e) => {
    if (token) $(where).textContent = e.message;
  });
}

function message(data) {
  const d = data && data.detail;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) return d.map((x) => x.msg).join("; ");
  if (d && d.msg) return d.msg;
  return "the request failed";
}

// bearing [deg, clockwise from north] from a to b (L.LatLng), on the local tangent plane
function bearing(a, b) {
  const east = (b.lng - a.lng) * Math.cos((a.lat * Math.PI) / 180), north = b.lat - a.lat;
  return ((Math.atan2(east, north) * 180) / Math.PI + 360) % 360;
}

// the point `m` metres from `at` on bearing `deg`
function ahead(at, deg, m) {
  const r = (deg * Math.PI) / 180;
  return L.latLng(at.lat + (m * Math.cos(r)) / 111320,
    at.lng + (m * Math.sin(r)) / (111320 * Math.cos((at.lat * Math.PI) / 180)));
}

// --- log in and out ----------------------------------------------------------------------
$("login").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("login-error").textContent = "";
  const form = new URLSearchParams({ username: $("username").value, password: $("password").value });
  const r = await fetch(API + "/auth/token", { method: "POST", body: form });
  const data = await r.json();
  if (!r.ok) { $("login-error").textContent = message(data); return; }
  token = data.access_token;
  sessionStorage.setItem("agbot-token", token);
  safe(start)();
});

function logout() {
  token = null;
  sessionStorage.removeItem("agbot-token");
  for (const w of live.values()) w.events.close();
  live.clear(); if (vehicleLayer) vehicleLayer.clearLayers();
  clearInterval(photoTimer); clearInterval(refreshTimer);
  $("app-view").hidden = true; $("login-view").hidden = false; $("logout").hidden = true;
  $("who").textContent = "";
}
$("logout").addEventListener("click", logout);

// --- the map: a plain background, a scale bar and a north arrow ----------------------------
function setUpMap() {
  if (map) return;
  map = L.map("map", { zoomSnap: 0.25, maxZoom: 22, attributionControl: false }).setView([52, 5.6], 5);
  L.control.scale({ metric: true, imperial: false }).addTo(map);
  const North = L.Control.extend({
    onAdd() { const d = L.DomUtil.create("div", "north"); d.innerHTML = "&uarr;<br>N"; d.title = "north"; return d; },
  });
  new North({ position: "topright" }).addTo(map);
  map.createPane("ortho").style.zIndex = 250; // under the outlines and the plan
  fieldLayer = L.geoJSON(null, { style: { color: "#1d3b1d", weight: 2, fillOpacity: 0.05 }, pmIgnore: true }).addTo(map);
  // thousands of lanes, rows and cells: drawn on a canvas, not as SVG elements
  const canvas = L.canvas({ padding: 0.2 });
  planLayer = L.geoJSON(null, {
    pmIgnore: true,
    renderer: canvas,
    style: (f) => ({
      color: PLAN_COLOURS[f.properties.kind] || "#8a5a00",
      weight: f.properties.kind === "crop_row" ? 0.5 : 1.5,
      fillOpacity: 0.04,
      interactive: false,
    }),
    pointToLayer: (f, ll) => L.circleMarker(ll, {
      renderer: canvas, radius: f.properties.kind === "sample" ? 5 : 2, fillOpacity: 0.9,
      interactive: f.properties.kind === "sample", pmIgnore: true,
    }),
    onEachFeature: (f, layer) => {
      if (f.properties.kind === "sample") layer.on("click", () => safe(showSample)(f.properties.sample_id, layer));
    },
  }).addTo(map);
  weedLayer = L.geoJSON(null, { style: weedStyle, pmIgnore: true, interactive: false, renderer: canvas }).addTo(map);
  vehicleLayer = L.layerGroup().addTo(map);
  directionLayer = L.layerGroup().addTo(map);
  map.pm.setGlobalOptions({ allowSelfIntersection: false, snappable: true, finishOnEnter: true });
  map.on("pm:create", (e) => { if (e.shape === "Polygon") newDraft(e.layer, null); });
  map.on("pm:cut", (e) => { if (draft && e.originalLayer === draft.layer) { draft.layer = e.layer; watchDraft(); } });
  map.on("click", (e) => safe(onMapClick, "job-error")(e));
}

// cover [%] 0 green .. 5+ red; the uncertainty on a grey-to-violet ramp
function weedStyle(f) {
  if ($("show-uncertainty").checked) {
    const t = Math.min(1, (f.properties.uncertainty_pct || 0) / 5);
    return { stroke: false, fillColor: `rgb(${Math.round(90 + 110 * t)},${Math.round(90 - 60 * t)},${Math.round(110 + 120 * t)})`, fillOpacity: 0.75 };
  }
  const c = Object.values(f.properties.cover_pct || {}).reduce((a, b) => a + b, 0);
  const t = Math.min(1, c / 5);
  return { stroke: false, fillColor: `rgb(${Math.round(255 * t)},${Math.round(200 * (1 - t))},40)`, fillOpacity: 0.7 };
}

// --- fields --------------------------------------------------------------------------------
async function loadFields() {
  fields = await api("/fields");
  const ul = $("fields"); ul.innerHTML = "";
  fieldLayer.clearLayers();
  const sel = $("job-field_id"); const was = sel.value; sel.innerHTML = "";
  for (const f of fields) {
    const li = document.createElement("li");
    const b = document.createElement("button");
    b.type = "button"; b.dataset.field = f.id;
    b.textContent = `${f.properties.name} — ${f.properties.area_ha.toFixed(f.properties.area_ha < 10 ? 3 : 2)} ha`;
    b.addEventListener("click", () => selectField(f.id, true));
    li.appendChild(b); ul.appendChild(li);
    fieldLayer.addData(f);
    const o = document.createElement("option"); o.value = f.id; o.textContent = f.properties.name; sel.appendChild(o);
  }
  if (fields.some((f) => f.id === was)) sel.value = was;
  if (fields.length && !draft) map.fitBounds(fieldLayer.getBounds(), { maxZoom: 19 });
  await selectField(sel.value, false);
}

function fieldById(id) { return fields.find((f) => f.id === id); }

async function selectField(id, fit) {
  const f = fieldById(id);
  for (const b of document.querySelectorAll("#fields button")) b.setAttribute("aria-current", String(b.dataset.field === id));
  $("edit-field").disabled = !f;
  if (!f) return;
  $("job-field_id").value = id;
  if (fit) map.fitBounds(L.geoJSON(f).getBounds(), { maxZoom: 20 });
  const ab = $("job-ab_lines"); ab.innerHTML = '<option value="">(none)</option>';
  (f.properties.ab_lines || []).forEach((l, i) => {
    const o = document.createElement("option"); o.value = String(i); o.textContent = l.name || `AB line ${i + 1}`; ab.appendChild(o);
  });
  setAbLine(null);
  const gn = f.properties.grid_north_deg || 0;
  $("grid-hint").textContent = `from the field's grid north (its UTM zone's, ${Math.abs(gn).toFixed(2)} deg ` +
    `${gn >= 0 ? "east" : "west"} of true north here); or drag the arrow's head on the map,`;
  showOrtho(f);
  fillPriorJobs();
  drawDirection();
  schedulePreview();
}

$("job-field_id").addEventListener("change", () => selectField($("job-field_id").value, true));

$("goto").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const m = $("goto-at").value.split(/[ ,;]+/).filter(Boolean).map(Number);
  const ok = m.length === 2 && m.every(Number.isFinite) && Math.abs(m[0]) <= 90 && Math.abs(m[1]) <= 180;
  $("goto-error").textContent = ok ? "" : "give a latitude and a longitude in degrees, e.g. 52.0, 5.6";
  if (ok) map.setView(m, 19);
});

// drawing: a new polygon, holes cut out of it, or an existing field's outline edited
$("draw-field").addEventListener("click", () => {
  discardDraft();
  map.pm.enableDraw("Polygon", { finishOn: null });
});

$("cut-hole").addEventListener("click", () => {
  if (draft) map.pm.enableGlobalCutMode({ layersToCut: [draft.layer] });
});

$("edit-field").addEventListener("click", () => {
  const f = fieldById($("job-field_id").value);
  if (!f) return;
  discardDraft();
  const layer = L.geoJSON(f).getLayers()[0];
  layer.addTo(map);
  newDraft(layer, f.id);
  $("field-name").value = f.properties.name;
});

// the boundary typed (no pointer needed): corners as "lat, lon" lines, then editable as drawn
$("corners-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const pts = [];
  const lines = $("corners").value.split("\n").map((l) => l.trim()).filter(Boolean);
  for (const [i, line] of lines.entries()) {
    const m = line.split(/[ ,;\t]+/).filter(Boolean).map(Number);
    if (m.length !== 2 || !m.every(Number.isFinite) || Math.abs(m[0]) > 90 || Math.abs(m[1]) > 180) {
      $("corners-error").textContent = `line ${i + 1}: give a latitude and a longitude in degrees`;
      return;
    }
    pts.push(m);
  }
  if (pts.length < 3) { $("corners-error").textContent = "give at least 3 corners"; return; }
  $("corners-error").textContent = "";
  discardDraft();
  const layer = L.polygon(pts).addTo(map);
  map.fitBounds(layer.getBounds(), { maxZoom: 20 });
  newDraft(layer, null);
});

function newDraft(layer, fieldId) {
  draft = { layer, fieldId };
  layer.setStyle({ color: "#c05000", weight: 3 });
  layer.pm.enable({ allowSelfIntersection: false });
  $("save-field").hidden = false; $("cut-hole").disabled = false;
  $("save-field-error").textContent = "";
  if (!fieldId) $("field-name").value = "";
  watchDraft();
  $("field-name").focus();
}

function watchDraft() {
  const show = () => {
    const g = draft.layer.toGeoJSON().geometry;
    $("draft-area").textContent = `drawn: ${(ringsArea(g.coordinates) / 1e4).toFixed(3)} ha, ${g.coordinates.length - 1} hole(s)`;
  };
  draft.layer.pm.enable({ allowSelfIntersection: false });
  draft.layer.on("pm:edit pm:vertexadded pm:vertexremoved pm:markerdragend", show);
  show();
}

// the area of a GeoJSON polygon's rings [m2] (outer minus holes), on the local tangent plane
function ringsArea(rings) {
  const lat0 = rings[0][0][1], kx = 111320 * Math.cos((lat0 * Math.PI) / 180), ky = 110574;
  const a = (ring) => Math.abs(ring.reduce((s, p, i) => {
    const q = ring[(i + 1) % ring.length]; return s + (p[0] * kx) * (q[1] * ky) - (q[0] * kx) * (p[1] * ky);
  }, 0) / 2);
  return a(rings[0]) - rings.slice(1).reduce((s, r) => s + a(r), 0);
}

function discardDraft() {
  map.pm.disableDraw(); map.pm.disableGlobalCutMode();
  if (draft) { draft.layer.pm.disable(); map.removeLayer(draft.layer); }
  draft = null;
  $("save-field").hidden = true; $("cut-hole").disabled = true;
}
$("discard-field").addEventListener("click", discardDraft);

$("save-field").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  if (!draft) return;
  $("save-field-error").textContent = "";
  const g = draft.layer.toGeoJSON().geometry;
  const rings = g.type === "MultiPolygon" ? g.coordinates[0] : g.coordinates;
  const body = {
    name: $("field-name").value.trim(),
    boundary: { type: "Polygon", coordinates: [rings[0]] },
    holes: rings.slice(1).map((r) => ({ type: "Polygon", coordinates: [r] })),
  };
  try {
    const f = draft.fieldId
      ? await api(`/fields/${draft.fieldId}`, { method: "PATCH", body })
      : await api("/fields", { method: "POST", body });
    discardDraft();
    await loadFields();
    await selectField(f.id, true);
  } catch (e) {
    const where = Array.isArray(e.detail) ? e.detail.map((d) => `${d.loc.slice(1).join(".")}: ${d.msg}`).join("; ") : e.message;
    $("save-field-error").textContent = where;
  }
});

$("import").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("import-error").textContent = "";
  const fd = new FormData();
  fd.append("file", $("field-file").files[0]);
  try { const f = await api("/fields/import", { method: "POST", form: fd }); await loadFields(); await selectField(f.id, true); }
  catch (e) { $("import-error").textContent = e.message; }
});

// an orthophoto the farmer uploaded, under the outlines (the server warps it to the map's CRS)
$("ortho").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("ortho-error").textContent = "";
  const id = $("job-field_id").value;
  if (!id) { $("ortho-error").textContent = "select a field first"; return; }
  const fd = new FormData();
  fd.append("file", $("ortho-file").files[0]);
  try { await api(`/fields/${id}/orthophoto`, { method: "POST", form: fd }); await loadFields(); }
  catch (e) { $("ortho-error").textContent = e.message; }
});
$("ortho-show").addEventListener("change", () => showOrtho(fieldById($("job-field_id").value)));

async function showOrtho(f) {
  if (orthoLayer) { URL.revokeObjectURL(orthoLayer._url); orthoLayer.remove(); orthoLayer = null; }
  const o = f && f.properties.orthophoto;
  if (!o || !$("ortho-show").checked) return;
  const blob = await api(`/fields/${f.id}/orthophoto`);
  const [w, s, e, n] = o.bounds;
  orthoLayer = L.imageOverlay(URL.createObjectURL(blob), [[s, w], [n, e]], { pane: "ortho", alt: "orthophoto" }).addTo(map);
}

async function loadVehicles() {
  const sel = $("job-vehicle_id"); const was = sel.value;
  sel.innerHTML = '<option value="">(none yet)</option>';
  for (const v of await api("/vehicles")) {
    const o = document.createElement("option"); o.value = v.id;
    o.textContent = `${v.name} (${v.connected ? "connected" : "not connected"})`; sel.appendChild(o);
  }
  if ([...sel.options].some((o) => o.value === was && was)) sel.value = was;
  else if (sel.options.length > 1) sel.selectedIndex = 1;
}

// --- the sowing direction: typed, an arrow dragged, a field edge, or an AB line ------------
function fieldCentre() {
  const f = fieldById($("job-field_id").value);
  return f ? L.geoJSON(f).getBounds().getCenter() : null;
}

// sowing directions are bearings from the field's grid north (its UTM zone's, as the planner
// takes them); the map is drawn to true north: this is the difference there
function gridNorth() {
  const f = fieldById($("job-field_id").value);
  return (f && f.properties.grid_north_deg) || 0;
}

const norm = (deg, m = 360) => ((deg % m) + m) % m;

function fieldSize() {
  const f = fieldById($("job-field_id").value);
  const b = L.geoJSON(f).getBounds();
  return b.getSouthWest().distanceTo(b.getNorthEast());
}

function drawDirection() {
  directionLayer.clearLayers();
  const c = fieldCentre();
  if (!c) return;
  if (abLine) {
    const a = L.latLng(abLine.lat_a, abLine.lon_a), b = L.latLng(abLine.lat_b, abLine.lon_b);
    L.polyline([a, b], { color: "#7a1fa0", weight: 3, dashArray: "6 4", pmIgnore: true }).addTo(directionLayer);
    L.marker(a, { icon: label("A"), keyboard: false, pmIgnore: true }).addTo(directionLayer);
    L.marker(b, { icon: label("B"), keyboard: false, pmIgnore: true }).addTo(directionLayer);
  }
  const deg = norm((Number($("job-sowing_direction_deg").value) || 0) + gridNorth()); // true
  const tip = ahead(c, deg, fieldSize() / 4);
  const shaft = L.polyline([c, tip], { color: "#7a1fa0", weight: 3, pmIgnore: true }).addTo(directionLayer);
  const head = L.marker(tip, {
    draggable: true, pmIgnore: true, title: "sowing direction: drag me", alt: "sowing direction",
    icon: L.divIcon({ className: "arrow-head", html: `<span style="transform:rotate(${deg}deg)">&#9650;</span>`, iconSize: [22, 22] }),
  }).addTo(directionLayer);
  head.on("drag", (e) => {
    const d = bearing(c, e.target.getLatLng());
    shaft.setLatLngs([c, e.target.getLatLng()]);
    e.target.getElement().firstChild.style.transform = `rotate(${d}deg)`;
    $("job-sowing_direction_deg").value = norm(d - gridNorth()).toFixed(1);
  });
  head.on("dragend", () => {
    // a direction dragged replaces an AB line
    if (abLine) { abLine = null; $("job-ab_lines").value = ""; $("ab-line").textContent = ""; }
    drawDirection(); schedulePreview();
  });
}

function label(text) {
  return L.divIcon({ className: "ab-label", html: text, iconSize: [18, 18] });
}

function setAbLine(line, what = "AB line") {
  abLine = line;
  const input = $("job-sowing_direction_deg");
  if (line) {
    const deg = norm(bearing(L.latLng(line.lat_a, line.lon_a), L.latLng(line.lat_b, line.lon_b)) - gridNorth());
    input.value = deg.toFixed(1);
    $("ab-line").textContent = `${what} set: ${deg.toFixed(1)} deg; type a direction to drop it`;
  } else $("ab-line").textContent = "";
  drawDirection();
}

$("job-ab_lines").addEventListener("change", () => {
  const f = fieldById($("job-field_id").value);
  const i = $("job-ab_lines").value;
  const l = i === "" ? null : f.properties.ab_lines[Number(i)];
  setAbLine(l ? { lon_a: l.lon_a, lat_a: l.lat_a, lon_b: l.lon_b, lat_b: l.lat_b } : null);
  schedulePreview();
});

function setPick(mode) {
  pick = pick === mode ? null : mode;
  abPoints = [];
  $("pick-edge").setAttribute("aria-pressed", String(pick === "edge"));
  $("draw-ab").setAttribute("aria-pressed", String(pick === "ab"));
  map.getContainer().classList.toggle("picking", !!pick);
}
$("pick-edge").addEventListener("click", () => setPick("edge"));
$("draw-ab").addEventListener("click", () => setPick("ab"));

async function onMapClick(e) {
  if (pick === "edge") {
    const f = fieldById($("job-field_id").value);
    if (!f) return;
    // the boundary edge nearest the click, in screen space
    const p = map.latLngToLayerPoint(e.latlng);
    let best = null;
    for (const ring of f.geometry.coordinates) {
      for (let i = 0; i + 1 < ring.length; i++) {
        const a = L.latLng(ring[i][1], ring[i][0]), b = L.latLng(ring[i + 1][1], ring[i + 1][0]);
        const d = L.LineUtil.pointToSegmentDistance(p, map.latLngToLayerPoint(a), map.latLngToLayerPoint(b));
        if (!best || d < best.d) best = { d, a, b };
      }
    }
    setPick(null);
    // the edge as the AB line: rows exactly parallel to it (the planner projects A and B),
    // A to B the way that makes the bearing fall in [0, 180) whichever way the ring runs
    const [a, b] = norm(bearing(best.a, best.b) - gridNorth()) < 180 ? [best.a, best.b] : [best.b, best.a];
    $("job-ab_lines").value = "";
    setAbLine({ lon_a: a.lng, lat_a: a.lat, lon_b: b.lng, lat_b: b.lat }, "field edge");
    schedulePreview();
  } else if (pick === "ab") {
    abPoints.push(e.latlng);
    if (abPoints.length === 1) { directionLayer.clearLayers(); L.marker(e.latlng, { icon: label("A"), pmIgnore: true }).addTo(directionLayer); return; }
    const [a, b] = abPoints;
    setPick(null);
    $("job-ab_lines").value = "";
    setAbLine({ lon_a: a.lng, lat_a: a.lat, lon_b: b.lng, lat_b: b.lat });
    schedulePreview();
  }
}

// --- the job form, its preview and its submission -------------------------------------------
function jobBody() {
  const v = (id) => $(`job-${id}`).value;
  const adaptive = v("sampling") !== "grid";
  const body = {
    field_id: v("field_id"), row_spacing: Number(v("row_spacing")),
    headland_m: Number(v("headland_m")),
    sampling: {
      spacing_m: Number(v("spacing_m")), every_lanes: Number(v("every_lanes")),
      adaptive: adaptive ? { prior_job_id: v("sampling"), budget: Number(v("budget")) } : null,
    },
    speed: Number(v("speed")), vehicle_id: v("vehicle_id") || null,
    start_at: v("start_at") ? new Date(v("start_at")).toISOString() : null,
  };
  if (abLine) body.ab_line = abLine; else body.sowing_direction_deg = Number(v("sowing_direction_deg"));
  return body;
}

function showFormErrors(e) {
  for (const p of document.querySelectorAll("#job .error")) p.textContent = "";
  if (!e) return;
  // each error next to the input it names (the last part of its location)
  for (const d of Array.isArray(e.detail) ? e.detail : []) {
    const name = d.loc[d.loc.length - 1];
    const p = document.querySelector(`#job .error[data-for="${name}"]`) || $("job-error");
    p.textContent = d.msg;
  }
  if (!Array.isArray(e.detail)) $("job-error").textContent = e.message;
}

function statsText(s) {
  return `${(s.path_length_m || 0).toFixed(0)} m, about ${Math.round((s.estimated_time_s || 0) / 60)} min, ` +
    `${s.samples || 0} samples, cropped ${((s.cropped_area_m2 || 0) / 1e4).toFixed(2)} ha`;
}

function schedulePreview() {
  clearTimeout(previewTimer);
  previewTimer = setTimeout(() => safe(preview, "job-error")(), 100);
}

// re-plan as the form changes; an answer overtaken by a newer request is dropped
async function preview() {
  if (!$("job-field_id").value) return;
  const seq = ++previewSeq, t0 = performance.now();
  $("preview-stats").textContent = "planning…";
  try {
    const p = await api("/jobs/preview", { method: "POST", body: jobBody() });
    if (seq !== previewSeq) return;
    showFormErrors(null);
    if (currentJob) deselectJob();
    planLayer.clearLayers(); planLayer.addData(p.plan);
    drawDirection();
    $("preview-stats").textContent = `Preview: ${statsText(p.stats)} (planned in ${Math.round(performance.now() - t0)} ms)`;
  } catch (e) {
    if (seq !== previewSeq) return;
    $("preview-stats").textContent = "";
    showFormErrors(e);
  }
}

for (const el of document.querySelectorAll("#job input, #job select")) {
  if (el.id === "job-field_id" || el.id === "job-ab_lines") continue;
  el.addEventListener("input", () => {
    if (el.id === "job-sowing_direction_deg") { if (abLine) { $("job-ab_lines").value = ""; abLine = null; $("ab-line").textContent = ""; } drawDirection(); }
    if (el.id === "job-sampling") $("job-budget").disabled = el.value === "grid";
    schedulePreview();
  });
}

function fillPriorJobs() {
  const sel = $("job-sampling"); sel.innerHTML = '<option value="grid">a grid</option>';
  for (const j of jobs.filter((j) => j.status === "done" && j.field_id === $("job-field_id").value)) {
    const o = document.createElement("option"); o.value = j.id; o.textContent = `adaptive, from job ${j.id.slice(0, 8)}'s weed map`;
    sel.appendChild(o);
  }
  $("job-budget").disabled = true;
}

$("job").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  clearTimeout(previewTimer); previewSeq++;
  showFormErrors(null);
  try {
    const job = await api("/jobs", { method: "POST", body: jobBody() });
    $("preview-stats").textContent = "";
    await loadJobs(); await safe(selectJob)(job.id);
  } catch (e) { showFormErrors(e); }
});

// --- jobs: live and results -------------------------------------------------------------
async function loadJobs() {
  jobs = await api("/jobs");
  const ul = $("jobs");
  const focused = document.activeElement && document.activeElement.closest("#jobs") ? document.activeElement.dataset.job : null;
  ul.innerHTML = "";
  for (const j of jobs) {
    const li = document.createElement("li");
    const b = document.createElement("button"); b.type = "button"; b.dataset.job = j.id;
    const f = fieldById(j.field_id);
    b.textContent = `${j.id.slice(0, 8)} ${f ? f.properties.name : ""} — ${j.status}, ${j.legs_done}/${j.legs_total} legs`;
    if (currentJob && currentJob.id === j.id) b.setAttribute("aria-current", "true");
    b.addEventListener("click", safe(() => selectJob(j.id)));
    li.appendChild(b); ul.appendChild(li);
    if (j.id === focused) b.focus(); // a refresh must not take the keyboard's place away
    if (["running", "paused"].includes(j.status)) watch(j);
  }
  $("stop-all").hidden = !jobs.some((j) => ["running", "paused"].includes(j.status));
}

// in the header whenever a vehicle is out, whichever job is selected
$("stop-all").addEventListener("click", safe(async () => {
  const out = jobs.filter((j) => ["running", "paused"].includes(j.status));
  const got = await Promise.allSettled(out.map((j) =>
    api(`/jobs/${j.id}/commands`, { method: "POST", body: { command: "emergency_stop" } })));
  const failed = got.filter((r) => r.status === "rejected").map((r) => r.reason.message);
  if (failed.length) $("detail-error").textContent = `not stopped: ${failed.join("; ")}`;
  await loadJobs();
  if (currentJob) { const j = jobs.find((x) => x.id === currentJob.id); if (j) showProgress(j); }
}));

function deselectJob() {
  currentJob = null;
  clearInterval(photoTimer);
  $("job-detail").hidden = true;
  weedLayer.clearLayers();
  if (legend) { legend.remove(); legend = null; }
  for (const b of document.querySelectorAll("#jobs button")) b.removeAttribute("aria-current");
}

async function selectJob(id) {
  deselectJob();
  directionLayer.clearLayers(); // the form's arrow: back with the form's next change
  currentJob = await api(`/jobs/${id}`);
  $("job-detail").hidden = false; $("detail-error").textContent = ""; $("sample").innerHTML = "";
  $("job-stats").textContent = statsText(currentJob.stats || {});
  photos = new Map(); weedMap = null;
  showProgress(currentJob);
  planLayer.clearLayers();
  planLayer.addData(await api(`/jobs/${id}/plan.geojson`));
  trail = live.get(id) || { line: L.polyline([]), marker: null };
  await loadPhotos();
  if (currentJob.status === "done") await showWeedMap(id);
  if (["running", "paused"].includes(currentJob.status)) follow(currentJob);
  showViewer();
  await loadJobs();
}

// the selected job's progress: { status, legs_done, legs_total, commands } as the API gives it
// (a job or a `progress` event); `commands` are the server's, for its status
function showProgress(p) {
  if (p) progress = p;
  if (!progress || !currentJob) return;
  currentJob.status = progress.status;
  $("job-progress").textContent = `${progress.status}: ${progress.legs_done} of ${progress.legs_total} legs, ` +
    `${photos.size} of ${(currentJob.stats && currentJob.stats.samples) || 0} samples photographed`;
  for (const b of document.querySelectorAll("[data-command]")) b.disabled = !progress.commands.includes(b.dataset.command);
  document.querySelector(".estop").classList.toggle("live", ["running", "paused"].includes(progress.status));
  for (const b of document.querySelectorAll("[data-export]")) b.disabled = photos.size === 0;
}

// the selected job, live: its vehicle's stream (opened if need be) and its photos
function follow(job) {
  trail = watch(job);
  clearInterval(photoTimer);
  photoTimer = setInterval(safe(loadPhotos), 3000);
}

// a running job's event stream: its vehicle on the map for as long as it runs, whichever job
// is selected; the progress shown when it is the selected one
function watch(job) {
  if (live.has(job.id)) return live.get(job.id);
  const w = {
    vehicle: job.vehicle_id, marker: null,
    line: L.polyline([], { color: "#d04000", weight: 2, pmIgnore: true }).addTo(vehicleLayer),
    events: new EventSource(`${API}/jobs/${job.id}/events?access_token=${encodeURIComponent(token)}`),
  };
  live.set(job.id, w);
  const mine = () => currentJob && currentJob.id === job.id;
  w.events.addEventListener("progress", (e) => {
    const p = JSON.parse(e.data);
    if (mine()) showProgress(p);
    if (["done", "aborted", "failed"].includes(p.status)) {
      w.events.close(); live.delete(job.id);
      if (mine()) clearInterval(photoTimer);
      safe(async () => {
        if (mine()) { await loadPhotos(); if (p.status === "done") await showWeedMap(job.id); }
        await loadJobs();
      })();
    }
  });
  w.events.addEventListener("telemetry", (e) => moveVehicle(w, JSON.parse(e.data)));
  w.events.addEventListener("alert", (e) => addAlert(w, JSON.parse(e.data)));
  return w;
}

// a vehicle at its telemetry's rate: an arrow on its heading, its trail behind it
function moveVehicle(w, t) {
  if (t.lat === undefined) return;
  const at = L.latLng(t.lat, t.lon);
  if (!w.marker) {
    w.marker = L.marker(at, {
      pmIgnore: true, keyboard: false, title: `vehicle ${w.vehicle}`, alt: `vehicle ${w.vehicle}`,
      icon: L.divIcon({ className: "vehicle", html: "<span>&#10148;</span>", iconSize: [26, 26] }),
    }).addTo(vehicleLayer);
    w.marker.bindTooltip(w.vehicle || "vehicle", { permanent: true, direction: "right", offset: [12, 0] });
  }
  w.marker.setLatLng(at);
  // the glyph points east: turn it to the heading
  w.marker.getElement().firstChild.style.transform = `rotate(${t.heading_deg - 90}deg)`;
  w.marker.getElement().dataset.mode = t.mode;
  const pts = w.line.getLatLngs();
  if (pts.length >= TRAIL_MAX) pts.shift();
  w.line.addLatLng(at);
}

function addAlert(w, ev) {
  const li = document.createElement("li");
  li.className = ev.kind === "clear" ? "cleared" : "raised";
  li.textContent = `${new Date().toLocaleTimeString()} ${w.vehicle || ""} ${ev.kind.replace("_", " ")}: ${ev.detail || ""}`;
  const ul = $("alerts"); ul.prepend(li);
  while (ul.children.length > 20) ul.lastChild.remove();
}

async function loadPhotos() {
  if (!currentJob) return;
  const got = await api(`/jobs/${currentJob.id}/photos`);
  photos = new Map(got.filter((p) => p.sample_id).map((p) => [p.sample_id, p]));
  planLayer.eachLayer((l) => {
    if (l.feature && l.feature.properties.kind === "sample" && photos.has(l.feature.properties.sample_id)) {
      l.setStyle({ fillColor: "#ffd000", color: "#c00000" });
    }
  });
  showProgress(); // the samples photographed
}

// a sample point clicked: its photo and what the analysis found
async function showSample(sampleId, layer) {
  if (!currentJob) return;
  const box = $("sample");
  const p = photos.get(sampleId);
  if (!p) { box.innerHTML = `<h3>Sample ${sampleId}</h3><p>no photo yet</p>`; return; }
  const img = await api(p.thumbnail_url.replace(API, ""));
  const a = p.analysis || {};
  const pct = (v) => (v === undefined || v === null ? "–" : `${Number(v).toFixed(2)} %`);
  box.innerHTML = `<h3>Sample ${sampleId}</h3>`;
  const im = document.createElement("img");
  im.src = URL.createObjectURL(img); im.alt = `photo of sample ${sampleId}`; im.width = 256;
  box.appendChild(im);
  const dl = document.createElement("dl");
  for (const [k, v] of [["weed cover", pct(a.weed_cover_pct)], ["vegetation", pct(a.vegetation_pct)],
    ["crop", pct(a.crop_pct)], ["ExG threshold", a.exg_threshold === undefined ? "–" : Number(a.exg_threshold).toFixed(3)],
    ["taken", new Date(p.received_at).toLocaleString()]]) {
    const dt = document.createElement("dt"); dt.textContent = k; const dd = document.createElement("dd"); dd.textContent = v;
    dl.append(dt, dd);
  }
  box.appendChild(dl);
  const full = document.createElement("button");
  full.type = "button"; full.textContent = "Open the full photo";
  full.addEventListener("click", safe(async () => {
    const blob = await api(p.url.replace(API, ""));
    window.open(URL.createObjectURL(blob), "_blank", "noopener");
  }));
  box.appendChild(full);
  if (layer) layer.bindPopup(`sample ${sampleId}: weed cover ${pct(a.weed_cover_pct)}`).openPopup();
}

async function showWeedMap(id) {
  try {
    weedMap = await api(`/jobs/${id}/weedmap`);
    drawWeedMap();
  } catch (e) { $("detail-error").textContent = e.message; }
}

function drawWeedMap() {
  weedLayer.clearLayers();
  if (legend) { legend.remove(); legend = null; }
  if (!weedMap) return;
  weedLayer.addData(weedMap);
  // the samples (to click) and the trail stay above the cells
  planLayer.eachLayer((l) => { if (l.feature && l.feature.properties.kind === "sample") l.bringToFront(); });
  if (trail) trail.line.bringToFront();
  const unc = $("show-uncertainty").checked;
  legend = L.control({ position: "bottomright" });
  legend.onAdd = () => {
    const d = L.DomUtil.create("div", "legend");
    d.innerHTML = (unc ? "uncertainty" : "weed cover") + "<br>" + [0, 1, 2.5, 5].map((c) => {
      const props = unc ? { uncertainty_pct: c } : { cover_pct: { w: c } };
      return `<i style="background:${weedStyle({ properties: props }).fillColor}"></i>${c}${c === 5 ? "+" : ""} %`;
    }).join("<br>");
    return d;
  };
  legend.addTo(map);
}
$("show-uncertainty").addEventListener("change", drawWeedMap);

function showViewer() {
  const p = $("viewer"); const frame = $("viewer-frame");
  frame.innerHTML = "";
  if (!health || !health.viewer_port) { p.textContent = "3D view: not enabled on this base station (agbot server --viser-port)."; return; }
  const url = `${location.protocol}//${location.hostname}:${health.viewer_port}/`;
  p.innerHTML = "";
  const a = document.createElement("a"); a.href = url; a.target = "_blank"; a.rel = "noopener"; a.textContent = "Open the 3D view";
  const b = document.createElement("button"); b.type = "button"; b.textContent = "Show the 3D view here";
  b.addEventListener("click", () => {
    if (frame.firstChild) { frame.innerHTML = ""; b.textContent = "Show the 3D view here"; return; }
    const f = document.createElement("iframe"); f.src = url; f.title = "3D view of the running job";
    frame.appendChild(f); b.textContent = "Hide the 3D view";
  });
  p.append(a, " ", b);
}

for (const b of document.querySelectorAll("[data-command]")) {
  b.addEventListener("click", async () => {
    if (!currentJob) return;
    $("detail-error").textContent = "";
    try {
      const j = await api(`/jobs/${currentJob.id}/commands`, { method: "POST", body: { command: b.dataset.command } });
      currentJob.status = j.status;
      showProgress(j);
      if (["running", "paused"].includes(j.status)) follow(j);
      await loadJobs();
    } catch (e) { $("detail-error").textContent = e.message; }
  });
}

for (const b of document.querySelectorAll("[data-export]")) {
  b.addEventListener("click", async () => {
    if (!currentJob) return;
    try {
      const data = await api(`/jobs/${currentJob.id}/${b.dataset.export}`);
      const blob = data instanceof Blob ? data : new Blob([JSON.stringify(data)], { type: "application/geo+json" });
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = `${currentJob.id.slice(0, 8)}-${b.dataset.export}${b.dataset.export === "weedmap" ? ".geojson" : ""}`;
      document.body.appendChild(a); a.click(); a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
    } catch (e) { $("detail-error").textContent = e.message; }
  });
}

async function start() {
  $("login-view").hidden = true; $("app-view").hidden = false; $("logout").hidden = false;
  setUpMap();
  map.invalidateSize();
  try {
    const me = await api("/users/me");
    $("who").textContent = me.username;
  } catch (e) { /* the bootstrap admin token has no user */ }
  health = await api("/health");
  await Promise.all([loadVehicles(), (async () => { jobs = await api("/jobs"); })()]);
  await loadFields();
  await loadJobs();
  // vehicles connect and jobs change from elsewhere (a schedule, another farmer's browser)
  clearInterval(refreshTimer);
  refreshTimer = setInterval(safe(async () => { if (token) { await loadVehicles(); await loadJobs(); } }), 5000);
}
let refreshTimer = null;

if (token) safe(start)();
