// The jobs: their list, the one selected (its plan, progress and commands, live while it
// runs), and the header's emergency stop for every vehicle out.
import { api } from "./api.js";
import { clearDirection } from "./direction.js";
import { $, el, safe } from "./dom.js";
import { jobLabel, progressText, statsText } from "./format.js";
import { FINAL, follow as followWatch, selectWatch, watch } from "./live.js";
import { drawPlan } from "./map.js";
import { loadPhotos, showWeedMap } from "./results.js";
import { fieldById, set, state, subscribe } from "./state.js";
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
}

export async function loadJobs() {
  set({ jobs: await api("/jobs") });
  // a refresh must not take the keyboard's place away
  const focused = [...buttons].find(([, b]) => b === document.activeElement);
  const ul = $("jobs");
  ul.replaceChildren();
  buttons.clear();
  for (const j of state.jobs) {
    const b = el("button", { type: "button", textContent: jobLabel(j, fieldById(j.field_id)) });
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
}

export async function selectJob(id) {
  deselectJob();
  clearDirection(); // the form's arrow: back with the form's next change
  const job = await api(`/jobs/${id}`);
  $("job-detail").hidden = false;
  $("detail-error").textContent = "";
  $("sample").replaceChildren();
  $("job-stats").textContent = statsText(job.stats || {});
  set({ currentJob: job, progress: job, photos: new Map(), weedMap: null });
  drawPlan(null); // the preview's goes at once
  drawPlan(await api(`/jobs/${id}/plan.geojson`));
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
  $("job-progress").textContent = progressText(p, photographed, (job.stats && job.stats.samples) || 0);
  for (const [command, b] of commands) b.disabled = !p.commands.includes(command);
  $("stop-all").classList.toggle("live", OUT.includes(p.status));
  for (const b of document.querySelectorAll("[data-export]")) b.disabled = photographed === 0;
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
  $("detail-error").textContent = "";
  try {
    const j = await api(`/jobs/${state.currentJob.id}/commands`, { method: "POST", body: { command } });
    if (!state.currentJob) return; // deselected meanwhile
    progressed(j);
    if (OUT.includes(j.status)) followJob(j);
    await loadJobs();
  } catch (e) {
    $("detail-error").textContent = e.message;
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
