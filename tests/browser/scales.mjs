// The channel view's colour and arrow scales, checked in the page. e2e.mjs calls `scaleUnitChecks` once the page
// has loaded and `scaleChecks` once its run has completed (its last frame then stays on the page).
//
// The unit checks import the page's own modules in the page (/scale.js and /app.js, the instances the page runs,
// as served by the server under test) and check the pure functions: quantiles, the nodes outside a capsule, the
// robust statistics ignoring a spike, the vorticity's symmetric range, a uniform field, the colour index clamped at the ends, the widest range
// over a run, and the typed range's validation.
//
// The page checks: the default mode is "robust, per frame" and the label under the colour bar says so; the
// "fluid outside the capsules" option changes the range (the nodes inside the capsule, at its inside pressure,
// are left out); "fixed for the run" holds a range at least as wide as the frame's and says over how many frames;
// a typed min and max show in the label as typed, "0,5", "abc" and min >= max are refused with a visible message
// and the scale keeps the last range applied; the same frame re-opened (the run watched again from the run list,
// the page then has its last frame only) is drawn pixel for pixel as it was live, per frame and typed, and its
// "fixed for the run" then spans all its kept frames (read in a pass over GET /frames: the range is the widest
// 2-98 % of the fluid over every kept frame, fetched and decoded in the page here, and wider than the one frame
// received); and with
// a typed range, the canvas's colour under the probe is the colour map's colour for the probe's pressure, and the
// end colours for a range below and above it.

/** Runs in the page: the pure functions of /scale.js and /app.js; returns the failures, in words. */
async function unitChecksInPage() {
  const s = await import("/scale.js");
  const a = await import("/app.js");
  const failures = [];
  const expect = (ok, what) => ok || failures.push(what);
  const near = (x, y) => Math.abs(x - y) <= 1e-9 * Math.max(1, Math.abs(y));

  expect(near(s.quantile(Float64Array.from([1, 2, 3, 4, 5]), 0.5), 3), "the median of 1..5 is not 3");
  expect(near(s.quantile(Float64Array.from([0, 10]), 0.98), 9.8), "the 98 % quantile of [0, 10] is not 9.8");
  expect(s.quantile(new Float64Array(0), 0.5) === null, "the quantile of nothing is not null");

  // A square capsule around (0.5, 0.5): the node there is inside, the others outside.
  const square = [0.4, 0.4, 0.6, 0.4, 0.6, 0.6, 0.4, 0.6];
  const nodes = [0, 0, 1, 0, 0.5, 0.5, 2, 2];
  expect(Array.from(s.outsideCapsules(nodes, [square])).join() === "1,1,0,1", "outsideCapsules misplaces the nodes");

  // 1000 nodes at 0..0.999 Pa, with a 1000 Pa spike on 1 % of them: the robust range ignores it, min/max do not.
  const p = Float32Array.from({ length: 1000 }, (_, k) => (k % 100 === 7 ? 1000 : k / 1000));
  const u = Float32Array.from({ length: 2000 }, (_, k) => (k % 2 === 0 ? 1 : 0));
  const r = s.robustStats(p, u, null);
  expect(r.hi < 1 && r.lo >= 0 && r.max === 1000, `the 2-98 % range is not robust to a 1 % spike: ${JSON.stringify(r)}`);
  expect(near(r.speed, 1), `the 98 % speed of a uniform |u| = 1 is ${r.speed}`);

  // The fluid region leaves out the node inside the capsule.
  const stats = s.frameStats(nodes, { pressure_pa: Float32Array.from([0, 1, 67, 2]) }, [square]);
  expect(stats.fluid.max === 2 && stats.all.max === 67 && stats.fluid.nodes === 3,
    `the fluid outside the capsule keeps the inside node: ${JSON.stringify(stats)}`);

  // The vorticity's range: symmetric about 0 at the 98 % of |v|, its extremes signed.
  const sym = s.symmetricStats(Float64Array.from({ length: 101 }, (_, k) => (k === 100 ? -500 : k - 50)), null);
  expect(sym.lo === -sym.hi && sym.hi >= 49 && sym.hi < 51 && sym.min === -500 && sym.max === 49 && sym.nodes === 101,
    `symmetricStats: ${JSON.stringify(sym)}`);

  const uniform = s.drawableRange(3, 3);
  expect(uniform.uniform && uniform.range[0] < 3 && uniform.range[1] > 3 && near(uniform.range[0] + uniform.range[1], 6),
    `a uniform field does not get a span about its value: ${JSON.stringify(uniform)}`);
  expect(s.colorIndex(-1, 0, 1) === 0 && s.colorIndex(0, 0, 1) === 0 && s.colorIndex(1, 0, 1) === 255 &&
    s.colorIndex(7, 0, 1) === 255 && s.colorIndex(0.5, 0, 1) === 128, "colorIndex does not clamp to the ends");
  expect(s.formatScaleValue(-0.00001) === "-0.00001" && s.formatScaleValue(-0) === "0" &&
    s.formatScaleValue(123456) === "123500", "formatScaleValue");

  // The run's scale is the widest over its frames; per frame and typed do not depend on the others.
  const scales = new s.Scales();
  const frame = (lo, hi, speed) => ({ fluid: { lo, hi, speed }, all: { lo, hi, speed } });
  scales.add(frame(0, 1, 2));
  scales.add(frame(-1, 0.5, 3));
  scales.mode = "run";
  const run = scales.resolve(frame(-1, 0.5, 3), "fluid");
  expect(run.range.join() === "-1,1" && run.speed === 3 && /over the 2 frames/.test(run.rangeSource),
    `the run's widest range: ${JSON.stringify(run)}`);
  scales.mode = "frame";
  const one = scales.resolve(frame(-1, 0.5, 3), "fluid");
  expect(one.range.join() === "-1,0.5" && /this frame/.test(one.rangeSource), `per frame: ${JSON.stringify(one)}`);
  scales.mode = "typed";
  scales.typed = [-2, 4.5];
  const typed = scales.resolve(frame(-1, 0.5, 3), "fluid");
  expect(typed.typed && typed.range.join() === "-2,4.5" && typed.rangeSource === "typed" && typed.speed === 3,
    `typed: ${JSON.stringify(typed)}`);
  scales.reset();
  expect(scales.frames === 0 && scales.typed !== null, "reset forgets the typed range or keeps the frames");

  const comma = a.parseTypedRange("0,5", "1");
  expect(comma.errors?.length === 1 && comma.errors[0].field === "min" && /comma/.test(comma.errors[0].message),
    `"0,5" is not refused for its comma: ${JSON.stringify(comma)}`);
  const word = a.parseTypedRange("0", "abc");
  expect(word.errors?.[0].field === "max" && /not a number/.test(word.errors[0].message), `"abc": ${JSON.stringify(word)}`);
  const order = a.parseTypedRange("5", "1");
  expect(order.errors?.[0].field === "both", `min 5 > max 1 is not refused: ${JSON.stringify(order)}`);
  expect(a.parseTypedRange("2", "2").errors?.[0].field === "both", "min = max is not refused");
  expect(a.parseTypedRange(" -1e-1 ", "2.5").value?.join() === "-0.1,2.5", "\" -1e-1 \" to \"2.5\" is not read");
  return failures;
}

export async function scaleUnitChecks({ page, check, log }) {
  const failures = await page.evaluate(unitChecksInPage);
  check(failures.length === 0, `scale unit checks failed:\n  ${failures.join("\n  ")}`);
  log("scale unit checks (quantiles, fluid nodes, robust range, symmetric range, clamping, run widest, typed validation) pass");
}

/** After two animation frames every draw the page had asked for has happened. */
function drawn(page) {
  return page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

/** A digest of the channel canvas's pixels: equal pictures, equal digests. */
function canvasDigest(page) {
  return page.evaluate(() => {
    const c = document.querySelector("#channel");
    const d = new Uint32Array(c.getContext("2d").getImageData(0, 0, c.width, c.height).data.buffer);
    let h = 2166136261;
    for (let k = 0; k < d.length; k++) h = Math.imul(h ^ d[k], 16777619) >>> 0;
    return `${c.width}x${c.height}:${h.toString(16)}`;
  });
}

/** The RGB of the channel canvas at CSS px (x, y) and the colour map's entries. */
function pixelAndColormap(page, x, y) {
  return page.evaluate(async ([px, py]) => {
    const { COLORMAP } = await import("/view.js");
    const c = document.querySelector("#channel");
    const dpr = window.devicePixelRatio || 1;
    const d = c.getContext("2d").getImageData(Math.floor(px * dpr), Math.floor(py * dpr), 1, 1).data;
    return { rgb: [d[0], d[1], d[2]], colormap: Array.from(COLORMAP), dpr };
  }, [x, y]);
}

export async function scaleChecks({ page, snap, check, log, waitFor, runId }) {
  const scaleOf = async () => (await snap()).scale;
  const labelSays = (re, what) => waitFor(what, async () => {
    await drawn(page);
    const s = await scaleOf();
    return re.test(s.label) ? s : null;
  }, 5000, async () => JSON.stringify(await scaleOf()));
  const select = page.locator("#opt-scale");
  const region = page.locator("#opt-range");
  const min = page.locator("#range-min");
  const max = page.locator("#range-max");
  const error = page.locator("#range-error");

  // No probe on the canvas: it would be drawn in one picture and not in another.
  await page.mouse.move(2, 2);
  await waitFor("the probe to go", async () => (await snap()).probe === null, 5000);

  check((await select.inputValue()) === "frame", `the scale mode starts at ${await select.inputValue()}`);
  check(await min.isHidden(), "the typed range's inputs show in the per-frame mode");
  const fluid = await labelSays(/^p from \S+ to \S+ Pa: 2–98 % of the fluid outside the capsules in this frame/,
    "the per-frame label");
  log(`per frame: ${fluid.label}`);

  // The nodes inside the capsule are left out of the fluid's range, and so the range changes with the option
  // (with the solver, by tens of Pa: the capsule's inside pressure sits on more than 2 % of the nodes).
  const { fluid: fluidStats, all: allStats } = (await snap()).scaleStats;
  check(fluidStats.nodes < allStats.nodes, `the fluid outside the capsules counts ${fluidStats.nodes} nodes, the whole ` +
    `field ${allStats.nodes}: the nodes inside the capsules are not left out`);
  await region.selectOption("all");
  const all = await labelSays(/2–98 % of the whole field in this frame/, "the whole field's label");
  check(all.range.join() !== fluid.range.join(), `"fluid outside the capsules" and "whole field" give the same range ` +
    `${all.range}`);
  log(`whole field (${allStats.nodes} nodes, ${fluidStats.nodes} outside the capsules): ${all.label}`);
  await region.selectOption("fluid");
  await labelSays(/outside the capsules in this frame/, "the fluid's label again");

  const live = { frame: fluid, frameDigest: await canvasDigest(page), step: (await snap()).step };
  await select.selectOption("run");
  const run = await labelSays(/widest 2–98 % of the fluid outside the capsules over the (\d+) frames? received/,
    "the run's label");
  const runFrames = Number(/over the (\d+) frame/.exec(run.label)[1]);
  check(runFrames === run.frames && runFrames > 1, `the run's scale is over ${runFrames} frames, the page has ${run.frames}`);
  check(run.range[0] <= fluid.range[0] && run.range[1] >= fluid.range[1],
    `the run's range ${run.range} is narrower than the frame's ${fluid.range}`);
  log(`fixed for the run: ${run.label}`);

  // Typed: the inputs start from the range on screen; what is typed is what the label shows.
  await select.selectOption("typed");
  check(await min.isVisible(), "the typed range's inputs do not show in the typed mode");
  check((await min.inputValue()) !== "" && (await max.inputValue()) !== "", "the typed inputs start empty");
  await min.fill("-2");
  await max.fill("4.5");
  const typed = await labelSays(/^p from -2 to 4\.5 Pa: typed/, "the typed label");
  check(typed.range[0] === -2 && typed.range[1] === 4.5, `the typed range is ${typed.range}`);
  log(`typed: ${typed.label}`);
  const refused = async (minText, maxText, re, invalid) => {
    await min.fill(minText);
    await max.fill(maxText);
    const message = await waitFor(`"${minText}" to "${maxText}" refused`, async () => {
      const t = (await error.textContent())?.trim();
      return t && (await error.isVisible()) ? t : null;
    }, 5000);
    check(re.test(message), `"${minText}" to "${maxText}": the message "${message}" does not match ${re}`);
    check(/stays at -2 to 4\.5 Pa/.test(message), `the message "${message}" does not say the range kept`);
    for (const [input, name] of [[min, "min"], [max, "max"]]) {
      const marked = (await input.getAttribute("aria-invalid")) === "true";
      check(marked === invalid.includes(name), `${name} is ${marked ? "" : "not "}marked invalid for "${minText}" to "${maxText}"`);
    }
    await drawn(page);
    const s = await scaleOf();
    check(s.range[0] === -2 && s.range[1] === 4.5 && /^p from -2 to 4\.5 Pa: typed/.test(s.label),
      `the refused "${minText}" to "${maxText}" changed the scale: ${s.label}`);
    return message;
  };
  const commaMessage = await refused("0,5", "4.5", /^min: .*comma/, ["min"]);
  await refused("-2", "abc", /^max: .*not a number/, ["max"]);
  await refused("5", "1", /min \(5\) must be below max \(1\)/, ["min", "max"]);
  log(`refused with a visible message: "${commaMessage}"; "abc" and min 5 > max 1 too`);
  await min.fill("-2");
  await max.fill("4.5");
  await waitFor("the error to clear", async () => !(await error.isVisible()), 5000);
  await drawn(page);
  live.typedDigest = await canvasDigest(page);

  // The same frame re-opened: the run watched again from the run list; the page has its last frame only.
  await page.locator(`tr[data-id="${runId}"] button.watch`).click();
  await waitFor("the re-opened run's frame", async () => {
    const s = await snap();
    return s.runId === runId && s.meshReceived && s.framesReceived >= 1 && s.status === "completed";
  }, 15000, async () => JSON.stringify((await snap()).scale));
  const again = await snap();
  check(again.step === live.step, `the re-opened run's frame is step ${again.step}, the live page's last was ${live.step}`);
  await labelSays(/^p from -2 to 4\.5 Pa: typed/, "the typed label after re-opening");
  const typedDigest = await canvasDigest(page);
  check(typedDigest === live.typedDigest, `typed: the re-opened frame is drawn ${typedDigest}, live ${live.typedDigest}`);
  await select.selectOption("frame");
  const replayed = await labelSays(/in this frame/, "the per-frame label after re-opening");
  const frameDigest = await canvasDigest(page);
  check(replayed.label === live.frame.label && replayed.range.join() === live.frame.range.join(),
    `per frame: re-opened "${replayed.label}", live "${live.frame.label}"`);
  check(frameDigest === live.frameDigest, `per frame: the re-opened frame is drawn ${frameDigest}, live ${live.frameDigest}`);
  await select.selectOption("run");
  const replayedRun = await labelSays(/over the \d+ frames? received/, "the run's label after re-opening");
  check(replayedRun.frames === again.framesReceived, `the run's scale is over ${replayedRun.frames} frames, the page has ${again.framesReceived}`);
  log(`re-opened at step ${again.step}: per frame and typed drawn pixel for pixel as live (${frameDigest}); ` +
    `fixed for the run is over ${replayedRun.frames} frame(s) received`);

  // The finished run's "fixed for the run" then spans all its kept frames, read in a pass over them: its range
  // is the widest 2-98 % of the fluid over every frame GET /frames lists, each fetched and decoded here.
  const expected = await page.evaluate(async (id) => {
    const { decodeFrame } = await import("/app.js");
    const { frameStats } = await import("/scale.js");
    const { nodes } = window.capflow.frameData();
    const list = (await (await fetch(`/api/runs/${id}/frames`)).json()).frames;
    let lo = Infinity;
    let hi = -Infinity;
    for (const entry of list) {
      const frame = decodeFrame(await (await fetch(`/api/runs/${id}/frames/${entry.index}`)).arrayBuffer());
      const outlines = [];
      for (let i = 1; frame.arrays[`capsule${i}_mm`]; i++) outlines.push(frame.arrays[`capsule${i}_mm`]);
      const st = frameStats(nodes, frame.arrays, outlines)?.fluid;
      if (st?.lo === null || st?.lo === undefined) continue;
      lo = Math.min(lo, st.lo);
      hi = Math.max(hi, st.hi);
    }
    return { n: list.length, lo, hi };
  }, runId);
  const passed = await waitFor("the pass over the kept frames", async () => {
    await drawn(page);
    const s = await scaleOf();
    return new RegExp(`and all ${expected.n} kept frames of the run`).test(s.label) ? s : null;
  }, 30000, async () => JSON.stringify(await scaleOf()));
  const close = (a, b) => Math.abs(a - b) <= 1e-9 * Math.max(1, Math.abs(b));
  check(close(passed.range[0], expected.lo) && close(passed.range[1], expected.hi),
    `fixed for the run over all kept frames is ${passed.range}, the kept frames' widest is ${expected.lo} to ${expected.hi} Pa`);
  check(passed.range[0] < replayedRun.range[0] || passed.range[1] > replayedRun.range[1],
    `the pass over ${expected.n} kept frames did not widen the range ${replayedRun.range} of the frame received`);
  log(`fixed for the run after the pass: ${passed.label}`);

  // The colour under the probe, with a typed range and no arrows over it: the colour map's at the probe's p.
  await page.locator("#opt-arrows").uncheck();
  await select.selectOption("typed");
  const probe = await probePoint(page, snap, check);
  const { p, gradient, pxPerMm } = probe;
  // Width of the range: wide enough that the field's change within a pixel of the probe is under half a colour.
  const w = Math.max(1, 4 * Math.abs(p), 2 * 255 * gradient / pxPerMm);
  const colourAt = async (lo, hi) => {
    const loText = lo.toPrecision(7);
    const hiText = hi.toPrecision(7);
    await min.fill(loText);
    await max.fill(hiText);
    await waitFor(`the typed range ${loText} to ${hiText}`, async () => {
      await drawn(page);
      const s = await scaleOf();
      return s.range[0] === Number(loText) && s.range[1] === Number(hiText);
    }, 5000, async () => (await error.textContent()) ?? "");
    const at = (await snap()).probe;
    check(at.sample.p === p, `the probe moved or its reading changed: ${at.sample.p} Pa, was ${p} Pa`);
    const { rgb, colormap } = await pixelAndColormap(page, at.px, at.py);
    return { rgb, colormap, lo: Number(loText), hi: Number(hiText) };
  };
  const distance = (rgb, colormap, k) => Math.max(...[0, 1, 2].map((c) => Math.abs(rgb[c] - colormap[3 * k + c])));

  const inside = await colourAt(p - 0.37 * w, p + 0.63 * w);
  const f = ((p - inside.lo) / (inside.hi - inside.lo)) * 255;
  let best = { k: -1, d: Infinity };
  for (let k = Math.max(0, Math.floor(f - 1)); k <= Math.min(255, Math.ceil(f + 1)); k++) {
    const d = distance(inside.rgb, inside.colormap, k);
    if (d < best.d) best = { k, d };
  }
  check(best.d <= 2, `at the probe (p = ${p} Pa, colour ${f.toFixed(2)} of 255 on ${inside.lo} to ${inside.hi} Pa) ` +
    `the canvas is rgb(${inside.rgb}), the colour map's nearest there is entry ${best.k}, ${best.d} off`);
  const below = await colourAt(p + w, p + 2 * w);
  check(distance(below.rgb, below.colormap, 0) <= 1, `p below the typed range is drawn rgb(${below.rgb}), not the first colour`);
  const above = await colourAt(p - 2 * w, p - w);
  check(distance(above.rgb, above.colormap, 255) <= 1, `p above the typed range is drawn rgb(${above.rgb}), not the last colour`);
  log(`probe at (${probe.x}, ${probe.y}) mm, p = ${p.toPrecision(6)} Pa: on ${inside.lo} to ${inside.hi} Pa the canvas ` +
    `is rgb(${inside.rgb}), colour map entry ${best.k} (expected ${f.toFixed(2)}) within ${best.d}; ` +
    `clamped to the end colours below and above the range`);

  // Back to the defaults for the screenshot.
  await select.selectOption("frame");
  await page.locator("#opt-arrows").check();
  await page.mouse.move(2, 2);
  await drawn(page);
}

/**
 * Moves the probe with the keyboard to a point on a 0.25 mm grid (from x = 1.5 mm on the axis, where the arrow
 * keys start) in the fluid and clear of every capsule, and returns it with its p, the local |dp/dx| (Pa/mm, from
 * a 0.05 mm step) and the canvas's CSS px per mm.
 */
async function probePoint(page, snap, check) {
  const outlines = (await snap()).capsuleOutlines;
  const clear = (x, y) => outlines.every((xy) => {
    for (let k = 0; k < xy.length; k += 2) if (Math.hypot(xy[k] - x, xy[k + 1] - y) < 0.1) return false;
    let inside = false;
    for (let k = 0, m = xy.length - 2; k < xy.length; m = k, k += 2) {
      if ((xy[k + 1] > y) !== (xy[m + 1] > y) && x < ((xy[m] - xy[k]) * (y - xy[k + 1])) / (xy[m + 1] - xy[k + 1]) + xy[k]) {
        inside = !inside;
      }
    }
    return !inside;
  });
  const steps = [1, -1, 2, -2, 3, -3, 4, -4, 5, 6, 7, 8, 9, 10];
  const k = steps.find((s) => clear(1.5 + 0.25 * s, 0));
  check(k !== undefined, "no probe point on the axis clear of the capsules");
  const channel = page.locator("#channel");
  await channel.focus();
  await page.keyboard.press("Escape");
  const key = k > 0 ? "Shift+ArrowRight" : "Shift+ArrowLeft";
  for (let n = 0; n < Math.abs(k); n++) await page.keyboard.press(key);
  const at = (await snap()).probe;
  check(at && Math.abs(at.x - (1.5 + 0.25 * k)) < 1e-12 && at.y === 0 && at.sample,
    `the probe is at ${JSON.stringify(at)}, not (${1.5 + 0.25 * k}, 0) mm in the fluid`);
  await page.keyboard.press("ArrowRight");
  const next = (await snap()).probe;
  await page.keyboard.press("ArrowLeft");
  const back = (await snap()).probe;
  check(back.sample.p === at.sample.p, "the probe did not come back to its point");
  const pxPerMm = (next.px - at.px) / 0.05;
  const gradient = Math.abs(next.sample.p - at.sample.p) / 0.05;
  return { x: at.x, y: at.y, p: at.sample.p, gradient, pxPerMm };
}
