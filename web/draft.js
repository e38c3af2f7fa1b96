// A field's boundary drawn, typed (corners, no pointer needed) or an existing one's edited,
// holes cut out of it, then saved (POST a new field, PATCH an edited one).
import { api } from "./api.js";
import { $ } from "./dom.js";
import { loadFields, selectField } from "./fields.js";
import { draftText, errorsAt } from "./format.js";
import { latLon } from "./geo.js";
import { fitTo, map } from "./map.js";
import { selectedField, set, state } from "./state.js";

export function setUpDraft() {
  $("draw-field").addEventListener("click", () => {
    discard();
    map.pm.enableDraw("Polygon", { finishOn: null });
  });
  $("cut-hole").addEventListener("click", () => {
    if (state.draft) map.pm.enableGlobalCutMode({ layersToCut: [state.draft.layer] });
  });
  $("edit-field").addEventListener("click", () => {
    const f = selectedField();
    if (!f) return;
    discard();
    const layer = L.geoJSON(f).getLayers()[0];
    layer.addTo(map);
    start(layer, f.id, f.properties.name);
  });
  $("corners-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const pts = corners($("corners").value);
    if (!pts) return;
    discard();
    const layer = L.polygon(pts).addTo(map);
    fitTo(layer, 20);
    start(layer, null, "");
  });
  $("field-name").addEventListener("input", (ev) => {
    if (state.draft) set({ draft: { ...state.draft, name: ev.target.value } });
  });
  $("discard-field").addEventListener("click", discard);
  $("save-field").addEventListener("submit", save);
}

// "lat, lon" lines as [[lat, lon], ...], or null with what is wrong said
function corners(text) {
  const pts = [];
  const lines = text
    .split("\n")
    .map((l) => l.trim())
    .filter(Boolean);
  for (const [i, line] of lines.entries()) {
    const at = latLon(line, /[ ,;\t]+/);
    if (!at) {
      $("corners-error").textContent = `line ${i + 1}: give a latitude and a longitude in degrees`;
      return null;
    }
    pts.push(at);
  }
  if (pts.length < 3) {
    $("corners-error").textContent = "give at least 3 corners";
    return null;
  }
  $("corners-error").textContent = "";
  return pts;
}

// a polygon drawn on the map (Geoman's): a new field's draft
export const drawn = (layer) => start(layer, null, "");

// a hole cut out of the draft: Geoman gives the cut polygon as a new layer
export function cut(original, layer) {
  if (!state.draft || original !== state.draft.layer) return;
  set({ draft: { ...state.draft, layer } });
  watchArea();
}

// the outline `layer` to edit: a new field's (fieldId null) or the field's
function start(layer, fieldId, name) {
  set({ draft: { layer, fieldId, name } });
  layer.setStyle({ color: "#c05000", weight: 3 });
  layer.pm.enable({ allowSelfIntersection: false });
  $("save-field").hidden = false;
  $("cut-hole").disabled = false;
  $("save-field-error").textContent = "";
  watchArea();
  $("field-name").focus();
  $("field-name").value = name;
}

// the draft's area and holes, as it is edited; of the draft's layer at the time (a layer cut
// still says it was edited)
function watchArea() {
  const show = () => {
    $("draft-area").textContent = draftText(state.draft.layer.toGeoJSON().geometry);
  };
  state.draft.layer.pm.enable({ allowSelfIntersection: false });
  state.draft.layer.on("pm:edit pm:vertexadded pm:vertexremoved pm:markerdragend", show);
  show();
}

function discard() {
  map.pm.disableDraw();
  map.pm.disableGlobalCutMode();
  if (state.draft) {
    state.draft.layer.pm.disable();
    map.removeLayer(state.draft.layer);
  }
  set({ draft: null });
  $("save-field").hidden = true;
  $("cut-hole").disabled = true;
}

async function save(ev) {
  ev.preventDefault();
  const draft = state.draft;
  if (!draft) return;
  $("save-field-error").textContent = "";
  const g = draft.layer.toGeoJSON().geometry;
  const rings = g.type === "MultiPolygon" ? g.coordinates[0] : g.coordinates;
  const body = {
    name: draft.name.trim(),
    boundary: { type: "Polygon", coordinates: [rings[0]] },
    holes: rings.slice(1).map((r) => ({ type: "Polygon", coordinates: [r] })),
  };
  try {
    const f = draft.fieldId
      ? await api(`/fields/${draft.fieldId}`, { method: "PATCH", body })
      : await api("/fields", { method: "POST", body });
    discard();
    await loadFields();
    selectField(f.id, true);
  } catch (e) {
    $("save-field-error").textContent = Array.isArray(e.detail) ? errorsAt(e.detail) : e.message;
  }
}
