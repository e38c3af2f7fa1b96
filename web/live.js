// The vehicles: their list (connected or last seen, battery, job; found and followed on the
// map), an admin registering one (its credentials and agent command shown once), the form's
// choice of one, and each running or paused job's event stream with its vehicle on the map
// (an arrow on its heading, its trail) and its alerts.
import { api, jobEvents } from "./api.js";
import { $, el, replaceOptions, safe } from "./dom.js";
import { batteryText, plainError, vehicleText } from "./format.js";
import { map, vehicleLayer } from "./map.js";
import { set, state } from "./state.js";

export const FINAL = ["done", "aborted", "failed"]; // a job's statuses with no stream
const TRAIL_MAX = 20000; // points kept of a vehicle's trail
const ALERTS_MAX = 20;

// each watched job's { events, vehicle, marker, line, battery } by its id
export const watches = new Map();
let followed = null; // the selected job's watch (or a trail of its own, off the map)

export function setUpVehicles() {
  $("vehicle-form").addEventListener("submit", safe(register, "vehicle-error"));
  $("follow-stop").addEventListener("click", () => followVehicle(null));
}

// an admin registers a vehicle: its one-time credentials and the command to run on it
async function register(ev) {
  ev.preventDefault();
  for (const p of document.querySelectorAll("#vehicle-form .error")) p.textContent = "";
  const body = { id: $("vehicle-id").value.trim(), name: $("vehicle-name").value.trim() };
  try {
    const v = await api("/vehicles", { method: "POST", body });
    const note = v.zenoh_active ? "" : " The router takes them once no job is running.";
    $("vehicle-created").replaceChildren(
      el("p", { textContent: `${v.name} (${v.id}) is registered. Its password is shown only now: run this on the vehicle (add --platform hardware on the real one).${note}` }),
      el("pre", { className: "command", textContent: v.agent_command, tabIndex: 0, ariaLabel: "the agent command" }),
    );
    $("vehicle-form").reset();
    await loadVehicles();
    // shown only now: brought into view (the list above has just grown)
    $("vehicle-created").scrollIntoView({ block: "nearest" });
  } catch (e) {
    for (const d of Array.isArray(e.detail) ? e.detail : []) {
      const p = document.querySelector(`#vehicle-form .error[data-for="${d.loc[d.loc.length - 1]}"]`) || $("vehicle-error");
      p.textContent = plainError(d);
    }
    if (!Array.isArray(e.detail)) $("vehicle-error").textContent = e.message;
  }
}

// the map on the vehicle `id` (null: none), kept on it as it moves
export function followVehicle(id) {
  set({ following: id });
  $("follow-stop").hidden = !id;
  const w = id && [...watches.values()].find((x) => x.vehicle === id && x.marker);
  if (w) map.setView(w.marker.getLatLng(), Math.max(map.getZoom(), 19));
  showVehicles();
}

// the vehicles' list, as last loaded
function showVehicles() {
  const ul = $("vehicles");
  const focused = document.activeElement && ul.contains(document.activeElement) ? document.activeElement.dataset.vehicle : null;
  ul.replaceChildren();
  for (const v of state.vehicles) {
    const on = [...watches.values()].some((w) => w.vehicle === v.id && w.marker);
    const find = el("button", {
      type: "button",
      textContent: state.following === v.id ? "Following" : "Find",
      disabled: !on,
      title: on ? `show ${v.name} on the map and follow it` : "no position: it is on no running job",
    });
    find.dataset.vehicle = v.id;
    find.setAttribute("aria-pressed", String(state.following === v.id));
    find.setAttribute("aria-label", `Find ${v.name} on the map`);
    find.addEventListener("click", () => followVehicle(state.following === v.id ? null : v.id));
    ul.append(el("li", {}, el("i", { className: `dot${v.connected ? " on" : ""}`, ariaHidden: "true" }), el("span", { textContent: vehicleText(v) }), find));
    if (focused === v.id) find.focus();
  }
  if (!state.vehicles.length) ul.append(el("li", { textContent: "No vehicle registered yet." }));
}

export async function loadVehicles() {
  const vehicles = await api("/vehicles");
  set({ vehicles });
  showVehicles();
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
    battery: null, // its charge in words, as last shown
    // the trail runs over the samples the vehicle stopped at: it takes no clicks, they do
    line: L.polyline([], { color: "#d04000", weight: 2, pmIgnore: true, interactive: false }).addTo(vehicleLayer),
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
  w.events.addEventListener("alert", (e) => {
    const ev = JSON.parse(e.data);
    // the base's own alert: the vehicle silent (and its clearing)
    const lost = ev.kind === "telemetry_lost" || (ev.kind === "clear" && ev.detail.startsWith("telemetry_lost"));
    if (lost) {
      const s = new Set(state.lostTelemetry);
      if (ev.kind === "telemetry_lost") s.add(job.id);
      else s.delete(job.id);
      set({ lostTelemetry: s });
    }
    addAlert(w, ev);
  });
  return w;
}

// the selected job's vehicle: its watch, opened if need be (`onProgress` as for watch)
export function follow(job, onProgress) {
  followed = watch(job, onProgress);
  $("job-battery").textContent = followed.battery ? `Vehicle ${followed.battery}` : "";
}

// the job `id` selected: its watch if it has one
export function selectWatch(id) {
  followed = watches.get(id) || { line: L.polyline([]), marker: null };
  $("job-battery").textContent = followed.battery ? `Vehicle ${followed.battery}` : "";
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
    // "auto": to its left once it is right of the map's centre (it ran off the map's edge)
    w.marker.bindTooltip(w.vehicle || "vehicle", { permanent: true, direction: "auto", offset: [12, 0] });
    showVehicles(); // it can be found now
  }
  w.marker.setLatLng(at);
  showBattery(w, batteryText(t.battery));
  // the glyph points east: turn it to the heading
  w.marker.getElement().firstChild.style.transform = `rotate(${t.heading_deg - 90}deg)`;
  w.marker.getElement().dataset.mode = t.mode;
  const pts = w.line.getLatLngs();
  if (pts.length >= TRAIL_MAX) pts.shift();
  w.line.addLatLng(at);
  // followed: kept in view, panned only when it nears the edge (the farmer may zoom)
  if (state.following === w.vehicle && !map.getBounds().pad(-0.2).contains(at)) map.panTo(at);
}

// the vehicle's charge by its name on the map and, for the selected job, in its panel;
// written only when the whole percent changes
function showBattery(w, text) {
  if (text === w.battery) return;
  w.battery = text;
  w.marker.setTooltipContent(text ? `${w.vehicle || "vehicle"} · ${text}` : w.vehicle || "vehicle");
  if (w === followed) $("job-battery").textContent = text ? `Vehicle ${text}` : "";
}

// an alert in words, its reason said once: a detail may start with it ("telemetry_lost: no
// telemetry from av01 for 5 s"), a stop's or a clearing's with its reason ("emergency_stop:
// ..." is said "emergency stop: ...", its clearing "emergency stop cleared: ...")
function alertWords(ev) {
  const m = /^([a-z_]+): (.*)$/s.exec(ev.detail || "");
  const cleared = ev.kind === "clear";
  const named = m && (m[1] === ev.kind || cleared || ev.kind === "stop"); // a stop says its reason
  const [what, rest] = named ? [m[1], m[2]] : [cleared ? "stop" : ev.kind, ev.detail || ""];
  return `${what.replaceAll("_", " ")}${cleared ? " cleared" : ""}: ${rest}`;
}

// the newest alert first, the oldest past ALERTS_MAX dropped
function addAlert(w, ev) {
  const alert = { cleared: ev.kind === "clear", text: `${new Date().toLocaleTimeString()} ${w.vehicle || ""} ${alertWords(ev)}` };
  const full = state.alerts.length >= ALERTS_MAX;
  set({ alerts: [alert, ...state.alerts].slice(0, ALERTS_MAX) });
  const ul = $("alerts");
  ul.prepend(el("li", { className: alert.cleared ? "cleared" : "raised", textContent: alert.text }));
  if (full) ul.lastChild.remove();
}
