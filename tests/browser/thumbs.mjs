// The run table's thumbnails, called by e2e.mjs once its run has completed (before runs.mjs adds its runs).
//
// GET /api/pictures says whether the server draws pictures. When it does, the completed run's row has an img of
// its last kept frame: loaded and 160 px wide (naturalWidth), not one flat colour (its pixels read back through
// a canvas), its alt text naming the run and the frame's time, and its URL answering a PNG 160 px wide whose
// X-Capflow-Frame-Time-S is the time of the run's last kept frame (GET /api/runs/{id}/frames) and which may be
// cached (the run is finished). Over two refreshes of the table the img stays the same element and is not
// fetched again. When the server draws no pictures no row has a thumbnail, and the log says why; with
// CAPFLOW_REQUIRE_GPU=1 (CI, which has an adapter) that is a failure.

const PNG_SIGNATURE = [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a];
const WIDTH_PX = 160;
const POLL_MS = 2000; // the page's refresh of the run list

export async function thumbnailChecks({ page, check, log, waitFor, api, baseUrl, runId }) {
  const pictures = (await api("/api/pictures")).json;
  check(pictures && typeof pictures.available === "boolean", `GET /api/pictures: ${JSON.stringify(pictures)}`);
  const row = page.locator(`tr[data-id="${runId}"]`);
  await page.locator("#runs-filter").fill(runId);
  await waitFor("the run alone in the table", async () => (await page.locator("#runs-body tr").count()) === 1, 5000);
  await row.scrollIntoViewIfNeeded();

  if (!pictures.available) {
    check(process.env.CAPFLOW_REQUIRE_GPU !== "1",
      `CAPFLOW_REQUIRE_GPU=1 but the server draws no pictures: ${pictures.adapter}`);
    // The page asked at its start; a refresh later its rows would have them if it had got it wrong.
    await page.waitForTimeout(POLL_MS + 500);
    const shown = await page.locator("#runs-body img.thumb").count();
    check(shown === 0, `${shown} thumbnails shown though the server draws no pictures`);
    log(`no thumbnails: the server draws no pictures (${pictures.adapter})`);
    await page.locator("#runs-filter").fill("");
    return;
  }

  const frames = (await api(`/api/runs/${runId}/frames`)).json.frames;
  check(frames.length > 0, "the completed run keeps no frames");
  const last = frames[frames.length - 1];
  const img = row.locator("img.thumb");
  // The server's first picture opens its renderer: a software adapter takes a few seconds.
  const loaded = await waitFor("the completed run's thumbnail to load", async () => {
    if ((await img.count()) !== 1) return null;
    const s = await img.evaluate((el) => ({ complete: el.complete, natural: el.naturalWidth, height: el.naturalHeight,
      src: el.currentSrc || el.src, alt: el.alt }));
    return s.complete && s.natural > 0 ? s : null;
  }, 60000, async () => `${await img.count()} img in the row`);
  check(loaded.natural === WIDTH_PX, `the thumbnail is ${loaded.natural} px wide, not ${WIDTH_PX}`);
  check(loaded.alt.includes(runId) && loaded.alt.includes(`t = ${last.time_s.toFixed(3)} s`),
    `the thumbnail's alt text "${loaded.alt}" does not name ${runId} and t = ${last.time_s.toFixed(3)} s`);

  // Its pixels: the channel's colour map and more, not one flat colour (a blank or failed picture).
  const pixels = await img.evaluate((el) => {
    const c = document.createElement("canvas");
    c.width = el.naturalWidth;
    c.height = el.naturalHeight;
    const ctx = c.getContext("2d");
    ctx.drawImage(el, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    const seen = new Map();
    for (let k = 0; k < d.length; k += 4) {
      const q = ((d[k] >> 3) << 10) | ((d[k + 1] >> 3) << 5) | (d[k + 2] >> 3);
      seen.set(q, (seen.get(q) ?? 0) + 1);
    }
    const commonest = Math.max(...seen.values());
    return { distinct: seen.size, commonest: commonest / (d.length / 4) };
  });
  check(pixels.distinct > 16 && pixels.commonest < 0.9,
    `the thumbnail looks flat: ${pixels.distinct} colours, the commonest on ${(100 * pixels.commonest).toFixed(0)} % of it`);

  // Its URL, fetched here: a PNG of the width asked, of the run's last kept frame.
  const response = await fetch(new URL(loaded.src, baseUrl));
  check(response.status === 200, `GET ${loaded.src}: ${response.status}`);
  check(response.headers.get("content-type") === "image/png", `GET ${loaded.src}: ${response.headers.get("content-type")}`);
  const png = new Uint8Array(await response.arrayBuffer());
  check(PNG_SIGNATURE.every((b, k) => png[k] === b), `GET ${loaded.src} is not a PNG`);
  const pngWidth = new DataView(png.buffer).getUint32(16); // IHDR's width, big-endian, after the signature and tag
  check(pngWidth === WIDTH_PX, `the PNG is ${pngWidth} px wide`);
  const frameTime = Number(response.headers.get("x-capflow-frame-time-s"));
  check(frameTime === last.time_s,
    `the thumbnail is of t = ${response.headers.get("x-capflow-frame-time-s")} s, the last kept frame is at ${last.time_s} s`);
  const cache = response.headers.get("cache-control") ?? "";
  check(/max-age=\d+/.test(cache), `a finished run's picture is not cacheable: Cache-Control "${cache}"`);

  // Refreshes of the table keep the img: the same element, no new request for it.
  const fetched = [];
  const onRequest = (r) => r.url().includes(`/api/runs/${runId}/frame.png`) && fetched.push(r.url());
  page.on("request", onRequest);
  await img.evaluate((el) => { window.__capflowThumb = el; });
  await page.waitForTimeout(2 * POLL_MS + 500);
  page.off("request", onRequest);
  const same = await img.evaluate((el) => el === window.__capflowThumb);
  check(same, "the thumbnail's img was created again on a refresh of the table");
  check(fetched.length === 0, `the thumbnail was fetched again on a refresh: ${fetched.join(", ")}`);
  await page.evaluate(() => { delete window.__capflowThumb; });
  log(`thumbnail of ${runId} (${pictures.adapter}): ${loaded.natural} x ${loaded.height} px, ${pixels.distinct} colours, ` +
    `of the last kept frame t = ${frameTime} s ("${cache}"), kept over two refreshes; alt "${loaded.alt}"`);
  await page.locator("#runs-filter").fill("");
}
