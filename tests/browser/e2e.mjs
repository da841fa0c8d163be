// The page's end-to-end test in real headless Chromium.
//
//   node tests/browser/e2e.mjs URL OUTDIR [--allow-static-membrane]
//
// Against `capflow serve` (tests/browser.rs starts it) or the mock (mock-server.mjs). It opens the page, checks
// that the form is the one GET /api/defaults describes (every field, its default, limits and choices), its hints,
// errors and preview (form.mjs: limits and defaults beside each number, three errors at once, the geometry drawn
// to scale), that a modulus below the limit the answer gives is answered beside its field, sets E and d, starts a
// short run, waits until the membrane has
// moved and the dp chart has at least 20 points, pauses (status paused, time frozen), lets a page of another origin
// try to create, stop, resume and delete runs, open the stream and read the run list (attacker.mjs: the server
// must refuse all of it and the browser must keep every answer from that page), resumes (time advances),
// waits for the run to end, downloads log.csv through the page's link and checks its rows against what the
// charts showed, reads p and |u| with the probe, checks the colour and arrow scales on the run's last frame
// (scales.mjs: the modes, their labels, a refused typed range, the same picture re-opened, the colour under the
// probe), checks the timeline of the run's kept frames while paused and once ended (timeline.mjs: the slider
// against GET /api/runs/{id}/frames, a middle frame shown, the charts' markers, play to the last frame), checks
// the fields on the last kept frame (fields.mjs: the pressure's jump exactly at the membrane, speed and vorticity,
// the membrane coloured by tension, the centroid trail), checks the streamlines there (streamlines.mjs: inside the
// walls, along the velocity, level in the inflow, drawn only when on), checks the charts against log.csv (charts.mjs: the extra
// dp over the no-capsule flow and its peak, the Taylor deformation, the tensions, the log axis of the area change),
// the completed run's thumbnail (thumbs.mjs: a PNG of its last kept frame, drawn by the server, kept over refreshes)
// and the run table (runs.mjs: edit copy, the queue's places, pages, the filter, links with back and forward, long
// names at 1280 and 420 px, the form first at 420 px), and saves OUTDIR/page.png. The page's pure scale functions are checked first. A blank or broken page
// fails it: the channel, legend and chart canvases must not be uniform, the capsule's outline must be drawn, and
// there must be no console error, page error, failed request or HTTP error response.
//
// Environment: CHROMIUM (default /usr/bin/chromium), E2E_END_TIME_S (default 1.2: the run must still be going when
// the page pauses it, after the checks that come first, and its capsule still in the channel at its end, for the
// timeline's checks; the run covers a third to a half of a simulated second per wall second here, the page paused
// it at t = 0.57 s (at 0.85 s of the 1 s it ran before), and the capsule's front reaches the outlet at about 1.3 s),
// E2E_TIMEOUT_S (default 300,
// the whole run's budget), CAPFLOW_REQUIRE_GPU=1 (a server that draws no pictures fails the thumbnail checks).
// --allow-static-membrane skips the "membrane moved" check (for a solver whose
// capsule is not coupled to the flow yet); it is never the default.

import { mkdtempSync, mkdirSync, readFileSync, rmSync, existsSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { chromium } from "playwright-core";
import { attackerProbes } from "./attacker.mjs";
import { scaleChecks, scaleUnitChecks } from "./scales.mjs";
import { pausedTimelineChecks, timelineChecks } from "./timeline.mjs";
import { fieldChecks } from "./fields.mjs";
import { streamlineChecks } from "./streamlines.mjs";
import { chartChecks } from "./charts.mjs";
import { formChecks } from "./form.mjs";
import { runsChecks } from "./runs.mjs";
import { thumbnailChecks } from "./thumbs.mjs";

const args = process.argv.slice(2);
const allowStaticMembrane = args.includes("--allow-static-membrane");
const [baseUrl, outDir] = args.filter((a) => !a.startsWith("--"));
if (!baseUrl || !outDir) {
  console.error("usage: node e2e.mjs URL OUTDIR [--allow-static-membrane]");
  process.exit(2);
}
const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
const END_TIME_S = Number(process.env.E2E_END_TIME_S ?? 1.2);
const BUDGET_MS = 1000 * Number(process.env.E2E_TIMEOUT_S ?? 300);
const MODULUS = 0.02;
const DIAMETER = 0.6;
const started = Date.now();

function log(message) {
  console.log(`[e2e ${((Date.now() - started) / 1000).toFixed(1).padStart(6)} s] ${message}`);
}

class Failure extends Error {}
function check(condition, message) {
  if (!condition) throw new Failure(message);
}

/** Polls `probe` until it returns a truthy value or `ms` pass; then fails with `what` and the last state. */
async function waitFor(what, probe, ms, describe) {
  const deadline = Math.min(Date.now() + ms, started + BUDGET_MS);
  let last;
  for (;;) {
    last = await probe();
    if (last) return last;
    if (Date.now() > deadline) {
      const state = describe ? await describe() : "";
      throw new Failure(`timed out waiting for ${what}${state ? `; state: ${state}` : ""}`);
    }
    await new Promise((r) => setTimeout(r, 200));
  }
}

async function api(pathName, init) {
  const response = await fetch(new URL(pathName, baseUrl), init);
  const text = await response.text();
  return { status: response.status, json: text ? JSON.parse(text) : null };
}

function parseCsv(text) {
  const lines = text.split(/\r?\n/).filter((l) => l.length > 0);
  const names = lines[0].split(",").map((s) => s.trim());
  const rows = lines.slice(1).map((l) => l.split(",").map(Number));
  return {
    names,
    rows,
    column(name) {
      const i = names.indexOf(name);
      check(i >= 0, `log.csv has no column ${name} (columns: ${names.join(", ")})`);
      return rows.map((r) => r[i]);
    },
  };
}

/** The fraction of the channel canvas painted in colours of the page's pressure colour map. */
async function colormapCoverage(page) {
  return page.evaluate(async () => {
    const { COLORMAP } = await import("/view.js");
    const canvas = document.querySelector("#channel");
    const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    const lut = new Set();
    for (let k = 0; k < 256; k++) lut.add(((COLORMAP[3 * k] >> 2) << 12) | ((COLORMAP[3 * k + 1] >> 2) << 6) | (COLORMAP[3 * k + 2] >> 2));
    let hits = 0;
    for (let k = 0; k < data.length; k += 4) {
      if (lut.has(((data[k] >> 2) << 12) | ((data[k + 1] >> 2) << 6) | (data[k + 2] >> 2))) hits += 1;
    }
    return hits / (data.length / 4);
  });
}

/** Pixel statistics of a canvas: distinct colours (quantised) and the count close to a given RGB. */
async function canvasStats(page, selector, rgb) {
  return page.evaluate(
    ([sel, target]) => {
      const canvas = document.querySelector(sel);
      if (!canvas || canvas.width === 0 || canvas.height === 0) return { width: 0, height: 0, distinct: 0, near: 0 };
      const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
      const seen = new Set();
      let near = 0;
      for (let k = 0; k < data.length; k += 4) {
        seen.add(((data[k] >> 3) << 10) | ((data[k + 1] >> 3) << 5) | (data[k + 2] >> 3) | ((data[k + 3] >> 6) << 15));
        if (target && data[k + 3] > 200 && Math.abs(data[k] - target[0]) + Math.abs(data[k + 1] - target[1]) +
          Math.abs(data[k + 2] - target[2]) < 60) near += 1;
      }
      return { width: canvas.width, height: canvas.height, distinct: seen.size, near };
    },
    [selector, rgb ?? null],
  );
}

async function main() {
  check(existsSync(CHROMIUM), `no Chromium at ${CHROMIUM} (apt-get install chromium, or set CHROMIUM)`);
  mkdirSync(outDir, { recursive: true });
  for (const f of ["page.png", "page-failed.png", "log.csv"]) rmSync(path.join(outDir, f), { force: true });
  const profile = mkdtempSync(path.join(tmpdir(), "capflow-e2e-profile-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    acceptDownloads: true,
    viewport: { width: 1400, height: 1000 },
    args: [
      "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
      "--disable-sync", "--no-first-run", "--disable-quic",
    ],
  });
  const problems = [];
  let closing = false;
  let expectRejection = false; // the deliberate 422 shows in the console as a failed resource load
  const page = context.pages()[0] ?? (await context.newPage());
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    if (expectRejection && /status of 422/.test(m.text())) return;
    problems.push(`console error: ${m.text()}`);
  });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("requestfailed", (r) => {
    // A websocket or download cut off when the browser closes is not a page failure; anything earlier is.
    if (!closing) problems.push(`request failed: ${r.url()} (${r.failure()?.errorText})`);
  });
  page.on("response", (r) => {
    if (r.status() >= 400 && !(expectRejection && r.status() === 422)) problems.push(`HTTP ${r.status()}: ${r.url()}`);
  });
  const snap = () => page.evaluate(() => window.capflow.snapshot());
  const brief = async () => {
    const s = await snap();
    return JSON.stringify({ run: s.runId, status: s.status, connection: s.connection, mesh: s.meshReceived,
      frames: s.framesReceived, t: s.timeS, dpPoints: s.dp.t.length, first: s.firstCentroidMm, now: s.centroidMm });
  };

  try {
    log(`open ${baseUrl}`);
    await page.goto(baseUrl, { waitUntil: "load" });
    await waitFor("the page's state (window.capflow)", () => page.evaluate(() => Boolean(window.capflow)), 10000);
    check((await page.title()).includes("capflow"), `unexpected page title ${await page.title()}`);
    await scaleUnitChecks({ page, check, log });
    const runsBefore = new Set(((await api("/api/runs")).json?.runs ?? []).map((r) => r.id));

    // The form is built from the server's description of the short form: each field, its default and limits.
    const defaults = (await api("/api/defaults")).json;
    const spec = (name) => {
      const f = defaults.fields.find((x) => x.name === name);
      check(f, `GET /api/defaults has no field ${name}`);
      return f;
    };
    await waitFor("the form to be built", () => page.getByRole("button", { name: "Start" }).isEnabled(), 10000);
    for (const f of defaults.fields) {
      const input = page.locator(`#new-run [name="${f.name}"]`);
      check((await input.count()) === 1, `the form has no field ${f.name}`);
      const value = await input.inputValue();
      check(f.type === "number" ? Number(value) === f.default : value === String(f.default),
        `the form's ${f.name} starts at ${JSON.stringify(value)}, the server's default is ${JSON.stringify(f.default)}`);
      if (f.type === "number") {
        check((await input.getAttribute("min")) === String(f.min), `${f.name}: min is not ${f.min}`);
        check((await input.getAttribute("max")) === (f.max === null ? null : String(f.max)), `${f.name}: max is not ${f.max}`);
      } else if (f.type === "choice") {
        const options = await input.locator("option").evaluateAll((os) => os.map((o) => o.value));
        check(JSON.stringify(options) === JSON.stringify(f.choices.map((c) => c.value)),
          `${f.name}: the choices ${options} are not the server's ${f.choices.map((c) => c.value)}`);
      }
    }
    const endTime = spec("end_time_s");
    check(END_TIME_S > endTime.min && END_TIME_S <= endTime.max, `E2E_END_TIME_S = ${END_TIME_S} s is outside the server's limits`);
    log(`the form has the ${defaults.fields.length} fields of GET /api/defaults, with their defaults and limits`);
    // The hints of limits and defaults, all errors at once beside their fields, the geometry's preview (form.mjs).
    await formChecks({ page, snap, check, log, waitFor, api, defaults });

    // A decimal comma is refused beside its field, whatever the browser's locale, and no run starts: a number
    // input had read "0,05" as 5. As it is typed, the field says what it would send.
    await page.getByLabel(/membrane modulus E/).fill("0,05");
    const commaHint = (await page.locator("#sent-modulus_n_per_m").textContent())?.trim() ?? "";
    check(commaHint.includes("comma"), `the typed "0,05" is not flagged as it is typed: "${commaHint}"`);
    await page.getByRole("button", { name: "Start" }).click();
    const commaError = await waitFor(
      "the decimal comma refused beside its field",
      async () => (await page.locator("#err-modulus_n_per_m").textContent())?.trim(),
      5000,
    );
    check(commaError.includes("comma"), `the error for "0,05" does not name the comma: "${commaError}"`);
    const runsAfterComma = ((await api("/api/runs")).json?.runs ?? []).map((r) => r.id).filter((id) => !runsBefore.has(id));
    check(runsAfterComma.length === 0, `"0,05" started a run: ${runsAfterComma}`);
    await page.getByLabel(/membrane modulus E/).fill("0.05");
    const pointHint = (await page.locator("#sent-modulus_n_per_m").textContent())?.trim();
    check(pointHint === "sends 0.05 N/m", `"0.05" is shown as "${pointHint}"`);
    log(`"0,05" for E is refused before sending ("${commaError}"); "0.05" shows "${pointHint}"`);

    // The server's validation error appears beside the field it names.
    expectRejection = true;
    const tooSoft = spec("modulus_n_per_m").min - 1;
    await page.getByLabel(/membrane modulus E/).fill(String(tooSoft));
    await page.getByRole("button", { name: "Start" }).click();
    const fieldError = await waitFor(
      "the modulus error beside its field",
      async () => (await page.locator("#err-modulus_n_per_m").textContent())?.trim(),
      10000,
    );
    check(
      (await page.getByLabel(/membrane modulus E/).getAttribute("aria-invalid")) === "true",
      "the rejected modulus field is not marked aria-invalid",
    );
    log(`E = ${tooSoft} is refused beside its field: "${fieldError}"`);
    await page.waitForTimeout(300);
    expectRejection = false;

    // Start a short run from the form.
    await page.getByLabel(/membrane modulus E/).fill(String(MODULUS));
    await page.getByLabel(/capsule diameter d/).fill(String(DIAMETER));
    await page.getByLabel(/inflow ramp/).selectOption(spec("ramp").default);
    await page.getByLabel(/resolution preset/).selectOption(spec("preset").default);
    await page.getByLabel(/end time/).fill(String(END_TIME_S));
    await page.getByRole("button", { name: "Start" }).click();
    check(!(await page.locator("#err-modulus_n_per_m").textContent())?.trim(), "the modulus error stayed after a valid start");
    const runId = await waitFor("the page to watch the new run", async () => {
      const s = await snap();
      return s.runId && !runsBefore.has(s.runId) ? s.runId : null;
    }, 15000, brief);
    const info = (await api(`/api/runs/${runId}`)).json;
    check(info.modulus_n_per_m === MODULUS && info.diameter_mm === DIAMETER && Math.abs(info.end_time_s - END_TIME_S) < 1e-12,
      `the run's parameters are not the form's: ${JSON.stringify(info)}`);
    log(`started ${runId} (E ${info.modulus_n_per_m} N/m, d ${info.diameter_mm} mm, end ${info.end_time_s} s): ${info.status}`);

    // Mesh, frames, a moving membrane and 20 points in the dp chart.
    const moved = (s) => {
      if (!s.firstCentroidMm || !s.centroidMm) return 0;
      return Math.hypot(s.centroidMm[0] - s.firstCentroidMm[0], s.centroidMm[1] - s.firstCentroidMm[1]);
    };
    await waitFor(allowStaticMembrane ? "20 dp points" : "the membrane to move and 20 dp points", async () => {
      const s = await snap();
      const ok = s.meshReceived && s.dp.t.length >= 20 && s.capsuleOutlines.length > 0 && (allowStaticMembrane || moved(s) > 0.01);
      // A run that ended without it will never get there: say so now rather than at the time-out.
      check(ok || !["completed", "stopped", "failed", "interrupted"].includes(s.status),
        `the run ended (${s.status}) before the membrane moved 0.01 mm and the chart had 20 points: ` +
        `${s.dp.t.length} points, centroid ${JSON.stringify(s.firstCentroidMm)} -> ${JSON.stringify(s.centroidMm)} mm`);
      return ok;
    }, BUDGET_MS, brief);
    let s = await snap();
    log(`${s.framesReceived} frames, ${s.dp.t.length} dp points, t = ${s.timeS.toFixed(4)} s, centroid moved ${moved(s).toFixed(4)} mm`);
    check(s.dp.t.every((t, k) => k === 0 || t > s.dp.t[k - 1]), "the dp chart's times do not increase");

    // The running run's pace: simulated seconds per wall second of its solver, from the frames' times and the
    // solver's clock, in the status line. This small run does a few simulated seconds per wall second or less
    // on this machine; the bound only says it is a pace, not a time.
    const paced = await waitFor("the simulated seconds per wall second in the status line", async () => {
      const p = await snap();
      return p.simulatedPerWall !== null && /simulated s per wall s/.test(p.statusLine) ? p : null;
    }, 20000, brief);
    check(paced.simulatedPerWall > 1e-3 && paced.simulatedPerWall < 1e3 && paced.wallTimeS > 0,
      `simulated s per wall s ${paced.simulatedPerWall} (wall ${paced.wallTimeS} s)`);
    log(`pace: ${paced.statusLine}`);
    // With the pace, the steps per second of the run so far and the time left at that pace: the steps the frame
    // says over the solver's wall time, and (end - t) / pace, to the two digits shown.
    // The run is past its first step: the set-up phases are over and no longer shown.
    check(!/setting up|the first step/.test(paced.statusLine), `a set-up phase still shown: "${paced.statusLine}"`);
    const steps = /([0-9.e+-]+) steps\/s/.exec(paced.statusLine);
    const left = /about ([0-9.e+-]+) s left/.exec(paced.statusLine);
    check(steps && left, `no steps/s or time left in the status line "${paced.statusLine}"`);
    const expectLeft = (END_TIME_S - paced.timeS) / paced.simulatedPerWall;
    check(Math.abs(Number(left[1]) - expectLeft) <= 0.06 * expectLeft + 0.01,
      `time left ${left[1]} s against (end - t) / pace = ${expectLeft} s`);
    check(Math.abs(Number(steps[1]) - paced.step / paced.wallTimeS) <= 0.01 * (paced.step / paced.wallTimeS),
      `steps/s ${steps[1]} against ${paced.step / paced.wallTimeS}`);

    // Pause: the status says so, the buttons follow, time stops.
    const pause = page.getByRole("button", { name: "Pause" });
    const resume = page.getByRole("button", { name: "Resume" });
    check(await pause.isEnabled(), "Pause is disabled on a running run");
    check(await resume.isDisabled(), "Resume is enabled on a running run");
    await pause.click();
    await waitFor("status paused", async () => (await snap()).status === "paused", 15000, brief);
    check((await api(`/api/runs/${runId}`)).json.status === "paused", "the server does not report the run paused");
    check((await page.locator("#big-status").textContent()).includes("paused"), "the status readout does not say paused");
    check(await resume.isEnabled(), "Resume is disabled on a paused run");
    await page.waitForTimeout(500); // a frame already on its way may still land
    const t1 = (await snap()).timeS;
    const serverT1 = (await api(`/api/runs/${runId}`)).json.time_s;
    await page.waitForTimeout(1500);
    const t2 = (await snap()).timeS;
    const serverT2 = (await api(`/api/runs/${runId}`)).json.time_s;
    check(t2 === t1, `time advanced while paused: ${t1} -> ${t2} s`);
    check(serverT2 === serverT1, `the server's time advanced while paused: ${serverT1} -> ${serverT2} s`);
    log(`paused at t = ${t1} s; 1.5 s later still ${t2} s`);

    // The page is drawn: the channel, its legend and the charts are not blank, the capsule's outline shows. Checked
    // while paused, so that the run is paused early in its course: the faster the solver, the less a check made
    // while it runs may take.
    await page.waitForTimeout(300);
    const channel = await canvasStats(page, "#channel", [0xc2, 0x18, 0x5b]);
    check(channel.width > 300 && channel.height > 60, `the channel canvas is ${channel.width} x ${channel.height}`);
    check(channel.distinct > 64, `the channel canvas looks blank (${channel.distinct} distinct colours)`);
    check(channel.near > 30, `no capsule outline on the channel canvas (${channel.near} outline-coloured pixels)`);
    const coverage = await colormapCoverage(page);
    check(coverage > 0.3, `the pressure colour map covers ${(100 * coverage).toFixed(1)} % of the channel canvas`);
    for (const sel of ["#legend", "#dp-chart", "#area-chart"]) {
      const c = await canvasStats(page, sel);
      check(c.distinct > 8, `${sel} looks blank (${c.distinct} distinct colours)`);
    }
    log(`canvases drawn: channel ${channel.width} x ${channel.height} px, ${channel.distinct} colours, ` +
      `${(100 * coverage).toFixed(0)} % in the pressure colour map, capsule outline ${channel.near} px`);

    // A page of another origin in the same browser tries to create, stop, resume and delete runs, open the
    // stream and read the run list; none of it may work (attacker.mjs says what it proves).
    await attackerProbes({ context, baseUrl, runId, api, check, log });
    check((await api(`/api/runs/${runId}`)).json.status === "paused", "the run is no longer paused after the attacker page");

    // The paused run's kept frames: one shown off live, then back to live (timeline.mjs).
    await pausedTimelineChecks({ page, snap, check, log, waitFor, runId, api });

    // Resume: time moves on.
    await resume.click();
    // The run leaves `paused` and its time moves on; what is left of it may take less than a poll of the status,
    // so the run may be `completed` by the first look.
    await waitFor("status running (or completed) after resume", async () => ["running", "completed"].includes((await snap()).status), 15000, brief);
    await waitFor("time to advance after resume", async () => (await snap()).timeS > t1, 60000, brief);
    log(`resumed; t = ${(await snap()).timeS} s`);

    // The run ends (completed at the end time).
    await waitFor("the run to complete", async () => (await snap()).status === "completed", BUDGET_MS, brief);
    await page.waitForTimeout(500);
    s = await snap();
    check((await pause.isDisabled()) && (await resume.isDisabled()), "Pause or Resume enabled on a completed run");
    check((await page.locator("#big-status").textContent()).includes("completed"), "the status readout does not say completed");
    log(`completed at t = ${s.timeS} s after ${s.framesReceived} frames; ${s.dp.t.length} dp points in the chart`);

    // Download log.csv through the page's link and compare with the charts.
    const link = page.locator(`tr[data-id="${runId}"] a.file-log-csv`);
    await waitFor("the run's row in the run list", async () => (await link.count()) === 1, 10000);
    const [download] = await Promise.all([page.waitForEvent("download"), link.click()]);
    const csvPath = path.join(outDir, "log.csv");
    await download.saveAs(csvPath);
    const csv = parseCsv(readFileSync(csvPath, "utf8"));
    const time = csv.column("time_s");
    const dp = csv.column("pressure_drop_pa");
    // The area change is compared where the chart has it (a solver may not report it yet: null in the frames).
    const area = s.areaChange.t.length > 0 ? csv.column("capsule1_area_change_pct") : [];
    check(csv.rows.length >= s.dp.t.length, `log.csv has ${csv.rows.length} rows, fewer than the ${s.dp.t.length} points seen`);
    check(time.every((t, k) => Number.isFinite(t) && (k === 0 || t > time[k - 1])), "log.csv's time_s does not increase");
    check(Math.abs(time[time.length - 1] - END_TIME_S) < 1e-6, `log.csv ends at ${time[time.length - 1]} s, not ${END_TIME_S} s`);
    const matchSeries = (series, values, what) => {
      let worst = 0;
      let j = 0;
      for (let k = 0; k < series.t.length; k++) {
        const t = series.t[k];
        while (j < time.length - 1 && Math.abs(time[j + 1] - t) <= Math.abs(time[j] - t)) j += 1;
        check(Math.abs(time[j] - t) <= 1e-6 * Math.max(1, Math.abs(t)),
          `the chart's ${what} point at t = ${t} s has no row in log.csv (nearest ${time[j]} s)`);
        const err = Math.abs(values[j] - series.v[k]);
        worst = Math.max(worst, err);
        check(err <= 1e-4 * Math.abs(series.v[k]) + 1e-7,
          `${what} at t = ${t} s: the chart shows ${series.v[k]}, log.csv has ${values[j]}`);
      }
      return worst;
    };
    const worstDp = matchSeries(s.dp, dp, "dp");
    const worstArea = s.areaChange.t.length > 0 ? matchSeries(s.areaChange, area, "area change") : NaN;
    log(`log.csv: ${csv.rows.length} rows, times increasing to ${time[time.length - 1]} s; all ${s.dp.t.length} chart points found ` +
      `(largest dp difference ${worstDp.toExponential(2)} Pa, area change ${
        s.areaChange.t.length > 0 ? `${worstArea.toExponential(2)} %` : "not reported by the server"})`);

    // The probe reads p and |u| in the throat (the channel scrolled into view: the download's link scrolled down).
    await page.locator("#channel").scrollIntoViewIfNeeded();
    const box = await page.locator("#channel").boundingBox();
    const at = await page.evaluate(() => {
      const canvas = document.querySelector("#channel");
      return { w: canvas.clientWidth, h: canvas.clientHeight };
    });
    // x = 1.5 mm (the throat) on the axis: the canvas maps x linearly between its margins (56 px and 12 px).
    const px = 56 + (1.5 / 4.5) * (at.w - 56 - 12);
    await page.mouse.move(box.x + px, box.y + at.h / 2 - 14);
    const readout = await waitFor("the probe readout", async () => {
      const text = await page.locator("#probe").textContent();
      return /p = .*Pa.*\|u\| = .*mm\/s/.test(text) ? text : null;
    }, 5000);
    log(`probe: ${readout.trim()}`);

    // The colour and arrow scales on the completed run's last frame (scales.mjs says what is checked).
    await scaleChecks({ page, snap, check, log, waitFor, runId });

    // The ended run's kept frames on the timeline: the slider, a middle frame, the charts' markers, play to the
    // end (timeline.mjs says what is checked).
    await timelineChecks({ page, snap, check, log, waitFor, runId, api, baseUrl });

    // The fields drawn on the last kept frame: the Laplace jump at the membrane, the field select, the vorticity's
    // diverging map, the membrane by tension and the centroid trail (fields.mjs says what is checked).
    await fieldChecks({ page, snap, check, log, waitFor });

    // The streamlines on that frame: inside the walls, along the velocity, level in the inflow, drawn only when
    // asked for (streamlines.mjs says what is checked).
    await streamlineChecks({ page, snap, check, log, waitFor });

    // The charts against log.csv and the no-capsule flow: the extra dp and its peak, the Taylor deformation, the
    // tensions, the area change on a log axis (charts.mjs says what is checked).
    await chartChecks({ page, snap, check, log, waitFor, csv, api, ramp: info.ramp });

    // The run table's thumbnail of the completed run, drawn by the server when it can (thumbs.mjs says what is
    // checked; CAPFLOW_REQUIRE_GPU=1 makes a server without pictures a failure).
    await thumbnailChecks({ page, check, log, waitFor, api, baseUrl, runId });

    // The run table and links: edit copy, the queue's places, pages, the filter, #/runs/ID with back and forward,
    // long names at 1280 and 420 px, the form first at 420 px (runs.mjs says what is checked).
    await runsChecks({ page, snap, check, log, waitFor, api, baseUrl, runId, context });

    await page.evaluate(() => window.scrollTo(0, 0));
    await page.screenshot({ path: path.join(outDir, "page.png"), fullPage: true });
    log(`screenshot ${path.join(outDir, "page.png")}`);
    for (const e of (await snap()).pageErrors) problems.push(`error event in the page: ${e}`);
    check(problems.length === 0, `the page reported problems:\n  ${problems.join("\n  ")}`);
    log("PASS");
  } finally {
    if (!existsSync(path.join(outDir, "page.png"))) {
      await page.screenshot({ path: path.join(outDir, "page-failed.png"), fullPage: true }).catch(() => {});
    }
    closing = true;
    await context.close();
    rmSync(profile, { recursive: true, force: true });
  }
}

main().catch((err) => {
  console.error(`[e2e] FAIL: ${err instanceof Failure ? err.message : err.stack}`);
  process.exit(1);
});
