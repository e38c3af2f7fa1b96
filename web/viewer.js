// The base station's 3D view (viser, on its own port when enabled): linked, and embedded on
// request.
import { $, el } from "./dom.js";
import { set, state } from "./state.js";

export function showViewer() {
  const p = $("viewer"),
    frame = $("viewer-frame");
  frame.replaceChildren();
  set({ viewerShown: false });
  if (!state.health || !state.health.viewer_port) {
    p.textContent = "3D view: not enabled on this base station (agbot server --viser-port).";
    return;
  }
  const url = `${location.protocol}//${location.hostname}:${state.health.viewer_port}/`;
  const a = el("a", { href: url, target: "_blank", rel: "noopener", textContent: "Open the 3D view" });
  const b = el("button", { type: "button", textContent: "Show the 3D view here" });
  b.addEventListener("click", () => {
    set({ viewerShown: !state.viewerShown });
    const view = el("iframe", { src: url, title: "3D view of the running job" });
    frame.replaceChildren(...(state.viewerShown ? [view] : []));
    b.textContent = state.viewerShown ? "Hide the 3D view" : "Show the 3D view here";
  });
  p.replaceChildren(a, " ", b);
}
