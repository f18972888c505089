// The dashboard's shell: the token, calls to the API, the event streams, the router.
// Every text from the API is put in the page with textContent, never as markup.
import { sweepsPage, sweepPage, alicePage, workersPage, comparePage } from "./pages.js";

const TOKEN_KEY = "tells-token";

export function token() { return sessionStorage.getItem(TOKEN_KEY) || ""; }

function headers(extra = {}) {
  const h = { ...extra };
  if (token()) h.Authorization = "Bearer " + token();
  return h;
}

export function showBanner(text) {
  const b = document.getElementById("banner");
  b.textContent = text;
  b.hidden = !text;
}

// The API's JSON, or an Error whose message is the API's (the banner says it).
export async function api(path, options = {}) {
  let res;
  try {
    res = await fetch("/api/v1" + path, { ...options, headers: headers(options.headers) });
  } catch (e) {
    showBanner("The dashboard does not answer: is `tells dashboard` still running?");
    throw e;
  }
  const type = res.headers.get("Content-Type") || "";
  const body = type.startsWith("application/json") ? await res.json() : await res.text();
  if (!res.ok) {
    const message = body && body.error ? body.error : `HTTP ${res.status}`;
    if (res.status === 503) showBanner("Coordinator unreachable: " + message);
    else if (res.status === 401 || res.status === 403) showBanner(message + " — sign in with a token that may.");
    const err = new Error(message);
    err.status = res.status;
    throw err;
  }
  showBanner("");
  return body;
}

// Downloads an API answer as a file (a link could not carry the token).
export async function download(path, name) {
  const res = await fetch("/api/v1" + path, { headers: headers() });
  const url = URL.createObjectURL(await res.blob());
  const a = el("a", { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  URL.revokeObjectURL(url);
}

// Server-sent events read through fetch (EventSource cannot send the token): calls
// onEvent(name, data) per event until the stream ends or `signal` aborts it.
export async function stream(path, onEvent, signal) {
  const res = await fetch("/api/v1" + path, { headers: headers(), signal });
  const reader = res.body.getReader();
  const decoder = new TextDecoder();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += decoder.decode(value, { stream: true });
    let end;
    while ((end = buffer.indexOf("\n\n")) >= 0) {
      const block = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let name = "message", data = "";
      for (const line of block.split("\n")) {
        if (line.startsWith("event: ")) name = line.slice(7);
        else if (line.startsWith("data: ")) data += line.slice(6);
      }
      if (data) onEvent(name, JSON.parse(data));
    }
  }
}

// An element with attributes (class, text, on* handlers) and children.
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "text") e.textContent = v;
    else if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children.flat()) {
    if (c !== null && c !== undefined) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

// Numbers as the CLI's tables show them: 4 significant digits.
export function num(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "";
  if (typeof v !== "number") return String(v);
  if (Number.isInteger(v) && Math.abs(v) < 1e6) return String(v);
  return String(Number(v.toPrecision(digits)));
}

export function duration(s) {
  if (s < 0) return "?";
  const t = Math.round(s);
  if (t >= 3600) return `${Math.floor(t / 3600)}h${Math.floor((t % 3600) / 60)}m`;
  if (t >= 60) return `${Math.floor(t / 60)}m${t % 60}s`;
  return `${t}s`;
}

// The page's streams and charts end when another page is shown.
let pageAbort = new AbortController();

function route() {
  pageAbort.abort();
  pageAbort = new AbortController();
  const main = document.getElementById("page");
  main.replaceChildren();
  const parts = location.hash.replace(/^#\/?/, "").split("/").map(decodeURIComponent);
  const signal = pageAbort.signal;
  let shown;
  if (parts[0] === "" || parts[0] === "sweeps" && parts.length === 1) shown = sweepsPage(main, signal);
  else if (parts[0] === "sweeps" && parts.length === 2) shown = sweepPage(main, parts[1], signal);
  else if (parts[0] === "sweeps" && parts[2] === "alices" && parts.length === 4)
    shown = alicePage(main, parts[1], parts[3], signal);
  else if (parts[0] === "workers") shown = workersPage(main, signal);
  else if (parts[0] === "compare" && parts.length === 2) shown = comparePage(main, parts[1].split(","), signal);
  else {
    main.append(el("h1", { text: "Not found" }), el("p", { text: `There is no page ${location.hash}.` }));
    return;
  }
  Promise.resolve(shown).catch((e) => {
    if (e.name === "AbortError") return;
    main.append(el("p", { class: "error", text: e.message }));
  });
}

function setUpSignIn() {
  const dialog = document.getElementById("token-dialog");
  const input = document.getElementById("token");
  const who = document.getElementById("who");
  const show = () => { who.textContent = token() ? "signed in with a token" : ""; };
  document.getElementById("sign-in").addEventListener("click", () => { input.value = ""; dialog.showModal(); });
  dialog.addEventListener("close", () => {
    if (dialog.returnValue === "ok" && input.value) sessionStorage.setItem(TOKEN_KEY, input.value.trim());
    if (dialog.returnValue === "out") sessionStorage.removeItem(TOKEN_KEY);
    input.value = "";
    show();
    route();
  });
  show();
}

setUpSignIn();
window.addEventListener("hashchange", route);
route();
