// The new-run form's picture of the scene it would start, to scale: the channel's walls with the throat, and the
// capsule of the typed diameter at its start position. It says in words whether that capsule fits, by the
// server's own limit for d (GET /api/defaults), so the picture and the refusal never disagree.

/**
 * The preview's geometry from GET /api/defaults's `base` (the scene under the short form): `{geometry}` with the
 * heights and the layout in mm (the channel's length, the cosine throat's centre and length, the capsule's start),
 * or `{error}` naming what the answer lacks, so that a server that stops sending them is told, not drawn wrong.
 */
export function geometryFromBase(base) {
  const numbers = ["height_mm", "throat_gap_mm", "length_mm", "throat_centre_mm", "throat_length_mm"];
  const missing = numbers.filter((k) => !Number.isFinite(base?.[k]));
  const c = base?.capsule_centre_mm;
  if (!(Array.isArray(c) && c.length === 2 && c.every(Number.isFinite))) missing.push("capsule_centre_mm ([x, y])");
  if (missing.length > 0) return { error: `GET /api/defaults's base has no ${missing.join(", ")}` };
  if (!(base.length_mm > 0 && base.height_mm > 0)) {
    return { error: `GET /api/defaults's base has a channel of ${base.length_mm} x ${base.height_mm} mm` };
  }
  return {
    geometry: {
      heightMm: base.height_mm, gapMm: base.throat_gap_mm, lengthMm: base.length_mm,
      throatCentreMm: base.throat_centre_mm, throatLengthMm: base.throat_length_mm, capsuleCentreMm: [c[0], c[1]],
    },
  };
}

const PAD_PX = 6;

/** The wall's half-height (mm) at x of a cosine throat: H/2 outside it, the gap's half at its centre. */
export function wallHalfHeight(x, { heightMm, gapMm, throatCentreMm, throatLengthMm }) {
  const u = (x - throatCentreMm) / throatLengthMm;
  if (Math.abs(u) >= 0.5) return heightMm / 2;
  const dip = (heightMm - gapMm) / 2; // how far the wall comes in at the centre
  return heightMm / 2 - (dip * (1 + Math.cos(2 * Math.PI * u))) / 2;
}

export class GeometryPreview {
  constructor(canvas, note) {
    this.canvas = canvas;
    this.note = note;
    this.geometry = null; // geometryFromBase's
    this.diameter = null; // {value} or {error}, as validateField says
    this.field = null; // the diameter's description, for its limit
    this.pending = false;
    new ResizeObserver(() => this.requestDraw()).observe(canvas);
  }

  /** The scene's geometry (`geometryFromBase`'s) and the diameter's field, for its limit. */
  setGeometry(geometry, field) {
    this.geometry = geometry;
    this.field = field;
    this.requestDraw();
  }

  /** The typed diameter, checked: `{value}` (mm, within the server's limits) or `{error}`; `raw` the number. */
  setDiameter(checked, raw) {
    this.diameter = { ...checked, raw };
    this.renderNote();
    this.requestDraw();
  }

  /** Whether the capsule fits: a diameter within the field's limits. */
  fits() {
    return Number.isFinite(this.diameter?.value);
  }

  renderNote() {
    const d = this.diameter;
    const g = this.geometry;
    if (!d || !g) return;
    const [cx] = g.capsuleCentreMm;
    let text;
    if (this.fits()) {
      text = `d = ${d.value} mm fits: its centre starts at x = ${cx} mm`;
      if (d.value > g.gapMm) text += `; wider than the throat's ${Number(g.gapMm.toPrecision(4))} mm gap, it must squeeze through`;
      text += ".";
    } else if (Number.isFinite(d.raw)) {
      const max = this.field?.max;
      text = `d = ${d.raw} mm does not fit: ${d.raw <= 0 ? "d must be above 0" : `a capsule starting at x = ${cx} mm must be ` +
        `${this.field?.max_exclusive ? "below" : "at most"} ${max} mm`}.`;
    } else {
      text = `No capsule drawn: d is not a number (${d.error}).`;
    }
    if (this.note.textContent !== text) this.note.textContent = text;
    this.note.classList.toggle("bad", !this.fits());
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  /** CSS px of a point in mm, as last drawn. */
  toPx(x, y) {
    const m = this.map;
    return m ? [PAD_PX + x * m.scale, m.midY - y * m.scale] : null;
  }

  draw() {
    const { canvas, geometry: g } = this;
    const cssW = canvas.clientWidth;
    if (!g || cssW === 0) return;
    const scale = (cssW - 2 * PAD_PX) / g.lengthMm;
    const cssH = Math.round(g.heightMm * scale + 2 * PAD_PX);
    if (canvas.style.height !== `${cssH}px`) canvas.style.height = `${cssH}px`;
    const dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(cssW * dpr) || canvas.height !== Math.round(cssH * dpr)) {
      canvas.width = Math.round(cssW * dpr);
      canvas.height = Math.round(cssH * dpr);
    }
    this.map = { scale, midY: cssH / 2 };
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const style = getComputedStyle(canvas);
    const color = (name, fallback) => style.getPropertyValue(name).trim() || fallback;
    ctx.fillStyle = color("--solid", "#e1e4e7");
    ctx.fillRect(0, 0, cssW, cssH);

    // The fluid between the walls, then the walls as lines.
    const xs = [];
    for (let k = 0; k <= 180; k++) xs.push((k / 180) * g.lengthMm);
    const top = xs.map((x) => this.toPx(x, wallHalfHeight(x, g)));
    const bottom = xs.map((x) => this.toPx(x, -wallHalfHeight(x, g))).reverse();
    ctx.beginPath();
    [...top, ...bottom].forEach(([x, y], k) => (k === 0 ? ctx.moveTo(x, y) : ctx.lineTo(x, y)));
    ctx.closePath();
    ctx.fillStyle = color("--fluid", "#eaf3fb");
    ctx.fill();
    ctx.strokeStyle = color("--wall", "#5b6670");
    ctx.lineWidth = 2;
    for (const wall of [top, bottom]) {
      ctx.beginPath();
      wall.forEach(([x, y], k) => (k === 0 ? ctx.moveTo(x, y) : ctx.lineTo(x, y)));
      ctx.stroke();
    }

    // The capsule: in green when it fits, dashed in the error colour (where it would be) when not.
    const d = this.diameter;
    const size = this.fits() ? d.value : d?.raw;
    if (Number.isFinite(size) && size > 0) {
      const [cx, cy] = this.toPx(...g.capsuleCentreMm);
      const ok = this.fits();
      ctx.beginPath();
      ctx.arc(cx, cy, (size / 2) * scale, 0, 2 * Math.PI);
      ctx.fillStyle = ok ? "rgba(30, 125, 50, 0.12)" : "rgba(179, 38, 30, 0.1)";
      ctx.fill();
      ctx.setLineDash(ok ? [] : [5, 3]);
      ctx.strokeStyle = ok ? color("--ok", "#1e7d32") : color("--error", "#b3261e");
      ctx.lineWidth = 2;
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }
}
