// The job's sowing direction: typed, the arrow's head dragged, a field edge clicked, an AB
// line drawn (two clicks) or one of the field's. Each change the farmer makes sets
// `state.direction` (the job form re-plans on it).
import { $, replaceOptions } from "./dom.js";
import { ahead, bearing, norm } from "./geo.js";
import { directionLayer, map } from "./map.js";
import { selectedField, set, state, subscribe } from "./state.js";

const label = (text) => L.divIcon({ className: "ab-label", html: text, iconSize: [18, 18] });

// sowing directions are true bearings, as the map and the planner take them: as typed
const shown = (trueDeg) => norm(trueDeg).toFixed(1);

export function setUpDirection() {
  $("job-sowing_direction_deg").value = state.direction.deg;
  // typing a direction drops the AB line
  $("job-sowing_direction_deg").addEventListener("input", (ev) => {
    setDirection({ deg: ev.target.value, abLine: null, choice: "" });
    drawDirection();
  });
  $("job-ab_lines").addEventListener("change", (ev) => {
    const i = ev.target.value;
    const l = i === "" ? null : selectedField().properties.ab_lines[Number(i)];
    setAbLine(l ? { lon_a: l.lon_a, lat_a: l.lat_a, lon_b: l.lon_b, lat_b: l.lat_b } : null, "AB line", i);
  });
  $("pick-edge").addEventListener("click", () => setPick("edge"));
  $("draw-ab").addEventListener("click", () => setPick("ab"));
  // a new field: its AB lines to choose from, none chosen (none when no field is selected,
  // as after one is deleted)
  subscribe("fieldId", () => {
    const f = selectedField();
    const lines = ((f && f.properties.ab_lines) || []).map((l, i) => [String(i), l.name || `AB line ${i + 1}`]);
    replaceOptions($("job-ab_lines"), [["", "(none)"], ...lines]);
    setAbLine(null);
  });
}

// the direction's state and what the form says of it (the typed input is left as typed)
function setDirection(patch) {
  set({ direction: { ...state.direction, ...patch } });
  const { abLine, choice, what, deg } = state.direction;
  $("job-ab_lines").value = choice;
  $("ab-line").textContent = abLine ? `${what} set: ${deg} deg; type a direction to drop it` : "";
}

// the AB line that fixes the direction (null: none); `choice` the field's line's index
function setAbLine(line, what = "AB line", choice = "") {
  if (line) {
    const deg = shown(bearing(L.latLng(line.lat_a, line.lon_a), L.latLng(line.lat_b, line.lon_b)));
    $("job-sowing_direction_deg").value = deg;
    setDirection({ deg, abLine: line, choice, what });
  } else setDirection({ abLine: null, choice });
  drawDirection();
}

// the arrow from the selected field's centre (its head dragged turns it), and the AB line
export function drawDirection() {
  directionLayer.clearLayers();
  const f = selectedField();
  if (!f) return;
  const bounds = L.geoJSON(f).getBounds();
  const c = bounds.getCenter();
  const { abLine } = state.direction;
  if (abLine) {
    const a = L.latLng(abLine.lat_a, abLine.lon_a),
      b = L.latLng(abLine.lat_b, abLine.lon_b);
    L.polyline([a, b], { color: "#7a1fa0", weight: 3, dashArray: "6 4", pmIgnore: true }).addTo(directionLayer);
    L.marker(a, { icon: label("A"), keyboard: false, pmIgnore: true }).addTo(directionLayer);
    L.marker(b, { icon: label("B"), keyboard: false, pmIgnore: true }).addTo(directionLayer);
  }
  const deg = norm(Number(state.direction.deg) || 0);
  const tip = ahead(c, deg, bounds.getSouthWest().distanceTo(bounds.getNorthEast()) / 4);
  const shaft = L.polyline([c, tip], { color: "#7a1fa0", weight: 3, pmIgnore: true }).addTo(directionLayer);
  const head = L.marker(tip, {
    draggable: true,
    pmIgnore: true,
    title: "sowing direction: drag me",
    alt: "sowing direction",
    icon: L.divIcon({
      className: "arrow-head",
      html: `<span style="transform:rotate(${deg}deg)">&#9650;</span>`,
      iconSize: [22, 22],
    }),
  }).addTo(directionLayer);
  // while dragged the input follows; the direction is the farmer's once dropped
  head.on("drag", (e) => {
    const d = bearing(c, e.target.getLatLng());
    shaft.setLatLngs([c, e.target.getLatLng()]);
    e.target.getElement().firstChild.style.transform = `rotate(${d}deg)`;
    $("job-sowing_direction_deg").value = shown(d);
  });
  // a direction dragged replaces an AB line
  head.on("dragend", (e) => {
    setDirection({ deg: shown(bearing(c, e.target.getLatLng())), abLine: null, choice: "" });
    drawDirection();
  });
}

export const clearDirection = () => directionLayer.clearLayers();

function setPick(mode) {
  set({ pick: state.pick === mode ? null : mode, abPoints: [] });
  $("pick-edge").setAttribute("aria-pressed", String(state.pick === "edge"));
  $("draw-ab").setAttribute("aria-pressed", String(state.pick === "ab"));
  map.getContainer().classList.toggle("picking", !!state.pick);
}

// a click on the map, in a pick mode: the field edge nearest it, or an AB line's point
export function onMapClick(e) {
  if (state.pick === "edge") {
    const f = selectedField();
    if (!f) return;
    // the boundary edge nearest the click, in screen space
    const p = map.latLngToLayerPoint(e.latlng);
    let best = null;
    for (const ring of f.geometry.coordinates) {
      for (let i = 0; i + 1 < ring.length; i++) {
        const a = L.latLng(ring[i][1], ring[i][0]),
          b = L.latLng(ring[i + 1][1], ring[i + 1][0]);
        const d = L.LineUtil.pointToSegmentDistance(p, map.latLngToLayerPoint(a), map.latLngToLayerPoint(b));
        if (!best || d < best.d) best = { d, a, b };
      }
    }
    setPick(null);
    // the edge as the AB line: rows exactly parallel to it (the planner projects A and B),
    // A to B the way that makes the bearing fall in [0, 180) whichever way the ring runs
    const [a, b] = norm(bearing(best.a, best.b)) < 180 ? [best.a, best.b] : [best.b, best.a];
    setAbLine({ lon_a: a.lng, lat_a: a.lat, lon_b: b.lng, lat_b: b.lat }, "field edge");
  } else if (state.pick === "ab") {
    set({ abPoints: [...state.abPoints, e.latlng] });
    if (state.abPoints.length === 1) {
      directionLayer.clearLayers();
      L.marker(e.latlng, { icon: label("A"), pmIgnore: true }).addTo(directionLayer);
      return;
    }
    const [a, b] = state.abPoints;
    setPick(null);
    setAbLine({ lon_a: a.lng, lat_a: a.lat, lon_b: b.lng, lat_b: b.lat });
  }
}
