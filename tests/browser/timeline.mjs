// The timeline of a run's kept frames (GET /api/runs/{id}/frames), checked in the page. e2e.mjs calls
// `pausedTimelineChecks` while its run is paused and `timelineChecks` once the run has ended and is watched again
// (scales.mjs re-opened it from the run list).
//
// While paused (a run that has not ended): the slider spans the frames the server lists; moving it to the first
// frame shows that frame (t = 0) and leaves live, the stream's numbers are kept apart; "live" brings back the
// stream's frame.
//
// On the ended run: the slider's max is the number of kept frames minus one and it starts at the last one; "live"
// is off (the run has ended); the slider moved with the keyboard to a middle index shows that kept frame (its time
// and step those the list gives, its capsule outline and big numbers those of the frame fetched from Node, the
// readout and a replay note saying which) while the run's own state stays at its end; both charts' markers are at
// its time and drawn there; play advances the shown time at the chosen speed, never faster than about 20 fetches
// a second, and stops on the last frame; pressed again at the end it plays from the first frame, and pressed
// while playing it holds.

/** Decodes a binary frame (the stream's format) in Node: its header and the named arrays. */
export function decodeFrameNode(bytes) {
  const buf = Buffer.from(bytes);
  const n = buf.readUInt32LE(0);
  const header = JSON.parse(buf.subarray(4, 4 + n).toString("utf8"));
  const arrays = {};
  let offset = 4 + n;
  for (const { name, len } of header.arrays ?? []) {
    const a = new Float32Array(len);
    for (let k = 0; k < len; k++) a[k] = buf.readFloatLE(offset + 4 * k);
    arrays[name] = a;
    offset += 4 * len;
  }
  return { header, arrays };
}

async function keptFrame(baseUrl, runId, index) {
  const response = await fetch(new URL(`/api/runs/${runId}/frames/${index}`, baseUrl));
  if (!response.ok) throw new Error(`GET frames/${index}: ${response.status}`);
  return decodeFrameNode(await response.arrayBuffer());
}

/** The page's number formats (app.js's fmt and sig), to compare the big numbers with a frame's header. */
function fmt(value, digits) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "—";
  const v = Math.abs(value) < 0.5 * 10 ** -digits ? 0 : Number(value);
  return v.toFixed(digits);
}
function sig(value, digits = 4) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "—";
  return Number(value).toPrecision(digits);
}

/** Runs in the page: app.js's keptIndexAt; returns the failures, in words. */
async function unitChecksInPage() {
  const { keptIndexAt } = await import("/app.js");
  const list = [0, 0.01, 0.02, 0.03].map((time_s, index) => ({ index, time_s }));
  const failures = [];
  const cases = [[-1, 0], [0, 0], [0.005, 0], [0.01, 1], [0.03 - 1e-13, 3], [0.0299, 2], [5, 3]];
  for (const [t, k] of cases) if (keptIndexAt(list, t) !== k) failures.push(`keptIndexAt(${t}) is ${keptIndexAt(list, t)}, not ${k}`);
  if (keptIndexAt([], 1) !== -1) failures.push("keptIndexAt of no frames is not -1");
  return failures;
}

const timeline = async (snap) => (await snap()).timeline;

/** Moves the slider with the keyboard to `index` (Home, then the arrow keys) and waits until that frame shows. */
async function keyTo(page, snap, waitFor, index, from) {
  const slider = page.locator("#tl-slider");
  await slider.focus();
  if (from === undefined) {
    await page.keyboard.press("Home");
    from = 0;
  }
  const key = index >= from ? "ArrowRight" : "ArrowLeft";
  for (let k = 0; k < Math.abs(index - from); k++) await page.keyboard.press(key);
  return waitFor(`kept frame ${index} on the channel`, async () => {
    const t = await timeline(snap);
    return t.shown?.index === index && !t.shown.loading && !t.live ? t : null;
  }, 10000, async () => JSON.stringify(await timeline(snap)));
}

/** The mean x of the first capsule's outline (mm), or null. */
const outlineX = (outline) => {
  if (!outline) return null;
  let x = 0;
  for (let k = 0; k < outline.length; k += 2) x += outline[k];
  return x / (outline.length / 2);
};

/** Checks on the paused run (not ended): the slider over its frames, a kept frame shown, and back to live. */
export async function pausedTimelineChecks({ page, snap, check, log, waitFor, runId, api }) {
  const listed = (await api(`/api/runs/${runId}/frames`)).json;
  const n = listed.frames.length;
  check(n >= 2, `the paused run keeps ${n} frames`);
  // The page lists them again every couple of seconds while the run has not ended.
  const t0 = await waitFor("the page's timeline to list the paused run's frames", async () => {
    const t = await timeline(snap);
    return t.count === n && t.sliderMax === n - 1 ? t : null;
  }, 10000, async () => JSON.stringify(await timeline(snap)));
  check(t0.live && !t0.hidden && t0.sliderValue === n - 1, `the paused run's timeline is not live at its end: ${JSON.stringify(t0)}`);
  check(/^live · /.test(t0.readout), `the live readout is "${t0.readout}"`);
  const live = await snap();
  const first = await keyTo(page, snap, waitFor, 0);
  check(first.shown.timeS === listed.frames[0].time_s && first.shown.step === listed.frames[0].step,
    `frame 0 shows t = ${first.shown.timeS} s, step ${first.shown.step}; listed ${JSON.stringify(listed.frames[0])}`);
  check(!(await page.locator("#tl-live").isDisabled()), "live is disabled on a paused run off live");
  const s = await snap();
  check(s.timeS === live.timeS && s.step === live.step, `the stream's time changed with the slider: ${live.timeS} -> ${s.timeS} s`);
  check((await page.locator("#big-time").textContent()) === fmt(first.shown.timeS, 3), "the big time is not the shown frame's");
  await page.getByRole("button", { name: "live", exact: true }).click();
  const back = await waitFor("live again", async () => ((await timeline(snap)).live ? snap() : null), 5000);
  check(JSON.stringify(back.capsuleOutlines) === JSON.stringify(live.capsuleOutlines),
    "live did not bring back the stream's frame (the capsule outline differs)");
  check(back.timeline.sliderValue === n - 1 && back.timeline.markers.dp === null && back.timeline.replayNote === null,
    `live: ${JSON.stringify(back.timeline)}`);
  check((await page.locator("#big-time").textContent()) === fmt(live.timeS, 3), "the big time is not the stream's after live");
  log(`paused with ${n} kept frames: frame 1 (t = ${first.shown.timeS} s) shown off live, "live" back at step ${back.step}`);
}

/** Checks on the ended run, watched again: the slider, a middle frame, the markers, play to the end. */
export async function timelineChecks({ page, snap, check, log, waitFor, runId, api, baseUrl }) {
  const unit = await page.evaluate(unitChecksInPage);
  check(unit.length === 0, `keptIndexAt: ${unit.join("; ")}`);

  const listed = (await api(`/api/runs/${runId}/frames`)).json;
  const frames = listed.frames;
  const n = frames.length;
  check(n >= 5, `the run keeps ${n} frames`);
  check(frames.every((f, k) => f.index === k && (k === 0 || f.time_s > frames[k - 1].time_s)),
    "GET /frames is not in time order with indices 0, 1, ...");
  const t0 = await waitFor("the timeline of the ended run", async () => {
    const t = await timeline(snap);
    return t.count === n ? t : null;
  }, 10000, async () => JSON.stringify(await timeline(snap)));
  const last = frames[n - 1];
  check(!t0.hidden && t0.sliderMax === n - 1, `the slider's max is ${t0.sliderMax}, the run keeps ${n} frames`);
  check(t0.sliderValue === n - 1, `the ended run's slider starts at ${t0.sliderValue}, not its last frame ${n - 1}`);
  check(t0.shown.index === n - 1 && t0.shown.timeS === last.time_s, `the ended run shows ${JSON.stringify(t0.shown)}`);
  check(t0.readout === `t = ${last.time_s.toFixed(3)} s · frame ${n} of ${n}`, `the readout is "${t0.readout}"`);
  check(await page.locator("#tl-live").isDisabled(), "live is enabled on an ended run");
  log(`ended run: ${n} kept frames every ${listed.interval_s} s (${(listed.bytes / 1e6).toFixed(1)} MB); ` +
    `slider 0..${t0.sliderMax} at ${t0.sliderValue}, "${t0.readout}"`);

  // A middle frame, reached with the keyboard.
  const m = Math.floor((n - 1) / 2);
  const before = await snap();
  const fetchesBefore = before.timeline.fetchesStarted;
  const mid = await keyTo(page, snap, waitFor, m);
  const s = await snap();
  const expected = frames[m];
  check(mid.shown.timeS === expected.time_s && mid.shown.step === expected.step,
    `slider at ${m}: the page shows t = ${mid.shown.timeS} s, step ${mid.shown.step}; the list has ${JSON.stringify(expected)}`);
  check(mid.shown.timeS !== last.time_s, `the middle frame's time is the last frame's (${last.time_s} s)`);
  check(mid.sliderValue === m, `the slider is at ${mid.sliderValue}, not ${m}`);
  check(mid.readout === `t = ${expected.time_s.toFixed(3)} s · frame ${m + 1} of ${n}`, `the readout is "${mid.readout}"`);
  check(s.timeS === before.timeS && s.step === before.step, "the run's own time moved with the slider");
  // The frame as the server keeps it, decoded in Node: the channel and the big numbers are that frame's.
  const kept = await keptFrame(baseUrl, runId, m);
  check(kept.header.time_s === expected.time_s && kept.header.step === expected.step, "GET frames/m is not the listed frame");
  const outline = kept.arrays.capsule1_mm;
  if (outline) {
    check(JSON.stringify(Array.from(outline)) === JSON.stringify(s.capsuleOutlines[0]),
      "the channel's capsule outline is not the kept frame's");
    check(Math.abs(outlineX(s.capsuleOutlines[0]) - outlineX(before.capsuleOutlines[0])) > 1e-6,
      "the middle frame's capsule is where the last frame's is");
  }
  const big = async (id) => (await page.locator(id).textContent()).trim();
  const cap = kept.header.capsules?.find((c) => (c.capsule ?? 1) === 1);
  check(await big("#big-time") === fmt(expected.time_s, 3), `the big time is ${await big("#big-time")}`);
  check(await big("#big-dp") === sig(kept.header.step > 0 ? kept.header.pressure_drop_pa : null),
    `the big dp ${await big("#big-dp")} is not the frame's ${kept.header.pressure_drop_pa}`);
  if (cap?.centroid_mm) check(await big("#big-centroid") === fmt(cap.centroid_mm[0], 3), "the big centroid is not the frame's");
  if (Number.isFinite(cap?.area_change_pct)) check(await big("#big-area") === fmt(cap.area_change_pct, 3), "the big area is not the frame's");
  check(mid.replayNote && mid.replayNote.includes(`frame ${m + 1} of ${n}`), `the replay note is ${JSON.stringify(mid.replayNote)}`);
  check(/replaying kept frame/.test(s.statusLine), `the status line does not say it replays: "${s.statusLine}"`);
  // Every chart marks that time, and the line is drawn where the marker says.
  const charts = ["dp", "extra", "area", "taylor", "tension"];
  check(charts.every((key) => mid.markers[key] === expected.time_s),
    `the charts' markers are at ${JSON.stringify(mid.markers)}, not ${expected.time_s} s`);
  await page.waitForTimeout(100);
  for (const [sel, key] of charts.map((key) => [`#${key}-chart`, key])) {
    const px = (await timeline(snap)).markerPx[key];
    check(Number.isFinite(px), `the ${key} chart's marker is not drawn`);
    const ink = await page.evaluate(([selector, x]) => {
      const canvas = document.querySelector(selector);
      const dpr = canvas.width / canvas.clientWidth;
      const ctx = canvas.getContext("2d");
      // The middle of the plot's height, on the marker's pixel column.
      const d = ctx.getImageData(Math.floor(x * dpr), Math.floor(canvas.height / 2), 1, 1).data;
      return [d[0], d[1], d[2], d[3]];
    }, [sel, px]);
    check(ink[3] > 100 && ink[0] + ink[1] + ink[2] < 3 * 140, `${key} chart: no dark marker line at x = ${px} px (rgba ${ink})`);
  }
  const fetchesMid = (await timeline(snap)).fetchesStarted - fetchesBefore;
  check(fetchesMid >= 1 && fetchesMid <= m + 1, `${fetchesMid} fetches to move ${m} frames with the keyboard`);
  log(`slider at ${m}: t = ${mid.shown.timeS} s, step ${mid.shown.step} as listed; outline, big numbers, readout ` +
    `"${mid.readout}" and the charts' markers at that time (${fetchesMid} fetches for ${m} key presses)`);

  // Play at 0.25x: the shown time advances, about 20 fetches a second at most, and stops on the last frame.
  await page.locator("#tl-speed").selectOption("0.25");
  const play = page.getByRole("button", { name: "Play", exact: true });
  const startWall = Date.now();
  const fetchesStart = (await timeline(snap)).fetchesStarted;
  await play.click();
  check((await play.getAttribute("aria-pressed")) === "true", "the play button is not pressed while playing");
  const moving = await waitFor("the shown time to advance while playing", async () => {
    const t = await timeline(snap);
    return t.shown?.timeS > expected.time_s ? t : null;
  }, 5000, async () => JSON.stringify(await timeline(snap)));
  const remaining = last.time_s - expected.time_s;
  const ended = await waitFor("playback to stop on the last frame", async () => {
    const t = await timeline(snap);
    return !t.playing && t.shown?.index === n - 1 && !t.shown.loading ? t : null;
  }, 5000 + (4000 * remaining) / 0.25, async () => JSON.stringify(await timeline(snap)));
  const wall = (Date.now() - startWall) / 1000;
  const fetches = ended.fetchesStarted - fetchesStart;
  check(ended.shown.timeS === last.time_s && ended.sliderValue === n - 1 && !ended.live,
    `playback ended at ${JSON.stringify(ended.shown)}, slider ${ended.sliderValue}`);
  check(wall >= (0.8 * remaining) / 0.25 - 0.3, `${remaining.toFixed(3)} s at 0.25x played in ${wall.toFixed(2)} s of wall time`);
  check(fetches <= 20 * wall + 2, `${fetches} fetches in ${wall.toFixed(2)} s of playback`);
  check(await page.locator("#tl-live").isDisabled(), "live is enabled at the end of an ended run");
  check((await play.getAttribute("aria-pressed")) === "false", "the play button stays pressed after the end");
  await page.waitForTimeout(500);
  const still = await timeline(snap);
  check(still.shown.index === n - 1 && !still.playing, `playback went on past the end: ${JSON.stringify(still.shown)}`);
  log(`play at 0.25x from t = ${expected.time_s} s: moving at t = ${moving.shown.timeS} s, stopped on frame ${n} ` +
    `(t = ${ended.shown.timeS} s) after ${wall.toFixed(2)} s with ${fetches} fetches`);

  // From the end, play starts again at the first frame; pressed again it holds.
  await page.locator("#tl-speed").selectOption("0.1");
  await play.click();
  const restarted = await waitFor("play from the first frame", async () => {
    const t = await timeline(snap);
    return t.playing && t.shown && t.shown.index < m ? t : null;
  }, 5000, async () => JSON.stringify(await timeline(snap)));
  await play.click();
  const held = await waitFor("playback to hold", async () => {
    const t = await timeline(snap);
    return !t.playing && !t.shown.loading ? t : null;
  }, 5000);
  await page.waitForTimeout(600);
  const after = await timeline(snap);
  check(after.shown.index === held.shown.index && !after.playing, `the held playback moved: ${held.shown.index} -> ${after.shown.index}`);
  log(`play from the end restarts at frame ${restarted.shown.index + 1}; pressed again it holds at frame ${after.shown.index + 1}`);

  // Back to the last frame for the screenshot, with the keyboard.
  await page.locator("#tl-slider").focus();
  await page.keyboard.press("End");
  await waitFor("the last frame again", async () => (await timeline(snap)).shown?.index === n - 1, 5000);
}
