// The farmer's UI, wired: the session (log in and out), each part set up, the map made on the
// first log-in, and the lists refreshed while logged in. See README.md for the module map.
import { api, logIn } from "./api.js";
import { onMapClick, setUpDirection } from "./direction.js";
import { $, safe } from "./dom.js";
import { cut, drawn, setUpDraft } from "./draft.js";
import { loadFields, setUpFields } from "./fields.js";
import { setUpJobForm } from "./jobform.js";
import { loadJobs, setUpJobs, stopPhotos } from "./jobs.js";
import { followedTrail, loadVehicles, setUpVehicles, stopWatching, watches } from "./live.js";
import { fieldLayer, map, planLayer, samplePoints, setBaseMap, setUpMap, weedColour, weedLayer } from "./map.js";
import { rehearsalLayer, setUpRehearsal } from "./rehearsal.js";
import { drawnCellM, showSample, setUpResults } from "./results.js";
import { TOKEN_KEY, set, state, subscribe } from "./state.js";

const REFRESH_MS = 5000; // vehicles connect and jobs change from elsewhere (a schedule, another browser)
let refreshTimer = null;

async function start() {
  $("login-view").hidden = true;
  $("app-view").hidden = false;
  $("logout").hidden = false;
  setUpMap({ onClick: safe(onMapClick, "job-error"), onDrawn: drawn, onCut: cut, onSample: safe(showSample) });
  map.invalidateSize();
  let admin = true; // the bootstrap admin token has no user
  try {
    const me = await api("/users/me");
    $("who").textContent = me.username;
    admin = me.role === "admin";
  } catch {
    $("who").textContent = "admin";
  }
  set({ admin });
  $("add-vehicle").hidden = !admin;
  set({ health: await api("/health") });
  setBaseMap(await api("/basemap"), state.token);
  await Promise.all([loadVehicles(), api("/jobs").then((jobs) => set({ jobs }))]);
  await loadFields();
  await loadJobs();
  clearInterval(refreshTimer);
  refreshTimer = setInterval(
    safe(async () => {
      if (!state.token) return;
      await loadVehicles();
      await loadJobs();
    }),
    REFRESH_MS,
  );
}

function stop() {
  stopWatching();
  stopPhotos();
  clearInterval(refreshTimer);
  $("app-view").hidden = true;
  $("login-view").hidden = false;
  $("logout").hidden = true;
  $("who").textContent = "";
}

// a token starts the session, none ends it (logged out, or refused by the API)
subscribe("token", () => {
  if (state.token) {
    sessionStorage.setItem(TOKEN_KEY, state.token);
    safe(start)();
  } else {
    sessionStorage.removeItem(TOKEN_KEY);
    stop();
  }
});

$("login").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("login-error").textContent = "";
  try {
    set({ token: await logIn($("username").value, $("password").value) });
  } catch (e) {
    $("login-error").textContent = e.message;
  }
});
$("logout").addEventListener("click", () => set({ token: null }));

setUpFields();
setUpDraft();
setUpDirection();
setUpJobForm();
setUpJobs();
setUpResults();
setUpRehearsal();
setUpVehicles();

// the map, its layers and the vehicles' streams, for the browser tests and the console
Object.defineProperties(window, {
  map: { get: () => map },
  fieldLayer: { get: () => fieldLayer },
  planLayer: { get: () => planLayer },
  weedLayer: { get: () => weedLayer },
  rehearsalLayer: { get: () => rehearsalLayer },
  live: { get: () => watches },
  trail: { get: followedTrail },
  samplePoints: { get: () => samplePoints },
  weedColour: { get: () => weedColour },
  drawnCellM: { get: () => drawnCellM },
});

if (state.token) safe(start)();
