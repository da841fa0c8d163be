// The channel drawn to scale on a Canvas2D: the pressure on the FE nodes as a colour map, the walls, velocity
// arrows, the capsules as smooth closed curves, mm axes, and a probe that reads p and |u| under the cursor.
//
// The mesh is structured: node (i, j) has index i + columns * j, each node column is a vertical line x = x_i
// (uniform, or packed towards the throat on a graded mesh) and, within a column, the nodes sit at y = s_j h(x).
// Every quad of the 9-node grid (an element's four sub-quads) is therefore bounded by two vertical lines, and a
// point is located by its column (a bisection over the x_i) and a short walk up the column.
// Inside a sub-quad, fields are interpolated bilinearly, which is what the colour map and the probe both use.
// What sets the colour and arrow scales (robust per frame, fixed for the run, typed) is scale.js's.

import { niceTicks, formatTick } from "./chart.js";
import { Scales, colorIndex, formatScaleValue, frameStats } from "./scale.js";

// Viridis (matplotlib's perceptually uniform map), tabulated at 17 stops and interpolated to 256 entries.
const VIRIDIS_STOPS = [
  [0.267004, 0.004874, 0.329415], [0.282327, 0.094955, 0.417331], [0.278826, 0.17549, 0.483397],
  [0.258965, 0.251537, 0.524736], [0.229739, 0.322361, 0.545706], [0.19943, 0.387607, 0.554642],
  [0.172719, 0.448791, 0.557885], [0.149039, 0.508051, 0.55725], [0.127568, 0.566949, 0.550556],
  [0.120638, 0.625828, 0.533488], [0.157851, 0.683765, 0.501686], [0.24607, 0.73891, 0.452024],
  [0.369214, 0.788888, 0.382914], [0.515992, 0.831158, 0.294279], [0.678489, 0.863742, 0.189503],
  [0.845561, 0.887322, 0.099702], [0.993248, 0.906157, 0.143936],
];

/** 256 RGB entries, 3 bytes each. */
export const COLORMAP = (() => {
  const lut = new Uint8Array(256 * 3);
  const last = VIRIDIS_STOPS.length - 1;
  for (let k = 0; k < 256; k++) {
    const f = (k / 255) * last;
    const i = Math.min(last - 1, Math.floor(f));
    const w = f - i;
    for (let c = 0; c < 3; c++) {
      lut[3 * k + c] = Math.round(255 * ((1 - w) * VIRIDIS_STOPS[i][c] + w * VIRIDIS_STOPS[i + 1][c]));
    }
  }
  return lut;
})();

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
   */
  constructor(canvas, legend, scaleLabel) {
    this.canvas = canvas;
    this.legend = legend;
    this.scaleLabel = scaleLabel;
    this.ctx = canvas.getContext("2d");
    this.mesh = null;
    this.frame = null;
    this.stats = null; // the current frame's robust statistics (scale.js), both regions
    this.options = { arrows: true, points: false, range: "fluid" };
    this.scales = new Scales();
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
    this.placeholder = "waiting for the first frame…";
    this.scales.reset();
    this.requestDraw();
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
    this.mesh = {
      cols, rows, nodes, length: mesh.length_mm, height: mesh.height_mm, xMin: nodes[0],
      xMax: nodes[2 * (cols - 1)], yMin, yMax, walls: mesh.walls,
    };
    this.resize();
  }

  /** @param {{header: object, arrays: Object<string, Float32Array>}} frame */
  setFrame(frame) {
    this.frame = frame;
    this.stats = this.mesh ? frameStats(this.mesh.nodes, frame.arrays, this.capsules()) : null;
    this.scales.add(this.stats);
    this.requestDraw();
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

  /** "frame", "run" or "typed" (scale.js); a typed range is [min, max] Pa with min < max. */
  setScaleMode(mode) {
    this.scales.mode = mode;
    this.requestDraw();
  }

  setTypedRange(range) {
    this.scales.typed = range ? [range[0], range[1]] : null;
    this.requestDraw();
  }

  /** The colour and arrow scales the current frame is drawn with (`Scales.resolve`). */
  currentScale() {
    return this.scales.resolve(this.stats, this.options.range);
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

  /** p (Pa) and u (mm/s) at (x, y) mm, or null outside the channel or before the first frame. */
  sample(x, y) {
    const loc = this.locate(x, y);
    if (!loc || !this.frame) return null;
    const p = this.frame.arrays.pressure_pa;
    const u = this.frame.arrays.velocity_mm_per_s;
    const ux = u ? this.interpolate(u, loc, 2, 0) : NaN;
    const uy = u ? this.interpolate(u, loc, 2, 1) : NaN;
    return { p: p ? this.interpolate(p, loc) : NaN, ux, uy, speed: Math.hypot(ux, uy) };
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
        if (this.frame?.arrays.pressure_pa && this.drawnScale.range) this.drawPressure();
        this.drawWalls();
        if (this.options.arrows && this.frame?.arrays.velocity_mm_per_s) this.drawArrows();
        this.drawCapsules();
        this.drawAxes();
        this.drawProbe();
      }
    } finally {
      ctx.restore();
    }
    this.drawLegend();
  }

  /** Rasterises the pressure into an ImageData of the channel's bounding box, one device pixel at a time. */
  drawPressure() {
    const m = this.mesh;
    const p = this.frame.arrays.pressure_pa;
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
    const ps = new Float64Array(m.rows);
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
        ps[j] = (1 - t) * p[a] + t * p[a + 1];
      }
      let j = m.rows - 2;
      for (let py = 0; py < height; py++) {
        const y = m.yMax + WALL_MM - (top + py + 0.5 - MARGIN.top * dpr) / scale;
        if (y > ys[m.rows - 1]) continue;
        if (y < ys[0]) break;
        while (j > 0 && y < ys[j]) j -= 1;
        const w = (y - ys[j]) / (ys[j + 1] - ys[j] || 1);
        const v = (1 - w) * ps[j] + w * ps[j + 1];
        const c = 3 * colorIndex(v, lo, hi);
        const o = 4 * (px + width * py);
        data[o] = COLORMAP[c];
        data[o + 1] = COLORMAP[c + 1];
        data[o + 2] = COLORMAP[c + 2];
        data[o + 3] = 255;
      }
    }
    this.ctx.setTransform(1, 0, 0, 1, 0, 0);
    this.ctx.putImageData(this.image, left, top);
    this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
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

  drawCapsules() {
    const { ctx } = this;
    for (const c of this.capsules()) {
      const px = new Float64Array(c.length);
      for (let k = 0; k < c.length; k += 2) [px[k], px[k + 1]] = this.toPx(c[k], c[k + 1]);
      ctx.beginPath();
      closedCurve(ctx, px);
      ctx.fillStyle = "rgba(255,255,255,0.10)";
      ctx.fill();
      ctx.lineJoin = "round";
      ctx.strokeStyle = "rgba(255,255,255,0.9)";
      ctx.lineWidth = 3.5;
      ctx.stroke();
      ctx.strokeStyle = "#c2185b";
      ctx.lineWidth = 1.6;
      ctx.stroke();
      if (this.options.points) {
        ctx.fillStyle = "#fff";
        for (let k = 0; k < px.length; k += 2) {
          ctx.beginPath();
          ctx.arc(px[k], px[k + 1], 2, 0, 2 * Math.PI);
          ctx.fill();
        }
      }
    }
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
   * The colour bar between the range's ends, with ticks in Pa (triangles mark values beyond it, drawn in the end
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
    const label = "p (Pa)";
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
    const grad = ctx.createLinearGradient(barX, 0, barX + barW, 0);
    for (let k = 0; k <= 16; k++) {
      const c = 3 * Math.round((k / 16) * 255);
      grad.addColorStop(k / 16, `rgb(${COLORMAP[c]},${COLORMAP[c + 1]},${COLORMAP[c + 2]})`);
    }
    ctx.fillStyle = grad;
    ctx.fillRect(barX, barY, barW, barH);
    ctx.lineWidth = 1;
    ctx.strokeRect(barX + 0.5, barY + 0.5, barW - 1, barH - 1);

    // Triangles where the current frame's field, capsules included, goes beyond the scale.
    const pMin = this.stats?.all.min ?? null;
    const pMax = this.stats?.all.max ?? null;
    if (pMin !== null) {
      const tri = (x, dir, c) => {
        ctx.beginPath();
        ctx.moveTo(x, barY);
        ctx.lineTo(x + dir * 9, barY + barH / 2);
        ctx.lineTo(x, barY + barH);
        ctx.closePath();
        ctx.fillStyle = `rgb(${COLORMAP[c]},${COLORMAP[c + 1]},${COLORMAP[c + 2]})`;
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
      text = `p from ${lo} to ${hi} Pa: ${s.rangeSource}`;
      if (this.options.arrows && s.speed) text += ` · arrows: ${s.speedSource} = ${formatScaleValue(s.speed)} mm/s`;
    }
    if (this.scaleLabel.textContent !== text) this.scaleLabel.textContent = text;
  }

  arrowPathOn(ctx, x, y, len) {
    ctx.moveTo(x, y);
    ctx.lineTo(x + len, y);
    ctx.moveTo(x + len - 5, y - 2.5);
    ctx.lineTo(x + len, y);
    ctx.lineTo(x + len - 5, y + 2.5);
  }
}
