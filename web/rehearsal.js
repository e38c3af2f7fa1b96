// The selected job rehearsed in simulation before Start: the button, its progress, the
// summary (time, battery, failed legs, samples missed, lane error, crop damage) and, on the
// map, the driven path coloured by lane error, the damage in red and the missed samples.
import { api } from "./api.js";
import { $, safe } from "./dom.js";
import { distance, hMin } from "./format.js";
import { map } from "./map.js";
import { set, state, subscribe } from "./state.js";

const POLL_MS = 1000;
const REHEARSABLE = ["planned", "scheduled"]; // a job with a plan, not yet out
export let rehearsalLayer = null;
let timer = null;

export function setUpRehearsal() {
  $("rehearse").addEventListener("click", safe(start, "rehearsal-error"));
  subscribe("currentJob", safe(jobChanged, "rehearsal-error"));
  subscribe("rehearsal", show);
}

// the layer on the map once there is one (the map is made at the first log-in)
function layer() {
  if (!rehearsalLayer) {
    rehearsalLayer = L.geoJSON(null, {
      style: (f) => lineStyle(f.properties),
      pointToLayer: (f, at) =>
        L.circleMarker(at, { radius: 7, color: "#c00000", weight: 3, fill: false }).bindTooltip(
          `sample ${f.properties.id} missed`,
        ),
    }).addTo(map);
  }
  return rehearsalLayer;
}

// lanes from green (on the lane) to red (2 cm off or more); the rest grey; damage red
function lineStyle(p) {
  if (p.kind === "damage") return { color: "#ff0000", weight: 5 };
  if (!p.converged) return { color: "#c00000", weight: 3, dashArray: "4 4" };
  if (p.lane_error_max_m === null || p.lane_error_max_m === undefined) return { color: "#777", weight: 2 };
  const t = Math.min(p.lane_error_max_m / 0.02, 1);
  return { color: `hsl(${Math.round(120 * (1 - t))}, 80%, 35%)`, weight: 3 };
}

let shownFor = null; // the job whose rehearsal is asked for or shown

async function jobChanged() {
  const job = state.currentJob;
  if (job && job.id === shownFor) {
    $("rehearse").disabled = !REHEARSABLE.includes(job.status) || busy();
    return;
  }
  stopPolling();
  shownFor = job ? job.id : null;
  set({ rehearsal: null });
  if (!job) return;
  $("rehearse").disabled = !REHEARSABLE.includes(job.status);
  try {
    set({ rehearsal: await api(`/jobs/${job.id}/rehearsal`) });
  } catch (e) {
    if (e.status !== 404) throw e; // 404: never rehearsed
  }
  if (busy()) poll(job.id);
}

const busy = () => state.rehearsal && ["queued", "running"].includes(state.rehearsal.state);

async function start() {
  const job = state.currentJob;
  if (!job) return;
  $("rehearsal-error").textContent = "";
  try {
    set({ rehearsal: await api(`/jobs/${job.id}/rehearsal`, { method: "POST" }) });
  } catch (e) {
    if (e.status === 503) throw new Error(`${e.message} (the base station is busy rehearsing)`);
    throw e;
  }
  poll(job.id);
}

function poll(jobId) {
  stopPolling();
  timer = setInterval(
    safe(async () => {
      if (shownFor !== jobId) return stopPolling();
      const r = await api(`/jobs/${jobId}/rehearsal`);
      if (shownFor !== jobId) return;
      set({ rehearsal: r });
      if (!busy()) stopPolling();
    }, "rehearsal-error"),
    POLL_MS,
  );
}

const stopPolling = () => clearInterval(timer);

function show() {
  const r = state.rehearsal;
  const out = $("rehearsal-summary");
  out.classList.remove("over");
  if (rehearsalLayer) rehearsalLayer.clearLayers();
  $("rehearse").disabled = Boolean(busy()) || !state.currentJob || !REHEARSABLE.includes(state.currentJob.status);
  if (!r) {
    out.textContent = "";
    return;
  }
  if (busy()) {
    out.textContent = `Rehearsing in simulation: ${r.legs_done} of ${r.legs_total} legs`;
    return;
  }
  if (r.state === "failed") {
    out.textContent = `The rehearsal stopped: ${r.error}`;
    return;
  }
  out.textContent = summaryText(r.summary);
  out.classList.toggle("over", !r.summary.battery_ok || r.summary.legs_failed.length > 0);
  layer().addData(r.path);
  layer().addData(r.damage);
}

// what the farmer needs before Start, from the rehearsal's summary.json
export function summaryText(s) {
  const failed = s.legs_failed;
  const parts = [
    `Rehearsal: ${hMin(s.duration_s)} h:min (the plan says ${hMin(s.planned_duration_s)})`,
    `${distance(s.distance_m)}`,
    `${Math.round(s.energy_wh)} Wh, ${s.battery_used_pct.toFixed(1)} % of the battery` +
      (s.battery_ok ? "" : " — MORE THAN ITS USABLE CHARGE: split the job"),
    `${s.samples_reached} of ${s.samples_total} samples reached`,
    `lane error ${(100 * (s.lane_error_rms_m || 0)).toFixed(1)} cm RMS`,
    `${s.wheel_crossings} wheel crossings of crop rows`,
    failed.length
      ? `${failed.length} legs cannot be driven: ` +
        failed
          .slice(0, 3)
          .map((f) => `leg ${f.seq} ${f.reason}`)
          .join("; ")
      : "every leg driven",
  ];
  return parts.join(", ");
}
