// What the UI says about its values, in one place.
import { ringsArea } from "./geo.js";

export const hectares = (ha) => ha.toFixed(ha < 10 ? 3 : 2);

// a duration as h:min ("0:07", "5:49")
export function hMin(seconds) {
  const m = Math.max(0, Math.round(seconds / 60));
  return `${Math.floor(m / 60)}:${String(m % 60).padStart(2, "0")}`;
}

export const distance = (m) => (m >= 1000 ? `${(m / 1000).toFixed(2)} km` : `${Math.round(m)} m`);

// a plan's summary: what the farmer needs to decide to send the vehicle out
export function statsText(s) {
  const parts = [
    `${s.mode || "coverage"}: ${s.lanes_driven ?? s.lanes} of ${s.lanes} lanes`,
    `${distance(s.path_length_m || 0)} to drive`,
    `${hMin(s.estimated_time_s || 0)} h:min`,
    `${s.samples || 0} samples`,
    `${((s.cropped_area_m2 || 0) / 1e4).toFixed(2)} ha cropped`,
  ];
  if (s.energy_wh !== undefined) {
    parts.push(
      `${Math.round(s.energy_wh)} Wh (${s.battery_pct} % of the battery` +
        // the share alone reads as if it fits: what it is over is said, in Wh
        (s.battery_ok === false ? `, over its usable ${usableWh(s)}: split the field` : "") +
        ")",
    );
  }
  return parts.join(", ");
}

// the battery's usable charge in Wh (jobs planned before the stats gave it: "charge")
const usableWh = (s) => (s.usable_wh === undefined ? "charge" : `${Math.round(s.usable_wh)} Wh`);

// a plan that needs more than the battery's usable charge, said before it is started; ""
// when it fits (or says nothing of its energy)
export function batteryWarning(s) {
  if (!s || s.battery_ok !== false) return "";
  return (
    `Too much for one battery: this job needs ${Math.round(s.energy_wh)} Wh, more than its` +
    ` usable ${usableWh(s)}. Split the field into smaller jobs, or it will run flat before the end.`
  );
}

// a running job's time left, from its plan's estimate and the share of legs done
export function remainingText(job, p) {
  const total = (job.stats && job.stats.estimated_time_s) || 0;
  const left = total * (1 - p.legs_done / Math.max(p.legs_total, 1));
  return `about ${hMin(left)} h:min left`;
}

// the drawn outline's area and holes
export function draftText(geometry) {
  const rings = geometry.coordinates;
  return `drawn: ${(ringsArea(rings) / 1e4).toFixed(3)} ha, ${rings.length - 1} hole(s)`;
}

export function jobLabel(job) {
  return `${job.name || job.id.slice(0, 8)} — ${job.status}, ${job.legs_done}/${job.legs_total} legs`;
}

// what each of the vehicle's stops means and what to do, in plain words
const STOPS = {
  emergency_stop: ["Emergency stop: the motors are off.", "When it is safe, press “Clear the emergency stop”, then Resume."],
  wheel_fault: ["A wheel's motor controller stopped answering: the motors are off.", "It drives on by itself when every wheel answers again; if it does not, check that wheel's cable and controller."],
  geofence: ["The vehicle left the field's boundary and stopped.", "Drive it back inside by hand (its 3D view's manual driving), then press Resume."],
  loop_stall: ["The vehicle stopped: its control computer fell behind for a moment.", "It drives on by itself after a second of keeping time; if it keeps stopping, check nothing else is running on it, then press Resume."],
  link_lost: ["The vehicle lost its radio link to the base station and holds where it is.", "Move closer or check the radio; once it shows connected, press Resume."],
  gps_lost: ["The vehicle lost its GPS fix and holds where it is.", "It drives on by itself when the fix returns; check the GPS antenna if it does not."],
  paused: ["The job is paused.", "Press Resume to go on."],
  aborted: ["The job was aborted.", "Plan a new job to go on."],
  telemetry_lost: ["No word from the vehicle for 5 s.", "It may be out of radio range or switched off: go and look; it holds by itself without the base."],
};

// the banner for the vehicle's stops (the worst first), or null
export function stopBanner(stops) {
  const order = Object.keys(STOPS);
  const worst = [...stops].sort((a, b) => order.indexOf(a) - order.indexOf(b))[0];
  if (!worst) return null;
  const [what, todo] = STOPS[worst] || [`The vehicle stopped (${worst}).`, "See the alerts, then press Resume."];
  return { what, todo, reason: worst };
}

// a state of charge (0..1) in words, or null when the vehicle reports none
export const batteryText = (b) => (b === null || b === undefined ? null : `battery ${Math.round(b * 100)} %`);

// a vehicle's line in the list: connected or when last seen, its battery and job
export function vehicleText(v, now = Date.now()) {
  let seen = "never connected";
  if (v.connected) seen = "connected";
  else if (v.last_seen) {
    const s = Math.max(0, (now - Date.parse(v.last_seen)) / 1000);
    seen = `last seen ${s < 90 ? `${Math.round(s)} s` : s < 5400 ? `${Math.round(s / 60)} min` : `${Math.round(s / 3600)} h`} ago`;
  }
  const battery = batteryText(v.battery) || "battery –";
  const job = v.job_name ? `on ${v.job_name}` : "no job";
  return `${v.name} (${v.id}): ${seen}, ${battery}, ${job}`;
}

// each job input's words and unit, for the API's refusals in plain words
export const INPUT_WORDS = {
  row_spacing: ["the row spacing", "m"],
  headland_m: ["the headland", "m"],
  spacing_m: ["the sample spacing", "m"],
  every_lanes: ["the lanes between samples", ""],
  mode: ["the mode", ""],
  budget: ["the number of samples", ""],
  speed: ["the speed", "m/s"],
  sowing_direction_deg: ["the sowing direction", "degrees"],
  start_at: ["the start time", ""],
  name: ["the name", ""],
  id: ["the vehicle id", ""],
};

// a validation error in plain words: "the speed must be at most 2 m/s"
export function plainError(d) {
  const name = d.loc[d.loc.length - 1];
  const [words, unit] = INPUT_WORDS[name] || [String(name).replace("_", " "), ""];
  const c = d.ctx || {};
  const u = unit ? ` ${unit}` : "";
  const bounds = {
    less_than_equal: `${words} must be at most ${c.le}${u}`,
    less_than: `${words} must be less than ${c.lt}${u}`,
    greater_than_equal: `${words} must be at least ${c.ge}${u}`,
    greater_than: `${words} must be more than ${c.gt}${u}`,
    float_parsing: `${words} must be a number${unit ? ` in ${unit}` : ""}`,
    int_parsing: `${words} must be a whole number`,
    int_from_float: `${words} must be a whole number`,
    string_too_short: `give ${words}`,
    string_pattern_mismatch: `${words} may have only lower case letters, digits, - and _ (and start with a letter or digit)`,
  }[d.type];
  const text = bounds || d.msg.replace(/^Value error, /, "");
  return text.charAt(0).toUpperCase() + text.slice(1);
}

export function progressText(p, photographed, samples) {
  return `${p.status}: ${p.legs_done} of ${p.legs_total} legs, ${photographed} of ${samples} samples photographed`;
}

export const pct = (v) => (v === undefined || v === null ? "–" : `${Number(v).toFixed(2)} %`);

// each validation error at its place in the request ("holes.1: ...")
export const errorsAt = (detail) => detail.map((d) => `${d.loc.slice(1).join(".")}: ${d.msg}`).join("; ");
