// The channel's fields, membrane colours and centroid trail, checked in the page. e2e.mjs calls `fieldChecks` once
// its run has ended and the timeline checks are done; it first moves the timeline to the last kept frame (where
// the capsule is deformed, so its p_c and its tensions are not zero).
//
// Checked: the frame carries the elements' own pressures and the page draws from them; with a typed pressure range,
// a pixel just inside the membrane is the colour map's colour of the element's linear pressure plus p_c there and
// a pixel just outside the colour of the element's pressure alone (within 1 entry), both evaluated here from the
// frame's arrays with this file's own element search, and the probe reads the same values there; the field select
// changes the colour bar's label, the words under it, the typed range's unit and the probe's readout to speed
// (mm/s) and vorticity (1/s), each field keeping its own typed range; the vorticity's robust range is symmetric
// about 0 and the canvas under the probe is the diverging map's colour of the probe's vorticity; the membrane
// option "tension" replaces the plain membrane's colour by the tension map's, the segments of the lowest and highest
// tension in the map's end colours, and its colour bar's words give the frame's lowest and highest tension, those
// of the frame's header; the centroid trail draws the first capsule's path over the frames seen up to the shown one.

/** After two animation frames every draw the page had asked for has happened. */
function drawn(page) {
  return page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

/** The colour map's entry for v on [lo, hi], as the page's colorIndex (scale.js) computes it. */
function colorIndex(v, lo, hi) {
  return Math.max(0, Math.min(255, Math.round(((v - lo) * 255) / (hi - lo))));
}

/** The RGB of the channel canvas at device pixel (ix, iy), and the colour maps of /view.js. */
function devicePixel(page, ix, iy) {
  return page.evaluate(async ([x, y]) => {
    const v = await import("/view.js");
    const d = document.querySelector("#channel").getContext("2d").getImageData(x, y, 1, 1).data;
    return {
      rgb: [d[0], d[1], d[2]], viridis: Array.from(v.COLORMAP), diverging: Array.from(v.DIVERGING),
      tension: Array.from(v.TENSION_COLORMAP),
    };
  }, [ix, iy]);
}

const distance = (rgb, lut, k) => Math.max(...[0, 1, 2].map((c) => Math.abs(rgb[c] - lut[3 * k + c])));

/** The entry within `spread` of `k` nearest to rgb, and how far it is (the largest channel difference). */
function nearestEntry(rgb, lut, k, spread = 1) {
  let best = { k: -1, d: Infinity };
  for (let m = Math.max(0, k - spread); m <= Math.min(255, k + spread); m++) {
    const d = distance(rgb, lut, m);
    if (d < best.d) best = { k: m, d };
  }
  return best;
}

/**
 * Runs in the page: two points at pixel centres 4 px either side of the first capsule's front segment, with the
 * pressure there evaluated from the frame's arrays (the element found by its own boundary polygon through its 8
 * outer nodes, the element's linear pressure, p_c added inside the outline).
 */
function jumpPointsInPage() {
  const cf = window.capflow;
  const d = cf.frameData();
  const s = cf.snapshot();
  if (!d || !d.arrays.element_pressure_pa || s.capsuleOutlines.length === 0) return { error: "no element pressure or capsule" };
  const dpr = window.devicePixelRatio || 1;
  const outline = s.capsuleOutlines[0];
  const pc = d.header.capsules[0].pressure_jump_pa;
  const inside = (x, y, xy) => {
    let r = false;
    for (let k = 0, m = xy.length - 2; k < xy.length; m = k, k += 2) {
      if ((xy[k + 1] > y) !== (xy[m + 1] > y) && x < ((xy[m] - xy[k]) * (y - xy[k + 1])) / (xy[m + 1] - xy[k + 1]) + xy[k]) r = !r;
    }
    return r;
  };
  const ep = d.arrays.element_pressure_pa;
  const node = (n) => [d.nodes[2 * n], d.nodes[2 * n + 1]];
  const elementPressure = (x, y) => {
    for (let e = 0; e < d.elements.length; e++) {
      const el = d.elements[e];
      const ring = [0, 1, 2, 5, 8, 7, 6, 3].flatMap((a) => node(el[a]));
      if (!inside(x, y, ring)) continue;
      const [x4, y4] = node(el[4]);
      return { e, p: ep[3 * e] + ep[3 * e + 1] * (x - x4) + ep[3 * e + 2] * (y - y4) };
    }
    return null;
  };
  // The front segment: its midpoint furthest downstream; the outline is counter-clockwise, so (dy, -dx) is outward.
  const n = outline.length / 2;
  let front = 0;
  for (let k = 0; k < n; k++) {
    const mx = (outline[2 * k] + outline[2 * ((k + 1) % n)]) / 2;
    if (mx > (outline[2 * front] + outline[2 * ((front + 1) % n)]) / 2) front = k;
  }
  const [ax, ay, bx, by] = [outline[2 * front], outline[2 * front + 1], outline[2 * ((front + 1) % n)], outline[2 * ((front + 1) % n) + 1]];
  const len = Math.hypot(bx - ax, by - ay);
  const [nx, ny] = [(by - ay) / len, -(bx - ax) / len];
  const pxPerMm = cf.toPx(1, 0)[0] - cf.toPx(0, 0)[0];
  const delta = 4 / pxPerMm;
  const at = (sign) => {
    const [px, py] = cf.toPx((ax + bx) / 2 + sign * delta * nx, (ay + by) / 2 + sign * delta * ny);
    const ix = Math.floor(px * dpr);
    const iy = Math.floor(py * dpr);
    const [x, y] = cf.toMm((ix + 0.5) / dpr, (iy + 0.5) / dpr);
    const element = elementPressure(x, y);
    const isInside = inside(x, y, outline);
    return { x, y, ix, iy, cssX: (ix + 0.5) / dpr, cssY: (iy + 0.5) / dpr, element, isInside,
      p: element ? element.p + (isInside ? pc : 0) : null };
  };
  return { pc, inner: at(-1), outer: at(1), pxPerMm, dpr, elementPressure: s.elementPressure };
}

export async function fieldChecks({ page, snap, check, log, waitFor }) {
  const fieldSelect = page.locator("#opt-field");
  const scaleSelect = page.locator("#opt-scale");
  const min = page.locator("#range-min");
  const max = page.locator("#range-max");
  const channel = page.locator("#channel");

  // The last kept frame, with the arrows, the probe and the trail off the canvas.
  await page.locator("#tl-slider").focus();
  await page.keyboard.press("End");
  await waitFor("the last kept frame on the channel", async () => {
    const t = (await snap()).timeline;
    return t.shown && t.shown.index === t.count - 1 && !t.shown.loading;
  }, 15000, async () => JSON.stringify((await snap()).timeline));
  await page.locator("#opt-arrows").uncheck();
  await page.locator("#opt-trail").uncheck();
  await page.locator("#opt-membrane").selectOption("plain");
  await fieldSelect.selectOption("pressure");
  await page.mouse.move(2, 2);
  await channel.focus();
  await page.keyboard.press("Escape");
  await drawn(page);

  // The Laplace jump, exactly at the membrane.
  const j = await page.evaluate(jumpPointsInPage);
  check(!j.error, `jump points: ${j.error}`);
  check(j.elementPressure, "the page does not draw the pressure from the frame's element pressures");
  check(Number.isFinite(j.pc) && j.pc !== 0, `the capsule's pressure_jump_pa is ${j.pc}`);
  check(j.inner.isInside && !j.outer.isInside && j.inner.element && j.outer.element,
    `the points either side of the membrane are not inside and outside it in the fluid: ${JSON.stringify(j)}`);
  const margin = 0.25 * Math.abs(j.pc);
  const lo = Math.min(j.inner.p, j.outer.p) - margin;
  const hi = Math.max(j.inner.p, j.outer.p) + margin;
  await scaleSelect.selectOption("typed");
  await min.fill(lo.toPrecision(9));
  await max.fill(hi.toPrecision(9));
  await waitFor("the typed pressure range", async () => {
    await drawn(page);
    const s = (await snap()).scale;
    return s.typed && s.range[0] === Number(lo.toPrecision(9)) && s.range[1] === Number(hi.toPrecision(9)) && s.field === "pressure";
  }, 5000, async () => JSON.stringify((await snap()).scale));
  const range = [Number(lo.toPrecision(9)), Number(hi.toPrecision(9))];
  const side = async (pt, what) => {
    const { rgb, viridis } = await devicePixel(page, pt.ix, pt.iy);
    const k = colorIndex(pt.p, range[0], range[1]);
    const best = nearestEntry(rgb, viridis, k, 1);
    check(best.d <= 2, `${what} the membrane at (${pt.x.toFixed(4)}, ${pt.y.toFixed(4)}) mm: p = ${pt.p} Pa is entry ${k} ` +
      `on ${range} Pa, the canvas is rgb(${rgb}), ${best.d} off the nearest entry within 1`);
    return k;
  };
  const kIn = await side(j.inner, "inside");
  const kOut = await side(j.outer, "outside");
  const jumpEntries = (255 * j.pc) / (range[1] - range[0]);
  check(Math.abs(kIn - kOut - jumpEntries) <= 2 && Math.abs(jumpEntries) > 20,
    `the jump across the membrane is ${kIn - kOut} entries, p_c = ${j.pc} Pa is ${jumpEntries.toFixed(1)}`);
  // The probe reads what the pixels are coloured by (the pointer on the inside pixel's centre).
  const box = await channel.boundingBox();
  for (const pt of [j.inner, j.outer]) {
    await page.mouse.move(box.x + pt.cssX, box.y + pt.cssY);
    const probe = await waitFor("the probe on the point", async () => (await snap()).probe, 5000);
    const entry = colorIndex(probe.sample.p, range[0], range[1]);
    check(Math.abs(entry - colorIndex(pt.p, range[0], range[1])) <= 1,
      `the probe at (${probe.x}, ${probe.y}) mm reads p = ${probe.sample.p} Pa, the element field there is ${pt.p} Pa`);
  }
  log(`the Laplace jump at the membrane: p_c = ${j.pc.toPrecision(4)} Pa; inside p = ${j.inner.p.toPrecision(6)} Pa ` +
    `(entry ${kIn}), outside ${j.outer.p.toPrecision(6)} Pa (entry ${kOut}) on ${range[0].toPrecision(4)} to ` +
    `${range[1].toPrecision(4)} Pa: the canvas matches both within 1 entry, and the probe reads them`);
  const pressureTyped = [await min.inputValue(), await max.inputValue()];

  // The field select: the colour bar, the words under it, the typed range's unit and the probe name the field.
  await page.mouse.move(2, 2);
  const labelled = async (field, legend, re, unit) => {
    await fieldSelect.selectOption(field);
    const s = await waitFor(`the ${field} label`, async () => {
      await drawn(page);
      const v = await snap();
      return v.legendLabel === legend && re.test(v.scale.label) ? v : null;
    }, 5000, async () => JSON.stringify({ legend: (await snap()).legendLabel, label: (await snap()).scale.label }));
    check(s.typedUnits.every((u) => u === unit), `the typed range's unit for ${field} is ${s.typedUnits}`);
    return s;
  };
  const speed = await labelled("speed", "|u| (mm/s)", /^\|u\| from \S+ to \S+ mm\/s: typed/, "mm/s");
  check(speed.scale.range[0] !== range[0] || speed.scale.range[1] !== range[1],
    `the speed's typed range is the pressure's: ${speed.scale.range}`);
  await scaleSelect.selectOption("frame");
  const speedFrame = await labelled("speed", "|u| (mm/s)", /^\|u\| from \S+ to \S+ mm\/s: 2–98 % of the fluid/, "mm/s");
  const vort = await labelled("vorticity", "ω (1/s)", /^ω from \S+ to \S+ 1\/s: −\/\+ 98 % of \|ω\| of the fluid outside the capsules in this frame/, "1/s");
  check(vort.scale.range[0] === -vort.scale.range[1] && vort.scale.range[1] > 0,
    `the vorticity's robust range is not symmetric about 0: ${vort.scale.range}`);
  log(`field select: "${speedFrame.scale.label}"; "${vort.scale.label}"`);

  // The vorticity under the probe (the pointer on a pixel's centre, in the fluid clear of the capsule, where
  // the shear is strong: 0.6 of the way from the axis to the upper wall) against the diverging map.
  const spot = await page.evaluate(() => {
    const cf = window.capflow;
    const s = cf.snapshot();
    const d = cf.frameData();
    const dpr = window.devicePixelRatio || 1;
    const clear = (x, y) => s.capsuleOutlines.every((xy) => {
      let r = false;
      for (let k = 0; k < xy.length; k += 2) if (Math.hypot(xy[k] - x, xy[k + 1] - y) < 0.15) return false;
      for (let k = 0, m = xy.length - 2; k < xy.length; m = k, k += 2) {
        if ((xy[k + 1] > y) !== (xy[m + 1] > y) && x < ((xy[m] - xy[k]) * (y - xy[k + 1])) / (xy[m + 1] - xy[k + 1]) + xy[k]) r = !r;
      }
      return !r;
    });
    const top = d.nodes.length / 2 - d.cols; // the upper wall's first node
    for (const x of [3.3, 3.7, 2.9, 4.0, 0.8, 2.5]) {
      let i = 0;
      while (i < d.cols - 1 && d.nodes[2 * (i + 1)] <= x) i += 1;
      const y = 0.6 * d.nodes[2 * (top + i) + 1];
      if (!clear(x, y)) continue;
      const [px, py] = cf.toPx(x, y);
      const ix = Math.floor(px * dpr);
      const iy = Math.floor(py * dpr);
      return { ix, iy, cssX: (ix + 0.5) / dpr, cssY: (iy + 0.5) / dpr };
    }
    return null;
  });
  check(spot, "no point for the vorticity probe clear of the capsule");
  await page.mouse.move(box.x + spot.cssX, box.y + spot.cssY);
  const probe = await waitFor("the vorticity probe", async () => {
    const p = (await snap()).probe;
    return p?.sample?.field === "vorticity" ? p : null;
  }, 5000);
  const probeText = (await snap()).probeText;
  check(/vorticity ω = \S+ 1\/s;.*p = .* Pa.*\|u\| = .* mm\/s/.test(probeText), `the probe's readout: "${probeText}"`);
  const w = probe.sample.vorticity;
  check(Number.isFinite(w) && w !== 0, `the vorticity at the probe is ${w} 1/s`);
  const vorticityColour = async (lo, hi, what) => {
    const { rgb, diverging } = await devicePixel(page, spot.ix, spot.iy);
    const k = colorIndex(w, lo, hi);
    const best = nearestEntry(rgb, diverging, k, 1);
    check(best.d <= 2, `${what}: the vorticity at the probe (${probe.x.toFixed(4)}, ${probe.y.toFixed(4)}) mm, ${w} 1/s, is ` +
      `entry ${k} on ${lo} to ${hi} 1/s; the canvas is rgb(${rgb}), ${best.d} off the diverging map's nearest within 1`);
    return { k, best };
  };
  const robust = await vorticityColour(...vort.scale.range, "robust range");
  // The robust range is set by the throat's walls, so the probe's colour may sit near the map's middle; a typed
  // range symmetric about 0 at 1.6 |omega| puts it well into its half of the map (blue below 0, red above).
  const a = Number((1.6 * Math.abs(w)).toPrecision(6));
  await scaleSelect.selectOption("typed");
  await min.fill(String(-a));
  await max.fill(String(a));
  await waitFor("the typed vorticity range", async () => {
    await drawn(page);
    const v = await snap();
    return v.scale.typed && v.scale.range[0] === -a && v.scale.range[1] === a && /^ω from \S+ to \S+ 1\/s: typed/.test(v.scale.label);
  }, 5000, async () => JSON.stringify((await snap()).scale));
  const typedW = await vorticityColour(-a, a, "typed range");
  check(Math.abs(typedW.k - 127.5) > 60 && (typedW.k > 127.5) === (w > 0),
    `on -${a} to ${a} 1/s the vorticity ${w} 1/s is entry ${typedW.k}, not in its half of the map`);
  log(`vorticity probe: "${probeText.trim()}"; the canvas is the diverging map's entry ${robust.best.k} on the robust ` +
    `range (expected ${robust.k}) and ${typedW.best.k} on -${a} to ${a} 1/s (expected ${typedW.k})`);
  await scaleSelect.selectOption("frame");

  // Back to pressure: its own typed range is kept.
  await fieldSelect.selectOption("pressure");
  await scaleSelect.selectOption("typed");
  check((await min.inputValue()) === pressureTyped[0] && (await max.inputValue()) === pressureTyped[1],
    `the pressure's typed range is not kept across fields: ${await min.inputValue()} to ${await max.inputValue()}`);
  await scaleSelect.selectOption("frame");
  await page.mouse.move(2, 2);

  // The membrane coloured by tension: the plain colour goes, the segments take the tension map's colours, the
  // tension colour bar says the frame's lowest and highest tension.
  const plainPixels = async () => page.evaluate(() => {
    const c = document.querySelector("#channel");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let k = 0; k < d.length; k += 4) {
      if (Math.abs(d[k] - 0xc2) + Math.abs(d[k + 1] - 0x18) + Math.abs(d[k + 2] - 0x5b) < 60) n += 1;
    }
    return n;
  });
  await drawn(page);
  const plain = await plainPixels();
  check(plain > 30, `the plain membrane has ${plain} pixels of its colour`);
  await page.locator("#opt-membrane").selectOption("tension");
  const tension = await waitFor("the tension colour bar", async () => {
    await drawn(page);
    const s = await snap();
    return !s.tension.hidden && /^membrane tension T from/.test(s.tension.label) ? s : null;
  }, 5000, async () => JSON.stringify((await snap()).tension));
  const after = await plainPixels();
  check(after < plain / 10, `with the tension colours, ${after} pixels keep the plain membrane's colour (${plain} before)`);
  const caps = tension.shownHeader.capsules;
  const tMin = Math.min(...caps.map((c) => c.tension_min_n_per_m));
  const tMax = Math.max(...caps.map((c) => c.tension_max_n_per_m));
  const [barMin, barMax] = tension.tension.range;
  const tol = 1e-5 * Math.max(Math.abs(tMin), Math.abs(tMax)) + 1e-12;
  check(Math.abs(barMin - tMin) <= tol && Math.abs(barMax - tMax) <= tol,
    `the tension colour bar spans ${barMin} to ${barMax} N/m, the frame's header says ${tMin} to ${tMax} N/m`);
  const fmt4 = (v) => String(Number(v.toPrecision(4)) === 0 ? 0 : Number(v.toPrecision(4)));
  check(tension.tension.label.includes(`from ${fmt4(barMin)} to ${fmt4(barMax)} N/m`),
    `the tension colour bar's words "${tension.tension.label}" do not give ${fmt4(barMin)} to ${fmt4(barMax)} N/m`);
  const legendShown = await page.locator("#tension-legend").isVisible();
  check(legendShown, "the tension colour bar is not shown");
  // A sample of segments around the membrane, each at its spline piece's middle, in the tension map's colour of
  // the tensions there on the bar's range: the best of the 3 x 3 pixels there (the stroke is antialiased) within
  // 2 entries of those of the segments k - 4 .. k + 4 (the solver's membrane has hundreds of points, segments a
  // third of a pixel long, and where its tension varies from segment to segment a pixel shows several).
  const sample = await page.evaluate(() => {
    const cf = window.capflow;
    const xy = cf.snapshot().capsuleOutlines[0];
    const t = cf.frameData().arrays.capsule1_tension_n_per_m;
    const n = xy.length / 2;
    const p = (m) => [xy[2 * ((m + n) % n)], xy[2 * ((m + n) % n) + 1]];
    const dpr = window.devicePixelRatio || 1;
    const c = document.querySelector("#channel").getContext("2d");
    const out = [];
    for (let s = 0; s < 24; s++) {
      const k = Math.floor((s * n) / 24);
      // The Catmull-Rom piece's middle: (-p0 + 9 p1 + 9 p2 - p3) / 16.
      const [a, b, d, e] = [p(k - 1), p(k), p(k + 1), p(k + 2)];
      const [px, py] = cf.toPx(...[0, 1].map((i) => (-a[i] + 9 * b[i] + 9 * d[i] - e[i]) / 16));
      const pixels = [];
      for (let dy = -1; dy <= 1; dy++) {
        for (let dx = -1; dx <= 1; dx++) {
          const v = c.getImageData(Math.floor(px * dpr) + dx, Math.floor(py * dpr) + dy, 1, 1).data;
          pixels.push([v[0], v[1], v[2]]);
        }
      }
      out.push({ k, t: [-4, -3, -2, -1, 0, 1, 2, 3, 4].map((m) => t[(k + m + n) % n]), pixels });
    }
    return out;
  });
  const { tension: lut } = await devicePixel(page, 0, 0);
  const uniform = !(barMax > barMin);
  const scored = sample.map(({ k, t, pixels }) => {
    const es = t.map((v) => (uniform ? 128 : colorIndex(v, barMin, barMax)));
    const [eLo, eHi] = [Math.min(...es), Math.max(...es)];
    const mid = Math.round((eLo + eHi) / 2);
    const d = Math.min(...pixels.map((rgb) => nearestEntry(rgb, lut, mid, Math.ceil((eHi - eLo) / 2) + 2).d));
    return { k, e: es[4], span: eHi - eLo, d };
  });
  const good = scored.filter((x) => x.d <= 12);
  const entries = scored.map((x) => x.e);
  check(good.length >= 0.8 * scored.length, `of ${scored.length} membrane segments sampled, ${good.length} are drawn in ` +
    `the tension map's colour of their tension: ${JSON.stringify(scored)}`);
  check(uniform || Math.max(...entries) - Math.min(...entries) > 60,
    `the sampled segments' tensions span entries ${Math.min(...entries)} to ${Math.max(...entries)} only`);
  log(`membrane by tension: ${plain} plain-coloured pixels -> ${after}; "${tension.tension.label}" (header ` +
    `${tMin} to ${tMax} N/m); ${good.length} of ${scored.length} sampled segments in their tension's colour ` +
    `(entries ${Math.min(...entries)} to ${Math.max(...entries)})`);

  // The centroid trail: drawn, over the frames seen up to the shown one.
  const trailPixels = async () => page.evaluate(() => {
    const c = document.querySelector("#channel");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let k = 0; k < d.length; k += 4) {
      if (Math.abs(d[k] - 0xe6) + Math.abs(d[k + 1] - 0x51) + Math.abs(d[k + 2] - 0x00) < 50) n += 1;
    }
    return n;
  });
  const before = await trailPixels();
  await page.locator("#opt-trail").check();
  await drawn(page);
  const s = await snap();
  const withTrail = await trailPixels();
  const seen = s.trail.filter(([t]) => t <= s.shownHeader.time_s + 1e-9);
  check(s.trail.length >= 2 && seen.length >= 2, `the trail has ${s.trail.length} points, ${seen.length} up to the shown frame`);
  check(s.trail.every(([t], k) => k === 0 || t > s.trail[k - 1][0]), "the trail's times do not increase");
  const last = seen[seen.length - 1];
  const cap = s.shownHeader.capsules.find((c) => (c.capsule ?? 1) === 1);
  check(Math.abs(last[1] - cap.centroid_mm[0]) < 1e-9 && Math.abs(last[2] - cap.centroid_mm[1]) < 1e-9,
    `the trail ends at (${last[1]}, ${last[2]}) mm, the shown frame's centroid is ${cap.centroid_mm}`);
  check(withTrail > before + 10, `the trail adds ${withTrail - before} pixels of its colour`);
  log(`centroid trail: ${seen.length} points up to t = ${s.shownHeader.time_s} s, ${withTrail - before} pixels drawn`);

  // The defaults back for the screenshot, with the tension colours and the trail on to look at.
  await page.locator("#opt-arrows").check();
  await drawn(page);
}
