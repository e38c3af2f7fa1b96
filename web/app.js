// The farmer's UI: plain JavaScript against the REST API (/api/v1), Leaflet vendored, no tiles.
"use strict";

const API = "/api/v1";
const $ = (id) => document.getElementById(id);
let token = sessionStorage.getItem("agbot-token");
let map, fieldLayer, planLayer, weedLayer, vehicleLayer, legend;
let fields = [];
let currentJob = null;
let events = null;
// lanes blue, crop rows green, turns and transits brown, samples red, way-points grey
const PLAN_COLOURS = {
  lane: "#2f6fd0", crop_row: "#3c8c3c", sample: "#c00000", waypoint: "#555555",
  boundary: "#1d3b1d", headland: "#8a5a00", cropped_area: "#3c8c3c",
};

async function api(path, { method = "GET", body, form } = {}) {
  const headers = token ? { Authorization: `Bearer ${token}` } : {};
  let payload;
  if (form) payload = form;
  else if (body !== undefined) { headers["Content-Type"] = "application/json"; payload = JSON.stringify(body); }
  const r = await fetch(API + path, { method, headers, body: payload });
  if (r.status === 401 && path !== "/auth/token") { logout(); throw new Error("please log in again"); }
  const data = (r.headers.get("content-type") || "").includes("json") ? await r.json() : await r.blob();
  if (!r.ok) { const e = new Error(message(data)); e.status = r.status; e.detail = data.detail; throw e; }
  return data;
}

// an event handler's failure is shown, never left as an unhandled rejection
function safe(fn) {
  return (...args) => Promise.resolve(fn(...args)).catch((e) => {
    if (token) $("detail-error").textContent = e.message;
  });
}

function message(data) {
  const d = data && data.detail;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) return d.map((x) => x.msg).join("; ");
  if (d && d.msg) return d.msg;
  return "the request failed";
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
  if (events) events.close();
  $("app-view").hidden = true; $("login-view").hidden = false; $("logout").hidden = true;
  $("who").textContent = "";
}
$("logout").addEventListener("click", logout);

// --- the map: a plain background, a scale bar and a north arrow ----------------------------
function setUpMap() {
  if (map) return;
  map = L.map("map", { zoomSnap: 0.25, attributionControl: false }).setView([52, 5.6], 5);
  L.control.scale({ metric: true, imperial: false }).addTo(map);
  const North = L.Control.extend({
    onAdd() { const d = L.DomUtil.create("div", "north"); d.innerHTML = "&uarr;<br>N"; d.title = "north"; return d; },
  });
  new North({ position: "topright" }).addTo(map);
  fieldLayer = L.geoJSON(null, { style: { color: "#1d3b1d", weight: 2, fillOpacity: 0.05 } }).addTo(map);
  planLayer = L.geoJSON(null, {
    style: (f) => ({
      color: PLAN_COLOURS[f.properties.kind] || "#8a5a00",
      weight: f.properties.kind === "crop_row" ? 0.5 : 1.5,
      fillOpacity: 0.04,
    }),
    pointToLayer: (f, ll) => L.circleMarker(ll, { radius: f.properties.kind === "sample" ? 4 : 2, fillOpacity: 0.9 }),
  }).addTo(map);
  weedLayer = L.geoJSON(null, { style: weedStyle }).addTo(map);
  vehicleLayer = L.layerGroup().addTo(map);
}

function weedStyle(f) {
  const c = Object.values(f.properties.cover_pct || {}).reduce((a, b) => a + b, 0);
  const t = Math.min(1, c / 5);
  return { stroke: false, fillColor: `rgb(${Math.round(255 * t)},${Math.round(200 * (1 - t))},40)`, fillOpacity: 0.7 };
}

// --- fields --------------------------------------------------------------------------------
async function loadFields() {
  fields = await api("/fields");
  const ul = $("fields"); ul.innerHTML = "";
  fieldLayer.clearLayers();
  const sel = $("job-field_id"); sel.innerHTML = "";
  for (const f of fields) {
    const li = document.createElement("li");
    const b = document.createElement("button");
    b.type = "button";
    b.textContent = `${f.properties.name} — ${f.properties.area_ha.toFixed(2)} ha`;
    b.addEventListener("click", () => map.fitBounds(L.geoJSON(f).getBounds()));
    li.appendChild(b); ul.appendChild(li);
    fieldLayer.addData(f);
    const o = document.createElement("option"); o.value = f.id; o.textContent = f.properties.name; sel.appendChild(o);
  }
  if (fields.length) map.fitBounds(fieldLayer.getBounds(), { maxZoom: 18 });
}

$("import").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("import-error").textContent = "";
  const fd = new FormData();
  fd.append("file", $("field-file").files[0]);
  try { await api("/fields/import", { method: "POST", form: fd }); await loadFields(); }
  catch (e) { $("import-error").textContent = e.message; }
});

async function loadVehicles() {
  const sel = $("job-vehicle_id"); sel.innerHTML = '<option value="">(none yet)</option>';
  for (const v of await api("/vehicles")) {
    const o = document.createElement("option"); o.value = v.id;
    o.textContent = `${v.name} (${v.connected ? "connected" : "not connected"})`; sel.appendChild(o);
  }
}

// --- jobs ----------------------------------------------------------------------------------
$("job").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  for (const p of document.querySelectorAll("#job .error")) p.textContent = "";
  const v = (id) => $(`job-${id}`).value;
  const body = {
    field_id: v("field_id"), row_spacing: Number(v("row_spacing")),
    sowing_direction_deg: Number(v("sowing_direction_deg")), headland_m: Number(v("headland_m")),
    sampling: { spacing_m: Number(v("spacing_m")), every_lanes: Number(v("every_lanes")) },
    speed: Number(v("speed")), vehicle_id: v("vehicle_id") || null,
  };
  try {
    const job = await api("/jobs", { method: "POST", body });
    await loadJobs(); await safe(selectJob)(job.id);
  } catch (e) {
    // each error next to the input it names (the last part of its location)
    for (const d of Array.isArray(e.detail) ? e.detail : []) {
      const name = d.loc[d.loc.length - 1];
      const p = document.querySelector(`#job .error[data-for="${name}"]`) || $("job-error");
      p.textContent = d.msg;
    }
    if (!Array.isArray(e.detail)) $("job-error").textContent = e.message;
  }
});

async function loadJobs() {
  const ul = $("jobs"); ul.innerHTML = "";
  for (const j of await api("/jobs")) {
    const li = document.createElement("li");
    const b = document.createElement("button"); b.type = "button"; b.dataset.job = j.id;
    b.textContent = `${j.id.slice(0, 8)} — ${j.status}, ${j.legs_done}/${j.legs_total} legs`;
    if (currentJob && currentJob.id === j.id) b.setAttribute("aria-current", "true");
    b.addEventListener("click", safe(() => selectJob(j.id)));
    li.appendChild(b); ul.appendChild(li);
  }
}

async function selectJob(id) {
  currentJob = await api(`/jobs/${id}`);
  $("job-detail").hidden = false; $("detail-error").textContent = "";
  const s = currentJob.stats || {};
  $("job-stats").textContent = `${(s.path_length_m || 0).toFixed(0)} m, about ${Math.round((s.estimated_time_s || 0) / 60)} min, ` +
    `${s.samples || 0} samples, cropped ${((s.cropped_area_m2 || 0) / 1e4).toFixed(2)} ha`;
  showProgress(currentJob.status, currentJob.legs_done, currentJob.legs_total);
  planLayer.clearLayers(); weedLayer.clearLayers(); vehicleLayer.clearLayers();
  if (legend) { legend.remove(); legend = null; }
  planLayer.addData(await api(`/jobs/${id}/plan.geojson`));
  if (currentJob.status === "done") await showWeedMap(id);
  if (["running", "paused"].includes(currentJob.status)) follow(id);
  await loadJobs();
}

function showProgress(status, done, total) {
  $("job-progress").textContent = `${status}: ${done} of ${total} legs`;
}

function follow(id) {
  if (events) events.close();
  events = new EventSource(`${API}/jobs/${id}/events?access_token=${encodeURIComponent(token)}`);
  events.addEventListener("progress", (e) => {
    const p = JSON.parse(e.data); showProgress(p.status, p.legs_done, p.legs_total);
    if (p.status === "done") { events.close(); safe(showWeedMap)(id); safe(loadJobs)(); }
  });
  events.addEventListener("alert", (e) => { $("detail-error").textContent = JSON.parse(e.data).detail; });
}

async function showWeedMap(id) {
  try {
    const wm = await api(`/jobs/${id}/weedmap`);
    weedLayer.clearLayers(); weedLayer.addData(wm);
    legend = L.control({ position: "bottomright" });
    legend.onAdd = () => {
      const d = L.DomUtil.create("div", "legend");
      d.innerHTML = "weed cover<br>" + [0, 1, 2.5, 5].map((c) =>
        `<i style="background:${weedStyle({ properties: { cover_pct: { w: c } } }).fillColor}"></i>${c} %`).join("<br>");
      return d;
    };
    legend.addTo(map);
  } catch (e) { $("detail-error").textContent = e.message; }
}

for (const b of document.querySelectorAll("[data-command]")) {
  b.addEventListener("click", async () => {
    if (!currentJob) return;
    try {
      await api(`/jobs/${currentJob.id}/commands`, { method: "POST", body: { command: b.dataset.command } });
      await selectJob(currentJob.id);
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
      a.click(); URL.revokeObjectURL(a.href);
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
  await Promise.all([loadFields(), loadVehicles(), loadJobs()]);
}

if (token) safe(start)();
