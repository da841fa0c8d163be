// The run table and the links to runs, called by e2e.mjs at its end (its run completed and watched).
//
// "edit copy" on the run fills the form with its scene's E, d, ramp, end time and coupling (GET
// /api/runs/{id}/scene.json read in Node) and its name plus " (copy)" (none for an unnamed run). Then it creates runs through the API (one
// of them with an unbreakable 80-character name): while they wait, each queued row says its place in the queue as
// the server lists it (and has no thumbnail: it has no frame to draw); they are stopped. The table shows 20 runs a
// page, in the server's order, and the pager moves between pages; the filter keeps the runs whose name, id or status has the text (the same ones as
// computed here from GET /api/runs), says so, and says when none match. A link #/runs/ID opens that run in a new
// page; a click on a run sets the hash; back and forward go between the runs watched. At 1280 and 420 px wide the
// long name wraps inside its cell: the table does not scroll sideways and its delete button is on the screen. At
// 420 px the form comes before the run view and the run list, inside the window, and its preview follows d.
// The runs it created are deleted at the end.

const LONG_NAME = "CapsuleThroughThroat_E0.02_d0.6_parabolic_standard_0.5s_no_spaces_at_all_xxxxxxx";

async function rowIds(page) {
  return page.locator("#runs-body tr").evaluateAll((rows) => rows.map((r) => r.dataset.id));
}

export async function runsChecks({ page, snap, check, log, waitFor, api, baseUrl, runId, context }) {
  check(LONG_NAME.length === 80, `the long name has ${LONG_NAME.length} characters`);
  const post = (path, body) => api(path, {
    method: "POST", headers: body ? { "content-type": "application/json" } : {}, body: body ? JSON.stringify(body) : undefined,
  });

  // Duplicate and edit: the form gets the run's settings.
  await page.locator("#runs-filter").fill(runId);
  await waitFor("the run alone in the table", async () => JSON.stringify(await rowIds(page)) === JSON.stringify([runId]), 5000);
  await page.locator(`tr[data-id="${runId}"] button.copy`).click();
  await waitFor("the copy's note", async () => (await page.locator("#form-copy-note").isVisible()), 5000);
  const scene = (await api(`/api/runs/${runId}/scene.json`)).json;
  const info = (await api(`/api/runs/${runId}`)).json;
  const want = {
    modulus_n_per_m: scene.capsules[0].membrane.modulus_n_per_m, diameter_mm: scene.capsules[0].shape.diameter_mm,
    ramp: scene.inflow.ramp.kind, end_time_s: scene.numerics.end_time_s, coupling: scene.numerics.coupling,
  };
  for (const [name, value] of Object.entries(want)) {
    const got = await page.locator(`#f-${name}`).inputValue();
    check(typeof value === "number" ? Number(got) === value : got === value, `edit copy: ${name} is ${got}, the scene has ${value}`);
  }
  // A named run's copy is named after it; an unnamed one's is unnamed (the server names it by its settings).
  const copyName = scene.name ? `${scene.name} (copy)` : "";
  check((await page.locator("#f-name").inputValue()) === copyName, `edit copy: the name is not "${copyName}"`);
  if (info.preset) check((await page.locator("#f-preset").inputValue()) === info.preset, "edit copy: the preset is not the run's");
  const note = await page.evaluate(() => window.capflow.preview()?.note ?? "");
  check(note.startsWith(`d = ${want.diameter_mm} mm`), `the preview did not follow the copied d: "${note}"`);
  log(`edit copy of ${runId}: the form has its scene's ${JSON.stringify(want)}; "${(await page.locator("#form-copy-note").textContent()).trim()}"`);
  await page.locator("#runs-filter").fill("");

  // More runs than a page: 21 plus the long name, created and stopped. Each is a second of flow, so that the
  // queue behind the two running ones lasts while the page's list catches up: runs of 0.05 s (0.2 s of wall time
  // each) drained the queue before the page showed five of them waiting.
  const created = [];
  for (let k = 1; k <= 22; k++) {
    const name = k === 22 ? LONG_NAME : `table-check ${String(k).padStart(2, "0")}`;
    const r = await post("/api/runs", { name, end_time_s: 1 });
    check(r.status === 201, `POST /api/runs for ${name}: ${r.status} ${JSON.stringify(r.json)}`);
    created.push(r.json.id);
  }
  // The ones waiting say their place in the queue, as the server lists it.
  const queued = await waitFor("the queued runs in the table", async () => {
    const rows = await page.locator("#runs-body tr").evaluateAll((trs) => trs.map((r) => [r.dataset.id,
      r.querySelector(".c-status").textContent + (r.querySelector("img.thumb") ? " with a thumbnail" : "")]));
    const listed = (await snap()).runs;
    const waiting = listed.filter((r) => r.status === "queued");
    if (waiting.length < 5) return null;
    const text = new Map(rows);
    return waiting.filter((r) => text.has(r.id)).map((r) => [r.queue_position, text.get(r.id)]);
  }, 10000);
  check(queued.length >= 5 && queued.every(([p, t]) => t === `queued (#${p})`), `queued rows: ${JSON.stringify(queued)}`);
  const places = queued.map(([p]) => p).sort((a, b) => a - b);
  check(places.every((p, k) => k === 0 || p === places[k - 1] + 1), `the places in the queue are not consecutive: ${places}`);
  log(`${queued.length} queued runs say their place: ${queued.slice(0, 3).map(([, t]) => t).join(", ")}, …`);
  for (const id of created) await post(`/api/runs/${id}/stop`);
  await waitFor("the created runs stopped", async () => {
    const runs = (await api("/api/runs")).json.runs;
    return created.every((id) => ["stopped", "completed", "failed"].includes(runs.find((r) => r.id === id)?.status));
  }, 60000);

  // Pages of 20, in the server's order.
  const all = (await api("/api/runs")).json.runs;
  const n = all.length;
  const first = await waitFor("page 1 of the run table", async () => {
    const ids = await rowIds(page);
    const text = await page.locator("#runs-page").textContent();
    return ids.length === 20 && text === `page 1 of ${Math.ceil(n / 20)} · ${n} runs` ? ids : null;
  }, 10000, async () => `${await page.locator("#runs-page").textContent()}, ${(await rowIds(page)).length} rows`);
  check(JSON.stringify(first) === JSON.stringify(all.slice(0, 20).map((r) => r.id)), "page 1 is not the server's first 20 runs");
  check(await page.locator("#runs-prev").isDisabled(), "newer is enabled on page 1");
  await page.locator("#runs-next").click();
  const second = await rowIds(page);
  check(JSON.stringify(second) === JSON.stringify(all.slice(20, 40).map((r) => r.id)), `page 2 has ${second}`);
  check((await page.locator("#runs-page").textContent()).startsWith("page 2 of"), "the pager does not say page 2");
  await page.locator("#runs-prev").click();
  check(JSON.stringify(await rowIds(page)) === JSON.stringify(first), "newer does not go back to page 1");
  log(`${n} runs: page 1 has the newest 20, page 2 the next ${second.length}`);

  // The filter, by name and by status.
  for (const text of ["table-check 1", "Stopped"]) {
    await page.locator("#runs-filter").fill(text);
    const f = text.toLowerCase();
    const expected = all.filter((r) => [r.name, r.id, r.status].some((v) => String(v ?? "").toLowerCase().includes(f)));
    const shown = await waitFor(`the rows matching "${text}"`, async () => {
      const ids = await rowIds(page);
      return ids.length === Math.min(20, expected.length) ? ids : null;
    }, 5000);
    check(JSON.stringify(shown) === JSON.stringify(expected.slice(0, 20).map((r) => r.id)), `filter "${text}": rows ${shown}`);
    check((await page.locator("#runs-page").textContent()).includes(`${expected.length} of ${n} runs match`), `filter "${text}": the pager's words`);
    log(`filter "${text}": the ${expected.length} runs whose name, id or status has it`);
  }
  await page.locator("#runs-filter").fill("no run has this");
  await waitFor("no row", async () => (await rowIds(page)).length === 0, 5000);
  check((await page.locator("#runs-empty").textContent()).includes("No run matches"), "no word when no run matches");
  await page.locator("#runs-filter").fill("");

  // Links: #/runs/ID opens that run in a new page; clicks set the hash; back and forward follow it.
  const [a, b] = [created[3], created[5]];
  const other = await context.newPage();
  await other.goto(new URL(`/#/runs/${a}`, baseUrl).href);
  const opened = await waitFor("the linked run in a new page", async () => {
    const id = await other.evaluate(() => window.capflow?.snapshot().runId).catch(() => null);
    return id ?? null;
  }, 10000);
  await other.close();
  check(opened === a, `#/runs/${a} opened ${opened}`);
  const watchRun = async (id) => {
    await page.locator("#runs-filter").fill(id);
    await page.locator(`tr[data-id="${id}"] button.watch`).click();
    await waitFor(`${id} watched`, async () => (await snap()).runId === id, 5000);
  };
  await watchRun(a);
  check((await page.evaluate(() => location.hash)) === `#/runs/${a}`, "a click did not set the hash");
  await watchRun(b);
  check((await page.evaluate(() => location.hash)) === `#/runs/${b}`, "a click did not set the hash");
  await page.goBack();
  await waitFor(`back to ${a}`, async () => (await snap()).runId === a, 5000);
  await page.goForward();
  await waitFor(`forward to ${b}`, async () => (await snap()).runId === b, 5000);
  log(`#/runs/${a} opens it in a new page; clicks set the hash; back shows ${a} again and forward ${b}`);
  await watchRun(runId);
  await page.locator("#runs-filter").fill("");

  // The long name wraps; the delete button stays on the screen, at 1280 and at 420 px.
  const viewport = page.viewportSize();
  for (const width of [1280, 420]) {
    await page.setViewportSize({ width, height: 900 });
    await page.locator(`tr[data-id="${created[21]}"]`).scrollIntoViewIfNeeded();
    await page.waitForTimeout(200);
    const m = await page.evaluate((id) => {
      const row = document.querySelector(`tr[data-id="${id}"]`);
      const box = document.querySelector(".table-scroll");
      const del = row.querySelector(".c-delete button").getBoundingClientRect();
      const name = row.querySelector(".c-run button");
      return {
        del: { left: del.left, right: del.right }, scroll: [box.scrollWidth, box.clientWidth], boxRight: box.getBoundingClientRect().right,
        name: [name.scrollWidth, name.clientWidth], nameRight: name.getBoundingClientRect().right,
        cellRight: row.querySelector(".c-run").getBoundingClientRect().right, page: document.documentElement.scrollWidth,
      };
    }, created[21]);
    check(m.scroll[0] <= m.scroll[1] + 1, `${width} px: the run table scrolls sideways (${m.scroll[0]} > ${m.scroll[1]} px)`);
    check(m.del.right <= Math.min(width, m.boxRight) + 1 && m.del.left >= 0, `${width} px: the delete button is at ${JSON.stringify(m.del)}`);
    check(m.name[0] <= m.name[1] + 1 && m.nameRight <= m.cellRight + 1, `${width} px: the long name overflows its button or cell`);
    check(m.page <= width, `${width} px: the page is ${m.page} px wide`);
    log(`${width} px: the 80-character name wraps in its cell; delete at ${m.del.left.toFixed(0)}–${m.del.right.toFixed(0)} px`);
  }

  // At 420 px the form comes first, inside the window, and works.
  const order = await page.evaluate(() => {
    const top = (sel) => document.querySelector(sel).getBoundingClientRect().top + window.scrollY;
    const inputs = [...document.querySelectorAll("#new-run input, #new-run select, #start")].map((e) => e.getBoundingClientRect());
    return { form: top("#new-run"), watch: top(".watch"), runs: top(".runs"), widest: Math.max(...inputs.map((r) => r.right)), left: Math.min(...inputs.map((r) => r.left)) };
  });
  check(order.form < order.watch && order.form < order.runs, `420 px: the form is not first (${JSON.stringify(order)})`);
  check(order.widest <= 420 && order.left >= 0, `420 px: the form's inputs reach ${order.left}–${order.widest} px`);
  await page.locator("#f-diameter_mm").fill("0.5");
  await waitFor("the preview at 420 px", async () => (await page.evaluate(() => window.capflow.preview()?.note ?? "")).startsWith("d = 0.5 mm fits"), 5000);
  log(`420 px: the form is first (top ${order.form.toFixed(0)} px, run view ${order.watch.toFixed(0)} px, list ${order.runs.toFixed(0)} px) and follows d`);
  await page.setViewportSize(viewport);

  for (const id of created) {
    const r = await api(`/api/runs/${id}`, { method: "DELETE" });
    check(r.status === 204 || r.status === 200, `DELETE ${id}: ${r.status}`);
  }
}
