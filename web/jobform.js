// The job form: its inputs into `state.form`, its live preview (re-planned 100 ms after each
// change), the API's errors next to the inputs they name, and the job planned on submission.
import { api } from "./api.js";
import { drawDirection } from "./direction.js";
import { $, replaceOptions, safe } from "./dom.js";
import { statsText } from "./format.js";
import { deselectJob, loadJobs, selectJob } from "./jobs.js";
import { drawPlan } from "./map.js";
import { set, state, subscribe } from "./state.js";

// the inputs kept in `state.form`, each as `job-<name>` (the field and the direction apart)
const INPUTS = [
  "row_spacing", "headland_m", "sampling", "spacing_m", "every_lanes", "budget", "speed", "start_at", "vehicle_id",
];

let previewTimer = null;
let previewSeq = 0; // the latest preview asked for: an answer to an older one is dropped

export function setUpJobForm() {
  for (const name of INPUTS) {
    const input = $(`job-${name}`);
    input.value = state.form[name];
    input.addEventListener("input", () => {
      set({ form: { ...state.form, [name]: input.value } });
      if (name === "sampling") showBudget();
      schedulePreview();
    });
  }
  showBudget();
  subscribe("fieldId", () => {
    fillPriorJobs();
    schedulePreview();
  });
  subscribe("direction", schedulePreview);
  $("job").addEventListener("submit", submit);
}

// the budget is the adaptive sampling's
function showBudget() {
  $("job-budget").disabled = state.form.sampling === "grid";
}

// sampling adaptive from each of the selected field's jobs done, or a grid (chosen again)
function fillPriorJobs() {
  const prior = state.jobs.filter((j) => j.status === "done" && j.field_id === state.fieldId);
  replaceOptions($("job-sampling"), [
    ["grid", "a grid"],
    ...prior.map((j) => [j.id, `adaptive, from job ${j.id.slice(0, 8)}'s weed map`]),
  ]);
  set({ form: { ...state.form, sampling: "grid" } });
  showBudget();
}

function jobBody() {
  const f = state.form;
  const { abLine, deg } = state.direction;
  const body = {
    field_id: state.fieldId,
    row_spacing: Number(f.row_spacing),
    headland_m: Number(f.headland_m),
    sampling: {
      spacing_m: Number(f.spacing_m),
      every_lanes: Number(f.every_lanes),
      adaptive: f.sampling !== "grid" ? { prior_job_id: f.sampling, budget: Number(f.budget) } : null,
    },
    speed: Number(f.speed),
    vehicle_id: f.vehicle_id || null,
    start_at: f.start_at ? new Date(f.start_at).toISOString() : null,
  };
  if (abLine) body.ab_line = abLine;
  else body.sowing_direction_deg = Number(deg);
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

function schedulePreview() {
  clearTimeout(previewTimer);
  previewTimer = setTimeout(() => safe(preview, "job-error")(), 100);
}

// the plan of the form as it is, in place of a selected job's
async function preview() {
  if (!state.fieldId) return;
  const seq = ++previewSeq,
    t0 = performance.now();
  $("preview-stats").textContent = "planning…";
  try {
    const p = await api("/jobs/preview", { method: "POST", body: jobBody() });
    if (seq !== previewSeq) return;
    showFormErrors(null);
    if (state.currentJob) deselectJob();
    drawPlan(p.plan);
    drawDirection();
    const ms = Math.round(performance.now() - t0);
    $("preview-stats").textContent = `Preview: ${statsText(p.stats)} (planned in ${ms} ms)`;
  } catch (e) {
    if (seq !== previewSeq) return;
    $("preview-stats").textContent = "";
    showFormErrors(e);
  }
}

async function submit(ev) {
  ev.preventDefault();
  clearTimeout(previewTimer);
  previewSeq++;
  showFormErrors(null);
  try {
    const job = await api("/jobs", { method: "POST", body: jobBody() });
    $("preview-stats").textContent = "";
    await loadJobs();
    await safe(selectJob)(job.id);
  } catch (e) {
    showFormErrors(e);
  }
}
