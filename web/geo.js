// Geometry on the local tangent plane, enough for drawing (the planner does the real maths).

// an angle [deg] brought into [0, m)
export const norm = (deg, m = 360) => ((deg % m) + m) % m;

// bearing [deg, clockwise from north] from a to b (L.LatLng)
export function bearing(a, b) {
  const east = (b.lng - a.lng) * Math.cos((a.lat * Math.PI) / 180),
    north = b.lat - a.lat;
  return ((Math.atan2(east, north) * 180) / Math.PI + 360) % 360;
}

// the point `m` metres from `at` on bearing `deg`
export function ahead(at, deg, m) {
  const r = (deg * Math.PI) / 180;
  return L.latLng(
    at.lat + (m * Math.cos(r)) / 111320,
    at.lng + (m * Math.sin(r)) / (111320 * Math.cos((at.lat * Math.PI) / 180)),
  );
}

// the area of a GeoJSON polygon's rings [m2] (outer minus holes)
export function ringsArea(rings) {
  const lat0 = rings[0][0][1],
    kx = 111320 * Math.cos((lat0 * Math.PI) / 180),
    ky = 110574;
  const a = (ring) =>
    Math.abs(
      ring.reduce((s, p, i) => {
        const q = ring[(i + 1) % ring.length];
        return s + (p[0] * kx) * (q[1] * ky) - (q[0] * kx) * (p[1] * ky);
      }, 0) / 2,
    );
  return a(rings[0]) - rings.slice(1).reduce((s, r) => s + a(r), 0);
}

// "lat, lon" typed (split on `separators`) as [lat, lon] in degrees, or null
export function latLon(text, separators) {
  const m = text.split(separators).filter(Boolean).map(Number);
  const ok = m.length === 2 && m.every(Number.isFinite) && Math.abs(m[0]) <= 90 && Math.abs(m[1]) <= 180;
  return ok ? m : null;
}
