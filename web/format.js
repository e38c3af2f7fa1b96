// What the UI says about its values, in one place.
import { ringsArea } from "./geo.js";

export const hectares = (ha) => ha.toFixed(ha < 10 ? 3 : 2);

export function statsText(s) {
  return (
    `${(s.path_length_m || 0).toFixed(0)} m, about ${Math.round((s.estimated_time_s || 0) / 60)} min, ` +
    `${s.samples || 0} samples, cropped ${((s.cropped_area_m2 || 0) / 1e4).toFixed(2)} ha`
  );
}

// the drawn outline's area and holes
export function draftText(geometry) {
  const rings = geometry.coordinates;
  return `drawn: ${(ringsArea(rings) / 1e4).toFixed(3)} ha, ${rings.length - 1} hole(s)`;
}

export function gridHint(gridNorthDeg) {
  return (
    `from the field's grid north (its UTM zone's, ${Math.abs(gridNorthDeg).toFixed(2)} deg ` +
    `${gridNorthDeg >= 0 ? "east" : "west"} of true north here); or drag the arrow's head on the map,`
  );
}

export function jobLabel(job, field) {
  const name = field ? field.properties.name : "";
  return `${job.id.slice(0, 8)} ${name} — ${job.status}, ${job.legs_done}/${job.legs_total} legs`;
}

export function progressText(p, photographed, samples) {
  return `${p.status}: ${p.legs_done} of ${p.legs_total} legs, ${photographed} of ${samples} samples photographed`;
}

export const pct = (v) => (v === undefined || v === null ? "–" : `${Number(v).toFixed(2)} %`);

// each validation error at its place in the request ("holes.1: ...")
export const errorsAt = (detail) => detail.map((d) => `${d.loc.slice(1).join(".")}: ${d.msg}`).join("; ");
