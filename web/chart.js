// Time-series charts on a Canvas2D: axes with units, several series (the live run, the no-capsule reference,
// earlier runs), an HTML legend, and a hover readout. Data live in growable typed arrays; the chart redraws on
// the next animation frame after a change, never more often.

/** "Nice" tick positions covering [lo, hi] with about `count` intervals. */
export function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) return { step: 1, ticks: [lo] };
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const norm = raw / mag;
  const step = (norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10) * mag;
  const ticks = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return { step, ticks };
}

/** Formats a tick value with as many decimals as its step needs. */
export function formatTick(value, step) {
  const decimals = Math.max(0, Math.min(8, -Math.floor(Math.log10(step) + 1e-9)));
  return value.toFixed(decimals);
}

/** A power of ten as a log axis labels it: plain for 0.001 to 1000, else "1e-5". */
export function formatDecade(k) {
  return k >= -3 && k <= 3 ? String(Number((10 ** k).toPrecision(1))) : `1e${k}`;
}

/** One line on a chart: x and y in growable Float64Arrays. */
export class Series {
  constructor({ label, color, dash = [], width = 1.5 }) {
    this.label = label;
    this.color = color;
    this.dash = dash;
    this.width = width;
    this.xs = new Float64Array(256);
    this.ys = new Float64Array(256);
    this.length = 0;
  }

  /** Appends one point; points must come in increasing x (older points at or after x are dropped). */
  push(x, y) {
    while (this.length > 0 && this.xs[this.length - 1] >= x) this.length -= 1;
    if (this.length === this.xs.length) {
      const xs = new Float64Array(this.xs.length * 2);
      const ys = new Float64Array(this.ys.length * 2);
      xs.set(this.xs);
      ys.set(this.ys);
      this.xs = xs;
      this.ys = ys;
    }
    this.xs[this.length] = x;
    this.ys[this.length] = y;
    this.length += 1;
  }

  /** Replaces all points. */
  set(xs, ys) {
    this.length = 0;
    for (let k = 0; k < xs.length; k++) if (Number.isFinite(xs[k]) && Number.isFinite(ys[k])) this.push(xs[k], ys[k]);
  }

  clear() {
    this.length = 0;
  }

  /** The y value at x by linear interpolation, or null outside the data. */
  valueAt(x) {
    const n = this.length;
    if (n === 0 || x < this.xs[0] || x > this.xs[n - 1]) return null;
    let lo = 0;
    let hi = n - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (this.xs[mid] <= x) lo = mid;
      else hi = mid;
    }
    const dx = this.xs[hi] - this.xs[lo];
    const w = dx > 0 ? (x - this.xs[lo]) / dx : 0;
    return this.ys[lo] + w * (this.ys[hi] - this.ys[lo]);
  }
}

const MARGIN = { left: 70, right: 24, top: 12, bottom: 40 };

/** A chart of y against time. */
export class TimeChart {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{xLabel: string, yLabel: string, unit: string, legend: HTMLElement, readout: HTMLElement,
   *          yIncludesZero?: boolean, emptyText?: string, peak?: {label: HTMLElement}}} options
   *   `peak`: the highest point of the series "current" is marked with a dot and its value and time, on the
   *   canvas and in `peak.label`.
   */
  constructor(canvas, options) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.options = options;
    this.series = new Map();
    this.xMax = 1;
    this.hoverX = null;
    this.marker = null; // the time (s) of the frame the channel shows, when it is not the latest
    this.markerPx = null; // where the marker was last drawn (CSS px from the canvas's left), for tests
    this.pending = false;
    this.legendDirty = true;
    this.log = false; // a log axis of |y|
    this.peak = null; // {t, v, px, py} of the marked peak as last drawn
    this.lastMap = null; // the last draw's data-to-pixel map, for tests: {px(x), py(y)} in CSS px
    this.yTicks = []; // the y ticks of the last draw, in data units
    new ResizeObserver(() => this.requestDraw()).observe(canvas);
    canvas.addEventListener("pointermove", (e) => this.hover(e));
    canvas.addEventListener("pointerleave", () => {
      this.hoverX = null;
      this.requestDraw();
    });
  }

  /** Adds or replaces the series under `key`; returns it. */
  setSeries(key, series) {
    this.series.set(key, series);
    this.legendDirty = true;
    this.requestDraw();
    return series;
  }

  removeSeries(key) {
    if (this.series.delete(key)) {
      this.legendDirty = true;
      this.requestDraw();
    }
  }

  get(key) {
    return this.series.get(key);
  }

  /** The time axis runs from 0 to `xMax` seconds. */
  setXMax(xMax) {
    if (xMax > 0 && xMax !== this.xMax) {
      this.xMax = xMax;
      this.requestDraw();
    }
  }

  /**
   * Marks the time (s) of the frame the channel view shows with a vertical line, or none for `null`, so that
   * the chart says where a replay is.
   */
  setMarker(x) {
    const value = Number.isFinite(x) ? x : null;
    if (value === this.marker) return;
    this.marker = value;
    this.requestDraw();
  }

  /**
   * A log axis of |y|: a point at 0 has no place on it and is left out (a gap in the line), and a negative one is
   * drawn at its size with a dashed line, so that the sign is not lost. `signCounts()` says how many of each.
   */
  setLogScale(on) {
    if (this.log === Boolean(on)) return;
    this.log = Boolean(on);
    this.requestDraw();
  }

  /** The current series' points below zero, at zero and in all. */
  signCounts() {
    const s = this.series.get("current");
    const counts = { negative: 0, zero: 0, total: 0 };
    for (let k = 0; k < (s?.length ?? 0); k++) {
      counts.total += 1;
      if (s.ys[k] < 0) counts.negative += 1;
      else if (s.ys[k] === 0) counts.zero += 1;
    }
    return counts;
  }

  /** The y a point is drawn at: itself, or log10 of its size on a log axis (NaN for 0, which has no place). */
  yOf(v) {
    if (!this.log) return v;
    return v !== 0 && Number.isFinite(v) ? Math.log10(Math.abs(v)) : NaN;
  }

  /** The highest point of the series "current", or null. */
  findPeak() {
    const s = this.series.get("current");
    let best = null;
    for (let k = 0; k < (s?.length ?? 0); k++) {
      if (Number.isFinite(s.ys[k]) && (best === null || s.ys[k] > best.v)) best = { t: s.xs[k], v: s.ys[k] };
    }
    return best;
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  hover(event) {
    const rect = this.canvas.getBoundingClientRect();
    const w = rect.width - MARGIN.left - MARGIN.right;
    const x = ((event.clientX - rect.left - MARGIN.left) / w) * this.xMax;
    this.hoverX = x >= 0 && x <= this.xMax ? x : null;
    this.requestDraw();
  }

  yRange() {
    let lo = Infinity;
    let hi = -Infinity;
    for (const s of this.series.values()) {
      for (let k = 0; k < s.length; k++) {
        if (s.xs[k] > this.xMax) break;
        const y = this.yOf(s.ys[k]);
        if (!Number.isFinite(y)) continue;
        lo = Math.min(lo, y);
        hi = Math.max(hi, y);
      }
    }
    if (this.log) {
      // Whole decades, so that the ticks are powers of ten; 0.001 to 1 before any point.
      if (!Number.isFinite(lo)) return [-3, 0];
      lo = Math.floor(lo + 1e-9);
      hi = Math.max(Math.ceil(hi - 1e-9), lo + 1);
      return [lo, hi];
    }
    if (this.options.yIncludesZero || !Number.isFinite(lo)) {
      lo = Math.min(Number.isFinite(lo) ? lo : 0, 0);
      hi = Math.max(Number.isFinite(hi) ? hi : 0, 0);
    }
    // A quantity that stays at round-off (the area change with the area correction) gets a readable axis.
    const minSpan = this.options.minSpan || 0;
    if (hi - lo < minSpan) {
      lo = Math.min(lo, -minSpan / 2);
      hi = Math.max(hi, minSpan / 2);
    }
    if (hi - lo < 1e-12) {
      const pad = hi === 0 ? 1 : Math.max(Math.abs(hi) * 0.1, 1e-6);
      return [lo - pad, hi + pad];
    }
    const pad = 0.06 * (hi - lo);
    return [lo - (lo === 0 ? 0 : pad), hi + pad];
  }

  draw() {
    const { canvas, ctx } = this;
    const dpr = window.devicePixelRatio || 1;
    const cssW = canvas.clientWidth;
    const cssH = canvas.clientHeight;
    if (cssW === 0 || cssH === 0) return;
    if (canvas.width !== Math.round(cssW * dpr) || canvas.height !== Math.round(cssH * dpr)) {
      canvas.width = Math.round(cssW * dpr);
      canvas.height = Math.round(cssH * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, cssW, cssH);
    const style = getComputedStyle(canvas);
    const ink = style.getPropertyValue("--ink").trim() || "#222";
    const grid = style.getPropertyValue("--grid").trim() || "#ddd";
    const font = `12px ${style.fontFamily}`;

    const w = cssW - MARGIN.left - MARGIN.right;
    const h = cssH - MARGIN.top - MARGIN.bottom;
    const [y0, y1] = this.yRange();
    const px = (x) => MARGIN.left + (x / this.xMax) * w;
    const py = (y) => MARGIN.top + (1 - (y - y0) / (y1 - y0)) * h;

    // Grid and ticks.
    ctx.font = font;
    ctx.lineWidth = 1;
    ctx.strokeStyle = grid;
    ctx.fillStyle = ink;
    const xt = niceTicks(0, this.xMax, Math.max(2, Math.floor(w / 80)));
    const yt = this.log ? this.decadeTicks(y0, y1, Math.max(2, Math.floor(h / 30))) : niceTicks(y0, y1, Math.max(2, Math.floor(h / 45)));
    this.yTicks = this.log ? yt.ticks.map((k) => 10 ** k) : [...yt.ticks];
    this.lastMap = { px, py: (y) => py(this.yOf(y)), range: [y0, y1], plot: { left: MARGIN.left, top: MARGIN.top, w, h } };
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (const t of xt.ticks) {
      const x = Math.round(px(t)) + 0.5;
      ctx.beginPath();
      ctx.moveTo(x, MARGIN.top);
      ctx.lineTo(x, MARGIN.top + h);
      ctx.stroke();
      ctx.fillText(formatTick(t, xt.step), x, MARGIN.top + h + 5);
    }
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (const t of yt.ticks) {
      if (t < y0 || t > y1) continue;
      const y = Math.round(py(t)) + 0.5;
      ctx.beginPath();
      ctx.moveTo(MARGIN.left, y);
      ctx.lineTo(MARGIN.left + w, y);
      ctx.stroke();
      ctx.fillText(this.log ? formatDecade(t) : formatTick(t, yt.step), MARGIN.left - 6, y);
    }
    ctx.strokeStyle = ink;
    ctx.strokeRect(MARGIN.left + 0.5, MARGIN.top + 0.5, w, h);

    // Axis labels with units.
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.fillText(this.options.xLabel, MARGIN.left + w / 2, cssH - 2);
    ctx.save();
    ctx.translate(14, MARGIN.top + h / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "middle";
    ctx.fillText(this.log ? this.options.logYLabel ?? this.options.yLabel : this.options.yLabel, 0, 0);
    ctx.restore();

    // Series, clipped to the plot, in reverse order of insertion: the current run (added first) is drawn last,
    // so overlays never hide it.
    ctx.save();
    ctx.beginPath();
    ctx.rect(MARGIN.left, MARGIN.top, w, h);
    ctx.clip();
    const all = [...this.series.values()].reverse();
    for (const s of all) {
      if (s.length === 0) continue;
      ctx.strokeStyle = s.color;
      ctx.lineWidth = s.width;
      this.drawLine(s, px, py);
      if (s.length === 1 && Number.isFinite(this.yOf(s.ys[0]))) {
        ctx.fillStyle = s.color;
        ctx.fillRect(px(s.xs[0]) - 2, py(this.yOf(s.ys[0])) - 2, 4, 4);
      }
    }
    ctx.setLineDash([]);
    ctx.restore();
    if (all.every((s) => s.length === 0) && this.options.emptyText) {
      ctx.fillStyle = style.getPropertyValue("--muted").trim() || "#666";
      ctx.textAlign = "center";
      ctx.textBaseline = "middle";
      ctx.fillText(this.options.emptyText, MARGIN.left + w / 2, MARGIN.top + h / 2);
    }

    this.peak = null;
    if (this.options.peak) this.drawPeak(ctx, px, py, w, h, font);

    // The shown frame's time: solid, in the axes' ink, with a small tab on top, so that it is told apart from
    // the dashed hover line and never taken for a series.
    this.markerPx = null;
    if (this.marker !== null && this.marker >= 0 && this.marker <= this.xMax) {
      const x = Math.round(px(this.marker)) + 0.5;
      ctx.strokeStyle = ink;
      ctx.fillStyle = ink;
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(x, MARGIN.top);
      ctx.lineTo(x, MARGIN.top + h);
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(x - 4, MARGIN.top);
      ctx.lineTo(x + 4, MARGIN.top);
      ctx.lineTo(x, MARGIN.top + 6);
      ctx.closePath();
      ctx.fill();
      this.markerPx = x;
    }

    if (this.hoverX !== null) {
      const x = Math.round(px(this.hoverX)) + 0.5;
      ctx.strokeStyle = ink;
      ctx.setLineDash([3, 3]);
      ctx.beginPath();
      ctx.moveTo(x, MARGIN.top);
      ctx.lineTo(x, MARGIN.top + h);
      ctx.stroke();
      ctx.setLineDash([]);
    }
    this.drawLegend();
  }

  /** The decades in [lo, hi] (whole numbers), every one or every few so that about `count` show. */
  decadeTicks(lo, hi, count) {
    const step = Math.max(1, Math.ceil((hi - lo) / count));
    const ticks = [];
    for (let k = lo; k <= hi; k += step) ticks.push(k);
    return { step, ticks };
  }

  /**
   * One series' line. A point with no place on the axis (0 on a log axis) breaks it; on a log axis the stretches
   * of negative values are dashed.
   */
  drawLine(s, px, py) {
    const { ctx } = this;
    let open = false;
    let negative = false;
    const stroke = () => {
      if (open) ctx.stroke();
      open = false;
    };
    for (let k = 0; k < s.length; k++) {
      const y = this.yOf(s.ys[k]);
      if (!Number.isFinite(y)) {
        stroke();
        continue;
      }
      const x = px(s.xs[k]);
      const neg = this.log && s.ys[k] < 0;
      if (open && neg !== negative) {
        ctx.lineTo(x, py(y));
        stroke();
      }
      if (!open) {
        ctx.setLineDash(neg ? [4, 3] : s.dash);
        ctx.beginPath();
        ctx.moveTo(x, py(y));
        open = true;
        negative = neg;
      } else ctx.lineTo(x, py(y));
    }
    stroke();
  }

  /** The peak of the series "current": a dot with a white ring and its value and time beside it. */
  drawPeak(ctx, px, py, w, h, font) {
    const s = this.series.get("current");
    const peak = this.findPeak();
    const text = peak ? `peak ${peak.v.toPrecision(3)} ${this.options.unit} at t = ${peak.t.toFixed(3)} s` : "";
    const out = this.options.peak.label;
    if (out && out.textContent !== text) out.textContent = text;
    if (!peak || !Number.isFinite(this.yOf(peak.v))) return;
    const x = px(peak.t);
    const y = py(this.yOf(peak.v));
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.arc(x, y, 4.5, 0, 2 * Math.PI);
    ctx.fillStyle = s.color;
    ctx.fill();
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = "#fff";
    ctx.stroke();
    // The label on the side with room, kept inside the plot.
    ctx.font = font;
    ctx.fillStyle = s.color;
    const right = x < MARGIN.left + w / 2;
    ctx.textAlign = right ? "left" : "right";
    ctx.textBaseline = "middle";
    const ly = Math.min(Math.max(y, MARGIN.top + 10), MARGIN.top + h - 10);
    ctx.fillText(text, x + (right ? 9 : -9), ly);
    this.peak = { t: peak.t, v: peak.v, px: x, py: y };
  }

  /**
   * The legend is HTML (legible, selectable); its values follow the hover line, else the marker, else the
   * latest points.
   */
  drawLegend() {
    const { legend, readout } = this.options;
    if (this.legendDirty) {
      legend.replaceChildren();
      for (const [key, s] of this.series) {
        const li = document.createElement("li");
        li.dataset.key = key;
        const swatch = document.createElement("span");
        swatch.className = "swatch";
        swatch.style.borderTopColor = s.color;
        swatch.style.borderTopStyle = s.dash.length ? "dashed" : "solid";
        const label = document.createElement("span");
        label.textContent = s.label;
        const value = document.createElement("span");
        value.className = "value";
        li.append(swatch, label, value);
        legend.append(li);
      }
      this.legendDirty = false;
    }
    const unit = this.options.unit;
    for (const li of legend.children) {
      const s = this.series.get(li.dataset.key);
      if (!s) continue;
      let v = null;
      if (this.hoverX !== null) v = s.valueAt(this.hoverX);
      else if (this.marker !== null) v = s.valueAt(this.marker);
      else if (s.length > 0 && li.dataset.key === "current") v = s.ys[s.length - 1];
      li.querySelector(".value").textContent = v === null || !Number.isFinite(v) ? "" : `${Math.abs(v) < 5e-7 ? "0" : v.toPrecision(4)} ${unit}`;
    }
    const at = this.hoverX ?? this.marker;
    const text = at === null ? "" : `${this.hoverX === null ? "▾ " : ""}t = ${at.toFixed(3)} s`;
    if (readout.textContent !== text) readout.textContent = text;
  }
}
