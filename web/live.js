// The vehicles: the form's list of them, and each running or paused job's event stream with
// its vehicle on the map (an arrow on its heading, its trail) and its alerts.
import { api, jobEvents } from "./api.js";
import { $, el, replaceOptions } from "./dom.js";
import { vehicleLayer } from "./map.js";
import { set, state } from "./state.js";

export const FINAL = ["done", "aborted", "failed"]; // a job's statuses with no stream
const TRAIL_MAX = 20000; // points kept of a vehicle's trail
const ALERTS_MAX = 20;

// each watched job's { events, vehicle, marker, line } by its id
export const watches = new Map();
let followed = null; // the selected job's watch (or a trail of its own, off the map)

export async function loadVehicles() {
  const vehicles = await api("/vehicles");
  // the one chosen while it is there, else the first
  const was = state.form.vehicle_id;
  const id = was && vehicles.some((v) => v.id === was) ? was : vehicles.length ? vehicles[0].id : "";
  const sel = $("job-vehicle_id");
  replaceOptions(sel, [
    ["", "(none yet)"],
    ...vehicles.map((v) => [v.id, `${v.name} (${v.connected ? "connected" : "not connected"})`]),
  ]);
  sel.value = id;
  set({ form: { ...state.form, vehicle_id: id } });
}

// a job's event stream: its vehicle on the map for as long as it runs, whichever job is
// selected; each progress to `onProgress` (after the stream closes, when it is the last)
export function watch(job, onProgress) {
  if (watches.has(job.id)) return watches.get(job.id);
  const w = {
    vehicle: job.vehicle_id,
    marker: null,
    line: L.polyline([], { color: "#d04000", weight: 2, pmIgnore: true }).addTo(vehicleLayer),
    events: jobEvents(job.id),
  };
  watches.set(job.id, w);
  w.events.addEventListener("progress", (e) => {
    const p = JSON.parse(e.data);
    if (FINAL.includes(p.status)) {
      w.events.close();
      watches.delete(job.id);
    }
    onProgress(p);
  });
  w.events.addEventListener("telemetry", (e) => moveVehicle(w, JSON.parse(e.data)));
  w.events.addEventListener("alert", (e) => addAlert(w, JSON.parse(e.data)));
  return w;
}

// the selected job's vehicle: its watch, opened if need be (`onProgress` as for watch)
export function follow(job, onProgress) {
  followed = watch(job, onProgress);
}

// the job `id` selected: its watch if it has one
export function selectWatch(id) {
  followed = watches.get(id) || { line: L.polyline([]), marker: null };
}

export const followedTrail = () => followed;

export function stopWatching() {
  for (const w of watches.values()) w.events.close();
  watches.clear();
  if (vehicleLayer) vehicleLayer.clearLayers();
}

// a vehicle at its telemetry's rate: an arrow on its heading, its trail behind it
function moveVehicle(w, t) {
  if (t.lat === undefined) return;
  const at = L.latLng(t.lat, t.lon);
  if (!w.marker) {
    w.marker = L.marker(at, {
      pmIgnore: true,
      keyboard: false,
      title: `vehicle ${w.vehicle}`,
      alt: `vehicle ${w.vehicle}`,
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

// the newest alert first, the oldest past ALERTS_MAX dropped
function addAlert(w, ev) {
  const alert = {
    cleared: ev.kind === "clear",
    text: `${new Date().toLocaleTimeString()} ${w.vehicle || ""} ${ev.kind.replace("_", " ")}: ${ev.detail || ""}`,
  };
  const full = state.alerts.length >= ALERTS_MAX;
  set({ alerts: [alert, ...state.alerts].slice(0, ALERTS_MAX) });
  const ul = $("alerts");
  ul.prepend(el("li", { className: alert.cleared ? "cleared" : "raised", textContent: alert.text }));
  if (full) ul.lastChild.remove();
}
