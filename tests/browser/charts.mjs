// The charts under the channel, checked against the run's log.csv and the no-capsule flow, called by e2e.mjs on
// the ended run (watched again: its charts are its log).
//
// The extra pressure drop: each point is the log's dp minus the no-capsule flow's (GET
// /api/reference/no-capsule for the run's ramp, interpolated linearly in Node) at the same time; the peak's dot
// is the largest of them, drawn in the run's colour where its time and value are, and its label gives that value
// in Pa (3 digits) and its time in s. The Taylor deformation and the largest and smallest tension: every point is
// the log's capsule1_taylor_deformation, _tension_max_n_per_m, _tension_min_n_per_m at that time, and sampled
// points are drawn in their series' colour. The area change on a log axis: the ticks are powers of ten, the
// largest |area change| is drawn in the run's colour at the height the log axis puts it (computed here from the
// axis's decades), and the note counts the negative and zero points as the data has them. Every y-axis label
// names its unit.

const CURRENT_RGB = [0xc2, 0x18, 0x5b];
const TENSION_MIN_RGB = [0x1f, 0x77, 0xb4];

/** Linear interpolation in ascending `xs`, or null outside. */
function interpolate(xs, ys, x) {
  const n = xs.length;
  if (n === 0 || x < xs[0] || x > xs[n - 1]) return null;
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (xs[mid] <= x) lo = mid;
    else hi = mid;
  }
  const dx = xs[hi] - xs[lo];
  const w = dx > 0 ? (x - xs[lo]) / dx : 0;
  return ys[lo] + w * (ys[hi] - ys[lo]);
}

/** Whether a pixel of `rgb` (within `tol` summed over channels) lies within `r` CSS px of (x, y) on a canvas. */
async function colourNear(page, selector, x, y, rgb, r = 2, tol = 60) {
  return page.evaluate(([sel, cx, cy, target, radius, tolerance]) => {
    const canvas = document.querySelector(sel);
    const dpr = canvas.width / canvas.clientWidth;
    const x0 = Math.max(0, Math.floor((cx - radius) * dpr));
    const y0 = Math.max(0, Math.floor((cy - radius) * dpr));
    const size = Math.ceil(2 * radius * dpr) + 1;
    const d = canvas.getContext("2d").getImageData(x0, y0, size, size).data;
    for (let k = 0; k < d.length; k += 4) {
      const diff = Math.abs(d[k] - target[0]) + Math.abs(d[k + 1] - target[1]) + Math.abs(d[k + 2] - target[2]);
      if (d[k + 3] > 200 && diff < tolerance) return true;
    }
    return false;
  }, [selector, x, y, rgb, r, tol]);
}

/** Each chart point has a log row at its time with the same value. */
function matchLog(check, series, time, values, what) {
  check(series.t.length > 0, `the ${what} chart has no points`);
  let j = 0;
  let worst = 0;
  for (let k = 0; k < series.t.length; k++) {
    const t = series.t[k];
    while (j < time.length - 1 && Math.abs(time[j + 1] - t) <= Math.abs(time[j] - t)) j += 1;
    check(Math.abs(time[j] - t) <= 1e-6 * Math.max(1, t), `the ${what} point at t = ${t} s has no log row`);
    const err = Math.abs(values[j] - series.v[k]);
    worst = Math.max(worst, err);
    check(err <= 1e-4 * Math.abs(values[j]) + 1e-9, `${what} at t = ${t} s: the chart has ${series.v[k]}, log.csv ${values[j]}`);
  }
  return worst;
}

export async function chartChecks({ page, snap, check, log, waitFor, csv, api, ramp }) {
  const time = csv.column("time_s");
  const dp = csv.column("pressure_drop_pa");
  await page.locator("#extra-chart").scrollIntoViewIfNeeded();
  await page.waitForTimeout(200);

  // Every axis names its unit.
  const labels = (await snap()).chartLabels;
  const units = { "dp-chart": "(Pa)", "extra-chart": "(Pa)", "area-chart": "(%", "taylor-chart": "(dimensionless)", "tension-chart": "(N/m)" };
  for (const [id, unit] of Object.entries(units)) {
    check(labels[id]?.includes(unit), `the ${id}'s y label "${labels[id]}" does not say ${unit}`);
  }

  // The extra pressure drop against the no-capsule flow of the same ramp.
  const ref = (await api(`/api/reference/no-capsule?ramp=${ramp}`)).json;
  check(Array.isArray(ref?.time_s) && ref.time_s.length > 1, `no no-capsule flow for the ramp ${ramp}`);
  const s = await waitFor("the extra pressure drop's points", async () => {
    const x = await snap();
    return x.extra.t.length > 0 && x.extra.t.length === x.dp.t.length - countOutside(x.dp.t, ref.time_s) ? x : null;
  }, 10000, async () => JSON.stringify((await snap()).extra.t.length));
  let expectedPeak = null;
  let j = 0;
  for (let k = 0; k < s.extra.t.length; k++) {
    const t = s.extra.t[k];
    while (j < time.length - 1 && Math.abs(time[j + 1] - t) <= Math.abs(time[j] - t)) j += 1;
    const want = dp[j] - interpolate(ref.time_s, ref.pressure_drop_pa, t);
    check(Math.abs(time[j] - t) <= 1e-6 * Math.max(1, t), `the extra dp point at t = ${t} s has no log row`);
    check(Math.abs(s.extra.v[k] - want) <= 1e-6 * Math.abs(dp[j]) + 1e-9,
      `extra dp at t = ${t} s: the chart has ${s.extra.v[k]} Pa, log.csv minus the no-capsule flow ${want} Pa`);
    if (expectedPeak === null || want > expectedPeak.v) expectedPeak = { t, v: want };
  }
  const peak = s.extraPeak;
  check(peak && Math.abs(peak.t - expectedPeak.t) < 1e-9 && Math.abs(peak.v - expectedPeak.v) <= 1e-6 * Math.abs(expectedPeak.v) + 1e-9,
    `the marked peak ${JSON.stringify(peak)} is not the largest dp - dp0 ${JSON.stringify(expectedPeak)}`);
  const peakText = `peak ${expectedPeak.v.toPrecision(3)} Pa at t = ${expectedPeak.t.toFixed(3)} s`;
  check(s.extraPeakText === peakText, `the peak's label is "${s.extraPeakText}", not "${peakText}"`);
  const at = await page.evaluate(([t, v]) => window.capflow.chartPx("extra", t, v), [expectedPeak.t, expectedPeak.v]);
  check(Math.abs(at[0] - peak.px) < 0.01 && Math.abs(at[1] - peak.py) < 0.01, `the peak's dot is at ${peak.px}, ${peak.py}, not ${at}`);
  // The dot's ring is white and its fill the run's colour: its centre has it.
  check(await colourNear(page, "#extra-chart", peak.px, peak.py, CURRENT_RGB, 1.5, 40), `no peak dot at ${peak.px}, ${peak.py} px`);
  log(`extra dp: ${s.extra.t.length} points = log.csv's dp minus the ${ramp} no-capsule flow; ${peakText}, its dot drawn`);

  // The Taylor deformation and the tensions, point for point against the log, and drawn.
  const pairs = [
    ["taylor", "#taylor-chart", s.taylor, "capsule1_taylor_deformation", CURRENT_RGB, null],
    ["tension", "#tension-chart", s.tensionMax, "capsule1_tension_max_n_per_m", CURRENT_RGB, null],
    ["tension", "#tension-chart", s.tensionMin, "capsule1_tension_min_n_per_m", TENSION_MIN_RGB, s.tensionMax],
  ];
  for (const [name, sel, series, column, rgb, above] of pairs) {
    matchLog(check, series, time, csv.column(column), column);
    const n = series.t.length;
    const px = (t, v) => page.evaluate(([c, tt, vv]) => window.capflow.chartPx(c, tt, vv), [name, t, v]);
    // The larger tension is drawn over the smaller: where they are within a line's width, the smaller is hidden.
    const visible = [];
    for (let k = 0; k < n; k++) {
      if (above && Math.abs((await px(above.t[k], above.v[k]))[1] - (await px(series.t[k], series.v[k]))[1]) < 4) continue;
      visible.push(k);
    }
    check(visible.length >= 6, `${column}: only ${visible.length} points not covered by another line`);
    let missing = 0;
    for (let q = 0; q < 12; q++) {
      const k = visible[Math.round((q * (visible.length - 1)) / 11)];
      const [x, y] = await px(series.t[k], series.v[k]);
      if (!(await colourNear(page, sel, x, y, rgb))) missing += 1;
    }
    check(missing === 0, `${column}: ${missing} of 12 sampled points not drawn in their colour`);
    log(`${column}: all ${n} points are the log's; 12 sampled points drawn in the series' colour`);
  }

  // The area change on a log axis of its size.
  await page.locator("#area-log").check();
  const lg = await waitFor("the area chart on a log axis", async () => {
    const x = await snap();
    return x.areaLog.on && x.areaLog.range && x.chartLabels["area-chart"].includes("log") ? x : null;
  }, 5000);
  await page.waitForTimeout(150);
  const after = await snap();
  const { areaLog } = after;
  check(areaLog.ticks.length >= 2 && areaLog.ticks.every((v) => Math.abs(Math.log10(v) - Math.round(Math.log10(v))) < 1e-9),
    `the log axis's ticks ${areaLog.ticks} are not powers of ten`);
  const a = lg.areaChange;
  const negative = a.v.filter((v) => v < 0).length;
  const zero = a.v.filter((v) => v === 0).length;
  check(areaLog.note.includes(`${negative} of ${a.v.length} points are negative`) && areaLog.note.includes(`${zero} exactly 0`),
    `the log axis's note "${areaLog.note}" does not count ${negative} negative and ${zero} zero of ${a.v.length} points`);
  let big = 0;
  for (let k = 1; k < a.v.length; k++) if (Math.abs(a.v[k]) > Math.abs(a.v[big])) big = k;
  if (a.v[big] !== 0) {
    const [lo, hi] = areaLog.range;
    const { top, h } = areaLog.plot;
    const y = top + (1 - (Math.log10(Math.abs(a.v[big])) - lo) / (hi - lo)) * h;
    const [x] = await page.evaluate(([t, v]) => window.capflow.chartPx("area", t, v), [a.t[big], a.v[big]]);
    check(await colourNear(page, "#area-chart", x, y, CURRENT_RGB, 2.5), `the largest |area change| ${a.v[big]} % is not drawn at ${x}, ${y} px on the log axis`);
  }
  log(`area change on a log axis: ticks ${areaLog.ticks.join(", ")} %, "${areaLog.note}", largest |value| drawn at its decade`);
  await page.locator("#area-log").uncheck();
  await waitFor("the area chart back on a linear axis", async () => !(await snap()).areaLog.on && (await snap()).areaLog.note === "", 5000);
}

/** The dp points after the no-capsule flow's last time (or before its first): left out of the extra chart. */
function countOutside(ts, refTimes) {
  return ts.filter((t) => t < refTimes[0] || t > refTimes[refTimes.length - 1]).length;
}
