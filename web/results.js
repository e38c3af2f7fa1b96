// The selected job's results: its photos (a sample clicked shows its own and its analysis),
// its weed map (cover or uncertainty) and the exports.
import { api, request } from "./api.js";
import { $, el, safe } from "./dom.js";
import { pct } from "./format.js";
import { followedTrail } from "./live.js";
import { drawWeedMap, markPhotographed } from "./map.js";
import { set, state, subscribe } from "./state.js";

export function setUpResults() {
  $("show-uncertainty").checked = state.showUncertainty;
  $("show-uncertainty").addEventListener("change", (ev) => set({ showUncertainty: ev.target.checked }));
  const draw = () => {
    const trail = followedTrail();
    drawWeedMap(state.weedMap, state.showUncertainty, trail && trail.line);
  };
  subscribe("weedMap", draw);
  subscribe("showUncertainty", draw);
  for (const b of document.querySelectorAll("[data-export]")) {
    b.addEventListener("click", () => download(b.dataset.export));
  }
}

export async function loadPhotos() {
  if (!state.currentJob) return;
  const got = await api(`/jobs/${state.currentJob.id}/photos`);
  set({ photos: new Map(got.filter((p) => p.sample_id).map((p) => [p.sample_id, p])) });
  markPhotographed(state.photos);
}

// the map's cells as drawn: 1 m, coarser on a large field so that at most about 25,000 are
// drawn (the 1 m map of 50 ha is 500,000 polygons, 176 MB of GeoJSON: more than a browser
// draws); the GeoJSON download keeps the 1 m cells
export const DRAWN_CELLS_MAX = 25000;
export function drawnCellM(areaM2) {
  return Math.max(1, Math.ceil(2 * Math.sqrt((areaM2 || 0) / DRAWN_CELLS_MAX)) / 2);
}

export async function showWeedMap(id) {
  const job = state.currentJob && state.currentJob.id === id ? state.currentJob : null;
  // the map's grid covers the field, its headland too: the cropped area and a margin
  const cell = drawnCellM(1.25 * ((job && job.stats && job.stats.cropped_area_m2) || 0));
  try {
    set({ weedMap: await api(`/jobs/${id}/weedmap?cell_m=${cell}`) });
  } catch (e) {
    $("detail-error").textContent = e.message;
  }
}

// a sample point clicked (its marker): its photo and what the analysis found, in a popup
// at the point and beside the map
export async function showSample(sampleId, marker) {
  if (!state.currentJob) return;
  const p = state.photos.get(sampleId);
  const url = p ? URL.createObjectURL(await request(p.thumbnail_url)) : null;
  // decoded first, so the popup opens at its full height and the map pans to show it all
  // (an image sized only once loaded grew the popup past the map's top edge)
  const probe = new Image();
  if (url) {
    probe.src = url;
    await probe.decode().catch(() => {}); // one that does not decode is shown as the browser can
  }
  const height = probe.naturalWidth ? Math.round((200 * probe.naturalHeight) / probe.naturalWidth) : undefined;
  const card = () => {
    const title = el("h3", { textContent: `Sample ${sampleId}` });
    if (!p) return el("div", { className: "sample-card" }, title, el("p", { textContent: "no photo yet" }));
    const a = p.analysis || {};
    const im = el("img", { src: url, alt: `photo of sample ${sampleId}`, width: 200 });
    if (height) im.height = height;
    const dl = el("dl");
    for (const [k, v] of [
      ["weed cover", pct(a.weed_cover_pct)],
      ["vegetation", pct(a.vegetation_pct)],
      ["crop", pct(a.crop_pct)],
      ["ExG threshold", a.exg_threshold === undefined ? "–" : Number(a.exg_threshold).toFixed(3)],
      ["taken", new Date(p.received_at).toLocaleString()],
    ]) {
      dl.append(el("dt", { textContent: k }), el("dd", { textContent: v }));
    }
    if (!p.analysis) dl.append(el("dt", { textContent: "analysis" }), el("dd", { textContent: "not yet made" }));
    const full = el("button", { type: "button", textContent: "Open the full photo" });
    full.addEventListener(
      "click",
      safe(async () => {
        const blob = await request(p.url);
        window.open(URL.createObjectURL(blob), "_blank", "noopener");
      }),
    );
    const del = el("button", { type: "button", textContent: "Delete this photo" });
    const error = el("p", { className: "error", role: "alert" });
    del.addEventListener("click", () => deletePhoto(sampleId, p, marker, error));
    return el("div", { className: "sample-card" }, title, im, dl, full, del, error);
  };
  $("sample").replaceChildren(card());
  if (marker) marker.bindPopup(card(), { maxWidth: 260, className: "sample-popup" }).openPopup();
}

// a photo deleted (asked first): the sample is un-photographed again and the weed map made
// from the photos left; a refusal is said under the button
async function deletePhoto(sampleId, photo, marker, error) {
  const job = state.currentJob;
  if (!job || !confirm(`Delete the photo of sample ${sampleId}? The weed map is made again without it.`)) return;
  try {
    await api(`/jobs/${job.id}/photos/${photo.sha256}`, { method: "DELETE" });
  } catch (e) {
    error.textContent = `The photo was not deleted: ${e.message}`;
    return;
  }
  // its bound popup shows the photo: unbound, so the next click asks again
  if (marker) marker.closePopup().unbindPopup();
  await loadPhotos();
  if (job.status === "done") {
    if (state.photos.size) await showWeedMap(job.id);
    else set({ weedMap: null });
  }
  await showSample(sampleId, null);
}

// an export of the selected job (its name in the API), as the browser saves a file
async function download(name) {
  const job = state.currentJob;
  if (!job) return;
  try {
    const data = await api(`/jobs/${job.id}/${name}`);
    const blob = data instanceof Blob ? data : new Blob([JSON.stringify(data)], { type: "application/geo+json" });
    const a = el("a", {
      href: URL.createObjectURL(blob),
      download: `${job.id.slice(0, 8)}-${name}${name === "weedmap" ? ".geojson" : ""}`,
    });
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  } catch (e) {
    $("detail-error").textContent = e.message;
  }
}
