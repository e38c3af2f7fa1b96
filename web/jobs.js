// The jobs: their list, the one selected (its plan, progress and commands, live while it
// runs), and the header's emergency stop for every vehicle out.
import { api } from "./api.js";
import { clearDirection } from "./direction.js";
import { $, el, safe } from "./dom.js";
import { batteryWarning, jobLabel, progressText, remainingText, statsText, stopBanner } from "./format.js";
import { FINAL, follow as followWatch, selectWatch, watch } from "./live.js";
import { drawPlan, fitTo, planLayer } from "./map.js";
import { loadPhotos, showWeedMap } from "./results.js";
import { set, state, subscribe } from "./state.js";
import { showViewer } from "./viewer.js";

const OUT = ["running", "paused"]; // a job's statuses with its vehicle out

const buttons = new Map(); // job id -> its entry in the list
let commands = []; // the selected job's command buttons: [command, button]
let photoTimer = null;

export function setUpJobs() {
  commands = [...document.querySelectorAll("[data-command]")].map((b) => [b.dataset.command, b]);
  for (const [command, b] of commands) b.addEventListener("click", () => send(command));
  $("stop-all").addEventListener("click", safe(stopAll));
  subscribe("progress", showProgress);
  subscribe("photos", showProgress);
  subscribe("vehicles", showProgress);
  subscribe("lostTelemetry", showBanner);
  $("job-rename").addEventListener("submit", safe(rename, "job-edit-error"));
  $("job-delete").addEventListener("click", safe(remove, "job-edit-error"));
}

async function rename(ev) {
  ev.preventDefault();
  $("job-edit-error").textContent = "";
  const name = $("job-rename-name").value.trim();
  if (!name) {
    $("job-edit-error").textContent = "Give the job a name";
    return;
  }
  const j = await api(`/jobs/${state.currentJob.id}`, { method: "PATCH", body: { name } });
  set({ currentJob: { ...state.currentJob, name: j.name } });
  $("job-name-title").textContent = j.name;
  await loadJobs();
}

async function remove() {
  const job = state.currentJob;
  $("job-edit-error").textContent = "";
  if (!job || !confirm(`Delete the job “${job.name}”, its plan and its place in the list? Its photos stay.`)) return;
  await api(`/jobs/${job.id}`, { method: "DELETE" });
  deselectJob();
  drawPlan(null);
  await loadJobs();
}

export async function loadJobs() {
  set({ jobs: await api("/jobs") });
  // a refresh must not take the keyboard's place away
  const focused = [...buttons].find(([, b]) => b === document.activeElement);
  const ul = $("jobs");
  ul.replaceChildren();
  buttons.clear();
  for (const j of state.jobs) {
    const b = el("button", { type: "button", textContent: jobLabel(j) });
    if (state.currentJob && state.currentJob.id === j.id) b.setAttribute("aria-current", "true");
    b.addEventListener("click", safe(() => selectJob(j.id)));
    ul.append(el("li", {}, b));
    buttons.set(j.id, b);
    if (focused && focused[0] === j.id) b.focus();
    if (OUT.includes(j.status)) watchJob(j);
  }
  $("stop-all").hidden = !state.jobs.some((j) => OUT.includes(j.status));
}

export function deselectJob() {
  stopPhotos();
  $("job-detail").hidden = true;
  for (const b of buttons.values()) b.removeAttribute("aria-current");
  set({ currentJob: null, weedMap: null });
  showBanner();
}

export async function selectJob(id) {
  deselectJob();
  clearDirection(); // the form's arrow: back with the form's next change
  const job = await api(`/jobs/${id}`);
  $("job-detail").hidden = false;
  $("detail-error").textContent = "";
  $("command-error").textContent = "";
  $("job-edit-error").textContent = "";
  $("sample").replaceChildren();
  $("job-name-title").textContent = job.name;
  $("job-rename-name").value = job.name;
  $("job-stats").textContent = `Plan: ${statsText(job.stats || {})}`;
  $("job-stats").classList.toggle("over", Boolean(batteryWarning(job.stats)));
  set({ currentJob: job, progress: job, photos: new Map(), weedMap: null });
  drawPlan(null); // the preview's goes at once, and its summary with it (the job's is shown)
  $("preview-stats").textContent = "";
  $("preview-stats").classList.remove("over");
  drawPlan(await api(`/jobs/${id}/plan.geojson`));
  fitTo(planLayer, 20); // the map goes where the job is
  $("job-detail").scrollIntoView({ block: "nearest" });
  selectWatch(id);
  await loadPhotos();
  // its status as its progress has it by now (its stream may have moved it on)
  if (state.currentJob.status === "done") await showWeedMap(id);
  if (OUT.includes(state.currentJob.status)) followJob(state.currentJob);
  showViewer();
  await loadJobs();
}

// a progress for the selected job, as the API gives it (a job or a `progress` event):
// { status, legs_done, legs_total, commands }, the commands the server allows in its status;
// the job's status follows it
function progressed(p) {
  const job = state.currentJob;
  set(job ? { currentJob: { ...job, status: p.status }, progress: p } : { progress: p });
}

function showProgress() {
  const p = state.progress,
    job = state.currentJob;
  if (!p || !job) return;
  const photographed = state.photos.size;
  const running = OUT.includes(p.status);
  $("job-progress").textContent =
    progressText(p, photographed, (job.stats && job.stats.samples) || 0) + (running ? `; ${remainingText(job, p)}` : "");
  for (const [command, b] of commands) b.disabled = !p.commands.includes(command);
  // a start needs the vehicle there: said at the button, before it is pressed
  const v = state.vehicles.find((x) => x.id === job.vehicle_id);
  let hint = "";
  if (p.commands.includes("start")) {
    if (!job.vehicle_id) hint = "No vehicle chosen for this job: plan it again with one.";
    else if (v && !v.connected) hint = `${v.name} (${v.id}) is not connected: start its agent, then Start.`;
    const battery = batteryWarning(job.stats);
    if (battery) hint = hint ? `${battery} ${hint}` : battery;
  }
  $("start-hint").textContent = hint;
  $("start-hint").classList.toggle("over", p.commands.includes("start") && Boolean(batteryWarning(job.stats)));
  $("stop-all").classList.toggle("live", running);
  for (const b of document.querySelectorAll("[data-export]")) b.disabled = photographed === 0;
  showBanner();
}

// the selected job's stop in plain words above the map: what happened, what to do
function showBanner() {
  const job = state.currentJob,
    p = state.progress;
  const stops = job && p && OUT.includes(p.status) ? [...(p.stops || [])] : [];
  if (job && state.lostTelemetry.has(job.id)) stops.push("telemetry_lost");
  const b = stopBanner(stops);
  const banner = $("banner");
  banner.hidden = !b;
  if (!b) return;
  banner.className = b.reason === "paused" ? "" : "stop";
  banner.replaceChildren(el("strong", { textContent: `${job.name}: ${b.what}` }), el("p", { textContent: b.todo }));
}

const isSelected = (id) => state.currentJob && state.currentJob.id === id;

// what a running job's stream does, whichever job is selected: its progress shown while it
// is the selected one, its photos and weed map fetched when it ends
const onProgress = (job) => (p) => {
  if (isSelected(job.id)) progressed(p);
  if (!FINAL.includes(p.status)) return;
  if (isSelected(job.id)) stopPhotos();
  safe(async () => {
    if (isSelected(job.id)) {
      await loadPhotos();
      if (p.status === "done") await showWeedMap(job.id);
    }
    await loadJobs();
  })();
};

const watchJob = (job) => watch(job, onProgress(job));

// the selected job, live: its vehicle's stream (opened if need be) and its photos
function followJob(job) {
  followWatch(job, onProgress(job));
  stopPhotos();
  photoTimer = setInterval(safe(loadPhotos), 3000);
}

export const stopPhotos = () => clearInterval(photoTimer);

async function send(command) {
  if (!state.currentJob) return;
  $("command-error").textContent = "";
  if (command === "abort" && !confirm(`Abort the job “${state.currentJob.name}”? It cannot be resumed after.`)) return;
  const battery = command === "start" ? batteryWarning(state.currentJob.stats) : "";
  if (battery && !confirm(`${battery} Start it anyway?`)) return;
  try {
    const j = await api(`/jobs/${state.currentJob.id}/commands`, { method: "POST", body: { command } });
    if (!state.currentJob) return; // deselected meanwhile
    progressed(j);
    if (OUT.includes(j.status)) followJob(j);
    await loadJobs();
  } catch (e) {
    $("command-error").textContent = e.message;
  }
}

async function stopAll() {
  const out = state.jobs.filter((j) => OUT.includes(j.status));
  const got = await Promise.allSettled(
    out.map((j) => api(`/jobs/${j.id}/commands`, { method: "POST", body: { command: "emergency_stop" } })),
  );
  const failed = got.filter((r) => r.status === "rejected").map((r) => r.reason.message);
  if (failed.length) $("detail-error").textContent = `not stopped: ${failed.join("; ")}`;
  await loadJobs();
  if (state.currentJob) {
    const j = state.jobs.find((x) => x.id === state.currentJob.id);
    if (j) progressed(j);
  }
}
