// The job form: its inputs into `state.form`, its live preview (re-planned 100 ms after each
// change), the errors in plain words next to the inputs they name (an empty number is one,
// found here before anything is sent), a failed plan said on the map, and the job planned
// on submission.
import { api } from "./api.js";
import { drawDirection } from "./direction.js";
import { $, replaceOptions, safe } from "./dom.js";
import { INPUT_WORDS, batteryWarning, plainError, statsText } from "./format.js";
import { deselectJob, loadJobs, selectJob } from "./jobs.js";
import { drawPlan, showNote } from "./map.js";
import { set, state, subscribe } from "./state.js";

// the inputs kept in `state.form`, each as `job-<name>` (the field and the direction apart)
const INPUTS = [
  "name", "row_spacing", "headland_m", "mode", "sampling", "spacing_m", "every_lanes", "budget", "speed", "start_at", "vehicle_id",
];
// the numbers the form needs (an empty one is an error, not 0)
const NUMBERS = ["headland_m", "spacing_m", "every_lanes", "budget", "speed"];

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
    // a field looked at while a job is selected leaves the job be: the form re-plans when
    // it is changed
    if (!state.currentJob) schedulePreview();
  });
  // the direction follows the field too: only the farmer's own change of it re-plans over a
  // selected job (typed here, or the arrow and lines drawn once the job is put away)
  subscribe("direction", () => {
    if (!state.currentJob) schedulePreview();
  });
  $("job-sowing_direction_deg").addEventListener("input", schedulePreview);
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

// the inputs' own errors, before anything is sent: [{ loc, msg }] as the API gives them
function localErrors() {
  const f = state.form,
    out = [];
  const check = (name, value) => {
    const [words, unit] = INPUT_WORDS[name];
    const u = unit ? ` in ${unit}` : "";
    if (String(value).trim() === "") out.push({ loc: ["body", name], msg: `Give ${words}${u}` });
    else if (!Number.isFinite(Number(value))) out.push({ loc: ["body", name], msg: `${words} must be a number${u}` });
  };
  for (const name of NUMBERS) if (name !== "budget" || f.sampling !== "grid") check(name, f[name]);
  if (!state.direction.abLine) check("sowing_direction_deg", state.direction.deg);
  return out;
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
    mode: f.mode,
    speed: Number(f.speed),
    vehicle_id: f.vehicle_id || null,
    name: f.name.trim() || null,
    start_at: f.start_at ? new Date(f.start_at).toISOString() : null,
  };
  if (abLine) body.ab_line = abLine;
  else body.sowing_direction_deg = Number(deg);
  return body;
}

// each error next to the input it names (the last part of its location), in plain words;
// the first error's input is brought into view
function showFormErrors(e) {
  for (const p of document.querySelectorAll("#job .error")) p.textContent = "";
  for (const i of document.querySelectorAll("#job [aria-invalid]")) i.removeAttribute("aria-invalid");
  if (!e) return;
  const details = Array.isArray(e.detail) ? e.detail : [];
  let first = null;
  for (const d of details) {
    const name = d.loc[d.loc.length - 1];
    const p = document.querySelector(`#job .error[data-for="${name}"]`) || $("job-error");
    p.textContent = p.textContent ? `${p.textContent}; ${plainError(d)}` : plainError(d);
    const input = $(`job-${name}`);
    if (input) input.setAttribute("aria-invalid", "true");
    first = first || (input ? p : null) || p;
  }
  if (!details.length) {
    $("job-error").textContent = e.message;
    first = $("job-error");
  }
  if (first) first.scrollIntoView({ block: "nearest" });
}

// a plan that cannot be made: no preview left to mislead, and why on the map
function failed(e) {
  drawPlan(null);
  const details = Array.isArray(e.detail) ? e.detail : [];
  showNote(`No plan: ${details.length ? details.map(plainError).join("; ") : e.message}`);
}

const selectedId = () => (state.currentJob ? state.currentJob.id : null);

// a preview 100 ms after the last change; it replaces the job selected when it was asked
// for (the farmer changed the form over it), never one selected since (a job clicked while
// the field's preview was on its way stays selected)
function schedulePreview() {
  clearTimeout(previewTimer);
  const over = selectedId();
  previewTimer = setTimeout(() => safe(preview, "job-error")(over), 100);
}

// the plan of the form as it is, in place of a selected job's
async function preview(over) {
  if (!state.fieldId || selectedId() !== over) return;
  const seq = ++previewSeq,
    t0 = performance.now();
  const local = localErrors();
  if (local.length) {
    $("preview-stats").textContent = "";
    const e = { detail: local, message: "" };
    showFormErrors(e);
    if (state.currentJob) deselectJob();
    failed(e);
    return;
  }
  $("preview-stats").textContent = "planning…";
  try {
    const p = await api("/jobs/preview", { method: "POST", body: jobBody() });
    if (seq !== previewSeq || selectedId() !== over) return;
    showFormErrors(null);
    showNote(null);
    if (state.currentJob) deselectJob();
    drawPlan(p.plan);
    drawDirection();
    const ms = Math.round(performance.now() - t0);
    $("preview-stats").textContent = `Preview: ${statsText(p.stats)} (planned in ${ms} ms)`;
    $("preview-stats").classList.toggle("over", Boolean(batteryWarning(p.stats)));
  } catch (e) {
    if (seq !== previewSeq || selectedId() !== over) return;
    $("preview-stats").textContent = "";
    showFormErrors(e);
    if (e.status === 422) failed(e);
  }
}

async function submit(ev) {
  ev.preventDefault();
  clearTimeout(previewTimer);
  previewSeq++;
  showFormErrors(null);
  const local = localErrors();
  if (local.length) {
    showFormErrors({ detail: local, message: "" });
    return;
  }
  try {
    const job = await api("/jobs", { method: "POST", body: jobBody() });
    $("preview-stats").textContent = "";
    showNote(null);
    set({ form: { ...state.form, name: "" } });
    $("job-name").value = "";
    await loadJobs();
    await safe(selectJob)(job.id);
  } catch (e) {
    showFormErrors(e);
  }
}
