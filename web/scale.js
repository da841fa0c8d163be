// The channel view's colour and arrow scales: which nodes set them, and how, in three modes.
//
// The streamed pressure is, at each node, the mean of the discontinuous pressures of the elements around it, so
// the nodes next to a membrane mix the pressure inside a capsule (tens of Pa) with the fluid's (a fraction of a
// Pa to a few Pa). Those few nodes, inside and just outside each membrane, hold a frame's extremes, and a scale
// set by the extremes paints the fluid one flat colour. So the default is robust: the 2nd and 98th percentiles,
// taken over the nodes outside every capsule polygon (option "fluid") or over all of them ("all"). The arrows
// are scaled by the 98th percentile of the speed over the same nodes.
//
// Modes: "frame" (this frame's percentiles), "run" (the widest of them over the frames this page has received
// of the run, and for a finished run over all its kept frames too, read in one pass) and "typed" (a range the
// user typed; the arrows then keep the frame's scale). "frame" and "typed" depend on the frame alone, so a frame
// looks the same watched live and replayed; "run" depends on how many frames the page saw, and says so.
//
// Each field the channel can show (pressure, speed, vorticity) has its own Scales: its own run-wide range and its
// own typed range, in its own unit. The vorticity's range is symmetric about 0 (the 98th percentile of |omega|),
// so that its diverging map has white at 0.
//
// The pressure's robust range is taken over the nodal means (`pressure_pa`) even when the frame carries the
// elements' own pressures, which the picture is drawn from: outside the capsules the two differ only at the
// nodes next to a membrane, a few nodes which the 2-98 % percentiles leave out anyway, and the nodal values give
// the same range for a frame of an older run (no element pressures) as for a new one, and cost nothing to find.

export const LOW_QUANTILE = 0.02;
export const HIGH_QUANTILE = 0.98;

const REGION_WORDS = { fluid: "the fluid outside the capsules", all: "the whole field" };

/** The q-quantile (0..1) of ascending values, interpolated linearly between order statistics. */
export function quantile(sorted, q) {
  const n = sorted.length;
  if (n === 0) return null;
  const pos = Math.min(1, Math.max(0, q)) * (n - 1);
  const i = Math.floor(pos);
  const w = pos - i;
  return i + 1 < n ? (1 - w) * sorted[i] + w * sorted[i + 1] : sorted[i];
}

/** Even-odd point-in-polygon test on interleaved (x, y). */
export function insidePolygon(x, y, xy) {
  let inside = false;
  const n = xy.length / 2;
  for (let k = 0, m = n - 1; k < n; m = k++) {
    const xk = xy[2 * k];
    const yk = xy[2 * k + 1];
    const xm = xy[2 * m];
    const ym = xy[2 * m + 1];
    if (yk > y !== ym > y && x < ((xm - xk) * (y - yk)) / (ym - yk) + xk) inside = !inside;
  }
  return inside;
}

/** [xMin, yMin, xMax, yMax] of interleaved (x, y). */
export function boundingBox(xy) {
  const box = [Infinity, Infinity, -Infinity, -Infinity];
  for (let k = 0; k < xy.length; k += 2) {
    box[0] = Math.min(box[0], xy[k]);
    box[1] = Math.min(box[1], xy[k + 1]);
    box[2] = Math.max(box[2], xy[k]);
    box[3] = Math.max(box[3], xy[k + 1]);
  }
  return box;
}

/** 1 for each node (interleaved mm coordinates) outside every capsule outline, 0 for a node inside one. */
export function outsideCapsules(nodes, capsules) {
  const n = nodes.length / 2;
  const outside = new Uint8Array(n).fill(1);
  for (const xy of capsules) {
    const [x0, y0, x1, y1] = boundingBox(xy);
    for (let k = 0; k < n; k++) {
      const x = nodes[2 * k];
      const y = nodes[2 * k + 1];
      if (x >= x0 && x <= x1 && y >= y0 && y <= y1 && insidePolygon(x, y, xy)) outside[k] = 0;
    }
  }
  return outside;
}

/**
 * The robust statistics of one frame over the nodes `keep` marks (all when null): `lo`, `hi` the 2nd and 98th
 * percentiles of the pressure (Pa), `min`, `max` its extremes, `speed` the 98th percentile of |u| (mm/s), and
 * `nodes` how many were counted; a missing field gives nulls. Non-finite values are left out.
 */
export function robustStats(p, u, keep) {
  const n = p ? p.length : u ? u.length / 2 : 0;
  const ps = new Float64Array(n);
  const speeds = new Float64Array(n);
  let np = 0;
  let nu = 0;
  for (let k = 0; k < n; k++) {
    if (keep && !keep[k]) continue;
    if (p && Number.isFinite(p[k])) ps[np++] = p[k];
    if (u) {
      const s = Math.hypot(u[2 * k], u[2 * k + 1]);
      if (Number.isFinite(s)) speeds[nu++] = s;
    }
  }
  const sp = ps.subarray(0, np).sort();
  const su = speeds.subarray(0, nu).sort();
  return {
    lo: quantile(sp, LOW_QUANTILE), hi: quantile(sp, HIGH_QUANTILE), min: np ? sp[0] : null,
    max: np ? sp[np - 1] : null, speed: quantile(su, HIGH_QUANTILE), nodes: Math.max(np, nu),
  };
}

/** The statistics of a frame for both regions, or null without a field. */
export function frameStats(nodes, arrays, capsules) {
  const p = arrays.pressure_pa;
  const u = arrays.velocity_mm_per_s;
  if (!p && !u) return null;
  return { fluid: robustStats(p, u, outsideCapsules(nodes, capsules)), all: robustStats(p, u, null) };
}

/**
 * The statistics of a field symmetric about 0 (vorticity) over the values `keep` marks (all when null): `lo`,
 * `hi` = -/+ the 98th percentile of |v|, `min`, `max` its extremes and `samples` how many were counted.
 */
export function symmetricStats(values, keep) {
  const n = values ? values.length : 0;
  const mags = new Float64Array(n);
  let m = 0;
  let min = Infinity;
  let max = -Infinity;
  for (let k = 0; k < n; k++) {
    if ((keep && !keep[k]) || !Number.isFinite(values[k])) continue;
    mags[m++] = Math.abs(values[k]);
    min = Math.min(min, values[k]);
    max = Math.max(max, values[k]);
  }
  const a = quantile(mags.subarray(0, m).sort(), HIGH_QUANTILE);
  return { lo: a === null ? null : -a, hi: a, min: m ? min : null, max: m ? max : null, nodes: m };
}

/** A range that can be drawn: a uniform field gets a small span around its value (it shows mid-map). */
export function drawableRange(lo, hi) {
  if (hi - lo > 1e-12 * Math.max(1, Math.abs(lo), Math.abs(hi))) return { range: [lo, hi], uniform: false };
  const mid = (lo + hi) / 2;
  const half = Math.max(1e-3, 1e-3 * Math.abs(mid));
  return { range: [mid - half, mid + half], uniform: true };
}

/** The colour map's entry (0..255) for v on [lo, hi]; values beyond the range take the end colours. */
export function colorIndex(v, lo, hi) {
  return Math.max(0, Math.min(255, Math.round(((v - lo) * 255) / (hi - lo))));
}

/** A value of a scale as the labels show it: 4 significant digits, no "-0". */
export function formatScaleValue(v) {
  if (!Number.isFinite(v)) return "—";
  const r = Number(v.toPrecision(4));
  return String(r === 0 ? 0 : r);
}

/**
 * `widest` widened by a frame's statistics `stats` in each of `regions` (a region's missing statistics leave it
 * as it was): the lowest lo, the highest hi and speed.
 */
export function widenStats(widest, stats, regions = ["fluid", "all"]) {
  const out = { ...widest };
  const widen = (a, b, pick) => (a === null || a === undefined ? b : b === null || b === undefined ? a : pick(a, b));
  for (const region of regions) {
    const s = stats?.[region];
    if (!s) continue;
    const w = out[region] ?? { lo: null, hi: null, speed: null };
    out[region] = { lo: widen(w.lo, s.lo, Math.min), hi: widen(w.hi, s.hi, Math.max), speed: widen(w.speed, s.speed, Math.max) };
  }
  return out;
}

/** The mode, the typed range and the widest robust statistics over the frames received of the watched run. */
export class Scales {
  /** @param {string} [quantiles] the words for how the robust range is taken, "2–98 %" unless told */
  constructor(quantiles = "2–98 %") {
    this.quantiles = quantiles;
    this.mode = "frame";
    this.typed = null; // [min, max] in the field's unit, kept from run to run so that runs can be compared on one scale
    this.reset();
  }

  /** Forgets the run's frames (a new run), not the mode or the typed range. */
  reset() {
    this.widest = { fluid: null, all: null };
    this.frames = 0;
    this.pass = null; // {widest, frames} over all the run's kept frames, once read
    this.passProgress = null; // [read, total] while they are read
  }

  /** Adds a frame's statistics (both regions) to the run's widest. */
  add(stats) {
    if (!stats) return;
    this.frames += 1;
    this.widest = widenStats(this.widest, stats);
  }

  /**
   * The statistics of every kept frame of a finished run (one entry per frame, null for a frame without this
   * field), or null to forget them: "fixed for the run" then spans them as well as the frames received.
   */
  setPass(list) {
    this.passProgress = null;
    if (!list) {
      this.pass = null;
      return;
    }
    let widest = { fluid: null, all: null };
    for (const stats of list) if (stats) widest = widenStats(widest, stats);
    this.pass = { widest, frames: list.length };
  }

  /** How far the pass over the kept frames has got, [read, total], or null. */
  setPassProgress(progress) {
    this.passProgress = progress;
  }

  /**
   * The scale a frame with statistics `stats` is drawn with: `range` [lo, hi] Pa (null without a pressure),
   * `typed` whether it is the typed one, and `rangeSource` the words saying what set it; `speed` the |u| (mm/s) whose arrow spans 0.95 of the arrows'
   * spacing (null without flow) and `speedSource`.
   */
  resolve(stats, region) {
    const where = REGION_WORDS[region] ?? REGION_WORDS.all;
    const frame = stats?.[region] ?? null;
    const widest = this.pass ? widenStats({ [region]: this.widest[region] }, { [region]: this.pass.widest[region] ?? null }, [region])[region]
      : this.widest[region];
    let over = `over the ${this.frames} frame${this.frames === 1 ? "" : "s"} received`;
    if (this.pass) over += ` and all ${this.pass.frames} kept frames of the run`;
    else if (this.passProgress) over += ` (reading the run's kept frames: ${this.passProgress[0]} of ${this.passProgress[1]})`;
    const useRun = this.mode === "run" && widest !== null;
    let raw = null;
    let rangeSource = "";
    const typed = this.mode === "typed" && this.typed !== null;
    if (typed) {
      raw = this.typed;
      rangeSource = "typed";
    } else if (useRun && widest.lo !== null) {
      raw = [widest.lo, widest.hi];
      rangeSource = `widest ${this.quantiles} of ${where} ${over}`;
    } else if (frame?.lo !== null && frame?.lo !== undefined) {
      raw = [frame.lo, frame.hi];
      rangeSource = `${this.quantiles} of ${where} in this frame`;
    }
    let range = null;
    if (raw) {
      const drawable = drawableRange(raw[0], raw[1]);
      range = drawable.range;
      if (drawable.uniform) rangeSource += " (a uniform field)";
    }
    const speed = useRun ? widest.speed : (frame?.speed ?? null);
    const speedSource = useRun ? `the largest 98 % of |u| ${over}` : "98 % of |u| in this frame";
    return { mode: this.mode, region, typed, range, rangeSource, speed: speed > 0 ? speed : null, speedSource };
  }
}
