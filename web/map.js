// The map (Leaflet, vendored as the global `L`, with Geoman's `map.pm`): a plain background
// (no tiles), a scale bar, a north arrow, and its layers from the bottom up: an orthophoto,
// the fields, the plan, the weed map, the vehicles and the sowing direction. It draws what it
// is given; the modules that own the values call it.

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

// the map in the #map element, once; `on` the farmer's acts on it: onClick(event),
// onDrawn(polygon layer), onCut(original layer, cut layer), onSample(sample id, its marker)
export function setUpMap(on) {
  if (map) return;
  map = L.map("map", { zoomSnap: 0.25, maxZoom: 22, attributionControl: false }).setView([52, 5.6], 5);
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
  const outline = { color: "#1d3b1d", weight: 2, fillOpacity: 0.05 };
  fieldLayer = L.geoJSON(null, { style: outline, pmIgnore: true }).addTo(map);
  // thousands of lanes, rows and cells: drawn on a canvas, not as SVG elements
  const canvas = L.canvas({ padding: 0.2 });
  planLayer = L.geoJSON(null, {
    pmIgnore: true,
    renderer: canvas,
    style: (f) => ({
      color: PLAN_COLOURS[f.properties.kind] || "#8a5a00",
      weight: f.properties.kind === "crop_row" ? 0.5 : 1.5,
      fillOpacity: 0.04,
      interactive: false,
    }),
    pointToLayer: (f, ll) =>
      L.circleMarker(ll, {
        renderer: canvas,
        radius: f.properties.kind === "sample" ? 5 : 2,
        fillOpacity: 0.9,
        interactive: f.properties.kind === "sample",
        pmIgnore: true,
      }),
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
}

// the view on a GeoJSON object or a layer, no closer than `maxZoom`
export function fitTo(target, maxZoom) {
  const layer = target instanceof L.Layer ? target : L.geoJSON(target);
  map.fitBounds(layer.getBounds(), { maxZoom });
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

// the plan's samples with a photo (`photos` keyed by sample id) turn yellow
export function markPhotographed(photos) {
  for (const l of samples()) {
    if (photos.has(l.feature.properties.sample_id)) l.setStyle({ fillColor: "#ffd000", color: "#c00000" });
  }
}

// cover [%] 0 green .. 5+ red; the uncertainty on a grey-to-violet ramp
function weedStyle(f, uncertainty) {
  if (uncertainty) {
    const t = Math.min(1, (f.properties.uncertainty_pct || 0) / 5);
    return {
      stroke: false,
      fillColor: `rgb(${Math.round(90 + 110 * t)},${Math.round(90 - 60 * t)},${Math.round(110 + 120 * t)})`,
      fillOpacity: 0.75,
    };
  }
  const c = Object.values(f.properties.cover_pct || {}).reduce((a, b) => a + b, 0);
  const t = Math.min(1, c / 5);
  const fillColor = `rgb(${Math.round(255 * t)},${Math.round(200 * (1 - t))},40)`;
  return { stroke: false, fillColor, fillOpacity: 0.7 };
}

// a weed map's cells (or none) with their legend, coloured by cover or by `uncertainty`; the
// samples (to click) and the vehicle's `trail` stay above them
export function drawWeedMap(weedMap, uncertainty, trail) {
  weedLayer.clearLayers();
  if (legend) {
    legend.remove();
    legend = null;
  }
  if (!weedMap) return;
  weedLayer.options.style = (f) => weedStyle(f, uncertainty); // Leaflet styles each cell as added
  weedLayer.addData(weedMap);
  for (const l of samples()) l.bringToFront();
  if (trail) trail.bringToFront();
  legend = L.control({ position: "bottomright" });
  legend.onAdd = () => {
    const d = L.DomUtil.create("div", "legend");
    const colour = (c) =>
      weedStyle({ properties: uncertainty ? { uncertainty_pct: c } : { cover_pct: { w: c } } }, uncertainty).fillColor;
    d.innerHTML =
      (uncertainty ? "uncertainty" : "weed cover") +
      "<br>" +
      [0, 1, 2.5, 5].map((c) => `<i style="background:${colour(c)}"></i>${c}${c === 5 ? "+" : ""} %`).join("<br>");
    return d;
  };
  legend.addTo(map);
}
