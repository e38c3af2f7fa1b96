// The UI's state: one object, the only place a value lives. Inputs are copied in when the
// farmer changes or submits them; nothing is read back from the page. Modules keep only their
// machinery: Leaflet layers, the elements they made, event streams, timers, the preview's
// request counter.

export const TOKEN_KEY = "agbot-token";

export const state = {
  token: sessionStorage.getItem(TOKEN_KEY),
  health: null, // the base station's /health (its 3D view's port)
  admin: false, // the session may register vehicles
  vehicles: [], // as GET /vehicles gives them
  following: null, // the vehicle id the map follows (null: none)
  lostTelemetry: new Set(), // the watched jobs whose vehicle has gone silent
  fields: [],
  fieldId: "", // the selected field's ("" while there is none)
  jobs: [],
  // the job form's inputs as typed (strings, as the inputs hold them); the field and the
  // sowing direction apart
  form: {
    name: "",
    row_spacing: "0.5",
    headland_m: "4",
    mode: "sampling", // or "coverage": every lane
    sampling: "grid", // "grid", or the prior job's id for adaptive sampling
    spacing_m: "20",
    every_lanes: "4",
    budget: "30",
    speed: "1",
    start_at: "",
    vehicle_id: "",
  },
  // deg: a true bearing, as typed; abLine ({lat_a, lon_a, lat_b, lon_b}) fixes
  // it when set, `choice` being the field's AB line's index ("" for none), `what` its name
  direction: { deg: "0", abLine: null, choice: "", what: "AB line" },
  pick: null, // a map-click mode: "edge" or "ab"
  abPoints: [], // the AB line's points clicked so far
  draft: null, // the field being drawn or edited: { layer (Geoman edits it), fieldId, name }
  showOrtho: true,
  currentJob: null, // the selected job
  progress: null, // its last progress: { status, legs_done, legs_total, commands, stops }
  photos: new Map(), // sample_id -> photo of the selected job
  rehearsal: null, // its rehearsal as GET /jobs/{id}/rehearsal gives it (null: none)
  weedMap: null,
  showUncertainty: false,
  viewerShown: false, // the 3D view embedded
  alerts: [], // the newest first: { text, cleared }
};

const subscribers = new Map(); // key -> the functions to call when it is set

export function subscribe(key, fn) {
  if (!subscribers.has(key)) subscribers.set(key, []);
  subscribers.get(key).push(fn);
}

// assign, then tell each subscriber of the keys set once (in the order they subscribed)
export function set(patch) {
  Object.assign(state, patch);
  const due = new Set(Object.keys(patch).flatMap((key) => subscribers.get(key) || []));
  for (const fn of due) fn();
}

export const fieldById = (id) => state.fields.find((f) => f.id === id);
export const selectedField = () => fieldById(state.fieldId);
