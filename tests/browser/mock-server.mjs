// A stand-in for `capflow serve` that speaks the page's protocol (/tmp/notes/protocol.md, the README's "server"
// section) with synthetic data, so the page can be developed and tested without the solver.
//
//   node tests/browser/mock-server.mjs [--port 8090] [--host 127.0.0.1] [--no-default-run] [--speed 1] [--web-dir DIR]
//                                      [--no-guard]
//
// It serves web/ at /, the HTTP API under /api and the websocket stream (refusing requests from other origins and
// bodies that are not JSON as the server does, unless --no-guard), and prints
// `capflow serving on http://ADDR:PORT/` like the real binary, so e2e.mjs runs against either. Node built-ins
// only (the websocket server is the few lines of RFC 6455 a send-mostly server needs).
//
// The physics is made up but shaped like the real thing: the paper's channel and mesh (52 x 13 Q2 elements),
// a lubrication pressure field that follows the throat, the inflow ramp with an inertial overshoot, and a
// capsule that travels with the flow, squeezes into an ellipse in the throat and adds to the pressure drop.

import { createServer } from "node:http";
import { createHash } from "node:crypto";
import { readFileSync } from "node:fs";
import { readFile } from "node:fs/promises";
import { fileURLToPath } from "node:url";
import path from "node:path";

let guard = true; // the server's request rules (refusal below); --no-guard turns them off
let webDir = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../../web");
const MAX_CONCURRENT_RUNS = 2;
const MAX_BODY_BYTES = 1 << 20;
const FRAME_MIN_INTERVAL_MS = 1000 / 30;
// The kept frames (GET /api/runs/{id}/frames), as the server keeps them: the first, then one per 10 ms of
// simulated time (C4's output.frame_interval_s), and the last; each the bytes the stream sends.
const KEPT_INTERVAL_S = 0.01;
const KEPT_BUDGET_BYTES = 200_000_000;

// ---------------------------------------------------------------------------------------------------------------
// The channel and its mesh (mm)

const CHANNEL = { length: 4.5, height: 1.0, alpha: 0.43, throatCentre: 1.5, throatLength: 1.0 };
const NX = 52;
const NY = 13;
const COLS = 2 * NX + 1;
const ROWS = 2 * NY + 1;

/** Wall half-height h(x) (mm) of the raised-cosine throat. */
function halfHeight(x) {
  const { height, alpha, throatCentre, throatLength } = CHANNEL;
  if (Math.abs(x - throatCentre) > throatLength / 2) return height / 2;
  const phase = (2 * Math.PI * (x - throatCentre)) / throatLength;
  return (height / 2) * (1 - ((1 - alpha) / 2) * (1 + Math.cos(phase)));
}

/** dh/dx. */
function halfHeightSlope(x) {
  const { height, alpha, throatCentre, throatLength } = CHANNEL;
  if (Math.abs(x - throatCentre) > throatLength / 2) return 0;
  const phase = (2 * Math.PI * (x - throatCentre)) / throatLength;
  return (height / 2) * ((1 - alpha) / 2) * Math.sin(phase) * ((2 * Math.PI) / throatLength);
}

function buildMesh() {
  const nodes = new Float64Array(2 * COLS * ROWS);
  for (let j = 0; j < ROWS; j++) {
    const s = -1 + (2 * j) / (ROWS - 1);
    for (let i = 0; i < COLS; i++) {
      const x = (CHANNEL.length * i) / (COLS - 1);
      const k = i + COLS * j;
      nodes[2 * k] = x;
      nodes[2 * k + 1] = s * halfHeight(x);
    }
  }
  const elements = [];
  for (let ey = 0; ey < NY; ey++) {
    for (let ex = 0; ex < NX; ex++) {
      const e = [];
      for (let b = 0; b < 3; b++) for (let a = 0; a < 3; a++) e.push(2 * ex + a + COLS * (2 * ey + b));
      elements.push(e);
    }
  }
  const top = [];
  const bottom = [];
  for (let i = 0; i < COLS; i++) {
    const x = (CHANNEL.length * i) / (COLS - 1);
    top.push([x, halfHeight(x)]);
    bottom.push([x, -halfHeight(x)]);
  }
  return { nodes, elements, walls: { top, bottom } };
}

const MESH = buildMesh();

// The lubrication pressure profile: dp/dx proportional to h^-3, scaled so the steady drop is the real solver's
// 0.2365148 Pa. G[i] = (integral from x_i to L of h^-3) / (integral over the channel).
const STEADY_DP_PA = 0.2365148;
const PRESSURE_SHAPE = (() => {
  const g = new Float64Array(COLS);
  const sub = 20;
  const dx = CHANNEL.length / (COLS - 1) / sub;
  for (let i = COLS - 2; i >= 0; i--) {
    let acc = 0;
    for (let k = 0; k < sub; k++) acc += dx / halfHeight((CHANNEL.length * i) / (COLS - 1) + (k + 0.5) * dx) ** 3;
    g[i] = g[i + 1] + acc;
  }
  const total = g[0];
  return g.map((v) => v / total);
})();

// ---------------------------------------------------------------------------------------------------------------
// The synthetic flow

const FLOW_RATE_MM2_PER_S = 2.0845;
const RAMP_TIME_S = 0.2;
const INERTIA_S = 0.0555; // dp = dp_steady (r + c r'): a 7.7 % overshoot under the parabolic ramp, as the solver's

function ramp(kind, t) {
  const s = t / RAMP_TIME_S;
  if (kind === "none") return { r: 1, dr: 0 };
  if (kind === "tanh") {
    const beta = Math.atanh(0.99);
    const th = Math.tanh(beta * s);
    return { r: th, dr: ((1 - th * th) * beta) / RAMP_TIME_S };
  }
  if (s >= 1) return { r: 1, dr: 0 };
  return { r: s * (2 - s), dr: (2 - 2 * s) / RAMP_TIME_S };
}

function noCapsuleDp(kind, t) {
  const { r, dr } = ramp(kind, t);
  return STEADY_DP_PA * (r + INERTIA_S * dr);
}

/** Signed polygon area (mm^2) of interleaved (x, y). */
function polygonArea(xy) {
  let a = 0;
  const n = xy.length / 2;
  for (let k = 0; k < n; k++) {
    const m = (k + 1) % n;
    a += xy[2 * k] * xy[2 * m + 1] - xy[2 * m] * xy[2 * k + 1];
  }
  return a / 2;
}

function polygonPerimeter(xy) {
  let p = 0;
  const n = xy.length / 2;
  for (let k = 0; k < n; k++) {
    const m = (k + 1) % n;
    p += Math.hypot(xy[2 * m] - xy[2 * k], xy[2 * m + 1] - xy[2 * k + 1]);
  }
  return p;
}

function insidePolygon(x, y, xy) {
  let inside = false;
  const n = xy.length / 2;
  for (let k = 0, m = n - 1; k < n; m = k++) {
    const xk = xy[2 * k], yk = xy[2 * k + 1], xm = xy[2 * m], ym = xy[2 * m + 1];
    if (yk > y !== ym > y && x < ((xm - xk) * (y - yk)) / (ym - yk) + xk) inside = !inside;
  }
  return inside;
}

const CAPSULE_POINTS = 48;

/**
 * The capsule's outline: a circle of radius r that becomes an ellipse of (nearly) equal area where the throat is
 * narrow, never touching the walls; it loses a little area as it deforms, as a discretised membrane does.
 */
function capsuleOutline(xc, radius, modulus) {
  // Stiffer capsules keep more clearance from the walls (and so load the flow more).
  const clearance = Math.min(0.95, Math.max(0.75, 0.88 - 0.05 * Math.log10(modulus / 0.01)));
  let a = radius;
  let b = radius;
  for (let k = 0; k < 4; k++) {
    let hMin = Infinity;
    for (let q = -1; q <= 1; q += 0.125) hMin = Math.min(hMin, halfHeight(xc + q * a));
    b = Math.min(radius, clearance * hMin);
    a = (radius * radius) / b;
  }
  const deformation = (a - b) / (a + b);
  const shrink = Math.sqrt(1 - 0.012 * deformation);
  const xy = new Float64Array(2 * CAPSULE_POINTS);
  for (let k = 0; k < CAPSULE_POINTS; k++) {
    const th = (2 * Math.PI * k) / CAPSULE_POINTS;
    // A rear slightly flatter than the front, as a capsule being pushed into a throat.
    const rear = Math.cos(th) < 0 ? 1 - 0.04 * deformation * Math.cos(th) ** 2 : 1;
    xy[2 * k] = xc + shrink * a * Math.cos(th) * rear;
    xy[2 * k + 1] = shrink * b * Math.sin(th);
  }
  return { xy, a, b };
}

/** One run's synthetic state after `step` steps. */
class MockSimulation {
  constructor(params) {
    this.params = params;
    this.time = 0;
    this.step = 0;
    this.dt = 1e-4;
    this.xc = 0.45;
    this.radius = params.diameter_mm / 2;
    this.initialArea = polygonArea(capsuleOutline(this.xc, this.radius, params.modulus_n_per_m).xy);
    this.wallStart = Date.now();
    this.snapshot();
  }

  advance() {
    this.dt = Math.min(this.dt, this.params.end_time_s - this.time);
    const { r } = ramp(this.params.ramp, this.time + this.dt);
    const speed = 1.15 * (r * FLOW_RATE_MM2_PER_S) / (2 * halfHeight(this.xc));
    this.velocity = speed;
    this.xc = Math.min(this.xc + speed * this.dt, CHANNEL.length - this.radius * 1.5);
    this.time += this.dt;
    this.step += 1;
    this.lastDt = this.dt;
    this.dt = Math.min(0.002, this.dt * 1.6);
    this.snapshot();
  }

  snapshot() {
    const { modulus_n_per_m: modulus, ramp: rampKind } = this.params;
    const { r } = ramp(rampKind, this.time);
    const outline = capsuleOutline(this.xc, this.radius, modulus);
    this.outline = outline;
    const gap = 2 * halfHeight(this.xc);
    const stiffness = Math.min(2, Math.max(0.5, 1 + 0.25 * Math.log10(modulus / 0.01)));
    this.capsuleDp = STEADY_DP_PA * r * 0.15 * stiffness * ((2 * this.radius) / gap) ** 4;
    this.dp = noCapsuleDp(rampKind, this.time) + this.capsuleDp;
    this.jump = 0.05 + 0.4 * (outline.a / outline.b - 1) * Math.sqrt(modulus / 0.01);
    this.area = polygonArea(outline.xy);
  }

  /**
   * Nodal pressure (Pa) and velocity (mm/s), and each element's own linear pressure (its value at the centre node
   * and its gradient in Pa/mm, from the nodal fluid pressure without p_c, as the server sends it).
   */
  fields() {
    const { ramp: rampKind } = this.params;
    const { r, dr } = ramp(rampKind, this.time);
    const pressure = new Float32Array(COLS * ROWS);
    const velocity = new Float32Array(2 * COLS * ROWS);
    const xy = this.outline.xy;
    const a = this.outline.a;
    const fluid = new Float64Array(COLS * ROWS);
    for (let j = 0; j < ROWS; j++) {
      const s = -1 + (2 * j) / (ROWS - 1);
      for (let i = 0; i < COLS; i++) {
        const k = i + COLS * j;
        const x = MESH.nodes[2 * k];
        const y = MESH.nodes[2 * k + 1];
        const h = halfHeight(x);
        const upstream = 0.5 * (1 + Math.tanh((2 * (this.xc - x)) / a));
        let p = STEADY_DP_PA * PRESSURE_SHAPE[i] * (r + INERTIA_S * dr) + this.capsuleDp * upstream;
        fluid[k] = p;
        if (insidePolygon(x, y, xy)) p += this.jump;
        pressure[k] = p;
        let ux = 1.5 * ((r * FLOW_RATE_MM2_PER_S) / (2 * h)) * (1 - s * s);
        // The capsule moves as a near-rigid plug: velocities inside it are drawn towards its speed.
        const dxn = (x - this.xc) / a;
        const dyn = y / Math.max(this.outline.b, 1e-6);
        const w = Math.exp(-(dxn * dxn + dyn * dyn)) * (1 - s * s);
        ux = (1 - w) * ux + w * this.velocity;
        velocity[2 * k] = ux;
        velocity[2 * k + 1] = ux * s * halfHeightSlope(x);
      }
    }
    const elementPressure = new Float32Array(3 * MESH.elements.length);
    MESH.elements.forEach((el, e) => {
      const x = (n) => MESH.nodes[2 * el[n]];
      const y = (n) => MESH.nodes[2 * el[n] + 1];
      elementPressure[3 * e] = fluid[el[4]];
      elementPressure[3 * e + 1] = (fluid[el[5]] - fluid[el[3]]) / (x(5) - x(3));
      elementPressure[3 * e + 2] = (fluid[el[7]] - fluid[el[1]]) / (y(7) - y(1));
    });
    return { pressure, velocity, elementPressure };
  }

  /** Each membrane segment's tension (N/m), from the header's lowest at the rear to its highest at the front. */
  tensions() {
    const { tension_min_n_per_m: lo, tension_max_n_per_m: hi } = this.diagnostics();
    return Float32Array.from({ length: CAPSULE_POINTS }, (_, k) =>
      lo + (hi - lo) * (0.5 + 0.5 * Math.cos((2 * Math.PI * k) / CAPSULE_POINTS)));
  }

  diagnostics() {
    const o = this.outline;
    const outsideIndex = Math.min(COLS - 1, Math.round(((this.xc + 1.2 * o.a) / CHANNEL.length) * (COLS - 1)));
    const { r, dr } = ramp(this.params.ramp, this.time);
    const pOut = STEADY_DP_PA * PRESSURE_SHAPE[outsideIndex] * (r + INERTIA_S * dr);
    const tension = this.params.modulus_n_per_m * (o.a / this.radius - 1);
    return {
      points: CAPSULE_POINTS,
      area_mm2: this.area,
      area_change_pct: (100 * (this.area - this.initialArea)) / this.initialArea,
      perimeter_mm: polygonPerimeter(o.xy),
      centroid_mm: [this.xc, 0],
      velocity_mm_per_s: [this.velocity ?? 0, 0],
      taylor_deformation: (o.a - o.b) / (o.a + o.b),
      tension_max_n_per_m: tension * 1.3 + 1e-4,
      tension_min_n_per_m: tension * 0.6,
      pressure_inside_pa: pOut + this.capsuleDp + this.jump,
      pressure_outside_pa: pOut,
      pressure_jump_pa: this.jump,
    };
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Runs

const LOG_COLUMNS = [
  "time_s", "step", "dt_s", "inflow_velocity_mm_per_s", "pressure_drop_pa", "newton_iterations",
  "residual_n_per_m", "error_estimate", "rejected_steps", "wall_time_s",
  "capsule1_area_mm2", "capsule1_area_change_pct", "capsule1_perimeter_mm", "capsule1_centroid_x_mm",
  "capsule1_centroid_y_mm", "capsule1_velocity_x_mm_per_s", "capsule1_velocity_y_mm_per_s",
  "capsule1_taylor_deformation", "capsule1_tension_max_n_per_m", "capsule1_tension_min_n_per_m",
  "capsule1_pressure_inside_pa", "capsule1_pressure_outside_pa", "capsule1_points",
];

// GET /api/defaults as the real server answers it: the defaults are read from the repository's c4.json, the
// limits stand in for the server's (its end-time limit, the diameter of a circle at C4's centre that reaches the
// inlet, its mesh limit).
const C4 = JSON.parse(readFileSync(path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../../assets/scenes/c4.json"), "utf8"));
const positive = (defaultValue, max, maxExclusive, step = null) =>
  ({ type: "number", default: defaultValue, min: 0, min_exclusive: true, max, max_exclusive: maxExclusive, step });
const choice = (defaultValue, values) => ({ type: "choice", default: defaultValue, choices: values.map((v) => ({ value: v, label: v })) });
const DEFAULTS = {
  base: {
    scene: C4.name, height_mm: C4.channel.height_mm, throat_gap_mm: C4.channel.constriction_ratio * C4.channel.height_mm,
    length_mm: C4.channel.length_mm, throat_centre_mm: C4.channel.throat.centre_mm,
    throat_length_mm: C4.channel.throat.length_mm, capsule_centre_mm: C4.capsules[0].centre_mm,
    flow_rate_mm2_per_s: C4.inflow.flow_rate_mm2_per_s ?? null, density_kg_per_m3: C4.fluid.density_kg_per_m3,
    viscosity_pa_s: C4.fluid.viscosity_pa_s,
  },
  fields: [
    { name: "modulus_n_per_m", label: "membrane modulus E", unit: "N/m", ...positive(C4.capsules[0].membrane.modulus_n_per_m, null, false) },
    { name: "diameter_mm", label: "capsule diameter d", unit: "mm", ...positive(C4.capsules[0].shape.diameter_mm, 2 * C4.capsules[0].centre_mm[0], true) },
    { name: "ramp", label: "inflow ramp", unit: null, ...choice(C4.inflow.ramp.kind, ["parabolic", "tanh", "none"]) },
    { name: "preset", label: "resolution preset", unit: null, ...choice("standard", ["draft", "paper", "standard", "fine", "reference"]) },
    { name: "end_time_s", label: "end time", unit: "s", ...positive(C4.numerics.end_time_s, 60, false, C4.numerics.time_step.dt_s ?? null) },
    { name: "coupling", label: "membrane coupling", unit: null, ...choice(C4.numerics.coupling, ["explicit", "implicit"]) },
    { name: "name", label: "name", unit: null, type: "text", default: "", max_chars: 200 },
  ],
};
const SHORT_FORM_DEFAULTS = Object.fromEntries(
  DEFAULTS.fields.filter((f) => f.type !== "text").map((f) => [f.name, f.default]),
);

const NO_PICTURES = "the mock server draws no pictures";

const runs = new Map();
let runCounter = 0;
let speed = 1;

class Run {
  constructor(params, name) {
    runCounter += 1;
    this.id = `r-${String(runCounter).padStart(6, "0")}`;
    this.name = name || `E = ${params.modulus_n_per_m} N/m, d = ${params.diameter_mm} mm, ${params.ramp} ramp, ` +
      `${params.preset ?? params.resolution} mesh, ${params.end_time_s} s`;
    this.params = params;
    this.sceneName = name || ""; // as the server's scene.json: the name given, empty for an unnamed run
    this.status = "queued";
    this.reason = null;
    this.created = Date.now() / 1000;
    this.sim = new MockSimulation(params);
    this.rows = [];
    this.peak = { dp: null, time: null };
    this.clients = new Set();
    this.latestFrame = null;
    this.kept = []; // [{entry: {index, time_s, step, bytes}, bytes: Buffer}]
    this.seq = 0;
    this.timer = null;
  }

  info() {
    const queued = [...runs.values()].filter((r) => r.status === "queued").sort((a, b) => a.created - b.created);
    return {
      id: this.id, name: this.name, status: this.status,
      queue_position: this.status === "queued" ? queued.indexOf(this) + 1 : null,
      created_unix_s: this.created, time_s: this.sim.time, end_time_s: this.params.end_time_s,
      steps: this.sim.step, peak_pressure_drop_pa: this.peak.dp, peak_time_s: this.peak.time, reason: this.reason,
      modulus_n_per_m: this.params.modulus_n_per_m, diameter_mm: this.params.diameter_mm,
      ramp: this.params.ramp, resolution: this.params.resolution, preset: this.params.preset ?? null,
    };
  }

  scene() {
    return {
      version: 1, name: this.sceneName, description: "mock scene",
      channel: { height_mm: 1, length_mm: 4.5, constriction_ratio: 0.43, throat: { shape: "cosine", centre_mm: 1.5, length_mm: 1 } },
      inflow: { flow_rate_mm2_per_s: FLOW_RATE_MM2_PER_S, ramp: { kind: this.params.ramp, time_s: RAMP_TIME_S } },
      numerics: { mesh: { resolution: this.params.resolution ?? "paper", refinement: 1 }, end_time_s: this.params.end_time_s,
        coupling: this.params.coupling ?? "implicit" },
      capsules: [{ shape: { kind: "circle", diameter_mm: this.params.diameter_mm }, centre_mm: [0.45, 0],
        membrane: { law: "paper", modulus_n_per_m: this.params.modulus_n_per_m } }],
    };
  }

  start() {
    this.status = "running";
    this.publishFrame(); // the initial state; the log, like the solver's, starts with the first step
    this.broadcastStatus();
    this.timer = setInterval(() => this.tick(), 20);
  }

  tick() {
    if (this.status !== "running") return;
    for (let k = 0; k < speed; k++) {
      this.sim.advance();
      this.recordRow();
      if (this.sim.time >= this.params.end_time_s - 1e-12) break;
      // The last step's frame is kept by finish(), with the final status, as the server keeps it.
      if (this.wantsKeep(false)) this.keep(this.buildFrame());
    }
    this.publishFrame();
    if (this.sim.time >= this.params.end_time_s - 1e-12) this.finish("completed", "reached the end time");
  }

  recordRow() {
    const s = this.sim;
    const d = s.diagnostics();
    if (this.peak.dp === null || s.dp > this.peak.dp) this.peak = { dp: s.dp, time: s.time };
    const row = [
      s.time, s.step, s.lastDt, ramp(this.params.ramp, s.time).r * FLOW_RATE_MM2_PER_S, s.dp, 3, 1.2e-9, 4.0e-5, 0, (Date.now() - s.wallStart) / 1000,
      d.area_mm2, d.area_change_pct, d.perimeter_mm, d.centroid_mm[0], d.centroid_mm[1],
      d.velocity_mm_per_s[0], d.velocity_mm_per_s[1], d.taylor_deformation, d.tension_max_n_per_m,
      d.tension_min_n_per_m, d.pressure_inside_pa, d.pressure_outside_pa, d.points,
    ];
    this.rows.push(row.map((v) => (Number.isInteger(v) ? String(v) : v.toPrecision(10))).join(","));
  }

  finish(status, reason) {
    clearInterval(this.timer);
    this.timer = null;
    this.status = status;
    this.reason = reason;
    this.publishFrame(true);
    this.broadcastStatus();
    startQueued();
  }

  /** Whether the frame of the current state is to be kept: the first, one per interval, and the last. */
  wantsKeep(last) {
    const previous = this.kept[this.kept.length - 1]?.entry;
    if (!previous) return true;
    if (last) return this.sim.time >= previous.time_s;
    return this.sim.time >= previous.time_s + KEPT_INTERVAL_S * (1 - 1e-6);
  }

  keep(frame) {
    const bytes = this.kept.reduce((n, k) => n + 4 + k.bytes.length, 0);
    if (bytes + 4 + frame.length > KEPT_BUDGET_BYTES) return;
    const entry = { index: this.kept.length, time_s: this.sim.time, step: this.sim.step, bytes: frame.length };
    this.kept.push({ entry, bytes: frame });
  }

  /**
   * Publishes the current state's frame: the one just kept when it is of this step (so that a stream frame and
   * a kept frame of the same step are the same bytes, as the server's are), else a new one; `last` keeps it too.
   */
  publishFrame(last = false) {
    const kept = this.kept[this.kept.length - 1];
    let frame;
    if (!last && kept && kept.entry.step === this.sim.step && kept.entry.time_s === this.sim.time) frame = kept.bytes;
    else {
      frame = this.buildFrame();
      if (last ? this.wantsKeep(true) : this.kept.length === 0) this.keep(frame);
    }
    this.latestFrame = frame;
    for (const client of this.clients) client.offer(this.latestFrame);
  }

  /** The binary frame of the current state, as the stream sends it. */
  buildFrame() {
    const s = this.sim;
    const { pressure, velocity, elementPressure } = s.fields();
    const d = s.diagnostics();
    const capsule = Float32Array.from(s.outline.xy);
    const tension = s.tensions();
    const header = {
      type: "frame", seq: this.seq++, time_s: s.time, step: s.step, pressure_drop_pa: s.dp,
      inflow_velocity_mm_per_s: ramp(this.params.ramp, s.time).r * FLOW_RATE_MM2_PER_S,
      status: this.status, end_time_s: this.params.end_time_s, wall_time_s: (Date.now() - s.wallStart) / 1000,
      capsules: [d],
      arrays: [
        { name: "pressure_pa", len: pressure.length },
        { name: "velocity_mm_per_s", len: velocity.length },
        { name: "element_pressure_pa", len: elementPressure.length },
        { name: "capsule1_mm", len: capsule.length },
        { name: "capsule1_tension_n_per_m", len: tension.length },
      ],
    };
    return encodeFrame(header, [pressure, velocity, elementPressure, capsule, tension]);
  }

  /** GET /api/runs/{id}/frames. */
  frameList() {
    return {
      interval_s: KEPT_INTERVAL_S, bytes: this.kept.reduce((n, k) => n + 4 + k.bytes.length, 0),
      budget_bytes: KEPT_BUDGET_BYTES, frames: this.kept.map((k) => k.entry),
    };
  }

  broadcastStatus() {
    const text = JSON.stringify({ type: "status", run: this.id, ...this.info() });
    for (const client of this.clients) client.sendText(text);
  }

  logCsv() {
    return `${LOG_COLUMNS.join(",")}\n${this.rows.join("\n")}\n`;
  }

  summary() {
    const last = this.rows.length;
    return {
      status: this.status === "paused" || this.status === "queued" ? "running" : this.status,
      reason: this.reason, scene: this.scene(), steps: this.sim.step, rows: last,
      peak_pressure_drop_pa: this.peak.dp, peak_time_s: this.peak.time, final_pressure_drop_pa: this.sim.dp,
    };
  }
}

function activeCount() {
  return [...runs.values()].filter((r) => r.status === "running" || r.status === "paused").length;
}

function startQueued() {
  const queued = [...runs.values()].filter((r) => r.status === "queued").sort((a, b) => a.created - b.created);
  for (const run of queued) {
    if (activeCount() >= MAX_CONCURRENT_RUNS) break;
    run.start();
  }
  for (const run of queued) if (run.status === "queued") run.broadcastStatus();
}

function createRun(params, name) {
  const run = new Run(params, name);
  runs.set(run.id, run);
  startQueued();
  return run;
}

// ---------------------------------------------------------------------------------------------------------------
// Validation of the short form (the real server validates the whole scene; the paths are the short form's)

function validateShortForm(body) {
  const errors = [];
  const fields = new Map(DEFAULTS.fields.map((f) => [f.name, f]));
  for (const key of Object.keys(body)) {
    if (!fields.has(key)) errors.push({ path: key, value: JSON.stringify(body[key]), message: "unknown field" });
  }
  const params = { ...SHORT_FORM_DEFAULTS, ...body };
  for (const f of fields.values()) {
    const v = params[f.name];
    if (f.type === "number") {
      const below = f.min_exclusive ? v <= f.min : v < f.min;
      const above = f.max !== null && (f.max_exclusive ? v >= f.max : v > f.max);
      if (typeof v !== "number" || !Number.isFinite(v)) {
        errors.push({ path: f.name, value: JSON.stringify(v), message: "must be a number" });
      } else if (below || above) {
        const limits = `${f.min_exclusive ? ">" : ">="} ${f.min}${f.max === null ? "" : ` and ${f.max_exclusive ? "<" : "<="} ${f.max}`}`;
        errors.push({ path: f.name, value: String(v), message: `must be ${limits} ${f.unit}` });
      }
    } else if (f.type === "choice" && !f.choices.some((c) => c.value === v)) {
      errors.push({ path: f.name, value: JSON.stringify(v), message: `must be one of ${f.choices.map((c) => c.value).join(", ")}` });
    } else if (f.type === "text" && v !== undefined && (typeof v !== "string" || v.length > f.max_chars)) {
      errors.push({ path: f.name, value: JSON.stringify(v), message: `must be a string of at most ${f.max_chars} characters` });
    }
  }
  return { errors, params };
}

function paramsFromScene(scene) {
  const capsule = scene.capsules?.[0] ?? {};
  return {
    modulus_n_per_m: capsule.membrane?.modulus_n_per_m ?? SHORT_FORM_DEFAULTS.modulus_n_per_m,
    diameter_mm: capsule.shape?.diameter_mm ?? SHORT_FORM_DEFAULTS.diameter_mm,
    ramp: scene.inflow?.ramp?.kind ?? SHORT_FORM_DEFAULTS.ramp,
    resolution: scene.numerics?.mesh?.resolution ?? "paper",
    preset: SHORT_FORM_DEFAULTS.preset,
    end_time_s: scene.numerics?.end_time_s ?? SHORT_FORM_DEFAULTS.end_time_s,
    coupling: scene.numerics?.coupling ?? SHORT_FORM_DEFAULTS.coupling,
  };
}

// ---------------------------------------------------------------------------------------------------------------
// Binary frames and the websocket

function encodeFrame(header, arrays) {
  let json = JSON.stringify(header);
  while ((4 + Buffer.byteLength(json)) % 4 !== 0) json += " ";
  const jsonBytes = Buffer.from(json, "utf8");
  const total = 4 + jsonBytes.length + arrays.reduce((n, a) => n + 4 * a.length, 0);
  const buf = Buffer.alloc(total);
  buf.writeUInt32LE(jsonBytes.length, 0);
  jsonBytes.copy(buf, 4);
  let offset = 4 + jsonBytes.length;
  for (const a of arrays) {
    for (let k = 0; k < a.length; k++, offset += 4) buf.writeFloatLE(a[k], offset);
  }
  return buf;
}

function wsFrame(opcode, payload) {
  const n = payload.length;
  let head;
  if (n < 126) {
    head = Buffer.from([0x80 | opcode, n]);
  } else if (n < 65536) {
    head = Buffer.alloc(4);
    head[0] = 0x80 | opcode;
    head[1] = 126;
    head.writeUInt16BE(n, 2);
  } else {
    head = Buffer.alloc(10);
    head[0] = 0x80 | opcode;
    head[1] = 127;
    head.writeBigUInt64BE(BigInt(n), 2);
  }
  return Buffer.concat([head, payload]);
}

/** One websocket subscriber: text messages always go; frames are latest-value, at most 30 per second. */
class StreamClient {
  constructor(socket, run) {
    this.socket = socket;
    this.run = run;
    this.pending = null;
    this.lastSent = 0;
    this.timer = null;
    this.closed = false;
    this.input = Buffer.alloc(0);
    socket.on("data", (data) => this.receive(data));
    socket.on("close", () => this.close());
    socket.on("error", () => this.close());
    socket.on("drain", () => this.flush());
  }

  sendText(text) {
    if (!this.closed) this.socket.write(wsFrame(0x1, Buffer.from(text, "utf8")));
  }

  offer(frame) {
    this.pending = frame;
    this.flush();
  }

  flush() {
    if (this.closed || !this.pending || this.timer) return;
    const wait = this.lastSent + FRAME_MIN_INTERVAL_MS - Date.now();
    if (wait > 0) {
      this.timer = setTimeout(() => {
        this.timer = null;
        this.flush();
      }, wait);
      return;
    }
    if (this.socket.writableLength > 1 << 18) return; // slow reader: keep only the latest, send on drain
    this.socket.write(wsFrame(0x2, this.pending));
    this.pending = null;
    this.lastSent = Date.now();
  }

  receive(data) {
    this.input = Buffer.concat([this.input, data]);
    for (;;) {
      if (this.input.length < 2) return;
      const opcode = this.input[0] & 0x0f;
      let n = this.input[1] & 0x7f;
      let offset = 2;
      if (n === 126) {
        if (this.input.length < 4) return;
        n = this.input.readUInt16BE(2);
        offset = 4;
      } else if (n === 127) {
        if (this.input.length < 10) return;
        n = Number(this.input.readBigUInt64BE(2));
        offset = 10;
      }
      const masked = (this.input[1] & 0x80) !== 0;
      const maskOffset = offset;
      if (masked) offset += 4;
      if (this.input.length < offset + n) return;
      const payload = Buffer.from(this.input.subarray(offset, offset + n));
      if (masked) for (let k = 0; k < n; k++) payload[k] ^= this.input[maskOffset + (k % 4)];
      this.input = this.input.subarray(offset + n);
      if (opcode === 0x8) {
        this.socket.end(wsFrame(0x8, payload.subarray(0, 2)));
        this.close();
        return;
      }
      if (opcode === 0x9) this.socket.write(wsFrame(0xa, payload));
    }
  }

  close() {
    if (this.closed) return;
    this.closed = true;
    clearTimeout(this.timer);
    this.run.clients.delete(this);
  }
}

function meshMessage(run) {
  return JSON.stringify({
    type: "mesh", run: run.id, length_mm: CHANNEL.length, height_mm: CHANNEL.height,
    node_columns: COLS, node_rows: ROWS, nodes_mm: Array.from(MESH.nodes, (v) => +v.toFixed(9)),
    elements: MESH.elements, walls: MESH.walls,
  });
}

function upgrade(req, socket) {
  const refused = guard ? refusal(req) : null;
  if (refused) {
    socket.end(`HTTP/1.1 ${refused[0]} Forbidden\r\nContent-Length: 0\r\nConnection: close\r\n\r\n`);
    return;
  }
  const match = /^\/api\/runs\/([^/]+)\/stream$/.exec(new URL(req.url, "http://x").pathname);
  const run = match && runs.get(match[1]);
  const key = req.headers["sec-websocket-key"];
  if (!run || !key) {
    socket.end("HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
    return;
  }
  const accept = createHash("sha1").update(`${key}258EAFA5-E914-47DA-95CA-C5AB0DC85B11`).digest("base64");
  socket.write(
    `HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: ${accept}\r\n\r\n`,
  );
  socket.setNoDelay(true);
  const client = new StreamClient(socket, run);
  run.clients.add(client);
  client.sendText(meshMessage(run));
  if (run.latestFrame) client.offer(run.latestFrame);
  if (!["running"].includes(run.status)) client.sendText(JSON.stringify({ type: "status", run: run.id, ...run.info() }));
}

// ---------------------------------------------------------------------------------------------------------------
// A stored (uncompressed) zip of the run folder

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

function crc32(buf) {
  let c = 0xffffffff;
  for (const byte of buf) c = CRC_TABLE[(c ^ byte) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function zipStored(files) {
  const locals = [];
  const centrals = [];
  let offset = 0;
  for (const [name, text] of files) {
    const data = Buffer.from(text, "utf8");
    const nameBytes = Buffer.from(name, "utf8");
    const crc = crc32(data);
    const local = Buffer.alloc(30);
    local.writeUInt32LE(0x04034b50, 0);
    local.writeUInt16LE(20, 4);
    local.writeUInt32LE(crc, 14);
    local.writeUInt32LE(data.length, 18);
    local.writeUInt32LE(data.length, 22);
    local.writeUInt16LE(nameBytes.length, 26);
    const central = Buffer.alloc(46);
    central.writeUInt32LE(0x02014b50, 0);
    central.writeUInt16LE(20, 4);
    central.writeUInt16LE(20, 6);
    central.writeUInt32LE(crc, 16);
    central.writeUInt32LE(data.length, 20);
    central.writeUInt32LE(data.length, 24);
    central.writeUInt16LE(nameBytes.length, 28);
    central.writeUInt32LE(offset, 42);
    locals.push(local, nameBytes, data);
    centrals.push(central, nameBytes);
    offset += 30 + nameBytes.length + data.length;
  }
  const centralBytes = Buffer.concat(centrals);
  const end = Buffer.alloc(22);
  end.writeUInt32LE(0x06054b50, 0);
  end.writeUInt16LE(files.length, 8);
  end.writeUInt16LE(files.length, 10);
  end.writeUInt32LE(centralBytes.length, 12);
  end.writeUInt32LE(offset, 16);
  return Buffer.concat([...locals, centralBytes, end]);
}

// ---------------------------------------------------------------------------------------------------------------
// HTTP

const STATIC_FILES = {
  "/": ["index.html", "text/html; charset=utf-8"],
  "/app.js": ["app.js", "text/javascript; charset=utf-8"],
  "/view.js": ["view.js", "text/javascript; charset=utf-8"],
  "/chart.js": ["chart.js", "text/javascript; charset=utf-8"],
  "/scale.js": ["scale.js", "text/javascript; charset=utf-8"],
  "/preview.js": ["preview.js", "text/javascript; charset=utf-8"],
  "/style.css": ["style.css", "text/css; charset=utf-8"],
};

function sendJson(res, status, value) {
  const body = JSON.stringify(value);
  res.writeHead(status, { "content-type": "application/json", "content-length": Buffer.byteLength(body) });
  res.end(body);
}

function sendError(res, status, pathName, value, message) {
  sendJson(res, status, { errors: [{ path: pathName, value, message }] });
}

function readBody(req) {
  return new Promise((resolve, reject) => {
    const chunks = [];
    let size = 0;
    req.on("data", (chunk) => {
      size += chunk.length;
      if (size > MAX_BODY_BYTES) {
        reject(new Error("too large"));
        req.destroy();
      } else chunks.push(chunk);
    });
    req.on("end", () => resolve(Buffer.concat(chunks).toString("utf8")));
    req.on("error", reject);
  });
}

function lineColumn(text, position) {
  const before = text.slice(0, position);
  const lines = before.split("\n");
  return { line: lines.length, column: lines[lines.length - 1].length + 1 };
}

async function postRun(req, res) {
  let text;
  try {
    text = await readBody(req);
  } catch {
    sendError(res, 413, "", "", `the body is larger than the limit of ${MAX_BODY_BYTES} bytes`);
    return;
  }
  let body;
  try {
    body = JSON.parse(text);
  } catch (err) {
    const m = /position (\d+)/.exec(err.message);
    const { line, column } = lineColumn(text, m ? Number(m[1]) : text.length);
    sendJson(res, 400, { errors: [{ path: "", value: "", message: err.message, line, column }] });
    return;
  }
  if (body === null || typeof body !== "object" || Array.isArray(body)) {
    sendError(res, 422, "", text.slice(0, 40), "expected a scene or a short form (a JSON object)");
    return;
  }
  let params;
  let name = body.name;
  if ("version" in body) {
    params = paramsFromScene(body);
  } else {
    const checked = validateShortForm(body);
    if (checked.errors.length > 0) {
      sendJson(res, 422, { errors: checked.errors });
      return;
    }
    params = checked.params;
  }
  const run = createRun(params, name);
  sendJson(res, 201, run.info());
}

function referenceSeries(kind) {
  const time_s = [];
  const pressure_drop_pa = [];
  for (let k = 0; k <= 400; k++) {
    const t = k * 0.0025;
    time_s.push(t);
    pressure_drop_pa.push(noCapsuleDp(kind, t));
  }
  return { time_s, pressure_drop_pa };
}

/**
 * The request rules of server/src/guard.rs but the Host check: a state-changing request or a websocket upgrade
 * with a `Sec-Fetch-Site` other than same-origin/none, or an `Origin` other than http:// + its Host, is 403; a
 * body that is not application/json is 415. Returns [status, path, value, message], or null to go on.
 * `--no-guard` turns it off, to check that e2e.mjs's attacker page fails on a server that lets it in.
 */
function refusal(req) {
  const upgrade = /\bwebsocket\b/i.test(req.headers.upgrade ?? "");
  if (!["GET", "HEAD", "OPTIONS"].includes(req.method) || upgrade) {
    const site = req.headers["sec-fetch-site"];
    if (site !== undefined && !["same-origin", "none"].includes(site.toLowerCase())) {
      return [403, "Sec-Fetch-Site", site, "the browser says this request comes from another site"];
    }
    const origin = req.headers.origin;
    if (origin !== undefined && origin.toLowerCase() !== `http://${req.headers.host ?? ""}`.toLowerCase()) {
      return [403, "Origin", origin, "only this server's own page may change state or open the stream"];
    }
  }
  const length = req.headers["content-length"];
  const hasBody = length !== undefined ? Number(length) > 0 : req.headers["transfer-encoding"] !== undefined;
  const type = req.headers["content-type"] ?? "";
  if (hasBody && type.split(";")[0].trim().toLowerCase() !== "application/json") {
    return [415, "Content-Type", type, "a request with a body must have Content-Type: application/json"];
  }
  return null;
}

async function handle(req, res) {
  const url = new URL(req.url, "http://localhost");
  const p = url.pathname;
  const method = req.method;
  const refused = guard ? refusal(req) : null;
  if (refused) {
    sendError(res, ...refused);
    return;
  }
  if (method === "GET" && STATIC_FILES[p]) {
    const [file, type] = STATIC_FILES[p];
    try {
      const data = await readFile(path.join(webDir, file));
      res.writeHead(200, { "content-type": type, "cache-control": "no-cache" });
      res.end(data);
    } catch {
      sendError(res, 404, "path", p, "not found");
    }
    return;
  }
  if (method === "GET" && p === "/api/defaults") {
    sendJson(res, 200, DEFAULTS);
    return;
  }
  // The mock draws no pictures: the page then shows no thumbnails (the server's answer without an adapter).
  if (method === "GET" && p === "/api/pictures") {
    sendJson(res, 200, { available: false, adapter: NO_PICTURES });
    return;
  }
  if (method === "GET" && /^\/api\/runs\/[^/]+\/frame\.png$/.test(p)) {
    sendError(res, 503, "", "", NO_PICTURES);
    return;
  }
  if (method === "GET" && p === "/api/health") {
    sendJson(res, 200, { version: "mock", cores: 2, max_concurrent_runs: MAX_CONCURRENT_RUNS });
    return;
  }
  if (method === "GET" && p === "/api/reference/no-capsule") {
    const kind = url.searchParams.get("ramp") ?? "parabolic";
    if (!["parabolic", "tanh"].includes(kind)) {
      sendError(res, 422, "ramp", kind, "must be one of parabolic, tanh");
      return;
    }
    sendJson(res, 200, referenceSeries(kind));
    return;
  }
  if (p === "/api/runs") {
    if (method === "GET") {
      const list = [...runs.values()].sort((a, b) => b.created - a.created || b.id.localeCompare(a.id));
      sendJson(res, 200, { runs: list.map((r) => r.info()) });
    } else if (method === "POST") {
      await postRun(req, res);
    } else sendError(res, 405, "method", method, "not allowed");
    return;
  }
  const kept = /^\/api\/runs\/([^/]+)\/frames(?:\/([^/]*))?$/.exec(p);
  if (kept && method === "GET") {
    const run = runs.get(kept[1]);
    if (!run) return sendError(res, 404, "id", kept[1], "no run with this id");
    if (kept[2] === undefined) return sendJson(res, 200, run.frameList());
    if (!/^\d+$/.test(kept[2])) return sendError(res, 400, "index", kept[2], "a frame's index is a whole number from 0");
    const frame = run.kept[Number(kept[2])];
    const n = run.kept.length;
    if (!frame) return sendError(res, 404, "index", kept[2], `the run keeps ${n} frames, numbered 0 to ${Math.max(0, n - 1)}`);
    res.writeHead(200, { "content-type": "application/octet-stream", "content-length": frame.bytes.length, "cache-control": "no-store" });
    res.end(frame.bytes);
    return;
  }
  const m = /^\/api\/runs\/([^/]+)(?:\/([a-z.]+))?$/.exec(p);
  if (m) {
    const run = runs.get(m[1]);
    if (!run) {
      sendError(res, 404, "id", m[1], "no run with this id");
      return;
    }
    const action = m[2];
    if (!action && method === "GET") return sendJson(res, 200, run.info());
    if (!action && method === "DELETE") {
      if (run.timer) run.finish("stopped", "deleted");
      runs.delete(run.id);
      res.writeHead(204);
      res.end();
      return;
    }
    if (method === "POST" && action === "pause") {
      if (run.status !== "running") return sendError(res, 409, "status", run.status, "only a running run can be paused");
      run.status = "paused";
      run.broadcastStatus();
      return sendJson(res, 200, run.info());
    }
    if (method === "POST" && action === "resume") {
      if (run.status !== "paused") return sendError(res, 409, "status", run.status, "only a paused run can be resumed");
      run.status = "running";
      run.broadcastStatus();
      return sendJson(res, 200, run.info());
    }
    if (method === "POST" && action === "stop") {
      if (run.status === "queued") {
        run.status = "stopped";
        run.reason = "stopped before it started";
        run.broadcastStatus();
        startQueued();
        return sendJson(res, 200, run.info());
      }
      if (!["running", "paused"].includes(run.status)) {
        return sendError(res, 409, "status", run.status, "the run has already ended");
      }
      run.finish("stopped", "stopped by the user");
      return sendJson(res, 200, run.info());
    }
    if (method === "GET" && action === "log.csv") {
      res.writeHead(200, { "content-type": "text/csv; charset=utf-8",
        "content-disposition": `attachment; filename="${run.id}-log.csv"` });
      res.end(run.logCsv());
      return;
    }
    if (method === "GET" && action === "summary.json") return sendJson(res, 200, run.summary());
    if (method === "GET" && action === "scene.json") return sendJson(res, 200, run.scene());
    if (method === "GET" && action === "run.zip") {
      const zip = zipStored([
        [`${run.id}/scene.json`, JSON.stringify(run.scene(), null, 2)],
        [`${run.id}/log.csv`, run.logCsv()],
        [`${run.id}/summary.json`, JSON.stringify(run.summary(), null, 2)],
      ]);
      res.writeHead(200, { "content-type": "application/zip", "content-length": zip.length,
        "content-disposition": `attachment; filename="${run.id}.zip"` });
      res.end(zip);
      return;
    }
  }
  sendError(res, 404, "path", p, "not found");
}

// ---------------------------------------------------------------------------------------------------------------

function parseArgs(argv) {
  const opts = { port: 8090, host: "127.0.0.1", defaultRun: true, speed: 1, guard: true };
  for (let k = 0; k < argv.length; k++) {
    const a = argv[k];
    if (a === "serve") continue;
    else if (a === "--port") opts.port = Number(argv[++k]);
    else if (a === "--host") opts.host = argv[++k];
    else if (a === "--no-default-run") opts.defaultRun = false;
    else if (a === "--speed") opts.speed = Math.max(1, Math.round(Number(argv[++k])));
    else if (a === "--web-dir") opts.webDir = argv[++k]; // another page (e.g. a broken copy, to test the test)
    else if (a === "--no-guard") opts.guard = false; // let other origins in, to check that the e2e fails then
    else if (a === "--data-dir") k++; // accepted for the real binary's command line; the mock keeps runs in memory
    else {
      console.error(`mock-server: unknown argument ${a}`);
      process.exit(2);
    }
  }
  return opts;
}

const opts = parseArgs(process.argv.slice(2));
speed = opts.speed;
guard = opts.guard;
if (opts.webDir) webDir = path.resolve(opts.webDir);
const server = createServer((req, res) => {
  handle(req, res).catch((err) => {
    console.error(err);
    if (!res.headersSent) sendError(res, 500, "", "", String(err));
  });
});
server.on("upgrade", upgrade);
server.listen(opts.port, opts.host, () => {
  const { address, port } = server.address();
  console.log(`capflow serving on http://${address}:${port}/`);
  if (opts.defaultRun) createRun({ ...SHORT_FORM_DEFAULTS }, "c4");
});
for (const signal of ["SIGINT", "SIGTERM"]) process.on(signal, () => process.exit(0));
