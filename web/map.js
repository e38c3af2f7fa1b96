// The map (Leaflet, vendored as the global `L`, with Geoman's `map.pm`): a base map (the base
// station's own tiles, an online tile server, or a plain background), a scale bar, a north
// arrow, and its layers from the bottom up: an orthophoto, the fields, the plan, the weed
// map, the vehicles and the sowing direction. It draws what it is given; the modules that
// own the values call it.

// lanes blue, crop rows green, turns and transits brown, samples red, way-points grey
const PLAN_COLOURS = {
  lane: "#2f6fd0",
  crop_row: "#3c8c3c",
  sample: "#c00000",
  waypoint: "#555555",
  boundary: "#1d3b1d",
  headland: "#8a5a00",
  cropped_area: "#3c8c3c",
};

export let map = null;
export let fieldLayer, planLayer, weedLayer, vehicleLayer, directionLayer;
let ortho = null; // the orthophoto shown: { layer, url } (its object URL to free)
let legend = null;
let note = null; // a message on the map (why there is no plan)

// matplotlib's YlOrRd and Greys (ColorBrewer's 9 classes), as the saved weedmap.png has them
export const PALETTES = {
  YlOrRd: ["#ffffcc", "#ffeda0", "#fed976", "#feb24c", "#fd8d3c", "#fc4e2a", "#e31a1c", "#bd0026", "#800026"],
  Greys: ["#ffffff", "#f0f0f0", "#d9d9d9", "#bdbdbd", "#969696", "#737373", "#525252", "#252525", "#000000"],
};

// the palette's colour at t in [0, 1], linear between its stops (as matplotlib interpolates)
export function ramp(palette, t) {
  const stops = PALETTES[palette];
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(x));
  const f = x - i;
  const rgb = (h) => [1, 3, 5].map((k) => parseInt(h.slice(k, k + 2), 16));
  const [a, b] = [rgb(stops[i]), rgb(stops[i + 1])];
  return `rgb(${a.map((v, k) => Math.round(v + (b[k] - v) * f)).join(",")})`;
}

// the map in the #map element, once; `on` the farmer's acts on it: onClick(event),
// onDrawn(polygon layer), onCut(original layer, cut layer), onSample(sample id, its marker)
export function setUpMap(on) {
  if (map) return;
  map = L.map("map", { zoomSnap: 0.25, maxZoom: 22 }).setView([52, 5.6], 5);
  map.attributionControl.setPrefix(false); // no flag, no link out: the base map's own words only
  L.control.scale({ metric: true, imperial: false }).addTo(map);
  const North = L.Control.extend({
    onAdd() {
      const d = L.DomUtil.create("div", "north");
      d.innerHTML = "&uarr;<br>N";
      d.title = "north";
      return d;
    },
  });
  new North({ position: "topright" }).addTo(map);
  map.createPane("ortho").style.zIndex = 250; // under the outlines and the plan
  // the outlines take no clicks: the samples and the map under them do
  const outline = { color: "#1d3b1d", weight: 2, fillOpacity: 0.05, interactive: false };
  fieldLayer = L.geoJSON(null, { style: outline, pmIgnore: true }).addTo(map);
  // thousands of lanes, rows and cells: drawn on a canvas, not as SVG elements
  const canvas = L.canvas({ padding: 0.2, tolerance: 4 });
  planLayer = L.geoJSON(null, {
    pmIgnore: true,
    renderer: canvas,
    // Leaflet styles every feature with this, the points too: each kind its own
    style: planStyle,
    pointToLayer: (f, ll) => L.circleMarker(ll, { renderer: canvas, pmIgnore: true, ...planStyle(f) }),
    onEachFeature: (f, layer) => {
      if (f.properties.kind === "sample") layer.on("click", () => on.onSample(f.properties.sample_id, layer));
    },
  }).addTo(map);
  weedLayer = L.geoJSON(null, { pmIgnore: true, interactive: false, renderer: canvas }).addTo(map);
  vehicleLayer = L.layerGroup().addTo(map);
  directionLayer = L.layerGroup().addTo(map);
  map.pm.setGlobalOptions({ allowSelfIntersection: false, snappable: true, finishOnEnter: true });
  map.on("pm:create", (e) => {
    if (e.shape === "Polygon") on.onDrawn(e.layer);
  });
  map.on("pm:cut", (e) => on.onCut(e.originalLayer, e.layer));
  map.on("click", on.onClick);
  let radius = sampleRadius();
  map.on("zoomend", () => {
    if (sampleRadius() === radius) return;
    radius = sampleRadius();
    for (const l of samples()) l.setStyle(planStyle(l.feature));
  });
}

// a sample's radius [px] at the map's zoom: 7 px close up (to be clicked), smaller further out,
// where hundreds of them at 7 px merged into one band hiding the lanes and the field
const sampleRadius = () => {
  const z = map ? map.getZoom() : 20;
  return z >= 19 ? 7 : z >= 17 ? 4 : 2;
};

// a plan feature's style: samples big, clickable and filled once photographed; lines thin
function planStyle(f) {
  const kind = f.properties.kind;
  const colour = PLAN_COLOURS[kind] || "#8a5a00";
  if (kind === "sample") {
    const shot = Boolean(f.properties.photographed);
    const radius = sampleRadius();
    return { radius, color: "#c00000", weight: radius > 2 ? 2 : 1, fillColor: shot ? "#ffd000" : "#ffffff", fillOpacity: 1, interactive: true };
  }
  if (f.geometry.type === "Point") return { radius: 2, color: colour, fillOpacity: 0.9, weight: 1, interactive: false };
  // a sampling mission drives only the lanes that hold samples: the others faint
  if (kind === "lane" && f.properties.driven === false) return { color: "#a9c4ec", weight: 0.7, interactive: false };
  const weight = kind === "crop_row" ? 0.5 : kind === "lane" ? 2.5 : 1.5;
  return { color: colour, weight, fillOpacity: 0.04, interactive: false };
}

// the base map under everything: `bm` as GET /basemap gives it; `token` for the base
// station's own tiles (an image request sends no header)
let baseTiles = null;
export function setBaseMap(bm, token) {
  if (baseTiles) baseTiles.remove();
  baseTiles = null;
  if (!bm || bm.kind === "none") return;
  const own = bm.kind === "offline";
  const url = own ? `${bm.url}?access_token=${encodeURIComponent(token)}` : bm.url;
  const b = bm.bounds;
  baseTiles = L.tileLayer(url, {
    attribution: bm.attribution || "",
    minZoom: 0,
    maxZoom: 22,
    minNativeZoom: bm.min_zoom,
    maxNativeZoom: bm.max_zoom,
    // the base's own set covers its bounds only: nothing asked outside them
    bounds: b ? [[b[1], b[0]], [b[3], b[2]]] : undefined,
  }).addTo(map);
}

// the view on a GeoJSON object, a layer or a LatLngBounds, no closer than `maxZoom`
export function fitTo(target, maxZoom) {
  const bounds = target instanceof L.LatLngBounds ? target : (target instanceof L.Layer ? target : L.geoJSON(target)).getBounds();
  if (bounds.isValid()) map.fitBounds(bounds, { maxZoom, padding: [20, 20] });
}

// a message on the map (why there is no plan), or none
export function showNote(text) {
  if (note) note.remove();
  note = null;
  if (!text) return;
  note = L.control({ position: "topleft" });
  note.onAdd = () => L.DomUtil.create("div", "map-note");
  note.addTo(map);
  note.getContainer().setAttribute("role", "status");
  note.getContainer().textContent = text;
}

export function drawFields(fields) {
  fieldLayer.clearLayers();
  for (const f of fields) fieldLayer.addData(f);
}

export function clearOrtho() {
  if (!ortho) return;
  URL.revokeObjectURL(ortho.url);
  ortho.layer.remove();
  ortho = null;
}

// an image (its object URL) over its bounds [west, south, east, north], under the outlines
export function drawOrtho(url, [w, s, e, n]) {
  ortho = { url, layer: L.imageOverlay(url, [[s, w], [n, e]], { pane: "ortho", alt: "orthophoto" }).addTo(map) };
}

// a plan's GeoJSON (a preview's or a job's) in place of the one shown; none clears it
export function drawPlan(plan) {
  planLayer.clearLayers();
  if (plan) planLayer.addData(plan);
}

const samples = () => planLayer.getLayers().filter((l) => l.feature && l.feature.properties.kind === "sample");

// the plan's samples with a photo (`photos` keyed by sample id) filled yellow
export function markPhotographed(photos) {
  for (const l of samples()) {
    l.feature.properties.photographed = photos.has(l.feature.properties.sample_id);
    l.setStyle(planStyle(l.feature));
  }
}

// where the plan's samples are: [{ id, lat, lng }], for the tests and the console
export const samplePoints = () =>
  samples().map((l) => ({ id: l.feature.properties.sample_id, ...l.getLatLng(), photographed: Boolean(l.feature.properties.photographed) }));

const coverOf = (f) => Object.values(f.properties.cover_pct || {}).reduce((a, b) => a + b, 0);
const uncertaintyOf = (f) => f.properties.uncertainty_pct || 0;

// the range of a value over the cells, as matplotlib's autoscale takes it (min to max)
function range(cells, value) {
  let lo = Infinity,
    hi = -Infinity;
  for (const f of cells) {
    const v = value(f);
    if (Number.isFinite(v)) [lo, hi] = [Math.min(lo, v), Math.max(hi, v)];
  }
  return lo <= hi ? [lo, hi > lo ? hi : lo + 1e-9] : [0, 1];
}

// the legend's numbers: enough digits to tell its ticks apart
function pctLabel(v, span) {
  const digits = span >= 5 ? 1 : span >= 0.5 ? 2 : 3;
  return `${v.toFixed(digits)} %`;
}

// a weed map's cells (or none) with their legend, coloured by cover (YlOrRd) or by its
// `uncertainty` (Greys), each on its own range fitted to the data as weedmap.png has it;
// the samples (to click) and the vehicle's `trail` stay above them
export function drawWeedMap(weedMap, uncertainty, trail) {
  weedLayer.clearLayers();
  if (legend) {
    legend.remove();
    legend = null;
  }
  if (!weedMap) return;
  const cells = weedMap.features.filter((f) => f.geometry.type === "Polygon");
  const value = uncertainty ? uncertaintyOf : coverOf;
  const palette = uncertainty ? "Greys" : "YlOrRd";
  const [lo, hi] = range(cells, value);
  const colour = (v) => ramp(palette, (v - lo) / (hi - lo));
  weedLayer.options.style = (f) => ({ stroke: false, fillColor: colour(value(f)), fillOpacity: 0.75 });
  weedLayer.addData({ type: "FeatureCollection", features: cells });
  for (const l of samples()) l.bringToFront();
  if (trail) trail.bringToFront();
  legend = L.control({ position: "bottomright" });
  legend.onAdd = () => {
    const d = L.DomUtil.create("div", "legend");
    const ticks = [0, 0.25, 0.5, 0.75, 1].map((t) => lo + t * (hi - lo)).reverse();
    d.innerHTML =
      `<strong>${uncertainty ? "uncertainty" : "weed cover"}</strong><br>` +
      ticks.map((v) => `<i style="background:${colour(v)}"></i>${pctLabel(v, hi - lo)}`).join("<br>");
    d.dataset.range = JSON.stringify([lo, hi]);
    return d;
  };
  legend.addTo(map);
}

// the colour a cell of `value` gets on the legend shown (for the tests and the console)
export function weedColour(value, uncertainty, lo, hi) {
  return ramp(uncertainty ? "Greys" : "YlOrRd", (value - lo) / (hi - lo));
}
