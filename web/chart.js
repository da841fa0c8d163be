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
   *          yIncludesZero?: boolean, emptyText?: string}} options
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
        lo = Math.min(lo, s.ys[k]);
        hi = Math.max(hi, s.ys[k]);
      }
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
    const yt = niceTicks(y0, y1, Math.max(2, Math.floor(h / 45)));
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
      ctx.fillText(formatTick(t, yt.step), MARGIN.left - 6, y);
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
    ctx.fillText(this.options.yLabel, 0, 0);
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
      ctx.setLineDash(s.dash);
      ctx.beginPath();
      for (let k = 0; k < s.length; k++) {
        const x = px(s.xs[k]);
        const y = py(s.ys[k]);
        if (k === 0) ctx.moveTo(x, y);
        else ctx.lineTo(x, y);
      }
      ctx.stroke();
      if (s.length === 1) {
        ctx.fillStyle = s.color;
        ctx.fillRect(px(s.xs[0]) - 2, py(s.ys[0]) - 2, 4, 4);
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
      li.querySelector(".value").textContent = v === null ? "" : `${Math.abs(v) < 5e-7 ? "0" : v.toPrecision(4)} ${unit}`;
    }
    const at = this.hoverX ?? this.marker;
    const text = at === null ? "" : `${this.hoverX === null ? "▾ " : ""}t = ${at.toFixed(3)} s`;
    if (readout.textContent !== text) readout.textContent = text;
  }
}
