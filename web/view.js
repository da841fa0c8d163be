// The channel drawn to scale on a Canvas2D: a field (pressure, speed or vorticity) as a colour map, the walls,
// velocity arrows, streamlines (traced on the same bilinear velocity the probe reads), the capsules as smooth
// closed curves (plain, or coloured by their segments' tension), the first capsule's centroid trail, mm axes, and a
// probe that reads the fields under the cursor.
//
// The mesh is structured: node (i, j) has index i + columns * j, each node column is a vertical line x = x_i
// (uniform, or packed towards the throat on a graded mesh) and, within a column, the nodes sit at y = s_j h(x).
// Every quad of the 9-node grid (an element's four sub-quads) is therefore bounded by two vertical lines, and a
// point is located by its column (a bisection over the x_i) and a short walk up the column.
// Inside a sub-quad, nodal fields are interpolated bilinearly; the vorticity is the derivative of that bilinear
// velocity (so it is continuous inside a sub-quad, not across its edges). The pressure, when the frame carries the
// elements' own linear pressures, is drawn from them and not from the nodal means: the element of a sub-quad is
// (column / 2, row / 2), and p_c is added inside each capsule's outline, so the Laplace jump sits on the membrane
// instead of being smeared over the elements it cuts. The colour map and the probe use the same function of
// (x, y) and the located sub-quad, so a pixel reads as the probe at its centre does.
// What sets the colour and arrow scales (robust per frame, fixed for the run, typed) is scale.js's.

import { niceTicks, formatTick } from "./chart.js";
import {
  Scales, boundingBox, colorIndex, drawableRange, formatScaleValue, frameStats, outsideCapsules, robustStats,
  symmetricStats,
} from "./scale.js";

// Viridis (matplotlib's perceptually uniform map), tabulated at 17 stops and interpolated to 256 entries.
const VIRIDIS_STOPS = [
  [0.267004, 0.004874, 0.329415], [0.282327, 0.094955, 0.417331], [0.278826, 0.17549, 0.483397],
  [0.258965, 0.251537, 0.524736], [0.229739, 0.322361, 0.545706], [0.19943, 0.387607, 0.554642],
  [0.172719, 0.448791, 0.557885], [0.149039, 0.508051, 0.55725], [0.127568, 0.566949, 0.550556],
  [0.120638, 0.625828, 0.533488], [0.157851, 0.683765, 0.501686], [0.24607, 0.73891, 0.452024],
  [0.369214, 0.788888, 0.382914], [0.515992, 0.831158, 0.294279], [0.678489, 0.863742, 0.189503],
  [0.845561, 0.887322, 0.099702], [0.993248, 0.906157, 0.143936],
];

// ColorBrewer's RdBu reversed: blue below 0, white at 0 (entry 127.5), red above; for the vorticity's sign.
const DIVERGING_STOPS = [
  [5, 48, 97], [33, 102, 172], [67, 147, 195], [146, 197, 222], [209, 229, 240], [247, 247, 247],
  [253, 219, 199], [244, 165, 130], [214, 96, 77], [178, 24, 43], [103, 0, 31],
].map((c) => c.map((v) => v / 255));

// Plasma (matplotlib), for the membrane's tension: unlike viridis, so a membrane reads against the field under it.
const TENSION_STOPS = [
  [13, 8, 135], [75, 3, 161], [125, 3, 168], [168, 34, 150], [203, 70, 121], [229, 107, 93], [248, 148, 65],
  [253, 195, 40], [240, 249, 33],
].map((c) => c.map((v) => v / 255));

/** 256 RGB entries (3 bytes each) interpolated linearly between evenly spaced stops (RGB in 0..1). */
function tabulate(stops) {
  const lut = new Uint8Array(256 * 3);
  const last = stops.length - 1;
  for (let k = 0; k < 256; k++) {
    const f = (k / 255) * last;
    const i = Math.min(last - 1, Math.floor(f));
    const w = f - i;
    for (let c = 0; c < 3; c++) lut[3 * k + c] = Math.round(255 * ((1 - w) * stops[i][c] + w * stops[i + 1][c]));
  }
  return lut;
}

/** Viridis: 256 RGB entries, 3 bytes each (the pressure's and the speed's map). */
export const COLORMAP = tabulate(VIRIDIS_STOPS);
/** The diverging map of the vorticity, 256 RGB entries: white in the middle. */
export const DIVERGING = tabulate(DIVERGING_STOPS);
/** The membrane tension's map, 256 RGB entries. */
export const TENSION_COLORMAP = tabulate(TENSION_STOPS);

/**
 * The fields the channel can show: the symbol and unit the colour bar, its label and the probe name them by, the
 * colour map, and how the robust range is taken (scale.js).
 */
export const FIELDS = {
  pressure: { symbol: "p", unit: "Pa", name: "pressure", colormap: COLORMAP, quantiles: "2–98 %" },
  speed: { symbol: "|u|", unit: "mm/s", name: "speed", colormap: COLORMAP, quantiles: "2–98 %" },
  vorticity: { symbol: "ω", unit: "1/s", name: "vorticity", colormap: DIVERGING, quantiles: "−/+ 98 % of |ω|" },
};

/** The streamlines' colour: white reads over every entry of the three colour maps, and no map has it. */
export const STREAMLINE_COLOR = "#ffffff";
/** Streamlines seeded across the inlet. */
const STREAMLINE_SEEDS = 12;
/** A streamline's step, as a fraction of the channel's length, and its budget of steps each way. */
const STREAMLINE_STEP = 1 / 1000;
const STREAMLINE_MAX_STEPS = 4000;

const MARGIN = { left: 56, right: 12, top: 10, bottom: 38 };
const WALL_MM = 0.08; // drawn thickness of the walls beyond the channel's extreme heights
const ARROW_SPACING_PX = 26;

/** The largest 1, 2 or 5 times a power of ten not above v. */
function niceFloor(v) {
  if (!(v > 0)) return 1;
  const mag = 10 ** Math.floor(Math.log10(v));
  const n = v / mag;
  return (n >= 5 ? 5 : n >= 2 ? 2 : 1) * mag;
}

/**
 * A horizontal colour bar of the 256-entry `lut` (r, g, b interleaved) sampled at `stops` + 1 stops, framed in the
 * current stroke style.
 */
function colourBar(ctx, lut, stops, x, y, w, h) {
  const grad = ctx.createLinearGradient(x, 0, x + w, 0);
  for (let k = 0; k <= stops; k++) {
    const c = 3 * Math.round((k / stops) * 255);
    grad.addColorStop(k / stops, `rgb(${lut[c]},${lut[c + 1]},${lut[c + 2]})`);
  }
  ctx.fillStyle = grad;
  ctx.fillRect(x, y, w, h);
  ctx.lineWidth = 1;
  ctx.strokeRect(x + 0.5, y + 0.5, w - 1, h - 1);
}

/** Adds a closed Catmull-Rom spline through the points (as cubic Beziers) to the current path. */
function closedCurve(ctx, pts) {
  const n = pts.length / 2;
  if (n < 3) return;
  const p = (k) => [pts[2 * ((k + n) % n)], pts[2 * ((k + n) % n) + 1]];
  ctx.moveTo(...p(0));
  for (let k = 0; k < n; k++) {
    const [x0, y0] = p(k - 1);
    const [x1, y1] = p(k);
    const [x2, y2] = p(k + 1);
    const [x3, y3] = p(k + 2);
    ctx.bezierCurveTo(x1 + (x2 - x0) / 6, y1 + (y2 - y0) / 6, x2 - (x3 - x1) / 6, y2 - (y3 - y1) / 6, x2, y2);
  }
  ctx.closePath();
}

/**
 * Adds piece k of closedCurve's spline (from point k to point k + 1) to the current path, moving to its start
 * first unless it continues the piece before.
 */
function curvePiece(ctx, pts, k, move = true) {
  const n = pts.length / 2;
  const p = (m) => [pts[2 * ((m + n) % n)], pts[2 * ((m + n) % n) + 1]];
  const [x0, y0] = p(k - 1);
  const [x1, y1] = p(k);
  const [x2, y2] = p(k + 1);
  const [x3, y3] = p(k + 2);
  if (move) ctx.moveTo(x1, y1);
  ctx.bezierCurveTo(x1 + (x2 - x0) / 6, y1 + (y2 - y0) / 6, x2 - (x3 - x1) / 6, y2 - (y3 - y1) / 6, x2, y2);
}

/**
 * The heights (mm) at which the vertical line at x crosses the edges of the closed polygon xy (interleaved).
 * A point (x, y) is inside by the even-odd rule when an odd number of them are above y (`insideColumn`). The
 * pixels of a column share them, and the probe computes them the same way, so both place the jump alike.
 */
function columnCrossings(x, xy) {
  const out = [];
  const n = xy.length / 2;
  for (let k = 0, m = n - 1; k < n; m = k++) {
    const xk = xy[2 * k];
    const xm = xy[2 * m];
    if (xk > x !== xm > x) out.push(xy[2 * k + 1] + ((xy[2 * m + 1] - xy[2 * k + 1]) * (x - xk)) / (xm - xk));
  }
  return out;
}

/** Whether y is below an odd number of a column's crossings: inside the polygon. */
function insideColumn(y, crossings) {
  let inside = false;
  for (const c of crossings) if (y < c) inside = !inside;
  return inside;
}

/**
 * One way of a streamline from (x, y): midpoint (RK2) steps of length `step` along the velocity's direction, times
 * `sign` (+1 downstream, -1 upstream). The direction, not the velocity, is integrated, so that the points are
 * evenly spaced whatever the speed. Returns the points after the start and why it stopped: "outside" (`velocity`
 * gave null: a wall, the inlet or the outlet), "slow" (|u| below `minSpeed`: a stagnation point) or "budget".
 */
function traceOneWay(velocity, x, y, sign, step, maxSteps, minSpeed) {
  const points = [];
  const direction = (px, py) => {
    const u = velocity(px, py);
    if (!u) return "outside";
    const speed = Math.hypot(u[0], u[1]);
    if (!(speed > minSpeed)) return "slow";
    return [(sign * u[0]) / speed, (sign * u[1]) / speed];
  };
  for (let k = 0; k < maxSteps; k++) {
    const d1 = direction(x, y);
    if (typeof d1 === "string") return { points, stop: d1 };
    const d2 = direction(x + 0.5 * step * d1[0], y + 0.5 * step * d1[1]);
    if (typeof d2 === "string") return { points, stop: d2 };
    const nx = x + step * d2[0];
    const ny = y + step * d2[1];
    // The end of a step must be in the fluid too: a step that would cross a wall stops the line before it.
    if (!velocity(nx, ny)) return { points, stop: "outside" };
    x = nx;
    y = ny;
    points.push([x, y]);
  }
  return { points, stop: "budget" };
}

/**
 * The streamline through `seed` ([x, y] mm) of a velocity field, traced both ways: `velocity(x, y)` gives [ux, uy]
 * or null outside the fluid; `step` is the spacing of the points (mm), `maxSteps` the budget each way, `minSpeed`
 * where it stops at a stagnation point. Returns `{points}` ([x, y] from the upstream end through the seed to the
 * downstream end) and `stops` [upstream, downstream], each "outside", "slow" or "budget" (traceOneWay).
 */
export function traceStreamline(velocity, seed, { step, maxSteps = STREAMLINE_MAX_STEPS, minSpeed = 0 }) {
  const [x, y] = seed;
  if (!velocity(x, y)) return { points: [], stops: ["outside", "outside"] };
  const up = traceOneWay(velocity, x, y, -1, step, maxSteps, minSpeed);
  const down = traceOneWay(velocity, x, y, 1, step, maxSteps, minSpeed);
  return { points: [...up.points.reverse(), [x, y], ...down.points], stops: [up.stop, down.stop] };
}

/** A scale's ends as the labels show them: a typed range as typed, a computed one to 4 significant digits. */
function rangeTexts(scale) {
  const f = scale.typed ? String : formatScaleValue;
  return scale.range.map(f);
}

export class ChannelView {
  /**
   * @param {HTMLCanvasElement} canvas the channel
   * @param {HTMLCanvasElement} legend the colour bar and the arrow scale
   * @param {HTMLElement} scaleLabel the words under the colour bar: the range used and what set it
   * @param {{canvas: HTMLCanvasElement, label: HTMLElement}} [tension] the membrane tension's colour bar and words
   */
  constructor(canvas, legend, scaleLabel, tension = null) {
    this.canvas = canvas;
    this.legend = legend;
    this.scaleLabel = scaleLabel;
    this.tensionLegend = tension;
    this.ctx = canvas.getContext("2d");
    this.mesh = null;
    this.frame = null;
    this.stats = null; // the current frame's robust statistics (scale.js) per field, both regions
    this.fieldData = null; // the current frame's element pressures (when usable) and capsules, see prepareFrame
    this.options = {
      arrows: true, points: false, range: "fluid", field: "pressure", membrane: "plain", trail: false, streamlines: false,
    };
    this.streamCache = null; // the streamlines of a frame on a mesh, traced once for both
    // One scale per field: a typed or run-wide range in Pa means nothing for a speed.
    this.scalesByField = Object.fromEntries(Object.entries(FIELDS).map(([k, f]) => [k, new Scales(f.quantiles)]));
    this.trail = []; // [time_s, x, y] of the first capsule's centroid, in time order (app.js fills it)
    this.probe = null; // {x, y} in mm
    this.placeholder = "waiting for the first frame…";
    this.pending = false;
    this.image = null;
    // Only a new width matters (the height follows from it); resizing on the next frame, not inside the
    // observer's callback, keeps the canvas's own height change from looping back into the observer.
    this.observedWidth = 0;
    new ResizeObserver(() => {
      const w = canvas.parentElement.clientWidth;
      if (w === this.observedWidth) return;
      this.observedWidth = w;
      requestAnimationFrame(() => this.resize());
    }).observe(canvas.parentElement);
  }

  /** Forgets the frame and the run's frames the "run" scale was widened over (a new run). */
  reset() {
    this.frame = null;
    this.stats = null;
    this.fieldData = null;
    this.placeholder = "waiting for the first frame…";
    for (const s of Object.values(this.scalesByField)) s.reset();
    this.requestDraw();
  }

  /** The shown field's scales (mode, typed range, run-wide range). */
  get scales() {
    return this.scalesByField[this.options.field] ?? this.scalesByField.pressure;
  }

  /** The shown field's symbol, unit, name and colour map (FIELDS). */
  get field() {
    return FIELDS[this.options.field] ?? FIELDS.pressure;
  }

  setMesh(mesh) {
    const cols = mesh.node_columns;
    const rows = mesh.node_rows;
    const nodes = Float64Array.from(mesh.nodes_mm);
    let yMin = Infinity;
    let yMax = -Infinity;
    for (let k = 1; k < nodes.length; k += 2) {
      yMin = Math.min(yMin, nodes[k]);
      yMax = Math.max(yMax, nodes[k]);
    }
    // Each sub-quad's element, by the element's centre node (local node 4, at odd column and row): sub-quad
    // (i0, j0) is in element column i0 >> 1, row j0 >> 1.
    const elementColumns = (cols - 1) >> 1;
    const elements = mesh.elements ?? [];
    const elementAt = new Int32Array(elementColumns * ((rows - 1) >> 1)).fill(-1);
    const centres = new Float64Array(2 * elements.length);
    elements.forEach((el, e) => {
      const c = el[4];
      elementAt[((c % cols) >> 1) + elementColumns * (Math.floor(c / cols) >> 1)] = e;
      centres[2 * e] = nodes[2 * c];
      centres[2 * e + 1] = nodes[2 * c + 1];
    });
    this.mesh = {
      cols, rows, nodes, length: mesh.length_mm, height: mesh.height_mm, xMin: nodes[0],
      xMax: nodes[2 * (cols - 1)], yMin, yMax, walls: mesh.walls, elementColumns, elementAt, centres,
      elementCount: elements.length, elementsComplete: elements.length > 0 && !elementAt.includes(-1), elements,
    };
    if (this.frame) {
      this.prepareFrame();
      this.stats = this.fieldStats();
    }
    this.resize();
  }

  /** @param {{header: object, arrays: Object<string, Float32Array>}} frame */
  setFrame(frame) {
    this.frame = frame;
    this.prepareFrame();
    this.stats = this.fieldStats();
    for (const [k, s] of Object.entries(this.scalesByField)) s.add(this.stats?.[k] ?? null);
    this.requestDraw();
  }

  /** A frame's statistics per field, as `fieldStats` gives the shown frame's, without showing it. */
  statsOfFrame(frame) {
    const shown = this.frame;
    this.frame = frame;
    try {
      return this.fieldStats();
    } finally {
      this.frame = shown;
    }
  }

  /**
   * The statistics of all the run's kept frames (one entry per frame, from `statsOfFrame`), so that "fixed for
   * the run" spans them; null forgets them. `progress` [read, total] says how far the reading has got meanwhile.
   */
  setRunPass(list, progress = null) {
    for (const [k, s] of Object.entries(this.scalesByField)) {
      if (list) s.setPass(list.map((stats) => stats?.[k] ?? null));
      else {
        s.setPass(null);
        s.setPassProgress(progress);
      }
    }
    this.requestDraw();
  }

  /**
   * What the pixels and the probe need of the frame: its capsules (outline, bounding box, p_c, tensions), the
   * elements' pressures when they can be used (one triple per element of the mesh and p_c of every capsule
   * known; otherwise the nodal means are drawn, as for a frame of an older run) and the frame's tension range.
   */
  prepareFrame() {
    const { header, arrays } = this.frame;
    const capsules = this.capsules().map((xy, k) => ({
      xy, box: boundingBox(xy), pc: header.capsules?.[k]?.pressure_jump_pa ?? null,
      tension: arrays[`capsule${k + 1}_tension_n_per_m`] ?? null,
    }));
    const ep = arrays.element_pressure_pa;
    const usable = Boolean(ep) && Boolean(this.mesh?.elementsComplete) && ep.length === 3 * this.mesh.elementCount &&
      capsules.every((c) => Number.isFinite(c.pc));
    let tMin = Infinity;
    let tMax = -Infinity;
    for (const c of capsules) {
      if (!c.tension) continue;
      for (const v of c.tension) {
        if (!Number.isFinite(v)) continue;
        tMin = Math.min(tMin, v);
        tMax = Math.max(tMax, v);
      }
    }
    this.fieldData = { elementPressure: usable ? ep : null, capsules, tension: tMin <= tMax ? [tMin, tMax] : null };
  }

  /**
   * The frame's robust statistics per field, both regions, or null without a field. The speed and vorticity
   * carry the pressure's arrow speed, so that the arrows keep one scale whatever field is shown.
   */
  fieldStats() {
    if (!this.mesh || !this.frame) return null;
    const { nodes } = this.mesh;
    const { arrays } = this.frame;
    const outlines = this.capsules();
    const pressure = frameStats(nodes, arrays, outlines);
    if (!pressure) return null;
    const out = { pressure, speed: null, vorticity: null };
    const u = arrays.velocity_mm_per_s;
    if (!u || u.length !== nodes.length) return out;
    const speeds = new Float64Array(u.length / 2);
    for (let k = 0; k < speeds.length; k++) speeds[k] = Math.hypot(u[2 * k], u[2 * k + 1]);
    const outside = outsideCapsules(nodes, outlines);
    out.speed = { fluid: robustStats(speeds, u, outside), all: robustStats(speeds, u, null) };
    // The vorticity at each sub-quad's centre, where its bilinear derivative is the sub-quad's mean one.
    const m = this.mesh;
    const centres = new Float64Array(2 * (m.cols - 1) * (m.rows - 1));
    const values = new Float64Array((m.cols - 1) * (m.rows - 1));
    const loc = { i0: 0, j0: 0, t: 0.5, w: 0.5 };
    let n = 0;
    for (let j0 = 0; j0 < m.rows - 1; j0++) {
      for (let i0 = 0; i0 < m.cols - 1; i0++) {
        loc.i0 = i0;
        loc.j0 = j0;
        centres[2 * n] = this.interpolate(nodes, loc, 2, 0);
        centres[2 * n + 1] = this.interpolate(nodes, loc, 2, 1);
        values[n++] = this.vorticityAt(loc);
      }
    }
    const keep = outsideCapsules(centres, outlines);
    const withArrows = (s, region) => ({ ...s, speed: pressure[region].speed });
    out.vorticity = {
      fluid: withArrows(symmetricStats(values, keep), "fluid"), all: withArrows(symmetricStats(values, null), "all"),
    };
    return out;
  }

  /** The shown field's statistics of the current frame (both regions), or null. */
  currentStats() {
    return this.stats?.[this.options.field] ?? null;
  }

  /** The text shown in the channel while there is no frame. */
  setPlaceholder(text) {
    this.placeholder = text;
    this.requestDraw();
  }

  setOption(name, value) {
    this.options[name] = value;
    this.requestDraw();
  }

  /** "frame", "run" or "typed" (scale.js), for every field; a typed range is the shown field's. */
  setScaleMode(mode) {
    for (const s of Object.values(this.scalesByField)) s.mode = mode;
    this.requestDraw();
  }

  /** The first capsule's centroid so far, [time_s, x, y] in time order; drawn up to the shown frame's time. */
  setTrail(points) {
    this.trail = points;
    this.requestDraw();
  }

  setTypedRange(range) {
    this.scales.typed = range ? [range[0], range[1]] : null;
    this.requestDraw();
  }

  /** The colour and arrow scales the current frame is drawn with (`Scales.resolve`), and the field's name. */
  currentScale() {
    const f = this.field;
    return {
      ...this.scales.resolve(this.currentStats(), this.options.range), field: this.options.field, symbol: f.symbol,
      unit: f.unit,
    };
  }

  /** The membrane tension's range over the current frame's segments, [min, max] N/m, or null. */
  tensionRange() {
    return this.fieldData?.tension ?? null;
  }

  /** The capsules' outlines of the current frame, as interleaved mm coordinates. */
  capsules() {
    if (!this.frame) return [];
    const out = [];
    for (let i = 1; this.frame.arrays[`capsule${i}_mm`]; i++) out.push(this.frame.arrays[`capsule${i}_mm`]);
    return out;
  }

  resize() {
    const cssW = this.canvas.parentElement.clientWidth;
    if (cssW === 0) return;
    const m = this.mesh ?? { xMin: 0, xMax: 4.5, yMin: -0.5, yMax: 0.5 };
    this.scale = (cssW - MARGIN.left - MARGIN.right) / (m.xMax - m.xMin); // CSS px per mm, both ways
    const cssH = Math.round(MARGIN.top + MARGIN.bottom + (m.yMax - m.yMin + 2 * WALL_MM) * this.scale);
    this.canvas.style.height = `${cssH}px`;
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.round(cssW * dpr);
    this.canvas.height = Math.round(cssH * dpr);
    this.dpr = dpr;
    this.cssW = cssW;
    this.cssH = cssH;
    this.image = null;
    this.requestDraw();
  }

  /** CSS px of a point in mm. */
  toPx(x, y) {
    const m = this.mesh;
    return [MARGIN.left + (x - m.xMin) * this.scale, MARGIN.top + (m.yMax + WALL_MM - y) * this.scale];
  }

  /** mm of a point in CSS px. */
  toMm(px, py) {
    const m = this.mesh;
    return [m.xMin + (px - MARGIN.left) / this.scale, m.yMax + WALL_MM - (py - MARGIN.top) / this.scale];
  }

  /**
   * Locates (x, y) mm in the node grid: the column pair i0, i0 + 1 with weight t, the row pair j0, j0 + 1 with
   * weight w, or null outside the channel.
   */
  locate(x, y) {
    const m = this.mesh;
    if (!m || x < m.xMin || x > m.xMax) return null;
    // The last column line at or left of x, by bisection over the lower wall's nodes.
    let lo = 0;
    let hi = m.cols - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (m.nodes[2 * mid] <= x) lo = mid;
      else hi = mid;
    }
    const i0 = lo;
    const xa = m.nodes[2 * i0];
    const xb = m.nodes[2 * (i0 + 1)];
    const t = xb > xa ? (x - xa) / (xb - xa) : 0;
    const yAt = (j) => (1 - t) * m.nodes[2 * (i0 + m.cols * j) + 1] + t * m.nodes[2 * (i0 + 1 + m.cols * j) + 1];
    if (y < yAt(0) || y > yAt(m.rows - 1)) return null;
    let j0 = 0;
    while (j0 < m.rows - 2 && y > yAt(j0 + 1)) j0 += 1;
    const ya = yAt(j0);
    const yb = yAt(j0 + 1);
    return { i0, j0, t, w: yb > ya ? (y - ya) / (yb - ya) : 0 };
  }

  /** Bilinear interpolation of a nodal field with `stride` components (component `c`) at a located point. */
  interpolate(field, loc, stride = 1, c = 0) {
    const { cols } = this.mesh;
    const v = (i, j) => field[stride * (i + cols * j) + c];
    const { i0, j0, t, w } = loc;
    const lower = (1 - t) * v(i0, j0) + t * v(i0 + 1, j0);
    const upper = (1 - t) * v(i0, j0 + 1) + t * v(i0 + 1, j0 + 1);
    return (1 - w) * lower + w * upper;
  }

  /**
   * Each capsule's crossings of the vertical line at x (`columnCrossings`), null for a capsule whose bounding
   * box the line misses.
   */
  capsuleCrossings(x) {
    return (this.fieldData?.capsules ?? []).map((c) => (x >= c.box[0] && x <= c.box[2] ? columnCrossings(x, c.xy) : null));
  }

  /**
   * The pressure (Pa) at (x, y) mm in a located sub-quad: the element's own linear pressure plus p_c inside a
   * capsule's outline when the frame has them, else the nodal means interpolated; NaN without a pressure.
   * `crossings` are `capsuleCrossings(x)` (computed here when not given).
   */
  pressureAt(x, y, loc, crossings = null) {
    const ep = this.fieldData?.elementPressure;
    if (ep) {
      const m = this.mesh;
      const e = m.elementAt[(loc.i0 >> 1) + m.elementColumns * (loc.j0 >> 1)];
      let p = ep[3 * e] + ep[3 * e + 1] * (x - m.centres[2 * e]) + ep[3 * e + 2] * (y - m.centres[2 * e + 1]);
      const cs = crossings ?? this.capsuleCrossings(x);
      this.fieldData.capsules.forEach((c, k) => {
        if (cs[k] && y >= c.box[1] && y <= c.box[3] && insideColumn(y, cs[k])) p += c.pc;
      });
      return p;
    }
    const p = this.frame.arrays.pressure_pa;
    return p ? this.interpolate(p, loc) : NaN;
  }

  /**
   * The vorticity dv/dx - du/dy (1/s) of the bilinear velocity of a located sub-quad. The sub-quad maps (t, w)
   * to x = xa + t (xb - xa) and y = (1 - w) y_lower(t) + w y_upper(t), so d/dy = (1 / y_w) d/dw and
   * d/dx = (d/dt - y_t d/dy) / x_t.
   */
  vorticityAt(loc) {
    const u = this.frame?.arrays.velocity_mm_per_s;
    if (!u) return NaN;
    const { cols, nodes } = this.mesh;
    const { i0, j0, t, w } = loc;
    const a = i0 + cols * j0; // corners a, a + 1, a + cols, a + cols + 1
    const b = a + cols;
    const dT = (f, s, c) => (1 - w) * (f[s * (a + 1) + c] - f[s * a + c]) + w * (f[s * (b + 1) + c] - f[s * b + c]);
    const dW = (f, s, c) => (1 - t) * (f[s * b + c] - f[s * a + c]) + t * (f[s * (b + 1) + c] - f[s * (a + 1) + c]);
    const xt = dT(nodes, 2, 0);
    const yt = dT(nodes, 2, 1);
    const yw = dW(nodes, 2, 1);
    if (!(xt > 0) || !(yw > 0)) return NaN;
    const ddy = (c) => dW(u, 2, c) / yw;
    const ddx = (c) => (dT(u, 2, c) - yt * ddy(c)) / xt;
    return ddx(1) - ddy(0);
  }

  /** The frame's velocity [ux, uy] (mm/s) at (x, y) mm, bilinear in its sub-quad, or null outside the channel. */
  velocityAt(x, y) {
    const u = this.frame?.arrays.velocity_mm_per_s;
    const loc = u ? this.locate(x, y) : null;
    return loc ? [this.interpolate(u, loc, 2, 0), this.interpolate(u, loc, 2, 1)] : null;
  }

  /**
   * The shown frame's streamlines: one through each of STREAMLINE_SEEDS points spread evenly across the inlet,
   * traced both ways on `velocityAt` (traceStreamline); each `{seed, points, stops}`, and the step they were
   * traced with. Traced once per frame: a frame's lines are the same at every redraw.
   */
  streamlines() {
    const m = this.mesh;
    const u = this.frame?.arrays.velocity_mm_per_s;
    if (!m || !u || u.length !== m.nodes.length) return { step: null, lines: [] };
    const c = this.streamCache;
    if (c?.frame === this.frame && c.mesh === m) return c.result;
    let fastest = 0;
    for (let k = 0; k < u.length; k += 2) fastest = Math.max(fastest, Math.hypot(u[k], u[k + 1]));
    const step = STREAMLINE_STEP * (m.xMax - m.xMin);
    const lines = [];
    // Before the flow starts no direction is defined: no lines.
    if (fastest > 0) {
      const bottom = m.nodes[1];
      const top = m.nodes[2 * m.cols * (m.rows - 1) + 1];
      const velocity = (x, y) => this.velocityAt(x, y);
      for (let k = 0; k < STREAMLINE_SEEDS; k++) {
        const seed = [m.xMin, bottom + ((k + 0.5) / STREAMLINE_SEEDS) * (top - bottom)];
        lines.push({ seed, ...traceStreamline(velocity, seed, { step, minSpeed: 1e-6 * fastest }) });
      }
    }
    const result = { step, lines };
    this.streamCache = { frame: this.frame, mesh: m, result };
    return result;
  }

  /**
   * The value of a field (FIELDS' key) at (x, y) mm in a located sub-quad: what its pixel is coloured by;
   * `crossings` as for pressureAt.
   */
  valueAt(field, x, y, loc, crossings = null) {
    if (field === "pressure") return this.pressureAt(x, y, loc, crossings);
    if (field === "vorticity") return this.vorticityAt(loc);
    const u = this.frame.arrays.velocity_mm_per_s;
    return u ? Math.hypot(this.interpolate(u, loc, 2, 0), this.interpolate(u, loc, 2, 1)) : NaN;
  }

  /**
   * p (Pa), u (mm/s), |u| and the vorticity (1/s) at (x, y) mm, with `field` the one shown and `value` its
   * value, or null outside the channel or before the first frame.
   */
  sample(x, y) {
    const loc = this.locate(x, y);
    if (!loc || !this.frame) return null;
    const u = this.frame.arrays.velocity_mm_per_s;
    const ux = u ? this.interpolate(u, loc, 2, 0) : NaN;
    const uy = u ? this.interpolate(u, loc, 2, 1) : NaN;
    const p = this.pressureAt(x, y, loc);
    const vorticity = this.vorticityAt(loc);
    const field = this.options.field;
    const speed = Math.hypot(ux, uy);
    const value = field === "pressure" ? p : field === "vorticity" ? vorticity : speed;
    return { p, ux, uy, speed, vorticity, field, value };
  }

  /** The probe's point (mm), where it is drawn (CSS px of the canvas) and what it reads, or null. */
  probeReading() {
    if (!this.probe || !this.mesh) return null;
    const [px, py] = this.toPx(this.probe.x, this.probe.y);
    return { x: this.probe.x, y: this.probe.y, px, py, sample: this.sample(this.probe.x, this.probe.y) };
  }

  setProbe(point) {
    this.probe = point;
    this.requestDraw();
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  draw() {
    const { ctx, mesh } = this;
    if (!this.cssW) return;
    this.drawnScale = this.currentScale();
    const style = getComputedStyle(this.canvas);
    this.colors = {
      ink: style.getPropertyValue("--ink").trim() || "#222",
      wall: style.getPropertyValue("--wall").trim() || "#8d939a",
      bg: style.getPropertyValue("--panel").trim() || "#fff",
      font: `12px ${style.fontFamily}`,
    };
    // Every draw starts from the context's default state (line caps and joins, alignments): left over from the
    // draw before, they would make a frame's picture depend on what was drawn before it, so that the same frame
    // looked different watched live and re-opened (a resize resets the state).
    ctx.save();
    try {
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
      ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      if (!mesh) {
        ctx.fillStyle = this.colors.ink;
        ctx.font = this.colors.font;
        ctx.fillText("waiting for the mesh…", MARGIN.left, MARGIN.top + 20);
      } else {
        if (this.frame && this.drawnScale.range) this.drawField();
        this.drawWalls();
        if (this.options.streamlines && this.frame) this.drawStreamlines();
        if (this.options.arrows && this.frame?.arrays.velocity_mm_per_s) this.drawArrows();
        if (this.options.trail && this.frame) this.drawTrail();
        this.drawCapsules();
        this.drawAxes();
        this.drawProbe();
      }
    } finally {
      ctx.restore();
    }
    this.drawLegend();
    this.drawTensionLegend();
  }

  /**
   * Rasterises the shown field into an ImageData of the channel's bounding box, one device pixel at a time, each
   * coloured by `valueAt` at its centre.
   */
  drawField() {
    const m = this.mesh;
    const field = this.options.field;
    const lut = this.field.colormap;
    const dpr = this.dpr;
    const [x0, y0] = this.toPx(m.xMin, m.yMax);
    const [x1, y1] = this.toPx(m.xMax, m.yMin);
    const left = Math.floor(x0 * dpr);
    const top = Math.floor(y0 * dpr);
    const width = Math.max(1, Math.ceil(x1 * dpr) - left);
    const height = Math.max(1, Math.ceil(y1 * dpr) - top);
    if (!this.image || this.image.width !== width || this.image.height !== height) {
      this.image = new ImageData(width, height);
    }
    const data = this.image.data;
    data.fill(0);
    const [lo, hi] = this.drawnScale.range;
    const scale = this.scale * dpr;
    const ys = new Float64Array(m.rows);
    const loc = { i0: 0, j0: 0, t: 0, w: 0 };
    // Pixels go left to right, so the column pair only ever moves right (node columns may be unevenly spaced).
    let i0 = 0;
    for (let px = 0; px < width; px++) {
      const x = m.xMin + (left + px + 0.5 - MARGIN.left * dpr) / scale;
      while (i0 < m.cols - 2 && x > m.nodes[2 * (i0 + 1)]) i0 += 1;
      const xa = m.nodes[2 * i0];
      const xb = m.nodes[2 * (i0 + 1)];
      const t = Math.min(1, Math.max(0, (x - xa) / (xb - xa)));
      for (let j = 0; j < m.rows; j++) {
        const a = i0 + m.cols * j;
        ys[j] = (1 - t) * m.nodes[2 * a + 1] + t * m.nodes[2 * a + 3];
      }
      loc.i0 = i0;
      loc.t = t;
      const crossings = field === "pressure" ? this.capsuleCrossings(x) : null;
      let j = m.rows - 2;
      for (let py = 0; py < height; py++) {
        const y = m.yMax + WALL_MM - (top + py + 0.5 - MARGIN.top * dpr) / scale;
        if (y > ys[m.rows - 1]) continue;
        if (y < ys[0]) break;
        while (j > 0 && y < ys[j]) j -= 1;
        loc.j0 = j;
        loc.w = (y - ys[j]) / (ys[j + 1] - ys[j] || 1);
        const v = this.valueAt(field, x, y, loc, crossings);
        if (!Number.isFinite(v)) continue;
        const c = 3 * colorIndex(v, lo, hi);
        const o = 4 * (px + width * py);
        data[o] = lut[c];
        data[o + 1] = lut[c + 1];
        data[o + 2] = lut[c + 2];
        data[o + 3] = 255;
      }
    }
    this.ctx.setTransform(1, 0, 0, 1, 0, 0);
    this.ctx.putImageData(this.image, left, top);
    this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }

  /** The frame's streamlines as thin lines over the field. */
  drawStreamlines() {
    const { ctx } = this;
    ctx.strokeStyle = STREAMLINE_COLOR;
    ctx.lineWidth = 1.2;
    ctx.lineJoin = "round";
    ctx.beginPath();
    for (const { points } of this.streamlines().lines) {
      points.forEach(([x, y], k) => (k === 0 ? ctx.moveTo(...this.toPx(x, y)) : ctx.lineTo(...this.toPx(x, y))));
    }
    ctx.stroke();
  }

  /** The first capsule's centroid path up to the shown frame's time, ending in a dot at its latest point. */
  drawTrail() {
    const { ctx } = this;
    const until = this.frame.header.time_s + 1e-9 * Math.max(1, Math.abs(this.frame.header.time_s));
    const pts = [];
    for (const [t, x, y] of this.trail) {
      if (t > until) break;
      pts.push(this.toPx(x, y));
    }
    if (pts.length === 0) return;
    ctx.lineJoin = "round";
    ctx.lineCap = "round";
    for (const [color, width] of [["rgba(255,255,255,0.85)", 3.5], ["#e65100", 1.6]]) {
      ctx.strokeStyle = color;
      ctx.lineWidth = width;
      ctx.beginPath();
      pts.forEach(([x, y], k) => (k === 0 ? ctx.moveTo(x, y) : ctx.lineTo(x, y)));
      if (pts.length === 1) ctx.lineTo(pts[0][0] + 0.01, pts[0][1]);
      ctx.stroke();
    }
    const [ex, ey] = pts[pts.length - 1];
    ctx.beginPath();
    ctx.arc(ex, ey, 2.5, 0, 2 * Math.PI);
    ctx.fillStyle = "#e65100";
    ctx.fill();
  }

  drawWalls() {
    const { ctx, mesh: m } = this;
    const { top, bottom } = m.walls;
    const edge = (pts, yFar) => {
      ctx.beginPath();
      ctx.moveTo(...this.toPx(pts[0][0], yFar));
      for (const [x, y] of pts) ctx.lineTo(...this.toPx(x, y));
      ctx.lineTo(...this.toPx(pts[pts.length - 1][0], yFar));
      ctx.closePath();
      ctx.fillStyle = this.colors.wall;
      ctx.fill();
      ctx.beginPath();
      pts.forEach(([x, y], k) => (k === 0 ? ctx.moveTo(...this.toPx(x, y)) : ctx.lineTo(...this.toPx(x, y))));
      ctx.strokeStyle = this.colors.ink;
      ctx.lineWidth = 1.5;
      ctx.stroke();
    };
    edge(top, m.yMax + WALL_MM);
    edge(bottom, m.yMin - WALL_MM);
    if (!this.frame) {
      ctx.fillStyle = this.colors.ink;
      ctx.font = this.colors.font;
      ctx.textAlign = "center";
      ctx.fillText(this.placeholder, ...this.toPx((m.xMin + m.xMax) / 2, 0));
      ctx.textAlign = "start";
    }
  }

  /** Arrows on a subsampled set of nodes, length proportional to |u| (the reference arrow is in the legend). */
  drawArrows() {
    const { ctx, mesh: m } = this;
    const u = this.frame.arrays.velocity_mm_per_s;
    const dxPx = ((m.xMax - m.xMin) / (m.cols - 1)) * this.scale;
    const dyPx = ((m.yMax - m.yMin) / (m.rows - 1)) * this.scale;
    const si = Math.max(1, Math.round(ARROW_SPACING_PX / dxPx));
    const sj = Math.max(1, Math.round(ARROW_SPACING_PX / dyPx));
    const pxPerMmPerS = this.arrowScale();
    if (!pxPerMmPerS) return;
    const jStart = Math.floor(((m.rows - 1) % sj) / 2) || sj;
    ctx.lineCap = "round";
    for (const [color, width] of [["rgba(255,255,255,0.5)", 2.4], ["#111", 1.1]]) {
      ctx.strokeStyle = color;
      ctx.lineWidth = width;
      ctx.beginPath();
      for (let j = jStart; j < m.rows - 1; j += sj) {
        for (let i = Math.floor(si / 2); i < m.cols; i += si) {
          const k = i + m.cols * j;
          const ux = u[2 * k];
          const uy = u[2 * k + 1];
          const len = Math.hypot(ux, uy) * pxPerMmPerS;
          if (len < 3) continue; // a head without a shaft reads as a dot
          const [x, y] = this.toPx(m.nodes[2 * k], m.nodes[2 * k + 1]);
          this.arrowPath(x - (ux * pxPerMmPerS) / 2, y + (uy * pxPerMmPerS) / 2, ux * pxPerMmPerS, -uy * pxPerMmPerS);
        }
      }
      ctx.stroke();
    }
  }

  /** CSS px per mm/s of the arrows, or 0 before any flow. */
  arrowScale() {
    const speed = this.drawnScale?.speed;
    return speed > 0 ? (0.95 * ARROW_SPACING_PX) / speed : 0;
  }

  arrowPath(x, y, dx, dy) {
    const ctx = this.ctx;
    const len = Math.hypot(dx, dy);
    const head = Math.min(5, 0.4 * len);
    const ex = x + dx;
    const ey = y + dy;
    const ax = dx / len;
    const ay = dy / len;
    ctx.moveTo(x, y);
    ctx.lineTo(ex, ey);
    ctx.moveTo(ex - head * (ax - 0.5 * ay), ey - head * (ay + 0.5 * ax));
    ctx.lineTo(ex, ey);
    ctx.lineTo(ex - head * (ax + 0.5 * ay), ey - head * (ay - 0.5 * ax));
  }

  /**
   * The capsules as closed splines through their points: plain, or each segment (the spline's piece from point k
   * to point k + 1) in the tension colour map's colour of its tension on the frame's range. The inside is not
   * tinted: its colours read on the colour bar as the fluid's do.
   */
  drawCapsules() {
    const { ctx } = this;
    const range = this.tensionRange();
    const byTension = this.options.membrane === "tension" && range !== null;
    const [lo, hi] = byTension ? drawableRange(range[0], range[1]).range : [0, 1];
    (this.fieldData?.capsules ?? []).forEach(({ xy: c, tension }) => {
      const px = new Float64Array(c.length);
      for (let k = 0; k < c.length; k += 2) [px[k], px[k + 1]] = this.toPx(c[k], c[k + 1]);
      ctx.beginPath();
      closedCurve(ctx, px);
      ctx.lineJoin = "round";
      ctx.strokeStyle = "rgba(255,255,255,0.9)";
      ctx.lineWidth = 3.5;
      ctx.stroke();
      if (byTension && tension && tension.length === c.length / 2) {
        ctx.lineCap = "round";
        ctx.lineWidth = 2.4;
        // A run of segments of one colour is one path, with round caps overlapping the next: a membrane of
        // hundreds of points has segments shorter than a pixel, and butt ends stroked one by one let the white
        // under them show through their antialiased seams (a washed-out membrane).
        const n = tension.length;
        for (let k = 0; k < n;) {
          const i = colorIndex(tension[k], lo, hi);
          ctx.beginPath();
          curvePiece(ctx, px, k);
          k += 1;
          while (k < n && colorIndex(tension[k], lo, hi) === i) curvePiece(ctx, px, k++, false);
          ctx.strokeStyle = `rgb(${TENSION_COLORMAP[3 * i]},${TENSION_COLORMAP[3 * i + 1]},${TENSION_COLORMAP[3 * i + 2]})`;
          ctx.stroke();
        }
        ctx.lineCap = "butt";
      } else {
        ctx.strokeStyle = "#c2185b";
        ctx.lineWidth = 1.6;
        ctx.stroke();
      }
      if (this.options.points) {
        ctx.fillStyle = "#fff";
        for (let k = 0; k < px.length; k += 2) {
          ctx.beginPath();
          ctx.arc(px[k], px[k + 1], 2, 0, 2 * Math.PI);
          ctx.fill();
        }
      }
    });
  }

  drawAxes() {
    const { ctx, mesh: m } = this;
    ctx.font = this.colors.font;
    ctx.fillStyle = this.colors.ink;
    ctx.strokeStyle = this.colors.ink;
    ctx.lineWidth = 1;
    const yBase = this.toPx(0, m.yMin - WALL_MM)[1];
    const xt = niceTicks(m.xMin, m.xMax, Math.max(2, Math.floor((this.cssW - MARGIN.left) / 70)));
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.beginPath();
    for (const t of xt.ticks) {
      const [x] = this.toPx(t, 0);
      ctx.moveTo(Math.round(x) + 0.5, yBase);
      ctx.lineTo(Math.round(x) + 0.5, yBase + 5);
      ctx.fillText(formatTick(t, xt.step), x, yBase + 7);
    }
    ctx.stroke();
    ctx.textBaseline = "bottom";
    ctx.fillText("x (mm)", MARGIN.left + (this.cssW - MARGIN.left - MARGIN.right) / 2, this.cssH - 1);
    const xLeft = MARGIN.left - 4;
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    ctx.beginPath();
    for (const t of [m.yMin, 0, m.yMax]) {
      const [, y] = this.toPx(0, t);
      ctx.moveTo(xLeft, Math.round(y) + 0.5);
      ctx.lineTo(xLeft - 5, Math.round(y) + 0.5);
      ctx.fillText(t.toFixed(1), xLeft - 7, y);
    }
    ctx.stroke();
    ctx.save();
    ctx.translate(12, this.toPx(0, 0)[1]);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.fillText("y (mm)", 0, 0);
    ctx.restore();
    ctx.textAlign = "start";
    ctx.textBaseline = "alphabetic";
  }

  drawProbe() {
    if (!this.probe) return;
    const { ctx } = this;
    const [x, y] = this.toPx(this.probe.x, this.probe.y);
    ctx.lineWidth = 1;
    for (const [color, r] of [["#fff", 7], ["#111", 6]]) {
      ctx.strokeStyle = color;
      ctx.beginPath();
      ctx.arc(x, y, r, 0, 2 * Math.PI);
      ctx.moveTo(x - r - 4, y);
      ctx.lineTo(x - r + 3, y);
      ctx.moveTo(x + r - 3, y);
      ctx.lineTo(x + r + 4, y);
      ctx.stroke();
    }
  }

  /**
   * The colour bar of the shown field between the range's ends, with ticks in its unit (triangles mark values beyond it, drawn in the end
   * colours), the reference arrow in mm/s, and in words under it the range and what set it.
   */
  drawLegend() {
    this.showScaleLabel();
    const canvas = this.legend;
    const ctx = canvas.getContext("2d");
    const dpr = window.devicePixelRatio || 1;
    const cssW = canvas.clientWidth;
    const cssH = canvas.clientHeight;
    if (!cssW) return;
    if (canvas.width !== Math.round(cssW * dpr)) canvas.width = Math.round(cssW * dpr);
    if (canvas.height !== Math.round(cssH * dpr)) canvas.height = Math.round(cssH * dpr);
    // From the default state every time, as the channel is (see draw).
    ctx.save();
    try {
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      ctx.clearRect(0, 0, cssW, cssH);
      this.drawLegendOn(ctx, cssW);
    } finally {
      ctx.restore();
    }
  }

  /** The legend's content on its context, in CSS px, `cssW` wide. */
  drawLegendOn(ctx, cssW) {
    const colors = this.colors ?? { ink: "#222", font: "12px sans-serif" };
    ctx.font = colors.font;
    ctx.fillStyle = colors.ink;
    ctx.strokeStyle = colors.ink;
    ctx.textBaseline = "middle";

    const scale = this.drawnScale ?? this.currentScale();
    const arrowW = this.options.arrows && this.arrowScale() > 0 ? 170 : 0;
    const f = this.field;
    const label = `${f.symbol} (${f.unit})`;
    this.legendText = label;
    const lut = f.colormap;
    const labelW = ctx.measureText(label).width + 10;
    const barY = 6;
    const barH = 14;
    ctx.fillText(label, 0, barY + barH / 2);
    if (!scale.range) {
      ctx.fillText(this.mesh ? "(no field to show)" : "(no frame yet)", labelW + 12, barY + barH / 2);
      return;
    }
    const [lo, hi] = scale.range;
    // The range's ends as numbers beside the bar, clear of the triangles (9 px) at its ends.
    const [loText, hiText] = rangeTexts(scale);
    const barX = labelW + ctx.measureText(loText).width + 24;
    const barW = Math.max(60, cssW - barX - ctx.measureText(hiText).width - arrowW - 36);
    ctx.textAlign = "right";
    ctx.fillText(loText, barX - 12, barY + barH / 2);
    ctx.textAlign = "start";
    ctx.fillText(hiText, barX + barW + 12, barY + barH / 2);
    colourBar(ctx, lut, 16, barX, barY, barW, barH);

    // Triangles where the current frame's field, capsules included, goes beyond the scale.
    const pMin = this.currentStats()?.all.min ?? null;
    const pMax = this.currentStats()?.all.max ?? null;
    if (pMin !== null) {
      const tri = (x, dir, c) => {
        ctx.beginPath();
        ctx.moveTo(x, barY);
        ctx.lineTo(x + dir * 9, barY + barH / 2);
        ctx.lineTo(x, barY + barH);
        ctx.closePath();
        ctx.fillStyle = `rgb(${lut[c]},${lut[c + 1]},${lut[c + 2]})`;
        ctx.fill();
        ctx.stroke();
      };
      if (pMax > hi + 1e-12 * Math.abs(hi)) tri(barX + barW, 1, 3 * 255);
      if (pMin < lo - 1e-12 * Math.abs(lo)) tri(barX, -1, 0);
    }

    ctx.fillStyle = colors.ink;
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const ticks = niceTicks(lo, hi, Math.max(2, Math.floor(barW / 70)));
    ctx.beginPath();
    for (const t of ticks.ticks) {
      if (t < lo - 1e-12 || t > hi + 1e-12) continue;
      const x = Math.round(barX + ((t - lo) / (hi - lo)) * barW) + 0.5;
      ctx.moveTo(x, barY + barH);
      ctx.lineTo(x, barY + barH + 4);
      ctx.fillText(formatTick(t, ticks.step), x, barY + barH + 5);
    }
    ctx.stroke();

    if (arrowW) {
      // The key: an arrow of a round speed at most the one the scale is set by, at the arrows' scale.
      const ref = niceFloor(scale.speed);
      const len = ref * this.arrowScale();
      const ax = cssW - arrowW + 10;
      const ay = barY + barH / 2;
      ctx.lineWidth = 1.4;
      ctx.beginPath();
      this.arrowPathOn(ctx, ax, ay, len);
      ctx.stroke();
      ctx.textAlign = "start";
      ctx.textBaseline = "middle";
      ctx.fillText(`|u| = ${formatTick(ref, ref)} mm/s`, ax + len + 8, ay);
    }
  }

  /** The scale in words under the colour bar; the DOM is touched only when they change. */
  showScaleLabel() {
    if (!this.scaleLabel) return;
    const s = this.drawnScale ?? this.currentScale();
    let text = "";
    if (s.range) {
      const [lo, hi] = rangeTexts(s);
      text = `${s.symbol} from ${lo} to ${hi} ${s.unit}: ${s.rangeSource}`;
      if (this.options.arrows && s.speed) text += ` · arrows: ${s.speedSource} = ${formatScaleValue(s.speed)} mm/s`;
    }
    if (this.scaleLabel.textContent !== text) this.scaleLabel.textContent = text;
  }

  /**
   * The membrane tension's colour bar (shown with the option "tension" only): the frame's min and max over the
   * segments of every capsule at its ends, in N/m, and the same in words under it.
   */
  drawTensionLegend() {
    const t = this.tensionLegend;
    if (!t) return;
    const range = this.options.membrane === "tension" ? this.tensionRange() : null;
    const shown = this.options.membrane === "tension";
    t.canvas.hidden = !shown;
    const words = !shown ? "" : range
      ? `membrane tension T from ${formatScaleValue(range[0])} to ${formatScaleValue(range[1])} N/m: this frame's ` +
        "lowest and highest over the segments"
      : "membrane tension: none in this frame";
    if (t.label.textContent !== words) t.label.textContent = words;
    t.label.hidden = !shown;
    if (!shown) return;
    const canvas = t.canvas;
    const ctx = canvas.getContext("2d");
    const dpr = window.devicePixelRatio || 1;
    const cssW = canvas.clientWidth;
    const cssH = canvas.clientHeight;
    if (!cssW) return;
    if (canvas.width !== Math.round(cssW * dpr)) canvas.width = Math.round(cssW * dpr);
    if (canvas.height !== Math.round(cssH * dpr)) canvas.height = Math.round(cssH * dpr);
    const colors = this.colors ?? { ink: "#222", font: "12px sans-serif" };
    ctx.save();
    try {
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      ctx.clearRect(0, 0, cssW, cssH);
      ctx.font = colors.font;
      ctx.fillStyle = colors.ink;
      ctx.strokeStyle = colors.ink;
      ctx.textBaseline = "middle";
      const label = "T (N/m)";
      const barY = 3;
      const barH = 10;
      ctx.fillText(label, 0, barY + barH / 2);
      if (!range) return;
      const [loText, hiText] = range.map(formatScaleValue);
      const barX = ctx.measureText(label).width + ctx.measureText(loText).width + 20;
      const barW = Math.max(40, Math.min(260, cssW - barX - ctx.measureText(hiText).width - 16));
      ctx.textAlign = "right";
      ctx.fillText(loText, barX - 6, barY + barH / 2);
      ctx.textAlign = "start";
      ctx.fillText(hiText, barX + barW + 6, barY + barH / 2);
      colourBar(ctx, TENSION_COLORMAP, 8, barX, barY, barW, barH);
    } finally {
      ctx.restore();
    }
  }

  arrowPathOn(ctx, x, y, len) {
    ctx.moveTo(x, y);
    ctx.lineTo(x + len, y);
    ctx.moveTo(x + len - 5, y - 2.5);
    ctx.lineTo(x + len, y);
    ctx.lineTo(x + len - 5, y + 2.5);
  }
}
