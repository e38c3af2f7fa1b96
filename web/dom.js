// Small helpers for the page.
import { state } from "./state.js";

export const $ = (id) => document.getElementById(id);

// an element with its properties set and its children appended
export function el(tag, props = {}, ...children) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...children);
  return e;
}

// a select's options from [value, text] pairs (the first is then selected)
export function replaceOptions(select, options) {
  select.replaceChildren(...options.map(([value, textContent]) => el("option", { value, textContent })));
}

// an event handler's failure is shown (in the element `where`), never left as an unhandled
// rejection; once logged out there is nothing to show it in
export function safe(fn, where = "detail-error") {
  return (...args) =>
    new Promise((resolve) => resolve(fn(...args))).catch((e) => {
      if (state.token) $(where).textContent = e.message;
    });
}
