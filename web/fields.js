// The fields: their list (and the job form's choice of one), the one selected (the map goes
// to it; the first view is the newest field's), renamed or deleted, going to a place,
// importing a file, and an orthophoto under it.
import { api } from "./api.js";
import { $, el, replaceOptions, safe } from "./dom.js";
import { hectares } from "./format.js";
import { latLon } from "./geo.js";
import { clearOrtho, drawFields, drawOrtho, fitTo, map } from "./map.js";
import { fieldById, selectedField, set, state } from "./state.js";

const buttons = new Map(); // field id -> its entry in the list

export function setUpFields() {
  $("job-field_id").addEventListener("change", (ev) => selectField(ev.target.value, true));
  $("goto").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const at = latLon($("goto-at").value, /[ ,;]+/);
    $("goto-error").textContent = at ? "" : "give a latitude and a longitude in degrees, e.g. 52.0, 5.6";
    if (at) map.setView(at, 19);
  });
  $("import").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const f = await upload("/fields/import", "field-file", "import-error");
    if (f) selectField(f.id, true);
  });
  // the server warps it to the map's CRS
  $("ortho").addEventListener("submit", (ev) => {
    ev.preventDefault();
    if (state.fieldId) upload(`/fields/${state.fieldId}/orthophoto`, "ortho-file", "ortho-error");
    else $("ortho-error").textContent = "select a field first";
  });
  $("field-edit").addEventListener("submit", safe(renameField, "field-edit-error"));
  $("field-delete").addEventListener("click", safe(deleteField, "field-edit-error"));
  $("ortho-show").checked = state.showOrtho;
  $("ortho-show").addEventListener("change", (ev) => {
    set({ showOrtho: ev.target.checked });
    showOrtho(selectedField());
  });
}

// the file chosen in the input `input` posted to `path`, then the fields loaded again: the
// answer, or null with the refusal said in the element `where`
async function upload(path, input, where) {
  $(where).textContent = "";
  const fd = new FormData();
  fd.append("file", $(input).files[0]);
  try {
    const answer = await api(path, { method: "POST", form: fd });
    await loadFields();
    return answer;
  } catch (e) {
    $(where).textContent = e.message;
    return null;
  }
}

async function renameField(ev) {
  ev.preventDefault();
  $("field-edit-error").textContent = "";
  const name = $("field-rename").value.trim();
  if (!name) {
    $("field-edit-error").textContent = "Give the field a name";
    return;
  }
  await api(`/fields/${state.fieldId}`, { method: "PATCH", body: { name } });
  await loadFields();
}

async function deleteField() {
  const f = selectedField();
  $("field-edit-error").textContent = "";
  if (!f || !confirm(`Delete the field “${f.properties.name}”?`)) return;
  await api(`/fields/${f.id}`, { method: "DELETE" }); // refused with the reason while it has jobs
  set({ fieldId: "" });
  await loadFields();
}

// the newest field (the one the farmer worked on last)
const newest = (fields) => fields.reduce((a, f) => (!a || f.properties.created_at > a.properties.created_at ? f : a), null);

export async function loadFields() {
  set({ fields: await api("/fields") });
  const was = state.fieldId;
  const kept = state.fields.some((f) => f.id === was);
  const id = kept ? was : state.fields.length ? newest(state.fields).id : "";
  const ul = $("fields");
  ul.replaceChildren();
  buttons.clear();
  for (const f of state.fields) {
    const name = `${f.properties.name} — ${hectares(f.properties.area_ha)} ha`;
    const b = el("button", { type: "button", textContent: name });
    b.addEventListener("click", () => selectField(f.id, true));
    ul.append(el("li", {}, b));
    buttons.set(f.id, b);
  }
  drawFields(state.fields);
  replaceOptions($("job-field_id"), state.fields.map((f) => [f.id, f.properties.name]));
  $("job-field_id").value = id;
  // the first view (or the selected field gone): the newest field, not all of them at once
  selectField(id, !kept && !state.draft);
}

// the field `id` selected (and the view `fit` to it): the job form and the map follow it
export function selectField(id, fit) {
  const f = fieldById(id);
  for (const [fid, b] of buttons) b.setAttribute("aria-current", String(fid === id));
  $("edit-field").disabled = !f;
  $("field-edit").hidden = !f;
  if (!f) return;
  $("field-rename").value = f.properties.name;
  $("job-field_id").value = id;
  if (fit) fitTo(f, 20);
  set({ fieldId: id });
  showOrtho(f);
}

// the field's orthophoto under the outlines, if it has one and it is to be shown
async function showOrtho(f) {
  clearOrtho();
  const o = f && f.properties.orthophoto;
  if (!o || !state.showOrtho) return;
  const blob = await api(`/fields/${f.id}/orthophoto`);
  drawOrtho(URL.createObjectURL(blob), o.bounds);
}
