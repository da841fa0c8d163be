// The channel view's streamlines, called by e2e.mjs after the fields' checks, on the run's last kept frame.
//
// First `traceStreamline` of /view.js on fields known exactly: a rigid rotation keeps its line on its circle
// (within 1e-5 of the radius) until the step budget, a uniform flow in a box gives a straight line, evenly
// spaced, that stops at both ends of the box, and a fluid at rest gives no line. Then on the frame, with the option
// "streamlines" on: one line per seed, the seeds spread evenly across the inlet; every point of every line is
// inside the channel (between the frame's mesh's lower and upper walls at its x, computed here from the nodes);
// the points are a step apart; the line's tangent (through its neighbours) is the direction of the velocity the
// view interpolates there (`window.capflow.velocityAt`) within 3 degrees at every point; near the inlet, where the
// inflow is Poiseuille's, each line keeps its height (within 1 % of H over the first 0.25 mm); the lines leave
// through the inlet upstream and the middle ones through the outlet downstream. On the canvas, the points of the
// lines are drawn in the streamline colour (a pixel at least halfway from the field's colour to it, as a thin
// antialiased line's are) with the option on, and nowhere near it with the option off.

/** After two animation frames every draw the page had asked for has happened. */
function drawn(page) {
  return page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

/** traceStreamline on fields whose streamlines are known, in the page. */
function pureChecksInPage() {
  return import("/view.js").then(({ traceStreamline }) => {
    const rotation = (x, y) => (Math.hypot(x, y) < 1 ? [-y, x] : null);
    const circle = traceStreamline(rotation, [0.5, 0], { step: 0.01, maxSteps: 200 });
    const radiusError = Math.max(...circle.points.map(([x, y]) => Math.abs(Math.hypot(x, y) - 0.5)));
    const box = (x, y) => (x >= 0 && x <= 1 && Math.abs(y) <= 1 ? [3, 0] : null);
    const straight = traceStreamline(box, [0.5, 0.2], { step: 0.01 });
    const gaps = straight.points.slice(1).map(([x], k) => x - straight.points[k][0]);
    const still = traceStreamline(() => [0, 0], [0.1, 0.1], { step: 0.01, minSpeed: 1e-9 });
    return {
      circle: { n: circle.points.length, stops: circle.stops, radiusError },
      straight: {
        stops: straight.stops, flat: straight.points.every(([, y]) => y === 0.2),
        first: straight.points[0][0], last: straight.points[straight.points.length - 1][0],
        gapError: Math.max(...gaps.map((g) => Math.abs(g - 0.01))),
      },
      still: { n: still.points.length, stops: still.stops },
    };
  });
}

/** The frame's streamlines against its mesh and velocity, evaluated in the page. */
function frameChecksInPage() {
  const { step, lines } = window.capflow.streamlines();
  const { cols, rows, nodes } = window.capflow.frameData();
  const xMin = nodes[0];
  const xMax = nodes[2 * (cols - 1)];
  // The walls at x: the lowest and highest node rows, linear between node columns.
  const walls = (x) => {
    let i = 0;
    while (i < cols - 2 && nodes[2 * (i + 1)] < x) i += 1;
    const xa = nodes[2 * i];
    const xb = nodes[2 * (i + 1)];
    const t = Math.min(1, Math.max(0, (x - xa) / (xb - xa)));
    const y = (j) => (1 - t) * nodes[2 * (i + cols * j) + 1] + t * nodes[2 * (i + 1 + cols * j) + 1];
    return [y(0), y(rows - 1)];
  };
  const inlet = walls(xMin);
  let outside = null;
  let worstAngle = 0;
  let worstAt = null;
  let worstGap = 0;
  let worstDrift = 0;
  let angles = 0;
  const perLine = lines.map(({ seed, points, stops }) => {
    let drift = 0;
    points.forEach(([x, y], k) => {
      const [lo, hi] = walls(x);
      if ((y < lo - 1e-9 || y > hi + 1e-9) && !outside) outside = { x, y, lo, hi };
      if (k > 0) worstGap = Math.max(worstGap, Math.abs(Math.hypot(x - points[k - 1][0], y - points[k - 1][1]) - step));
      if (x <= xMin + 0.25) drift = Math.max(drift, Math.abs(y - seed[1]));
      if (k === 0 || k === points.length - 1) return;
      const tx = points[k + 1][0] - points[k - 1][0];
      const ty = points[k + 1][1] - points[k - 1][1];
      const u = window.capflow.velocityAt(x, y);
      const cos = (tx * u[0] + ty * u[1]) / (Math.hypot(tx, ty) * Math.hypot(u[0], u[1]));
      const angle = (Math.acos(Math.min(1, Math.max(-1, cos))) * 180) / Math.PI;
      angles += 1;
      if (angle > worstAngle) {
        worstAngle = angle;
        worstAt = [x, y];
      }
    });
    worstDrift = Math.max(worstDrift, drift);
    const end = points[points.length - 1];
    return { seed, n: points.length, stops, start: points[0], end, drift };
  });
  return { step, xMin, xMax, inlet, outside, worstAngle, worstAt, angles, worstGap, worstDrift, perLine };
}

/**
 * The closest colour to `rgb` (sum of channel differences) within 1 CSS px of each of the lines' points that is
 * `every`th along its line and clear of the capsules' outlines (their white rim), on the channel canvas.
 */
function colourAtPointsInPage([rgb, every]) {
  const canvas = document.querySelector("#channel");
  const dpr = canvas.width / canvas.clientWidth;
  const ctx = canvas.getContext("2d");
  const outlines = window.capflow.snapshot().capsuleOutlines.map((xy) => {
    const px = [];
    for (let k = 0; k < xy.length; k += 2) px.push(window.capflow.toPx(xy[k], xy[k + 1]));
    return px;
  });
  const nearCapsule = ([x, y]) => outlines.some((o) => o.some(([a, b]) => Math.hypot(a - x, b - y) < 6));
  const out = [];
  for (const { points } of window.capflow.streamlines().lines) {
    for (let k = every; k < points.length - every; k += every) {
      const p = window.capflow.toPx(...points[k]);
      if (nearCapsule(p)) continue;
      const x0 = Math.floor((p[0] - 1) * dpr);
      const y0 = Math.floor((p[1] - 1) * dpr);
      const size = Math.ceil(2 * dpr) + 1;
      const d = ctx.getImageData(x0, y0, size, size).data;
      let best = Infinity;
      for (let i = 0; i < d.length; i += 4) {
        best = Math.min(best, Math.abs(d[i] - rgb[0]) + Math.abs(d[i + 1] - rgb[1]) + Math.abs(d[i + 2] - rgb[2]));
      }
      out.push(best);
    }
  }
  return out;
}

export async function streamlineChecks({ page, snap, check, log, waitFor }) {
  const pure = await page.evaluate(pureChecksInPage);
  check(pure.circle.n === 401 && pure.circle.stops.join() === "budget,budget" && pure.circle.radiusError < 1e-5,
    `a rigid rotation's streamline: ${JSON.stringify(pure.circle)}`);
  check(pure.straight.stops.join() === "outside,outside" && pure.straight.flat && pure.straight.gapError < 1e-9 &&
    pure.straight.first < 0.01 + 1e-9 && pure.straight.last > 0.99 - 1e-9,
  `a uniform flow's streamline: ${JSON.stringify(pure.straight)}`);
  check(pure.still.n === 1 && pure.still.stops.join() === "slow,slow", `a fluid at rest: ${JSON.stringify(pure.still)}`);
  log(`traceStreamline: a rotation's line stays on its circle within ${pure.circle.radiusError.toExponential(1)}, ` +
    "a uniform flow's is straight and stops at the box, a fluid at rest has none");

  // The last kept frame (fields.mjs left it shown), with only the field under the lines.
  const t = (await snap()).timeline;
  check(t.shown && t.shown.index === t.count - 1, `the last kept frame is not shown: ${JSON.stringify(t.shown)}`);
  const box = page.locator("#opt-streamlines");
  check(!(await box.isChecked()), "the streamlines are on by default");
  const trail = await page.locator("#opt-trail").isChecked();
  await page.locator("#opt-arrows").uncheck();
  await page.locator("#opt-trail").uncheck();
  await page.locator("#opt-membrane").selectOption("plain");
  await page.mouse.move(2, 2);
  await page.locator("#channel").focus();
  await page.keyboard.press("Escape");
  await box.check();
  await drawn(page);

  const f = await page.evaluate(frameChecksInPage);
  const n = f.perLine.length;
  check(n === 12, `${n} streamlines, not 12`);
  const h = f.inlet[1] - f.inlet[0];
  f.perLine.forEach(({ seed }, k) => {
    const want = f.inlet[0] + ((k + 0.5) / n) * h;
    check(seed[0] === f.xMin && Math.abs(seed[1] - want) < 1e-9, `seed ${k} at ${seed}, not (${f.xMin}, ${want})`);
  });
  check(!f.outside, `a streamline point outside the channel: ${JSON.stringify(f.outside)}`);
  check(f.worstGap < 1e-6 * f.step + 1e-12, `the points are not a step (${f.step} mm) apart: off by ${f.worstGap} mm`);
  check(f.angles > 1000 && f.worstAngle < 3,
    `a streamline's tangent is ${f.worstAngle.toFixed(2)} degrees off the velocity at ${JSON.stringify(f.worstAt)} mm`);
  check(f.worstDrift < 0.01 * h, `near the inlet a streamline moves ${f.worstDrift} mm across (1 % of H is ${0.01 * h} mm)`);
  for (const line of f.perLine) {
    check(line.stops[0] === "outside" && line.start[0] < f.xMin + f.step, `a line does not start at the inlet: ${JSON.stringify(line)}`);
  }
  const middle = f.perLine.slice(n / 2 - 2, n / 2 + 2);
  for (const line of middle) {
    check(line.stops[1] === "outside" && line.end[0] > f.xMax - 2 * f.step, `a middle line does not reach the outlet: ${JSON.stringify(line)}`);
  }
  log(`${n} streamlines from the inlet, ${f.perLine.reduce((a, l) => a + l.n, 0)} points a ${f.step} mm step apart, ` +
    `all inside the walls; tangent within ${f.worstAngle.toFixed(3)} degrees of the velocity over ${f.angles} points; ` +
    `at most ${f.worstDrift.toExponential(2)} mm across over the inlet's first 0.25 mm; ends: ` +
    `${f.perLine.map((l) => `${l.end[0].toFixed(2)}(${l.stops[1]})`).join(" ")}`);

  // The canvas: the lines' colour at their points with the option on, not with it off.
  const rgb = await page.evaluate(async () => {
    const { STREAMLINE_COLOR } = await import("/view.js");
    return [1, 3, 5].map((k) => parseInt(STREAMLINE_COLOR.slice(k, k + 2), 16));
  });
  const on = await page.evaluate(colourAtPointsInPage, [rgb, 25]);
  await box.uncheck();
  await drawn(page);
  const off = await page.evaluate(colourAtPointsInPage, [rgb, 25]);
  check(on.length > 50 && on.length === off.length, `${on.length} sampled points on, ${off.length} off`);
  // A thin antialiased line covers the pixel its centre crosses by more than half, so there the colour is at
  // least halfway from the field's to the line's; off, no pixel near a point is anywhere near it (the maps have
  // no white).
  const drawnOn = on.filter((d, k) => d <= 0.5 * off[k]).length;
  const nearOff = off.filter((d) => d < 150).length;
  check(drawnOn >= 0.95 * on.length,
    `only ${drawnOn} of ${on.length} streamline points are at least halfway to its colour with the option on`);
  check(nearOff === 0, `${nearOff} of ${off.length} streamline points are near its colour with the option off`);
  const median = (a) => [...a].sort((x, y) => x - y)[a.length >> 1];
  log(`canvas: ${drawnOn} of ${on.length} sampled points at least halfway to the streamline colour ${rgb} with the ` +
    `option on (median distance ${median(on)}, off ${median(off)}), none near it with the option off`);
  // The lines back on, over the arrows and the trail as they were, for the screenshot.
  await box.check();
  await page.locator("#opt-arrows").check();
  await page.locator("#opt-trail").setChecked(trail);
  await drawn(page);
}
