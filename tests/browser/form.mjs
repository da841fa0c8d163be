// The new-run form's hints, errors and preview, called by e2e.mjs before it starts its run.
//
// Each number field has a hint with the range and the default GET /api/defaults gives (checked against the
// answer). Three wrong fields at once (E not a number, d above its limit, end time 0) are all refused in one press
// of Start, each beside its field and marked aria-invalid, and no run starts. The preview's geometry is the
// answer's base (H, the throat's gap, the channel's length, the throat's centre and length, the capsule's start:
// `geometryFromBase` of /preview.js gives them back, and names each one a base lacks). It draws the channel to
// scale where the base puts it: the wall at the throat's centre at the gap (wall-coloured pixels there, the solid
// beyond it, the fluid at that height after the throat), at H/2 before the throat and at the outlet, the channel
// from 0 to its length across the canvas; and the capsule's circle of the typed d at its start (its rim's pixels
// at the centre's x plus d/2, in the "fits" colour), redrawn as d changes; a d above the limit is drawn in the
// error colour and the note says it does not fit.

const FITS_RGB = [0x1e, 0x7d, 0x32];
const BAD_RGB = [0xb3, 0x26, 0x1e];
const WALL_RGB = [0x5b, 0x66, 0x70];
const LAYOUT_KEYS = ["height_mm", "throat_gap_mm", "length_mm", "throat_centre_mm", "throat_length_mm", "capsule_centre_mm"];

/** The colour of the preview canvas at (x, y) mm, or the best match of `rgb` within `r` CSS px of it. */
async function previewNear(page, x, y, rgb, r = 1.5) {
  return page.evaluate(([mx, my, target, radius]) => {
    const canvas = document.querySelector("#preview");
    const [px, py] = window.capflow.previewPx(mx, my);
    const dpr = canvas.width / canvas.clientWidth;
    const x0 = Math.max(0, Math.floor((px - radius) * dpr));
    const y0 = Math.max(0, Math.floor((py - radius) * dpr));
    const size = Math.ceil(2 * radius * dpr) + 1;
    const d = canvas.getContext("2d").getImageData(x0, y0, size, size).data;
    let best = Infinity;
    for (let k = 0; k < d.length; k += 4) {
      best = Math.min(best, Math.abs(d[k] - target[0]) + Math.abs(d[k + 1] - target[1]) + Math.abs(d[k + 2] - target[2]));
    }
    return best;
  }, [x, y, rgb, r]);
}

export async function formChecks({ page, snap, check, log, waitFor, api, defaults }) {
  const numbers = defaults.fields.filter((f) => f.type === "number");
  for (const f of numbers) {
    const unit = f.unit ? ` ${f.unit}` : "";
    const limits = `${f.min_exclusive ? ">" : "≥"} ${f.min}` + (f.max === null ? "" : `, ${f.max_exclusive ? "<" : "≤"} ${f.max}`);
    const want = `allowed ${limits}${unit} · default ${f.default}${unit}`;
    const hint = (await page.locator(`#limits-${f.name}`).textContent())?.trim();
    check(hint === want, `${f.name}'s hint is "${hint}", not "${want}"`);
  }
  log(`each number field's hint gives its range and default as GET /api/defaults does (${numbers.length} fields)`);

  // Three errors at once, each beside its field; nothing is sent.
  const diameter = defaults.fields.find((f) => f.name === "diameter_mm");
  const before = ((await api("/api/runs")).json?.runs ?? []).length;
  const wrong = { modulus_n_per_m: "abc", diameter_mm: String(diameter.max + 0.3), end_time_s: "0" };
  for (const [name, value] of Object.entries(wrong)) await page.locator(`#f-${name}`).fill(value);
  await page.getByRole("button", { name: "Start" }).click();
  const texts = await waitFor("the three errors", async () => {
    const t = {};
    for (const name of Object.keys(wrong)) t[name] = (await page.locator(`#err-${name}`).textContent())?.trim();
    return Object.values(t).every(Boolean) ? t : null;
  }, 5000, async () => JSON.stringify(await page.locator(".field-error").allTextContents()));
  check(texts.modulus_n_per_m.includes("not a number"), `E's error: "${texts.modulus_n_per_m}"`);
  check(texts.diameter_mm.includes(`< ${diameter.max}`) && texts.diameter_mm.includes(`got ${diameter.max + 0.3}`), `d's error: "${texts.diameter_mm}"`);
  check(texts.end_time_s.includes("> 0") && texts.end_time_s.includes("got 0"), `the end time's error: "${texts.end_time_s}"`);
  for (const name of Object.keys(wrong)) {
    check((await page.locator(`#f-${name}`).getAttribute("aria-invalid")) === "true", `${name} is not marked invalid`);
    // Beside its field: in the field's own box, under its input, and said once (the "sends" hint is hidden).
    const place = await page.evaluate((n) => {
      const input = document.getElementById(`f-${n}`);
      const error = document.getElementById(`err-${n}`);
      const sent = document.getElementById(`sent-${n}`);
      return { same: input.closest(".field") === error.closest(".field"), below: error.getBoundingClientRect().top >= input.getBoundingClientRect().bottom,
        gap: error.getBoundingClientRect().top - input.getBoundingClientRect().bottom, sentShown: sent ? !sent.hidden : false };
    }, name);
    check(place.same && place.below && place.gap < 60 && !place.sentShown, `${name}'s error is not beside its input: ${JSON.stringify(place)}`);
  }
  const others = await page.locator(".field-error").evaluateAll((els) => els.filter((e) => e.textContent.trim()).map((e) => e.id));
  check(others.length === 3, `errors shown: ${others}`);
  check(((await api("/api/runs")).json?.runs ?? []).length === before, "a run started with three wrong fields");
  log(`three wrong fields refused at once, each beside its field: ${Object.values(texts).map((t) => `"${t}"`).join(", ")}`);

  // The preview's geometry is the answer's (its base's layout), and a base without it is refused by name.
  const base = defaults.base;
  for (const k of LAYOUT_KEYS) check(base[k] !== undefined, `GET /api/defaults's base has no ${k}`);
  const layout = await page.evaluate(async (b) => {
    const { geometryFromBase } = await import("/preview.js");
    const without = {};
    for (const k of ["length_mm", "throat_centre_mm", "throat_length_mm", "capsule_centre_mm"]) {
      const { [k]: _, ...rest } = b;
      without[k] = geometryFromBase(rest).error ?? null;
    }
    return { ok: geometryFromBase(b), without, bad: geometryFromBase({ ...b, capsule_centre_mm: [0.45] }).error ?? null };
  }, base);
  const g = layout.ok.geometry;
  check(g && g.lengthMm === base.length_mm && g.throatCentreMm === base.throat_centre_mm &&
    g.throatLengthMm === base.throat_length_mm && g.heightMm === base.height_mm && g.gapMm === base.throat_gap_mm &&
    JSON.stringify(g.capsuleCentreMm) === JSON.stringify(base.capsule_centre_mm),
  `geometryFromBase of the answer: ${JSON.stringify(layout.ok)}`);
  for (const [k, error] of Object.entries(layout.without)) {
    check(error?.includes(k), `geometryFromBase without ${k}: ${JSON.stringify(error)}`);
  }
  check(layout.bad?.includes("capsule_centre_mm"), `geometryFromBase with a one-number capsule centre: ${layout.bad}`);

  // The preview: the walls and the throat to scale, where the answer puts them.
  const gap = base.throat_gap_mm;
  const h = base.height_mm;
  const xc = base.throat_centre_mm;
  const upstream = Math.max(0.05, (xc - base.throat_length_mm / 2) / 2); // halfway from the inlet to the throat
  const after = (xc + base.throat_length_mm / 2 + base.length_mm) / 2; // halfway from the throat to the outlet
  check(await previewNear(page, xc, gap / 2, WALL_RGB) < 40, `no wall at the throat's gap (x = ${xc}, y = ${gap / 2} mm)`);
  check(await previewNear(page, xc, -gap / 2, WALL_RGB) < 40, `no wall at the throat's gap (x = ${xc}, y = ${-gap / 2} mm)`);
  check(await previewNear(page, upstream, h / 2, WALL_RGB) < 40, `no wall at y = H/2 before the throat (x = ${upstream} mm)`);
  check(await previewNear(page, base.length_mm - 0.02, h / 2, WALL_RGB) < 40, `no wall at y = H/2 at the outlet (x = ${base.length_mm} mm)`);
  const edge = await page.evaluate((L) => {
    const c = document.querySelector("#preview");
    return { outlet: window.capflow.previewPx(L, 0)[0], inlet: window.capflow.previewPx(0, 0)[0], width: c.clientWidth };
  }, base.length_mm);
  check(Math.abs(edge.inlet + edge.outlet - edge.width) < 1,
    `the preview's channel, 0 to ${base.length_mm} mm, spans ${edge.inlet}–${edge.outlet} px of a ${edge.width} px canvas: not centred`);
  const y = (gap / 2 + h / 2) / 2; // between the throat's wall and H/2: solid in the throat, fluid elsewhere
  const fluid = await page.evaluate(([ax, tx, my]) => {
    const c = document.querySelector("#preview");
    const dpr = c.width / c.clientWidth;
    const at = (x, yy) => Array.from(c.getContext("2d").getImageData(Math.round(x * dpr), Math.round(yy * dpr), 1, 1).data);
    return { after: at(...window.capflow.previewPx(ax, my)), throat: at(...window.capflow.previewPx(tx, my)) };
  }, [after, xc, y]);
  check(JSON.stringify(fluid.after) !== JSON.stringify(fluid.throat),
    `y = ${y} mm is painted the same in the throat (the wall's solid) as after it (the fluid): ${fluid.after}`);
  const start = base.capsule_centre_mm;

  // The capsule of each d at its start, redrawn as d is typed.
  for (const d of [0.6, 0.8]) {
    await page.locator("#f-diameter_mm").fill(String(d));
    const p = await waitFor(`the preview of d = ${d} mm`, async () => {
      const v = await page.evaluate(() => window.capflow.preview());
      return v?.fits && v.note.startsWith(`d = ${d} mm fits: its centre starts at x = ${start[0]} mm`) ? v : null;
    }, 5000);
    await page.waitForTimeout(100);
    const rim = await previewNear(page, start[0] + d / 2, start[1], FITS_RGB);
    check(rim < 40, `d = ${d} mm: no capsule rim at x = ${start[0] + d / 2} mm (closest colour off by ${rim})`);
    const beyond = await previewNear(page, start[0] + d / 2 + 0.08, start[1], FITS_RGB, 1);
    check(beyond > 60, `d = ${d} mm: the capsule's colour beyond its rim`);
    log(`preview d = ${d} mm: rim drawn at x = ${start[0] + d / 2} mm, "${p.note}"`);
  }
  const tooBig = diameter.max + 0.3;
  await page.locator("#f-diameter_mm").fill(String(tooBig));
  const bad = await waitFor("the preview of a capsule that does not fit", async () => {
    const v = await page.evaluate(() => window.capflow.preview());
    return v && !v.fits && v.note.includes("does not fit") ? v : null;
  }, 5000);
  await page.waitForTimeout(100);
  check(await previewNear(page, start[0] + tooBig / 2, start[1], BAD_RGB, 2.5) < 40, `d = ${tooBig} mm is not drawn in the error colour`);
  check(await page.locator("#preview-note").isVisible(), "the preview's note is not visible");
  log(`preview d = ${tooBig} mm: drawn dashed in the error colour, "${bad.note}"`);

  // Back to the defaults for the rest of the test.
  for (const name of Object.keys(wrong)) {
    await page.locator(`#f-${name}`).fill(String(defaults.fields.find((f) => f.name === name).default));
  }
}
