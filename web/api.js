// The base station's REST API (/api/v1) and its event streams, with the session's token.
import { set, state } from "./state.js";

const API = "/api/v1";

// the API's error as words: its detail, or each validation error's message
function message(data) {
  const d = data && data.detail;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) return d.map((x) => x.msg).join("; ");
  if (d && d.msg) return d.msg;
  return "the request failed";
}

// a call to a URL of the API (the photos' come whole from it); JSON or a blob back, an Error
// with the status and the detail on failure; a refused token ends the session
export async function request(url, { method = "GET", body, form } = {}) {
  const headers = state.token ? { Authorization: `Bearer ${state.token}` } : {};
  let payload;
  if (form) payload = form;
  else if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    payload = JSON.stringify(body);
  }
  const r = await fetch(url, { method, headers, body: payload });
  if (r.status === 401) {
    set({ token: null });
    throw new Error("please log in again");
  }
  if (r.status === 204) return null;
  const data = (r.headers.get("content-type") || "").includes("json") ? await r.json() : await r.blob();
  if (!r.ok) {
    const e = new Error(message(data));
    e.status = r.status;
    e.detail = data.detail;
    throw e;
  }
  return data;
}

export const api = (path, options) => request(API + path, options);

// a token for the user's name and password (a refusal is an Error with the API's words)
export async function logIn(username, password) {
  const body = new URLSearchParams({ username, password });
  const r = await fetch(`${API}/auth/token`, { method: "POST", body });
  const data = await r.json();
  if (!r.ok) throw new Error(message(data));
  return data.access_token;
}

// a job's server-sent events: progress, telemetry, alert (EventSource sends no headers)
export const jobEvents = (jobId) =>
  new EventSource(`${API}/jobs/${jobId}/events?access_token=${encodeURIComponent(state.token)}`);
