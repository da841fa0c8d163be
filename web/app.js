// capflow's page: the state of what is watched, the HTTP API, the websocket stream and its binary frames.
// Drawing lives in view.js (the channel) and chart.js (the time series). The protocol is documented in the
// README ("The server"): a mesh message once, then binary frames (u32 LE header length, JSON header padded to
// a multiple of 4 bytes, then little-endian f32 arrays named in the header), and status messages.

import { ChannelView, FIELDS } from "./view.js";
import { Series, TimeChart } from "./chart.js";
import { GeometryPreview, geometryFromBase } from "./preview.js";

const FINISHED = new Set(["completed", "stopped", "failed", "interrupted"]);
const POLL_MS = 2000;
/** Kept frames fetched per second at most while the slider moves or the timeline plays. */
const FRAME_FETCHES_PER_S = 20;
const CURRENT_COLOR = "#c2185b";
/** Solver wall time (s) over which a running run's simulated seconds per wall second are measured. */
const RATE_WINDOW_S = 3;
const REFERENCE_COLOR = "#5f6368";
const TENSION_MIN_COLOR = "#1f77b4";
/** Runs per page of the run table. */
export const RUNS_PER_PAGE = 20;
/** Width (px) of the run table's thumbnails as the server draws them. */
export const THUMB_WIDTH_PX = 160;
const OVERLAY_COLORS = ["#1f77b4", "#e08a00", "#2ca02c", "#7b4fc9", "#8c564b", "#0097a7", "#6b8e23"];

// ---------------------------------------------------------------------------------------------------------------
// Protocol helpers (pure functions)

/** Decodes one binary frame into its JSON header and its named Float32Arrays. */
export function decodeFrame(buffer) {
  const view = new DataView(buffer);
  const n = view.getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
  const arrays = {};
  let offset = 4 + n;
  const littleEndianHost = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;
  for (const { name, len } of header.arrays ?? []) {
    if (offset + 4 * len > buffer.byteLength) throw new Error(`frame ${header.seq}: array ${name} runs past the end`);
    if (littleEndianHost && offset % 4 === 0) {
      arrays[name] = new Float32Array(buffer, offset, len);
    } else {
      const a = new Float32Array(len);
      for (let k = 0; k < len; k++) a[k] = view.getFloat32(offset + 4 * k, true);
      arrays[name] = a;
    }
    offset += 4 * len;
  }
  return { header, arrays };
}

/** Parses a numeric CSV with a header row; columns are found by name. */
export function parseCsv(text) {
  const lines = text.split(/\r?\n/).filter((l) => l.length > 0);
  const names = (lines[0] ?? "").split(",").map((s) => s.trim());
  const rows = lines.slice(1).map((l) => l.split(","));
  return {
    names,
    rowCount: rows.length,
    has: (name) => names.includes(name),
    column(name) {
      const i = names.indexOf(name);
      if (i < 0) return null;
      return Float64Array.from(rows, (r) => Number.parseFloat(r[i]));
    },
  };
}

/** A JSON request; resolves to {ok, status, data} and never throws for HTTP errors. */
async function request(method, url, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["content-type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(url, init);
  } catch (err) {
    return { ok: false, status: 0, data: { errors: [{ path: "", message: `the server cannot be reached (${err.message})` }] } };
  }
  let data = null;
  const type = response.headers.get("content-type") ?? "";
  if (type.includes("json")) data = await response.json().catch(() => null);
  else await response.text();
  return { ok: response.ok, status: response.status, data };
}

function errorText(data, fallback) {
  const errors = data?.errors ?? [];
  if (errors.length === 0) return fallback;
  return errors.map((e) => (e.path ? `${e.path}: ${e.message}` : e.message)).join("; ");
}

function fmt(value, digits, unit = "") {
  if (value === null || value === undefined || !Number.isFinite(value)) return "—";
  const v = Math.abs(value) < 0.5 * 10 ** -digits ? 0 : Number(value); // no "-0.000"
  return `${v.toFixed(digits)}${unit ? ` ${unit}` : ""}`;
}

function sig(value, digits = 4) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "—";
  return Number(value).toPrecision(digits);
}

/** A number field's limits as the form says them, e.g. "> 0, ≤ 60" (from GET /api/defaults). */
export function rangeText(field) {
  const parts = [`${field.min_exclusive ? ">" : "≥"} ${field.min}`];
  if (field.max !== null && field.max !== undefined) parts.push(`${field.max_exclusive ? "<" : "≤"} ${field.max}`);
  return parts.join(", ");
}

/**
 * A number as the form reads it, whatever the browser's locale: digits with a point for decimals and an optional
 * exponent ("0.05", "5e-2", "-.5"). A comma, spaces inside or any other character is refused with the reason, so
 * that "0,05" never becomes 5 or 0.
 */
export function parseNumber(text) {
  const t = String(text).trim();
  if (t === "") return { error: "enter a number" };
  if (t.includes(",")) return { error: `"${t}" has a comma: write decimals with a point (0.05), without thousands separators` };
  if (!/^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(t)) return { error: `"${t}" is not a number (write it as 0.05 or 5e-2)` };
  const value = Number(t);
  return Number.isFinite(value) ? { value } : { error: `"${t}" is too large` };
}

/** A field's limits and default in words, for the hint beside it: "allowed > 0, < 0.9 mm · default 0.7 mm". */
export function limitsText(field) {
  const unit = field.unit ? ` ${field.unit}` : "";
  return `allowed ${rangeText(field)}${unit} · default ${field.default}${unit}`;
}

/**
 * One field's text as the form sends it: `{value}` (a number for a number field, within its limits), or
 * `{error}` saying why not. `{skip: true}` for an empty optional text.
 */
export function validateField(field, text) {
  const raw = String(text ?? "").trim();
  if (field.type === "number") {
    const parsed = parseNumber(raw);
    if (parsed.error) return { error: parsed.error };
    const v = parsed.value;
    const below = field.min_exclusive ? v <= field.min : v < field.min;
    const hasMax = field.max !== null && field.max !== undefined;
    const above = hasMax && (field.max_exclusive ? v >= field.max : v > field.max);
    if (below || above) return { error: `must be ${rangeText(field)}${field.unit ? ` ${field.unit}` : ""} (got ${v})` };
    return { value: v };
  }
  if (field.type === "choice") {
    return field.choices.some((c) => c.value === raw) ? { value: raw } : { error: `choose one of ${field.choices.map((c) => c.value).join(", ")}` };
  }
  if (field.max_chars && [...raw].length > field.max_chars) return { error: `at most ${field.max_chars} characters (got ${[...raw].length})` };
  return raw ? { value: raw } : { skip: true };
}

/**
 * The typed colour range, read as `parseNumber` reads the form: `{value: [min, max]}` (Pa, min < max), or
 * `{errors: [{field, message}]}` with `field` "min", "max" or "both".
 */
export function parseTypedRange(minText, maxText) {
  const min = parseNumber(minText);
  const max = parseNumber(maxText);
  const errors = [];
  if (min.error) errors.push({ field: "min", message: `min: ${min.error}` });
  if (max.error) errors.push({ field: "max", message: `max: ${max.error}` });
  if (errors.length === 0 && !(min.value < max.value)) {
    errors.push({ field: "both", message: `min (${min.value}) must be below max (${max.value})` });
  }
  return errors.length > 0 ? { errors } : { value: [min.value, max.value] };
}

/** A range rounded to 3 significant digits for the typed inputs, unrounded where rounding would close it. */
function roundedRange([lo, hi]) {
  const r = (v) => Number(v.toPrecision(3));
  return r(lo) < r(hi) ? [String(r(lo)), String(r(hi))] : [String(lo), String(hi)];
}

/** One field of the new-run form, built from its description in GET /api/defaults. */
function formField(field) {
  const box = document.createElement("div");
  box.className = "field";
  const id = `f-${field.name}`;
  const label = document.createElement("label");
  label.htmlFor = id;
  label.textContent = field.label;
  // The limits and the default are in the hint under the input; the label keeps the unit.
  const unit = field.unit || (field.type === "text" && field.default === "" ? "optional" : "");
  if (unit) {
    const span = document.createElement("span");
    span.className = "unit";
    span.textContent = `(${unit})`;
    label.append(" ", span);
  }
  let input;
  if (field.type === "choice") {
    input = document.createElement("select");
    for (const c of field.choices) input.append(new Option(c.label, c.value, c.value === field.default, c.value === field.default));
  } else {
    input = document.createElement("input");
    if (field.type === "number") {
      // A text box read by `parseNumber`, not type="number": a number input reads "0,05" by the browser's locale
      // rules (as 5 in Chromium: the comma taken for a thousands separator) or empties it, and the page cannot
      // see what was typed. The limits stay as attributes for the eye and for tests.
      input.type = "text";
      input.inputMode = "decimal";
      input.autocomplete = "off";
      input.spellcheck = false;
      input.min = String(field.min);
      if (field.max !== null && field.max !== undefined) input.max = String(field.max);
    } else {
      input.type = "text";
      input.autocomplete = "off";
      if (field.max_chars) input.maxLength = field.max_chars;
    }
    input.value = String(field.default);
  }
  input.id = id;
  input.name = field.name;
  input.setAttribute("aria-describedby", field.type === "number" ? `err-${field.name} limits-${field.name}` : `err-${field.name}`);
  const error = document.createElement("p");
  error.id = `err-${field.name}`;
  error.className = "field-error";
  error.setAttribute("aria-live", "polite");
  box.append(label, input);
  if (field.type === "number") {
    const limits = document.createElement("p");
    limits.className = "hint field-limits";
    limits.id = `limits-${field.name}`;
    limits.textContent = limitsText(field);
    box.append(limits);
  }
  // What a number field will send, as it is typed: the value, or why it is not one.
  if (field.type === "number") {
    const sent = document.createElement("p");
    sent.className = "hint sent-value";
    sent.id = `sent-${field.name}`;
    const show = () => {
      const checked = validateField(field, input.value);
      sent.textContent = checked.error ?? `sends ${checked.value}${field.unit ? ` ${field.unit}` : ""}`;
      sent.classList.toggle("bad", Boolean(checked.error));
      sent.hidden = false;
    };
    input.addEventListener("input", show);
    show();
    box.append(sent);
  }
  // A choice whose labels say more than the select can show (the presets' cost and error): the chosen one in full.
  if (field.type === "choice" && field.choices.some((c) => c.label.length > 30)) {
    const full = document.createElement("p");
    full.className = "hint choice-detail";
    const show = () => { full.textContent = input.selectedOptions[0]?.label ?? ""; };
    input.addEventListener("change", show);
    show();
    box.append(full);
  }
  box.append(error);
  // A refusal is about what was sent: once the field is edited, the hint as it is typed takes over.
  input.addEventListener(field.type === "choice" ? "change" : "input", () => {
    if (!error.textContent) return;
    error.textContent = "";
    input.removeAttribute("aria-invalid");
  });
  return box;
}

/** What the defaults are, in words, from the scene the short form is laid over. */
function defaultsHint(base) {
  const fluid = `a fluid of ${base.density_kg_per_m3} kg/m³ and ${base.viscosity_pa_s} Pa·s`;
  const flow = base.flow_rate_mm2_per_s === null ? "" : ` at q = ${base.flow_rate_mm2_per_s} mm²/s`;
  return `Defaults are case ${base.scene.toUpperCase()}'s values: ${fluid}${flow} through a ${base.height_mm} mm ` +
    `channel with a ${Number(base.throat_gap_mm.toPrecision(6))} mm throat.`;
}

/** The run a location hash names ("#/runs/r-000012"), or null. */
export function runIdFromHash(hash) {
  const m = /^#\/runs\/([^/?#]+)$/.exec(hash ?? "");
  if (!m) return null;
  try {
    return decodeURIComponent(m[1]);
  } catch {
    return null;
  }
}

/** The hash that names run `id`. */
export function hashOfRun(id) {
  return `#/runs/${encodeURIComponent(id)}`;
}

/**
 * The URL of a run's thumbnail: its last kept frame `last` ({time_s}) drawn THUMB_WIDTH_PX wide, or null when it
 * has none. The frame's time is in the URL so that a run whose last frame changes (an interrupted run resumed)
 * gets a new URL, not a cached picture of the old one.
 */
export function thumbnailUrl(id, last) {
  if (!last || !Number.isFinite(last.time_s)) return null;
  return `/api/runs/${encodeURIComponent(id)}/frame.png?w=${THUMB_WIDTH_PX}&t=${last.time_s}`;
}

/**
 * The runs the table shows: those whose name, id or status contains `filter` (case-insensitive; a queued run
 * also as "queued #2"), then page `page` (from 0, clamped) of `perPage`. Returns {runs, page, pages, matching}.
 */
export function runsPage(runs, filter, page, perPage = RUNS_PER_PAGE) {
  const f = String(filter ?? "").trim().toLowerCase();
  const matching = f
    ? runs.filter((r) => [r.name, r.id, r.status, r.queue_position ? `queued #${r.queue_position}` : ""]
      .some((v) => String(v ?? "").toLowerCase().includes(f)))
    : runs;
  const pages = Math.max(1, Math.ceil(matching.length / perPage));
  const p = Math.max(0, Math.min(pages - 1, Math.floor(page) || 0));
  return { runs: matching.slice(p * perPage, (p + 1) * perPage), page: p, pages, matching: matching.length };
}

/**
 * The short form's values of a run's scene (GET /api/runs/{id}/scene.json) and its listing, for the form:
 * `{values: {field: text}, missing: [field]}`; a field the scene does not say (or not as one of the choices) is
 * missing and keeps what the form has.
 */
export function formValuesFromScene(scene, info, fields) {
  const capsule = scene?.capsules?.[0];
  const known = {
    modulus_n_per_m: capsule?.membrane?.modulus_n_per_m,
    diameter_mm: capsule?.shape?.kind === "circle" ? capsule.shape.diameter_mm : undefined,
    ramp: scene?.inflow?.ramp?.kind,
    preset: info?.preset,
    end_time_s: scene?.numerics?.end_time_s,
    coupling: scene?.numerics?.coupling,
    // An unnamed run's name in the list describes its settings: the copy, unnamed too, gets its own.
    name: scene?.name ? `${scene.name} (copy)` : "",
  };
  const values = {};
  const missing = [];
  for (const f of fields) {
    let v = known[f.name];
    if (f.type === "choice" && !f.choices.some((c) => c.value === v)) v = undefined;
    if (f.type === "number" && !Number.isFinite(v)) v = undefined;
    if (f.type === "text" && typeof v === "string" && f.max_chars) v = [...v].slice(0, f.max_chars).join("");
    if (v === undefined || v === null) missing.push(f.name);
    else values[f.name] = String(v);
  }
  return { values, missing };
}

/** The index of the last kept frame at or before `timeS` (0 before the first, -1 for none); `list` in time order. */
export function keptIndexAt(list, timeS) {
  let lo = 0;
  let hi = list.length - 1;
  if (hi < 0) return -1;
  // Within round-off of a frame's time counts as at it: playback adds up wall time in floating point.
  const t = timeS + 1e-9 * Math.max(1, Math.abs(timeS));
  if (list[hi].time_s <= t) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (list[mid].time_s <= t) lo = mid;
    else hi = mid;
  }
  return lo;
}

/**
 * The timeline of a watched run: its kept frames (GET /api/runs/{id}/frames) and which one the channel shows.
 * `live` means the channel follows the stream; otherwise it shows kept frame `wanted` once fetched (`shown`).
 */
function newTimeline() {
  return {
    list: null, // [{index, time_s, step, bytes}] once listed
    listing: false,
    final: false, // listed after the run ended: the list will not grow
    error: null,
    live: true,
    wanted: null,
    shown: null, // {index, frame}
    // Bumped whenever the user moves (slider, play, live): a frame answered for an older value is dropped.
    generation: 0,
    playing: false,
    playToken: null,
    playTime: 0, // simulated s of the playhead
    lastTick: 0,
    noStreamFrame: false, // the stream said the run ended without sending a frame (a restart since)
  };
}

// ---------------------------------------------------------------------------------------------------------------
// The stream of one run

/** Connects to a run's stream; reconnects (with backoff) until closed or the run has ended. */
class Stream {
  constructor(runId, handlers) {
    this.runId = runId;
    this.handlers = handlers;
    this.closed = false;
    this.ended = false;
    this.retryMs = 500;
    this.connect();
  }

  connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const ws = new WebSocket(`${scheme}://${location.host}/api/runs/${encodeURIComponent(this.runId)}/stream`);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    this.handlers.onConnection("connecting");
    ws.onopen = () => {
      this.retryMs = 500;
      this.handlers.onConnection("connected");
    };
    ws.onmessage = (event) => {
      if (this.closed) return;
      if (typeof event.data === "string") {
        const message = JSON.parse(event.data);
        if (message.type === "mesh") this.handlers.onMesh(message);
        else if (message.type === "status") {
          if (FINISHED.has(message.status)) this.ended = true;
          this.handlers.onStatus(message);
        }
      } else {
        this.handlers.onFrame(decodeFrame(event.data));
      }
    };
    ws.onclose = () => {
      if (this.closed) return;
      this.handlers.onConnection(this.ended ? "closed" : "reconnecting");
      if (!this.ended) {
        setTimeout(() => !this.closed && this.connect(), this.retryMs);
        this.retryMs = Math.min(10000, this.retryMs * 2);
      }
    };
  }

  close() {
    this.closed = true;
    this.ws?.close();
  }
}

// ---------------------------------------------------------------------------------------------------------------
// The page

class App {
  constructor() {
    const $ = (id) => document.getElementById(id);
    this.el = {
      statusLine: $("status-line"), runTitle: $("run-title"), pause: $("pause"), resume: $("resume"), stop: $("stop"),
      time: $("big-time"), end: $("big-end"), progress: $("big-progress"), dp: $("big-dp"), area: $("big-area"),
      centroid: $("big-centroid"), status: $("big-status"), probe: $("probe"), form: $("new-run"),
      formErrors: $("form-errors"), start: $("start"), runsBody: $("runs-body"), runsEmpty: $("runs-empty"),
      arrows: $("opt-arrows"), streamlines: $("opt-streamlines"), points: $("opt-points"), range: $("opt-range"),
      channel: $("channel"),
      health: $("health"), formFields: $("form-fields"), formHint: $("form-hint"), scale: $("opt-scale"),
      typedRange: $("typed-range"), rangeMin: $("range-min"), rangeMax: $("range-max"), rangeError: $("range-error"),
      scaleLabel: $("scale-label"), tlControls: $("tl-controls"), tlPlay: $("tl-play"), tlSlider: $("tl-slider"),
      tlReadout: $("tl-readout"), tlSpeed: $("tl-speed"), tlLive: $("tl-live"), tlNote: $("tl-note"),
      replayNote: $("replay-note"), bigNumbers: document.querySelector(".big-numbers"), field: $("opt-field"),
      membrane: $("opt-membrane"), trail: $("opt-trail"), legend: $("legend"), tensionLabel: $("tension-label"),
      rangeUnits: [...document.querySelectorAll("#typed-range .range-unit")],
      runsFilter: $("runs-filter"), runsPrev: $("runs-prev"), runsNext: $("runs-next"), runsPage: $("runs-page"),
    };
    this.runsPageIndex = 0;
    this.view = new ChannelView(this.el.channel, this.el.legend, this.el.scaleLabel,
      { canvas: $("tension-legend"), label: this.el.tensionLabel });
    // What was typed in the range inputs, per field (each field has its own typed range, in its own unit).
    this.typedTexts = {};
    this.dpChart = new TimeChart($("dp-chart"), {
      xLabel: "t (s)", yLabel: "Δp (Pa)", unit: "Pa", legend: $("dp-legend"), readout: $("dp-readout"),
      emptyText: "no steps yet",
    });
    this.areaChart = new TimeChart($("area-chart"), {
      xLabel: "t (s)", yLabel: "area change (%)", unit: "%", legend: $("area-legend"), readout: $("area-readout"),
      yIncludesZero: true, minSpan: 0.02, emptyText: "no area change reported (yet) for this run",
      logYLabel: "|area change| (%, log)",
    });
    this.extraChart = new TimeChart($("extra-chart"), {
      xLabel: "t (s)", yLabel: "Δp − Δp₀ (Pa)", unit: "Pa", legend: $("extra-legend"), readout: $("extra-readout"),
      yIncludesZero: true, emptyText: "no steps, or no no-capsule flow for this ramp", peak: { label: $("extra-peak") },
    });
    this.taylorChart = new TimeChart($("taylor-chart"), {
      xLabel: "t (s)", yLabel: "D (dimensionless)", unit: "", legend: $("taylor-legend"), readout: $("taylor-readout"),
      yIncludesZero: true, minSpan: 0.01, emptyText: "no Taylor deformation reported (yet) for this run",
    });
    this.tensionChart = new TimeChart($("tension-chart"), {
      xLabel: "t (s)", yLabel: "tension (N/m)", unit: "N/m", legend: $("tension-chart-legend"), readout: $("tension-chart-readout"),
      yIncludesZero: true, emptyText: "no tension reported (yet) for this run",
    });
    // Every chart over time: they share the time axis and the timeline's marker.
    this.charts = [this.dpChart, this.extraChart, this.areaChart, this.taylorChart, this.tensionChart];
    this.el.areaLog = $("area-log");
    this.el.areaNote = $("area-note");
    this.el.extraNote = $("extra-note");
    this.runs = [];
    this.rows = new Map(); // run id -> <tr>
    // Whether the server draws pictures (GET /api/pictures), and per finished run its last kept frame, for the
    // table's thumbnails: id -> {key, last} (last null for none, undefined while listed).
    this.pictures = null;
    this.thumbs = new Map();
    this.overlays = new Map(); // run id -> {color, info}
    this.references = new Map(); // ramp -> Promise<{time_s, pressure_drop_pa}>
    this.current = null; // see watch()
    this.stream = null;
    this.pageErrors = [];
    this.formFields = []; // the short form's fields, from GET /api/defaults
    // One kept frame in flight at a time, for all runs: a switch of run waits for the answer it will drop.
    this.frameFetch = { busy: false, lastStart: -Infinity, timer: null, started: 0 };
    this.bindControls();
    this.exposeForTests();
  }

  async start() {
    await this.buildForm();
    const health = await request("GET", "/api/health");
    if (health.ok && health.data) {
      this.el.health.textContent = `capflow ${health.data.version} · ${health.data.cores} cores · up to ${health.data.max_concurrent_runs} runs at once`;
    }
    // Not awaited: opening the server's renderer may take a second, and the table waits for no picture.
    this.checkPictures();
    await this.refreshRuns();
    // A link to a run (#/runs/ID) opens it; otherwise the run going on, else the newest.
    const linked = runIdFromHash(location.hash);
    const info = linked ? await this.runInfo(linked) : null;
    const pick = ["running", "paused", "stopping", "queued"].map((s) => this.runs.find((r) => r.status === s)).find(Boolean);
    const chosen = info ?? pick ?? this.runs[0];
    if (chosen) this.watch(chosen, "replace");
    else this.setStatusLine("No run yet: start one with the form.");
    if (linked && !info) this.setStatusLine(`The link names run ${linked}, which this server does not have.`);
    // Back and forward move between the runs watched, as the hash says.
    window.addEventListener("popstate", () => this.followHash());
    window.addEventListener("hashchange", () => this.followHash());
    setInterval(() => this.refreshRuns(), POLL_MS);
  }

  /** A run's listing: from the run list, else asked of the server (null when it has no such run). */
  async runInfo(id) {
    const listed = this.runs.find((r) => r.id === id);
    if (listed) return listed;
    const r = await request("GET", `/api/runs/${encodeURIComponent(id)}`);
    return r.ok && r.data?.id === id ? r.data : null;
  }

  /** Watches the run the location's hash names, if it is not the one watched. */
  async followHash() {
    const id = runIdFromHash(location.hash);
    if (!id || id === this.current?.id) return;
    const info = await this.runInfo(id);
    if (runIdFromHash(location.hash) !== id) return; // moved on while asking
    if (info) this.watch(info, "none");
    else this.setStatusLine(`The link names run ${id}, which this server does not have.`);
  }

  // --- watching one run -------------------------------------------------------------------------------------

  /**
   * Shows `info`'s run: resets the view and the current series, loads its history, connects its stream. `history`
   * says what the location's hash does: "push" (a new entry, so that back returns to the run watched before),
   * "replace" or "none" (it already names the run: back or forward, or a link).
   */
  watch(info, history = "push") {
    const hash = hashOfRun(info.id);
    if (history !== "none" && location.hash !== hash) {
      if (history === "push" && location.hash) window.history.pushState(null, "", hash);
      else window.history.replaceState(null, "", hash);
    }
    this.stream?.close();
    if (this.current) this.current.timeline.playing = false;
    const previous = this.current?.id;
    this.current = {
      id: info.id, info: { ...info }, status: info.status, statusAt: performance.now(), header: null,
      meshReceived: false, frames: 0, firstCentroid: null, centroid: null, frameTimes: [], connection: "connecting",
      rateWindow: [], latestFrame: null, timeline: newTimeline(), trail: [],
    };
    this.view.reset();
    this.view.setTrail(this.current.trail);
    this.el.runTitle.textContent = `${info.name || info.id} (${info.id})`;
    const label = `this run: E ${info.modulus_n_per_m ?? "?"} N/m, d ${info.diameter_mm ?? "?"} mm`;
    this.dpChart.setSeries("current", new Series({ label, color: CURRENT_COLOR, width: 2 }));
    this.areaChart.setSeries("current", new Series({ label, color: CURRENT_COLOR, width: 2 }));
    this.extraChart.setSeries("current", new Series({ label: `${label}, minus the no-capsule flow`, color: CURRENT_COLOR, width: 2 }));
    this.taylorChart.setSeries("current", new Series({ label, color: CURRENT_COLOR, width: 2 }));
    this.tensionChart.setSeries("current", new Series({ label: "largest tension", color: CURRENT_COLOR, width: 2 }));
    this.tensionChart.setSeries("min", new Series({ label: "smallest tension", color: TENSION_MIN_COLOR, width: 2 }));
    this.updateExtra();
    if (previous && this.overlays.has(previous)) this.addOverlaySeries(previous);
    if (this.overlays.has(info.id)) {
      this.dpChart.removeSeries(`run:${info.id}`);
      this.areaChart.removeSeries(`run:${info.id}`);
    }
    this.updateXRange();
    this.loadReference(info.ramp);
    if (info.status !== "queued" && info.steps > 0) this.loadHistory(info.id);
    this.renderNumbers();
    this.renderControls();
    this.markCurrentRow();
    this.renderTimeline();
    this.loadFrames();
    const id = info.id;
    this.stream = new Stream(id, {
      onConnection: (state) => this.current?.id === id && this.onConnection(state),
      onMesh: (mesh) => this.current?.id === id && this.onMesh(mesh),
      onFrame: (frame) => this.current?.id === id && this.onFrame(frame),
      onStatus: (status) => this.current?.id === id && this.onStatus(status),
    });
  }

  onConnection(state) {
    this.current.connection = state;
    this.renderStatusLine();
  }

  onMesh(mesh) {
    this.current.meshReceived = true;
    this.view.setMesh(mesh);
    this.passOverKeptFrames();
  }

  /**
   * "Fixed for the run" of a finished run spans all its kept frames, not only those this page has received: once
   * the scale asks for it, every kept frame is fetched (one at a time, in the background) and its statistics
   * taken; the scale's words say how far that has got. A running run has more frames to come: it keeps the
   * frames received.
   */
  async passOverKeptFrames() {
    const c = this.current;
    const t = c?.timeline;
    if (!c || c.pass || this.el.scale.value !== "run" || !t.final || !t.list?.length || !this.view.mesh) return;
    const n = t.list.length;
    const pass = { stats: new Array(n).fill(null), read: 0, error: null };
    c.pass = pass;
    this.view.setRunPass(null, [0, n]);
    for (let k = 0; k < n; k++) {
      const r = await this.fetchKept(c.id, k);
      if (this.current !== c) return;
      if (r.error) {
        pass.error = r.error;
        this.view.setRunPass(null, null);
        t.error = `${r.error}; "fixed for the run" keeps the frames received`;
        this.renderTimeline();
        return;
      }
      pass.stats[k] = this.view.statsOfFrame(r.frame);
      pass.read = k + 1;
      if (k + 1 < n) this.view.setRunPass(null, [k + 1, n]);
    }
    this.view.setRunPass(pass.stats);
  }

  onFrame(frame) {
    const c = this.current;
    const h = frame.header;
    c.header = h;
    c.latestFrame = frame;
    c.frames += 1;
    const now = performance.now();
    c.frameTimes.push(now);
    while (c.frameTimes.length > 0 && now - c.frameTimes[0] > 1000) c.frameTimes.shift();
    this.trackRate(c, h);
    if (c.status === "queued" && h.status) this.setCurrentStatus(h.status);
    // The readouts and charts follow the scene's first capsule; once it has left through the outlet it is no
    // longer in the frame.
    const capsule = h.capsules?.find((k) => (k.capsule ?? 1) === 1);
    if (capsule?.centroid_mm) {
      c.centroid = [...capsule.centroid_mm];
      c.firstCentroid ??= [...capsule.centroid_mm];
    }
    this.addTrailPoint(c, h);
    // A frame before the first step carries a placeholder dp (the log starts with the first step): not charted.
    if (h.step > 0) {
      this.dpChart.get("current").push(h.time_s, h.pressure_drop_pa);
      // A capsule's numbers may be null (a solver that does not report them): their chart then stays empty.
      const add = (chart, key, value) => Number.isFinite(value) && chart.get(key).push(h.time_s, value);
      add(this.areaChart, "current", capsule?.area_change_pct);
      add(this.taylorChart, "current", capsule?.taylor_deformation);
      add(this.tensionChart, "current", capsule?.tension_max_n_per_m);
      add(this.tensionChart, "min", capsule?.tension_min_n_per_m);
      this.updateExtra();
      for (const chart of this.charts) chart.requestDraw();
      this.renderAreaNote();
    }
    // Off live, the picture stays on the kept frame chosen; the charts and the run's numbers go on.
    if (c.timeline.live) {
      this.view.setFrame(frame);
      this.updateProbe();
    } else {
      this.pumpFetch(); // the kept frame wanted may be this one
    }
    this.renderNumbers();
    this.renderStatusLine();
    this.renderTimeline();
  }

  /**
   * Adds a frame's first-capsule centroid to the run's trail, in time order, once per time: the trail is what the
   * page has received on the stream and fetched of the kept frames, so a run watched from the start has every
   * streamed frame's point, and a run re-opened has the points of the frames fetched since.
   */
  addTrailPoint(c, h) {
    const centroid = h.capsules?.find((k) => (k.capsule ?? 1) === 1)?.centroid_mm;
    if (!centroid || !Number.isFinite(h.time_s)) return;
    const trail = c.trail;
    let k = trail.length;
    while (k > 0 && trail[k - 1][0] > h.time_s) k -= 1;
    if (k > 0 && trail[k - 1][0] === h.time_s) return;
    trail.splice(k, 0, [h.time_s, centroid[0], centroid[1]]);
    if (this.view.options.trail) this.view.requestDraw();
  }

  onStatus(message) {
    // The phase is sent only while the run sets up; a message (or a listed run) without it has ended it.
    Object.assign(this.current.info, { phase: null }, message);
    this.setCurrentStatus(message.status);
    if (FINISHED.has(message.status) && this.current.frames === 0) {
      // The stream sends its current frame before its status: none means a restart since the run ended. Its kept
      // frames (if its folder has them) stand in, the last one first.
      this.view.setPlaceholder("no field kept for this run (it ended before the server restarted): its log is charted below");
      this.current.timeline.noStreamFrame = true;
      this.showLastKeptWithoutStream();
    }
    if (FINISHED.has(message.status) || message.status === "running") this.refreshRuns();
  }

  setCurrentStatus(status) {
    this.current.status = status;
    this.current.statusAt = performance.now();
    this.renderControls();
    this.renderNumbers();
    this.renderStatusLine();
  }

  /** The run's log so far, so a run watched mid-way (or after it ended) shows its whole trace. */
  async loadHistory(id) {
    const response = await fetch(`/api/runs/${encodeURIComponent(id)}/log.csv`);
    if (!response.ok || this.current?.id !== id) return;
    const csv = parseCsv(await response.text());
    const t = csv.column("time_s");
    if (!t || this.current?.id !== id) return;
    const merge = (series, values) => {
      if (!values) return;
      const liveX = series.xs.slice(0, series.length);
      const liveY = series.ys.slice(0, series.length);
      series.set(t, values);
      const last = t.length > 0 ? t[t.length - 1] : -Infinity;
      for (let k = 0; k < liveX.length; k++) if (liveX[k] > last) series.push(liveX[k], liveY[k]);
    };
    merge(this.dpChart.get("current"), csv.column("pressure_drop_pa"));
    merge(this.areaChart.get("current"), csv.column("capsule1_area_change_pct"));
    merge(this.taylorChart.get("current"), csv.column("capsule1_taylor_deformation"));
    merge(this.tensionChart.get("current"), csv.column("capsule1_tension_max_n_per_m"));
    merge(this.tensionChart.get("min"), csv.column("capsule1_tension_min_n_per_m"));
    this.updateExtra();
    for (const chart of this.charts) chart.requestDraw();
    this.renderAreaNote();
    this.renderNumbers();
  }

  loadReference(ramp) {
    this.dpChart.removeSeries("reference");
    if (ramp !== "parabolic" && ramp !== "tanh") return;
    if (!this.references.has(ramp)) {
      this.references.set(ramp, request("GET", `/api/reference/no-capsule?ramp=${ramp}`).then((r) => (r.ok ? r.data : null)));
    }
    this.references.get(ramp).then((data) => {
      if (!data || this.current?.info.ramp !== ramp) return;
      const s = new Series({ label: `no capsule (${ramp} ramp)`, color: REFERENCE_COLOR, dash: [6, 4], width: 1.5 });
      s.set(data.time_s, data.pressure_drop_pa);
      this.dpChart.setSeries("reference", s);
      this.updateExtra();
    });
  }

  /**
   * The extra pressure drop: the run's dp minus the no-capsule flow's at the same time (linear between the
   * reference's points), the reference the dp chart draws. Rebuilt whole: a few thousand points at most, and the
   * log's history can arrive after the stream's first points.
   */
  updateExtra() {
    const extra = this.extraChart.get("current");
    if (!extra) return;
    const dp = this.dpChart.get("current");
    const ref = this.dpChart.get("reference");
    extra.clear();
    let outside = 0;
    for (let k = 0; k < (ref ? dp.length : 0); k++) {
      const dp0 = ref.valueAt(dp.xs[k]);
      if (dp0 === null) outside += 1;
      else extra.push(dp.xs[k], dp.ys[k] - dp0);
    }
    const ramp = this.current?.info.ramp;
    let note = "";
    if (!ref && dp.length > 0) {
      note = ramp === "parabolic" || ramp === "tanh" ? "Loading the no-capsule flow…" : `No no-capsule flow for the ramp "${ramp ?? "?"}".`;
    } else if (outside > 0) note = `${outside} steps after the no-capsule flow's last time (${fmt(ref.xs[ref.length - 1], 3)} s) are left out.`;
    if (this.el.extraNote.textContent !== note) this.el.extraNote.textContent = note;
    this.extraChart.requestDraw();
  }

  /** What the log scale of the area change leaves out or draws dashed, in words under the chart. */
  renderAreaNote() {
    const on = this.el.areaLog.checked;
    let note = "";
    if (on) {
      const { negative, zero, total } = this.areaChart.signCounts();
      note = `Log axis of |area change|: ${negative} of ${total} points are negative (drawn dashed, at their size), ` +
        `${zero} exactly 0 (no place on a log axis: left out, a gap in the line).`;
    }
    if (this.el.areaNote.textContent !== note) this.el.areaNote.textContent = note;
  }

  updateXRange() {
    let end = this.current?.info.end_time_s ?? 1;
    for (const { info } of this.overlays.values()) end = Math.max(end, info.end_time_s ?? 0);
    for (const chart of this.charts) chart.setXMax(end);
  }

  // --- the timeline of the kept frames ---------------------------------------------------------------------

  /** Lists the watched run's kept frames (again: the list grows while the run goes); one request at a time. */
  async loadFrames() {
    const c = this.current;
    const t = c?.timeline;
    if (!t || t.listing) return;
    t.listing = true;
    // Asked after the run's end, the list has its last frame and is final.
    const ended = FINISHED.has(c.status);
    const r = await request("GET", `/api/runs/${encodeURIComponent(c.id)}/frames`);
    t.listing = false;
    if (this.current !== c) return;
    if (!r.ok || !Array.isArray(r.data?.frames)) {
      t.error = `the kept frames cannot be listed (${r.status || "no answer"}): ${errorText(r.data, "unexpected answer")}`;
      this.renderTimeline();
      return;
    }
    t.list = r.data.frames;
    t.final = ended;
    if (t.error?.startsWith("the kept frames")) t.error = null;
    const n = t.list.length;
    // A run resumed from a checkpoint older than its last frames loses those after it.
    if (t.wanted !== null && t.wanted >= n) t.wanted = n > 0 ? n - 1 : null;
    if (t.shown && t.shown.index >= n) t.shown = null;
    if (!t.live && t.wanted === null) t.live = true;
    this.showLastKeptWithoutStream();
    this.pumpFetch();
    this.renderTimeline();
    this.passOverKeptFrames();
  }

  /** A run that ended before a restart has no stream frame: its last kept frame is shown instead. */
  showLastKeptWithoutStream() {
    const t = this.current?.timeline;
    if (t?.noStreamFrame && t.live && t.list?.length) this.seek(t.list.length - 1, false);
  }

  /**
   * Shows kept frame `index` (clamped to the list) and leaves live: the stream then updates the charts and the
   * run's numbers, not the picture. `user` says the user moved there, so that answers for an earlier place are
   * dropped.
   */
  seek(index, user = true) {
    const t = this.current?.timeline;
    if (!t?.list?.length) return;
    const k = Math.max(0, Math.min(t.list.length - 1, Math.round(index)));
    if (user) t.generation += 1;
    t.live = false;
    t.wanted = k;
    if (t.playing && user) {
      t.playTime = t.list[k].time_s;
      t.lastTick = performance.now();
    }
    this.pumpFetch();
    this.renderTimeline();
    this.renderNumbers();
    this.renderStatusLine();
  }

  /** Back to the stream: the latest frame received, then every frame as it comes. */
  goLive() {
    const c = this.current;
    const t = c?.timeline;
    if (!t) return;
    t.generation += 1;
    t.live = true;
    t.playing = false;
    t.wanted = null;
    t.shown = null;
    if (c.latestFrame) {
      this.view.setFrame(c.latestFrame);
      this.updateProbe();
    }
    this.renderTimeline();
    this.renderNumbers();
    this.renderStatusLine();
  }

  /** Plays from the slider's place (from the first frame when at the end or live), or holds where it is. */
  togglePlay() {
    const c = this.current;
    const t = c?.timeline;
    const n = t?.list?.length ?? 0;
    if (n < 2) return;
    if (t.playing) {
      t.playing = false;
      this.renderTimeline();
      return;
    }
    let k = t.live || t.wanted === null ? n - 1 : t.wanted;
    if (k >= n - 1) k = 0;
    t.generation += 1;
    t.live = false;
    t.wanted = k;
    t.playing = true;
    t.playTime = t.list[k].time_s;
    t.lastTick = performance.now();
    const token = {};
    t.playToken = token;
    const tick = () => {
      if (this.current !== c || !t.playing || t.playToken !== token) return;
      this.advancePlayback(c);
      if (t.playing) requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
    this.pumpFetch();
    this.renderTimeline();
    this.renderNumbers();
    this.renderStatusLine();
  }

  /**
   * Moves the playhead by the speed times the wall time since the last tick and asks for the kept frame there
   * (frames in between are skipped when fetching is slower). At the end a finished run stops on its last frame
   * and a running one goes live.
   */
  advancePlayback(c) {
    const t = c.timeline;
    const now = performance.now();
    const speed = Number(this.el.tlSpeed.value) || 1;
    t.playTime += (speed * (now - t.lastTick)) / 1000;
    t.lastTick = now;
    const n = t.list.length;
    if (t.playTime >= t.list[n - 1].time_s) {
      t.playing = false;
      if (!FINISHED.has(c.status)) {
        this.goLive();
        return;
      }
      t.wanted = n - 1;
    } else {
      t.wanted = keptIndexAt(t.list, t.playTime);
    }
    this.pumpFetch();
    this.renderTimeline();
  }

  /**
   * Fetches the kept frame wanted, unless it is shown or is the stream's latest frame: never two requests at
   * once, at most FRAME_FETCHES_PER_S a second; what was asked in between is skipped for the latest wish.
   */
  pumpFetch() {
    const c = this.current;
    const t = c?.timeline;
    const f = this.frameFetch;
    if (!t || t.live || t.wanted === null || !t.list?.[t.wanted]) return;
    const k = t.wanted;
    if (t.shown?.index === k) return;
    const entry = t.list[k];
    const h = c.latestFrame?.header;
    // The stream's frame is that kept frame (a run's last one is both): no need to fetch it.
    if (h && h.step === entry.step && h.time_s === entry.time_s) {
      this.showKept(k, c.latestFrame);
      return;
    }
    if (f.busy || f.timer) return;
    const wait = f.lastStart + 1000 / FRAME_FETCHES_PER_S - performance.now();
    if (wait > 0) {
      f.timer = setTimeout(() => {
        f.timer = null;
        this.pumpFetch();
      }, wait);
      return;
    }
    f.busy = true;
    f.lastStart = performance.now();
    f.started += 1;
    const generation = t.generation;
    this.fetchKept(c.id, k).then((result) => {
      f.busy = false;
      // Dropped when another run is watched, or the user has moved (or gone live) since it was asked for.
      if (this.current === c && t.generation === generation && !t.live) {
        if (result.frame) this.showKept(k, result.frame);
        else {
          t.error = result.error;
          t.playing = false;
          this.renderTimeline();
        }
      }
      this.pumpFetch();
    });
  }

  /** One kept frame, decoded: `{frame}` or `{error}`. */
  async fetchKept(id, index) {
    try {
      const response = await fetch(`/api/runs/${encodeURIComponent(id)}/frames/${index}`);
      if (!response.ok) {
        const data = (response.headers.get("content-type") ?? "").includes("json") ? await response.json().catch(() => null) : null;
        if (!data) await response.text().catch(() => "");
        return { error: `kept frame ${index + 1} cannot be read (${response.status}): ${errorText(data, "no reason given")}` };
      }
      return { frame: decodeFrame(await response.arrayBuffer()) };
    } catch (err) {
      return { error: `kept frame ${index + 1} cannot be read (${err.message})` };
    }
  }

  showKept(index, frame) {
    const t = this.current.timeline;
    t.shown = { index, frame };
    if (t.error?.startsWith("kept frame")) t.error = null;
    this.addTrailPoint(this.current, frame.header);
    this.view.setFrame(frame);
    this.updateProbe();
    this.renderNumbers();
    this.renderStatusLine();
    this.renderTimeline();
  }

  /**
   * Where the timeline is: `index` of the kept frame on the channel (null for a stream frame that is not one),
   * its time and step, and whether that is the live stream's.
   */
  shownPosition() {
    const c = this.current;
    const t = c?.timeline;
    if (!t) return null;
    if (!t.live) {
      if (t.shown) {
        const h = t.shown.frame.header;
        return { live: false, index: t.shown.index, timeS: h.time_s, step: h.step, loading: t.shown.index !== t.wanted };
      }
      const e = t.list?.[t.wanted];
      if (e) return { live: false, index: null, timeS: null, step: null, loading: true };
    }
    const h = c.header;
    if (!h) return { live: true, index: null, timeS: c.info.time_s ?? null, step: null, loading: false };
    let index = null;
    const list = t.list ?? [];
    for (let k = list.length - 1; k >= 0 && list[k].time_s >= h.time_s; k--) {
      if (list[k].time_s === h.time_s && list[k].step === h.step) index = k;
    }
    return { live: true, index, timeS: h.time_s, step: h.step, loading: false };
  }

  /** The slider, readout, buttons, note and the charts' markers, from the watched run's timeline. */
  renderTimeline() {
    const { el } = this;
    const c = this.current;
    const t = c?.timeline;
    const n = t?.list?.length ?? 0;
    const finished = c ? FINISHED.has(c.status) : false;
    let note = "";
    if (!c) note = "No run watched.";
    else if (!t.list) note = t.error ? `The timeline is unavailable: ${t.error}.` : "Listing the kept frames…";
    else if (n === 0) {
      note = finished
        ? "This run kept no frames (its folder is from an earlier capflow): nothing to scrub; its log is charted below."
        : "No frame kept yet: the timeline starts with the run's first frame.";
    } else if (t.error) note = `${t.error}.`;
    if (el.tlNote.textContent !== note) el.tlNote.textContent = note;
    el.tlControls.hidden = n === 0;
    const pos = n > 0 ? this.shownPosition() : null;
    const markerAt = pos && (!t.live || finished) ? pos.timeS : null;
    for (const chart of this.charts) chart.setMarker(markerAt);
    if (n === 0) return;

    const value = t.live ? n - 1 : t.wanted;
    if (el.tlSlider.max !== String(n - 1)) el.tlSlider.max = String(n - 1);
    if (el.tlSlider.value !== String(value)) el.tlSlider.value = String(value);
    const at = t.list[value];
    el.tlSlider.setAttribute("aria-valuetext", `t = ${at.time_s.toFixed(3)} s, frame ${value + 1} of ${n}`);
    let readout;
    if (pos.timeS === null) readout = `loading frame ${value + 1} of ${n}…`;
    else if (pos.index !== null) readout = `t = ${pos.timeS.toFixed(3)} s · frame ${pos.index + 1} of ${n}`;
    else readout = `t = ${fmt(pos.timeS, 3)} s · ${n} frames kept`;
    if (t.live && !finished) readout = `live · ${readout}`;
    if (el.tlReadout.textContent !== readout) el.tlReadout.textContent = readout;
    el.tlPlay.disabled = n < 2;
    el.tlPlay.setAttribute("aria-pressed", String(t.playing));
    const icon = el.tlPlay.querySelector(".tl-icon");
    const glyph = t.playing ? "❚❚" : "▶";
    if (icon.textContent !== glyph) icon.textContent = glyph;
    // Live is where a running run's stream is; a finished run's last frame is reached with the slider or play.
    el.tlLive.disabled = t.live || finished;
    el.tlLive.setAttribute("aria-pressed", String(t.live && !finished));
  }

  // --- overlays of earlier runs -----------------------------------------------------------------------------

  async setOverlay(info, on) {
    if (!on) {
      this.overlays.delete(info.id);
      this.dpChart.removeSeries(`run:${info.id}`);
      this.areaChart.removeSeries(`run:${info.id}`);
      this.updateXRange();
      return;
    }
    const used = new Set([...this.overlays.values()].map((o) => o.color));
    const color = OVERLAY_COLORS.find((c) => !used.has(c)) ?? OVERLAY_COLORS[this.overlays.size % OVERLAY_COLORS.length];
    this.overlays.set(info.id, { color, info, csv: null });
    await this.fetchOverlay(info.id);
  }

  async fetchOverlay(id) {
    const response = await fetch(`/api/runs/${encodeURIComponent(id)}/log.csv`);
    const overlay = this.overlays.get(id);
    if (!response.ok || !overlay) return;
    overlay.csv = parseCsv(await response.text());
    this.addOverlaySeries(id);
    this.updateXRange();
  }

  addOverlaySeries(id) {
    const overlay = this.overlays.get(id);
    if (!overlay?.csv || id === this.current?.id) return;
    const { info, csv, color } = overlay;
    const t = csv.column("time_s");
    const label = `${info.id}: E ${info.modulus_n_per_m ?? "?"} N/m, d ${info.diameter_mm ?? "?"} mm`;
    const dp = csv.column("pressure_drop_pa");
    if (t && dp) {
      const s = new Series({ label, color, width: 1.5 });
      s.set(t, dp);
      this.dpChart.setSeries(`run:${id}`, s);
    }
    const area = csv.column("capsule1_area_change_pct");
    if (t && area) {
      const s = new Series({ label, color, width: 1.5 });
      s.set(t, area);
      this.areaChart.setSeries(`run:${id}`, s);
    }
  }

  // --- controls ---------------------------------------------------------------------------------------------

  bindControls() {
    const { el } = this;
    el.pause.addEventListener("click", () => this.act("pause"));
    el.resume.addEventListener("click", () => this.act("resume"));
    el.stop.addEventListener("click", () => this.act("stop"));
    el.form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.submit();
    });
    el.arrows.addEventListener("change", () => this.view.setOption("arrows", el.arrows.checked));
    el.streamlines.addEventListener("change", () => this.view.setOption("streamlines", el.streamlines.checked));
    el.points.addEventListener("change", () => this.view.setOption("points", el.points.checked));
    el.range.addEventListener("change", () => this.view.setOption("range", el.range.value));
    el.field.addEventListener("change", () => this.setField(el.field.value));
    el.membrane.addEventListener("change", () => this.view.setOption("membrane", el.membrane.value));
    el.trail.addEventListener("change", () => this.view.setOption("trail", el.trail.checked));
    el.scale.addEventListener("change", () => this.setScaleMode(el.scale.value));
    el.rangeMin.addEventListener("input", () => this.applyTypedRange());
    el.rangeMax.addEventListener("input", () => this.applyTypedRange());
    el.tlSlider.addEventListener("input", () => this.seek(Number(el.tlSlider.value)));
    el.tlPlay.addEventListener("click", () => this.togglePlay());
    el.tlLive.addEventListener("click", () => this.goLive());
    el.runsFilter.addEventListener("input", () => {
      this.runsPageIndex = 0;
      this.renderRuns();
    });
    el.runsPrev.addEventListener("click", () => this.turnRunsPage(-1));
    el.runsNext.addEventListener("click", () => this.turnRunsPage(1));
    el.areaLog.addEventListener("change", () => {
      this.areaChart.setLogScale(el.areaLog.checked);
      this.renderAreaNote();
    });
    this.areaChart.setLogScale(el.areaLog.checked);
    this.view.setOption("arrows", el.arrows.checked);
    this.view.setOption("points", el.points.checked);
    this.view.setOption("streamlines", el.streamlines.checked);
    this.view.setOption("range", el.range.value);
    this.view.setOption("membrane", el.membrane.value);
    this.view.setOption("trail", el.trail.checked);
    this.setField(el.field.value);
    this.setScaleMode(el.scale.value);

    // The probe: the pointer, or the arrow keys when the channel has the focus.
    const canvas = el.channel;
    canvas.addEventListener("pointermove", (event) => {
      const rect = canvas.getBoundingClientRect();
      const [x, y] = this.view.toMm(event.clientX - rect.left, event.clientY - rect.top);
      this.probeAt({ x, y });
    });
    canvas.addEventListener("pointerleave", () => this.probeAt(null));
    canvas.addEventListener("keydown", (event) => {
      const step = event.shiftKey ? 0.25 : 0.05;
      const moves = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
      if (event.key === "Escape") {
        this.probeAt(null);
        return;
      }
      const move = moves[event.key];
      if (!move) return;
      event.preventDefault();
      const p = this.view.probe ?? { x: 1.5, y: 0 };
      this.probeAt({ x: p.x + move[0], y: p.y + move[1] });
    });
  }

  /**
   * The field the channel shows. Each field keeps its own typed range: the inputs show what was typed for it (in
   * its unit, which the inputs' labels say), or, in the typed mode with nothing typed for it yet, start from its
   * range on screen.
   */
  setField(field) {
    const { el } = this;
    const f = FIELDS[field] ?? FIELDS.pressure;
    const previous = this.view.options.field;
    if (previous !== field) this.typedTexts[previous] = [el.rangeMin.value, el.rangeMax.value];
    this.view.setOption("field", field);
    [el.rangeMin.value, el.rangeMax.value] = this.typedTexts[field] ?? ["", ""];
    for (const span of el.rangeUnits) span.textContent = f.unit;
    el.legend.setAttribute("aria-label", `Colour scale of the ${f.name} in ${f.unit} and the velocity arrow scale in mm/s`);
    if (el.scale.value === "typed") this.setScaleMode("typed");
    this.updateProbe();
  }

  /** The colour and arrow scales' mode; "typed" shows the min and max inputs. */
  setScaleMode(mode) {
    const { el } = this;
    if (mode === "typed" && !el.rangeMin.value.trim() && !el.rangeMax.value.trim()) {
      // The range on screen is where a typed one usually starts from: adjusting it beats guessing one.
      const range = this.view.currentScale().range;
      if (range) [el.rangeMin.value, el.rangeMax.value] = roundedRange(range);
    }
    el.typedRange.hidden = mode !== "typed";
    if (mode === "typed") this.applyTypedRange();
    else el.rangeError.textContent = "";
    this.view.setScaleMode(mode);
    if (mode === "run") this.passOverKeptFrames();
  }

  /**
   * Applies the typed range, or refuses it beside the inputs: a refused range (a decimal comma, not a number,
   * min not below max) leaves the scale on the last range applied, and the message says which.
   */
  applyTypedRange() {
    const { el } = this;
    const parsed = parseTypedRange(el.rangeMin.value, el.rangeMax.value);
    const bad = (name) => parsed.errors?.some((e) => e.field === name || e.field === "both");
    for (const [input, name] of [[el.rangeMin, "min"], [el.rangeMax, "max"]]) {
      if (bad(name)) input.setAttribute("aria-invalid", "true");
      else input.removeAttribute("aria-invalid");
    }
    if (parsed.errors) {
      const kept = this.view.scales.typed;
      const unit = this.view.field.unit;
      const keeps = kept ? `the scale stays at ${kept[0]} to ${kept[1]} ${unit}` : "the scale stays robust, per frame";
      el.rangeError.textContent = `${parsed.errors.map((e) => e.message).join("; ")} (${keeps})`;
      return;
    }
    el.rangeError.textContent = "";
    this.view.setTypedRange(parsed.value);
  }

  probeAt(point) {
    this.view.setProbe(point);
    this.updateProbe();
  }

  updateProbe() {
    const p = this.view.probe;
    const out = this.el.probe;
    if (!p) {
      out.textContent = "Point at the channel (or focus it and use the arrow keys) to read p, |u| and ω.";
      return;
    }
    const where = `x = ${p.x.toFixed(3)} mm, y = ${p.y.toFixed(3)} mm`;
    const s = this.view.sample(p.x, p.y);
    if (!s) {
      out.textContent = `${where}: outside the fluid`;
      return;
    }
    // The field shown first, named with its unit; then the others.
    const readings = {
      pressure: `p = ${sig(s.p)} Pa`,
      speed: `|u| = ${sig(s.speed, 3)} mm/s  (u = ${sig(s.ux, 3)}, v = ${sig(s.uy, 3)} mm/s)`,
      vorticity: `ω = ${sig(s.vorticity, 3)} 1/s`,
    };
    const shown = FIELDS[s.field] ?? FIELDS.pressure;
    const others = Object.keys(readings).filter((k) => k !== s.field).map((k) => readings[k]);
    out.textContent = `${where}:  ${shown.name} ${readings[s.field]};  ${others.join(",  ")}`;
  }

  /** Pause, resume or stop the watched run. */
  async act(action) {
    const c = this.current;
    if (!c) return;
    const r = await request("POST", `/api/runs/${encodeURIComponent(c.id)}/${action}`);
    if (this.current !== c) return;
    if (r.ok && r.data) {
      // A resumed interrupted run has a new life: its stream, which had ended, is opened again.
      if (FINISHED.has(c.status)) {
        this.watch({ ...c.info, ...r.data }, "replace");
        this.refreshRuns();
        return;
      }
      Object.assign(c.info, { phase: null }, r.data);
      this.setCurrentStatus(r.data.status);
      this.refreshRuns();
    } else {
      this.setStatusLine(`${action} refused (${r.status}): ${errorText(r.data, "no reason given")}`);
    }
  }

  /** The new-run form, as the server describes its short form: fields, defaults, limits and choices. */
  async buildForm() {
    const r = await request("GET", "/api/defaults");
    if (!r.ok || !r.data?.fields) {
      this.showFormErrors([], `The form cannot be built (${r.status || "no answer"}): ${errorText(r.data, "no field list")}`);
      return;
    }
    this.formFields = r.data.fields;
    this.el.formFields.replaceChildren(...this.formFields.map(formField));
    this.el.formHint.textContent = defaultsHint(r.data.base);
    this.buildPreview(r.data.base);
    this.el.start.disabled = false;
  }

  /** The picture of the scene the form would start, redrawn as d is typed. */
  buildPreview(base) {
    const field = this.formFields.find((f) => f.name === "diameter_mm");
    const input = field && this.el.form.elements[field.name];
    const figure = document.getElementById("preview-figure");
    if (!input) return;
    figure.hidden = false;
    const { geometry, error } = geometryFromBase(base);
    const canvas = document.getElementById("preview");
    const note = document.getElementById("preview-note");
    if (error) {
      // Said where the picture would be: a preview drawn on a guessed channel could disagree with the run.
      canvas.hidden = true;
      note.textContent = `No preview of the channel: ${error}.`;
      note.classList.add("bad");
      return;
    }
    this.preview ??= new GeometryPreview(canvas, note);
    this.preview.setGeometry(geometry, field);
    const update = () => this.preview.setDiameter(validateField(field, input.value), parseNumber(input.value).value);
    input.addEventListener("input", update);
    update();
  }

  async submit() {
    const { el } = this;
    this.clearFormErrors();
    const data = new FormData(el.form);
    const body = {};
    // Every field is checked before anything is sent, so that all the form's errors show at once, each beside
    // its field; the server checks again (and more: the whole scene), and its errors show the same way.
    const local = [];
    for (const field of this.formFields) {
      const checked = validateField(field, data.get(field.name));
      if (checked.error) local.push({ path: field.name, value: "", message: checked.error });
      else if (!checked.skip) body[field.name] = checked.value;
    }
    if (local.length > 0) {
      this.showFormErrors(local);
      return;
    }
    el.start.disabled = true;
    const r = await request("POST", "/api/runs", body);
    el.start.disabled = false;
    if (r.status === 201 && r.data) {
      document.getElementById("form-copy-note").hidden = true;
      this.watch(r.data);
      this.refreshRuns();
      const where = r.data.status === "queued" ? `queued (place ${r.data.queue_position})` : r.data.status;
      this.setStatusLine(`Started ${r.data.id}: ${where}.`);
    } else if (r.status === 422) {
      this.showFormErrors(r.data?.errors ?? []);
    } else if (r.status === 400) {
      const e = r.data?.errors?.[0];
      const at = e?.line ? ` (line ${e.line}, column ${e.column})` : "";
      this.showFormErrors([], `The server could not read the request${at}: ${e?.message ?? "bad request"}`);
    } else {
      this.showFormErrors([], `The run was not started (${r.status || "no answer"}): ${errorText(r.data, "unexpected answer")}`);
    }
  }

  clearFormErrors() {
    this.el.formErrors.replaceChildren();
    this.el.formErrors.hidden = true;
    for (const { name } of this.formFields) {
      const input = this.el.form.elements[name];
      input?.removeAttribute("aria-invalid");
      const out = document.getElementById(`err-${name}`);
      if (out) out.textContent = "";
    }
  }

  /** Each error beside the field its path names; errors without a field at the top of the form. */
  showFormErrors(errors, topMessage) {
    const top = [];
    if (topMessage) top.push(topMessage);
    let first = null;
    for (const e of errors) {
      const input = this.formFields.some((f) => f.name === e.path) ? this.el.form.elements[e.path] : null;
      const out = input && document.getElementById(`err-${e.path}`);
      if (out) {
        const value = e.value !== undefined && e.value !== "" ? ` (got ${e.value})` : "";
        out.textContent = out.textContent ? `${out.textContent}; ${e.message}${value}` : `${e.message}${value}`;
        input.setAttribute("aria-invalid", "true");
        // The error says it all: the "sends …" hint under the input would say it twice.
        const sent = document.getElementById(`sent-${e.path}`);
        if (sent) sent.hidden = true;
        first ??= input;
      } else {
        top.push(e.path ? `${e.path}: ${e.message}${e.value ? ` (got ${e.value})` : ""}` : e.message);
      }
    }
    if (top.length > 0) {
      const list = document.createElement("ul");
      for (const t of top) {
        const li = document.createElement("li");
        li.textContent = t;
        list.append(li);
      }
      this.el.formErrors.replaceChildren(list);
      this.el.formErrors.hidden = false;
    }
    (first ?? (top.length > 0 ? this.el.formErrors : null))?.focus();
  }

  // --- the run list -----------------------------------------------------------------------------------------

  async refreshRuns() {
    const r = await request("GET", "/api/runs");
    if (!r.ok || !r.data) {
      this.setStatusLine(`Cannot list the runs (${r.status || "no answer"}): ${errorText(r.data, "")}`);
      return;
    }
    this.runs = r.data.runs ?? [];
    const c = this.current;
    if (c) {
      const info = this.runs.find((x) => x.id === c.id);
      if (info) {
        Object.assign(c.info, { phase: null }, info);
        // While the stream is up, it and the actions' answers say the status (a poll may predate them); the poll
        // is trusted when the stream is down, or when it reports an end the stream has not (yet) told.
        const trustPoll = c.connection !== "connected" || FINISHED.has(info.status);
        const recentLocal = performance.now() - c.statusAt < POLL_MS;
        if (trustPoll && !recentLocal && info.status !== c.status) this.setCurrentStatus(info.status);
      }
      // The kept frames grow while the run goes; once listed after its end, they are all there.
      if (!c.timeline.final) this.loadFrames();
    }
    for (const [id, overlay] of this.overlays) {
      const info = this.runs.find((x) => x.id === id);
      if (!info) this.setOverlay(overlay.info, false);
      else if (!FINISHED.has(overlay.info.status) || info.status !== overlay.info.status) {
        overlay.info = info;
        this.fetchOverlay(id);
      }
    }
    this.renderRuns();
  }

  renderRuns() {
    const body = this.el.runsBody;
    const seen = new Set();
    const filter = this.el.runsFilter.value;
    const shown = runsPage(this.runs, filter, this.runsPageIndex);
    this.runsPageIndex = shown.page;
    this.runs.forEach((info) => {
      seen.add(info.id);
      let row = this.rows.get(info.id);
      if (!row) {
        row = this.createRow(info);
        this.rows.set(info.id, row);
      }
      this.updateRow(row, info);
    });
    for (const [id, row] of this.rows) {
      if (!seen.has(id)) {
        row.remove();
        this.rows.delete(id);
        this.thumbs.delete(id);
      }
    }
    // Only the page's rows are in the table; the others keep their row for when they show again.
    const order = shown.runs.map((r) => this.rows.get(r.id));
    // Thumbnails for the page's rows only: the other pages' runs are listed when they show.
    shown.runs.forEach((r, k) => this.updateThumbnail(order[k], r));
    const inOrder = order.length === body.children.length && order.every((row, k) => body.children[k] === row);
    if (!inOrder) body.replaceChildren(...order);
    this.el.runsEmpty.hidden = shown.runs.length > 0;
    const empty = this.runs.length === 0 ? "No runs yet." : `No run matches “${filter.trim()}”.`;
    if (this.el.runsEmpty.textContent !== empty) this.el.runsEmpty.textContent = empty;
    const what = filter.trim() ? `${shown.matching} of ${this.runs.length} runs match` : `${this.runs.length} runs`;
    const pageText = `page ${shown.page + 1} of ${shown.pages} · ${what}`;
    if (this.el.runsPage.textContent !== pageText) this.el.runsPage.textContent = pageText;
    this.el.runsPrev.disabled = shown.page === 0;
    this.el.runsNext.disabled = shown.page >= shown.pages - 1;
    this.markCurrentRow();
  }

  /** Asks once whether the server can draw pictures; the table's thumbnails show only when it can. */
  async checkPictures() {
    const r = await request("GET", "/api/pictures");
    this.pictures = r.ok && r.data ? r.data : { available: false, adapter: `not known (${r.status || "no answer"})` };
    if (this.pictures.available) this.renderRuns();
  }

  /**
   * The thumbnail of a finished run's row: its last kept frame, once listed (GET /api/runs/{id}/frames). Only a
   * finished run's list is final, so a picture is never asked of a run that keeps no frames (404) or whose last
   * frame is still to come; the listing is redone when the run's status, steps or time change.
   */
  updateThumbnail(row, info) {
    const wanted = this.pictures?.available === true && FINISHED.has(info.status);
    const key = `${info.status}|${info.steps}|${info.time_s}`;
    let thumb = this.thumbs.get(info.id);
    if (wanted && thumb?.key !== key) {
      thumb = { key, last: undefined };
      this.thumbs.set(info.id, thumb);
      this.listLastFrame(info.id, thumb);
    }
    const last = wanted && thumb?.key === key ? thumb.last : null;
    const url = thumbnailUrl(info.id, last);
    // The same URL keeps its img: a new one on every refresh would flicker and load again.
    if ((row.dataset.thumb ?? "") === (url ?? "")) return;
    row.querySelector("img.thumb")?.remove();
    if (url) {
      const img = document.createElement("img");
      img.className = "thumb";
      img.loading = "lazy";
      img.decoding = "async";
      img.width = THUMB_WIDTH_PX;
      const title = info.name && info.name !== info.id ? `${info.name} (${info.id})` : info.id;
      img.alt = `${title} at t = ${last.time_s.toFixed(3)} s, its last kept frame`;
      img.src = url;
      img.addEventListener("click", () => this.watch(this.runs.find((r) => r.id === info.id) ?? info));
      row.querySelector(".c-run").append(img);
      row.dataset.thumb = url;
    } else delete row.dataset.thumb;
  }

  /** Lists a finished run's kept frames for its thumbnail, then updates its row. */
  async listLastFrame(id, thumb) {
    const r = await request("GET", `/api/runs/${encodeURIComponent(id)}/frames`);
    if (this.thumbs.get(id) !== thumb) return; // listed again since
    const frames = r.ok && Array.isArray(r.data?.frames) ? r.data.frames : [];
    thumb.last = frames.length > 0 ? frames[frames.length - 1] : null;
    const row = this.rows.get(id);
    const info = this.runs.find((x) => x.id === id);
    if (row && info) this.updateThumbnail(row, info);
  }

  /** Moves the run table by `delta` pages. */
  turnRunsPage(delta) {
    this.runsPageIndex += delta;
    this.renderRuns();
  }

  createRow(info) {
    const row = document.createElement("tr");
    row.dataset.id = info.id;
    const cell = (cls) => {
      const td = document.createElement("td");
      if (cls) td.className = cls;
      row.append(td);
      return td;
    };
    const overlay = document.createElement("input");
    overlay.type = "checkbox";
    overlay.className = "overlay";
    overlay.setAttribute("aria-label", `overlay ${info.id} in the charts`);
    overlay.addEventListener("change", () => this.setOverlay(this.runs.find((r) => r.id === info.id) ?? info, overlay.checked));
    cell("c-overlay").append(overlay);
    const watch = document.createElement("button");
    watch.type = "button";
    watch.className = "link watch";
    watch.addEventListener("click", () => this.watch(this.runs.find((r) => r.id === info.id) ?? info));
    cell("c-run").append(watch);
    // The labels show in the narrow layout, where each row is a card without the table's header.
    const labelled = (cls, label) => {
      const td = cell(cls);
      td.dataset.label = label;
      return td;
    };
    cell("c-status");
    labelled("num c-e", "E (N/m)");
    labelled("num c-d", "d (mm)");
    cell("c-setup");
    labelled("num c-time", "t (s)");
    labelled("num c-peak", "peak Δp (Pa)");
    const links = cell("c-files");
    for (const [file, label] of [["log.csv", "log.csv"], ["summary.json", "summary"], ["run.zip", "zip"]]) {
      const a = document.createElement("a");
      a.href = `/api/runs/${encodeURIComponent(info.id)}/${file}`;
      a.download = `${info.id}-${file}`;
      a.textContent = label;
      a.className = `file-${file.replace(".", "-")}`;
      a.setAttribute("aria-label", `${info.id} ${file}`);
      links.append(a);
    }
    const copy = document.createElement("button");
    copy.type = "button";
    copy.className = "link copy";
    copy.textContent = "edit copy";
    copy.setAttribute("aria-label", `fill the form with ${info.id}'s settings`);
    copy.addEventListener("click", () => this.copyToForm(this.runs.find((r) => r.id === info.id) ?? info));
    links.append(copy);
    const del = document.createElement("button");
    del.type = "button";
    del.className = "link danger";
    del.textContent = "delete";
    del.setAttribute("aria-label", `delete ${info.id}`);
    del.addEventListener("click", () => this.deleteRun(info.id));
    cell("c-delete").append(del);
    return row;
  }

  updateRow(row, info) {
    const q = (cls) => row.querySelector(`.${cls}`);
    const watch = row.querySelector("button.watch");
    const title = info.name && info.name !== info.id ? info.name : "";
    if (watch.dataset.title !== `${title}|${info.id}`) {
      const name = document.createElement("span");
      name.className = "run-name";
      name.textContent = title || info.id;
      const id = document.createElement("span");
      id.className = "run-id";
      id.textContent = title ? info.id : "";
      watch.replaceChildren(name, id);
      watch.dataset.title = `${title}|${info.id}`;
    }
    watch.title = `watch ${info.id}`;
    const status = info.status === "queued" && info.queue_position ? `queued (#${info.queue_position})` : info.status;
    const badge = q("c-status");
    badge.textContent = status;
    badge.dataset.status = info.status;
    if (info.reason) badge.title = info.reason;
    q("c-e").textContent = info.modulus_n_per_m ?? "—";
    q("c-d").textContent = info.diameter_mm ?? "—";
    const mesh = info.preset && info.preset !== info.resolution ? `${info.preset} (${info.resolution ?? "?"})` : info.resolution;
    q("c-setup").textContent = `${info.ramp ?? "?"} · ${mesh ?? "?"}`;
    q("c-time").textContent = `${fmt(info.time_s, 3)} / ${fmt(info.end_time_s, 2)}`;
    q("c-peak").textContent = info.peak_pressure_drop_pa === null ? "—" : sig(info.peak_pressure_drop_pa, 4);
    const overlay = row.querySelector("input.overlay");
    overlay.checked = this.overlays.has(info.id);
    row.dataset.hasLog = String(info.status !== "queued" && info.steps > 0);
    this.setOverlayEnabled(row);
  }

  /** A run can be overlaid once it has a log, and unless it is the one watched (already drawn). */
  setOverlayEnabled(row) {
    const overlay = row.querySelector("input.overlay");
    overlay.disabled = row.dataset.id === this.current?.id || (row.dataset.hasLog !== "true" && !overlay.checked);
  }

  markCurrentRow() {
    for (const [id, row] of this.rows) {
      const isCurrent = id === this.current?.id;
      row.classList.toggle("current", isCurrent);
      if (isCurrent) row.setAttribute("aria-current", "true");
      else row.removeAttribute("aria-current");
      this.setOverlayEnabled(row);
    }
  }

  /** Fills the form with a run's settings (its scene.json), for a new run to edit from there. */
  async copyToForm(info) {
    const note = document.getElementById("form-copy-note");
    const r = await request("GET", `/api/runs/${encodeURIComponent(info.id)}/scene.json`);
    if (!r.ok || !r.data) {
      note.textContent = `${info.id}'s settings cannot be read (${r.status || "no answer"}): ${errorText(r.data, "no scene")}`;
      note.hidden = false;
      return;
    }
    const { values, missing } = formValuesFromScene(r.data, info, this.formFields);
    this.clearFormErrors();
    for (const [name, value] of Object.entries(values)) {
      const input = this.el.form.elements[name];
      if (!input) continue;
      input.value = value;
      // The hints and the preview follow the value as if typed.
      input.dispatchEvent(new Event(input.tagName === "SELECT" ? "change" : "input", { bubbles: true }));
    }
    const kept = missing.length ? ` ${missing.join(", ")}: not in its scene as the form has them, left as they were.` : "";
    note.textContent = `Filled from ${info.id}'s settings: edit them and press Start for a new run.${kept} ` +
      "The rest of the scene (channel, fluid, mesh) is the defaults' scene's.";
    note.hidden = false;
    this.el.form.scrollIntoView({ block: "nearest" });
    this.el.form.elements[this.formFields.find((f) => f.type === "number")?.name]?.focus();
  }

  async deleteRun(id) {
    if (!window.confirm(`Delete run ${id} and its files?`)) return;
    const r = await request("DELETE", `/api/runs/${encodeURIComponent(id)}`);
    if (!r.ok) {
      this.setStatusLine(`Delete refused (${r.status}): ${errorText(r.data, "")}`);
      return;
    }
    if (this.overlays.has(id)) this.setOverlay({ id }, false);
    if (this.current?.id === id) {
      this.stream?.close();
      this.stream = null;
      this.current = null;
      this.view.reset();
      this.el.runTitle.textContent = "—";
      this.renderControls();
      this.renderNumbers();
      this.renderTimeline();
    }
    await this.refreshRuns();
  }

  // --- rendering of the numbers and the status line --------------------------------------------------------

  renderControls() {
    const s = this.current?.status;
    this.el.pause.disabled = s !== "running";
    // An interrupted run (cut off by a stop of the server) resumes from its checkpoint.
    this.el.resume.disabled = s !== "paused" && s !== "interrupted";
    this.el.stop.disabled = !["running", "paused", "queued"].includes(s);
  }

  renderNumbers() {
    const { el } = this;
    const c = this.current;
    // Off live, the time, dp, area and centroid are the shown kept frame's; the progress bar stays the run's.
    const replay = c && !c.timeline.live ? (c.timeline.shown?.frame.header ?? null) : null;
    const h = replay ?? c?.header;
    const end = h?.end_time_s ?? c?.info.end_time_s;
    // Without a frame (a run that ended before a restart of the server), the log's last row stands in.
    const dpSeries = this.dpChart.get("current");
    const areaSeries = this.areaChart.get("current");
    const last = (series) => (replay ? null : series?.length ? series.ys[series.length - 1] : null);
    const time = h ? h.time_s : (c?.info.time_s ?? null);
    const runTime = c?.header ? c.header.time_s : (c?.info.time_s ?? null);
    el.time.textContent = fmt(time, 3);
    el.end.textContent = end ? `of ${fmt(end, 2)} s` : "";
    el.progress.max = end || 1;
    el.progress.value = Number.isFinite(runTime) ? Math.min(runTime, end || 1) : 0;
    el.dp.textContent = sig(h && h.step > 0 ? h.pressure_drop_pa : last(dpSeries), 4);
    const cap = h?.capsules?.find((k) => (k.capsule ?? 1) === 1);
    el.area.textContent = fmt(cap ? cap.area_change_pct : last(areaSeries), 3);
    el.centroid.textContent = cap?.centroid_mm ? fmt(cap.centroid_mm[0], 3) : "—";
    el.bigNumbers.classList.toggle("replaying", Boolean(replay));
    el.replayNote.hidden = !replay;
    if (replay) {
      const n = c.timeline.list?.length ?? 0;
      const where = FINISHED.has(c.status) ? `the run ended at t = ${fmt(runTime, 3)} s` : `the run is at t = ${fmt(runTime, 3)} s`;
      const text = `Replay: time, Δp, area and centroid are those of kept frame ${c.timeline.shown.index + 1} of ${n} ` +
        `(step ${replay.step}); ${where} (${c.status}), and the charts and status follow it.`;
      if (el.replayNote.textContent !== text) el.replayNote.textContent = text;
    }
    const status = c?.status ?? "none";
    const label = status === "queued" && c?.info.queue_position ? `queued #${c.info.queue_position}` : status;
    if (el.status.textContent !== label) el.status.textContent = label;
    el.status.dataset.status = status;
  }

  /**
   * Keeps the last few seconds of (simulated time, solver wall time) of a running run's frames, for its
   * simulated seconds per wall second. The solver's own clock runs on while a run is paused, so the window
   * starts again at every frame that is not of a running run.
   */
  trackRate(c, h) {
    if (h.status !== "running" || !Number.isFinite(h.wall_time_s) || !(h.wall_time_s > 0)) {
      c.rateWindow = [];
      return;
    }
    c.rateWindow.push([h.time_s, h.wall_time_s]);
    while (c.rateWindow.length > 2 && h.wall_time_s - c.rateWindow[0][1] > RATE_WINDOW_S) c.rateWindow.shift();
  }

  /** Simulated seconds per wall second over the rate window, or null before two frames of it. */
  simulatedPerWall(c) {
    const w = c?.rateWindow ?? [];
    if (w.length < 2) return null;
    const [t0, w0] = w[0];
    const [t1, w1] = w[w.length - 1];
    return w1 > w0 && t1 > t0 ? (t1 - t0) / (w1 - w0) : null;
  }

  renderStatusLine() {
    const c = this.current;
    if (!c) return;
    const fps = c.frameTimes.length;
    const parts = [`${c.id}: ${c.status}`, `stream ${c.connection}`];
    if (c.connection === "connected" && c.status === "running") parts.push(`${fps} frames/s`);
    if (!c.timeline.live && c.timeline.shown) {
      parts.push(`replaying kept frame ${c.timeline.shown.index + 1} of ${c.timeline.list?.length ?? 0}`);
    }
    const rate = c.status === "running" ? this.simulatedPerWall(c) : null;
    if (c.status === "running" && c.info.phase) parts.push(c.info.phase);
    if (rate !== null) parts.push(`${sig(rate, 2)} simulated s per wall s`);
    const h = c.header;
    if (c.status === "running" && h?.step > 0 && h.wall_time_s > 0) {
      parts.push(`${sig(h.step / h.wall_time_s, 3)} steps/s`);
      // At the pace of the last seconds: a step that slows (a fine mesh in the throat) shows at once.
      if (rate !== null && h.end_time_s > h.time_s) parts.push(`about ${sig((h.end_time_s - h.time_s) / rate, 2)} s left`);
    }
    if (c.info.reason && FINISHED.has(c.status)) parts.push(c.info.reason);
    if (this.pageErrors.length > 0) parts.unshift(`Page error: ${this.pageErrors[this.pageErrors.length - 1]}`);
    this.setStatusLine(parts.join(" · "));
  }

  pageError(message) {
    this.pageErrors.push(message);
    this.setStatusLine(`Page error: ${message}`);
  }

  setStatusLine(text) {
    if (this.el.statusLine.textContent !== text) this.el.statusLine.textContent = text;
  }

  // --- a read-only view of the state, for the end-to-end test and for curious users ------------------------

  /** The timeline as the tests read it: the slider, the frame shown and the charts' markers. */
  timelineSnapshot() {
    const { el } = this;
    const t = this.current?.timeline;
    return {
      count: t?.list?.length ?? null,
      hidden: el.tlControls.hidden,
      note: el.tlNote.textContent,
      sliderMax: Number(el.tlSlider.max),
      sliderValue: Number(el.tlSlider.value),
      readout: el.tlReadout.textContent,
      live: t?.live ?? null,
      playing: t?.playing ?? false,
      speed: Number(el.tlSpeed.value),
      wanted: t?.wanted ?? null,
      shown: this.shownPosition(),
      replayNote: el.replayNote.hidden ? null : el.replayNote.textContent,
      markers: { dp: this.dpChart.marker, area: this.areaChart.marker, extra: this.extraChart.marker,
        taylor: this.taylorChart.marker, tension: this.tensionChart.marker },
      markerPx: { dp: this.dpChart.markerPx, area: this.areaChart.markerPx, extra: this.extraChart.markerPx,
        taylor: this.taylorChart.markerPx, tension: this.tensionChart.markerPx },
      fetchesStarted: this.frameFetch.started,
      error: t?.error ?? null,
    };
  }

  exposeForTests() {
    const app = this;
    const points = (series) => ({
      t: Array.from(series?.xs.subarray(0, series.length) ?? []),
      v: Array.from(series?.ys.subarray(0, series.length) ?? []),
    });
    window.capflow = Object.freeze({
      snapshot() {
        const c = app.current;
        return {
          runId: c?.id ?? null,
          status: c?.status ?? null,
          connection: c?.connection ?? null,
          meshReceived: c?.meshReceived ?? false,
          framesReceived: c?.frames ?? 0,
          timeS: c?.header?.time_s ?? null,
          step: c?.header?.step ?? null,
          pressureDropPa: c?.header?.pressure_drop_pa ?? null,
          wallTimeS: c?.header?.wall_time_s ?? null,
          simulatedPerWall: app.simulatedPerWall(c),
          statusLine: app.el.statusLine.textContent,
          firstCentroidMm: c?.firstCentroid ?? null,
          centroidMm: c?.centroid ?? null,
          capsuleOutlines: app.view.capsules().map((a) => Array.from(a)),
          scale: { ...app.view.currentScale(), frames: app.view.scales.frames, label: app.el.scaleLabel.textContent },
          scaleStats: app.view.currentStats(),
          field: app.view.options.field,
          legendLabel: app.view.legendText ?? null,
          probeText: app.el.probe.textContent,
          typedUnits: app.el.rangeUnits.map((u) => u.textContent),
          elementPressure: Boolean(app.view.fieldData?.elementPressure),
          shownHeader: app.view.frame?.header ?? null,
          tension: {
            range: app.view.tensionRange(), label: app.el.tensionLabel.textContent, hidden: app.el.tensionLabel.hidden,
          },
          trail: (c?.trail ?? []).map((p) => [...p]),
          probe: app.view.probeReading(),
          dp: points(app.dpChart.get("current")),
          areaChange: points(app.areaChart.get("current")),
          extra: points(app.extraChart.get("current")),
          reference: points(app.dpChart.get("reference")),
          taylor: points(app.taylorChart.get("current")),
          tensionMax: points(app.tensionChart.get("current")),
          tensionMin: points(app.tensionChart.get("min")),
          extraPeak: app.extraChart.peak ? { ...app.extraChart.peak } : null,
          extraPeakText: document.getElementById("extra-peak").textContent,
          areaLog: { on: app.areaChart.log, ticks: [...app.areaChart.yTicks], note: app.el.areaNote.textContent,
            range: app.areaChart.lastMap?.range ?? null, plot: app.areaChart.lastMap?.plot ?? null },
          chartLabels: Object.fromEntries(app.charts.map((c) => [c.canvas.id, c.log ? c.options.logYLabel : c.options.yLabel])),
          chartSeries: [...app.dpChart.series.keys()],
          timeline: app.timelineSnapshot(),
          runs: app.runs.map((r) => ({ ...r })),
          pageErrors: [...app.pageErrors],
        };
      },
      /** CSS px of the channel canvas of a point in mm, and back. */
      toPx: (x, y) => app.view.toPx(x, y),
      /** CSS px of the form's preview canvas of a point in mm; whether its capsule fits; its note. */
      preview: () => (app.preview ? { fits: app.preview.fits(), note: app.preview.note.textContent } : null),
      previewPx: (x, y) => app.preview?.toPx(x, y) ?? null,
      /** CSS px on a chart's canvas ("dp", "extra", "area", "taylor", "tension") of (t, y), as last drawn. */
      chartPx(name, t, y) {
        const chart = { dp: app.dpChart, extra: app.extraChart, area: app.areaChart, taylor: app.taylorChart, tension: app.tensionChart }[name];
        return chart?.lastMap ? [chart.lastMap.px(t), chart.lastMap.py(y)] : null;
      },
      toMm: (px, py) => app.view.toMm(px, py),
      /** The shown frame's velocity (mm/s) at (x, y) mm as the view interpolates it, and its streamlines. */
      velocityAt: (x, y) => app.view.velocityAt(x, y),
      streamlines: () => {
        const { step, lines } = app.view.streamlines();
        return { step, lines: lines.map((l) => ({ seed: [...l.seed], points: l.points.map((p) => [...p]), stops: [...l.stops] })) };
      },
      /** The mesh and the drawn frame's arrays, as plain arrays, for tests that evaluate the fields themselves. */
      frameData() {
        const { mesh, frame } = app.view;
        if (!mesh || !frame) return null;
        const arrays = Object.fromEntries(Object.entries(frame.arrays).map(([k, a]) => [k, Array.from(a)]));
        return { cols: mesh.cols, rows: mesh.rows, nodes: Array.from(mesh.nodes), elements: mesh.elements, header: frame.header, arrays };
      },
    });
  }
}

const app = new App();
// An error nobody caught still shows, in the status line (and in the state the tests read).
window.addEventListener("error", (e) => app.pageError(e.message));
window.addEventListener("unhandledrejection", (e) => app.pageError(String(e.reason?.message ?? e.reason)));
app.start();
