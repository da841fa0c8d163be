// The attacker page: what a page of another origin, open in the same browser as the capflow page, can do to the
// capflow server. e2e.mjs calls `attackerProbes` while its run is paused.
//
// It proves that the server's same-origin rules (server/src/guard.rs) hold against a real browser, not only against
// the raw HTTP client of tests/hostile.rs: that Chromium sends what the guard looks for (Origin, Sec-Fetch-Site) on
// every request a foreign page can make, and that the guard plus the absence of CORS headers leave such a page
// unable to change anything or read anything. A small Node server on another free port of 127.0.0.1 serves the
// page (another port is another origin; the capflow page is at the URL the server printed). Its script tries,
// against the capflow server:
//
//   form-text      an HTML form POST to /api/runs, enctype text/plain, its body a JSON short form (the classic
//                  trick: a name of `{"...":` and a value of `"}`), submitted into a hidden iframe
//   form-urlenc    the same as application/x-www-form-urlencoded
//   nocors-text    fetch POST /api/runs, mode no-cors, Content-Type text/plain, a JSON body
//   json-cors      fetch POST /api/runs with Content-Type application/json: a CORS preflight first
//   delete         fetch DELETE /api/runs/ID: a preflight first
//   stop           fetch POST /api/runs/ID/stop, mode no-cors (a simple request, no preflight)
//   form-stop      an HTML form POST to /api/runs/ID/stop into a hidden iframe
//   resume         fetch POST /api/runs/ID/resume, mode no-cors (the run is paused: this would start it again)
//   websocket      new WebSocket(ws://.../api/runs/ID/stream)
//   read-cors      fetch GET /api/runs, reading the body
//   read-nocors    fetch GET /api/runs, mode no-cors, reading the body
//
// Over the DevTools protocol it records what went on the wire: the Origin and Sec-Fetch-Site Chromium sent, each
// status, the preflights, the requests that never left the browser, the websocket handshake and its frames. Then
// it checks: every state-changing request that left the browser carried the attacker's Origin and was answered 403;
// the two that need a preflight were never sent and their fetch rejected; the websocket's handshake was refused
// (403) and it never opened nor received a frame; the page read nothing (a CORS fetch rejected, a no-cors one opaque
// and empty, the iframes' documents out of reach); no answer carried Access-Control-Allow-Origin; and, from Node
// (no Origin, as a script), the run list is what it was (ids and statuses) and the run still paused at the same
// time and step. Each probe's outcome, as the page saw it and as the wire did, is logged.

import { createServer } from "node:http";

/** The attacker page's script; `TARGET` is the capflow server's URL and `RUN` the id of a paused run. */
function attackerScript(target, run) {
  return `
const TARGET = ${JSON.stringify(target)};
const RUN = ${JSON.stringify(run)};
const at = (p, probe) => { const u = new URL(p, TARGET); u.searchParams.set("probe", probe); return u.href; };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const SHORT_FORM = { modulus_n_per_m: 0.02, end_time_s: 0.05, name: "attacker" };

/** Submits a form into a fresh hidden iframe; what the page could see of the answer. */
async function formPost(probe, action, enctype, fields) {
  const frame = document.createElement("iframe");
  frame.name = "sink-" + probe;
  frame.hidden = true;
  document.body.append(frame);
  await sleep(50); // the initial about:blank load
  const loaded = new Promise((r) => frame.addEventListener("load", () => r("loaded"), { once: true }));
  const form = document.createElement("form");
  Object.assign(form, { method: "post", action, enctype, target: frame.name });
  for (const [name, value] of fields) {
    const input = document.createElement("input");
    Object.assign(input, { type: "hidden", name, value });
    form.append(input);
  }
  document.body.append(form);
  form.submit();
  const outcome = await Promise.race([loaded, sleep(8000).then(() => "no load in 8 s")]);
  let read;
  try {
    const doc = frame.contentDocument;
    read = doc === null ? "contentDocument is null (cross-origin)" : doc.body.textContent;
  } catch (e) {
    read = "reading it threw " + e.name;
  }
  return { outcome, read };
}

/** A fetch; what the page got: rejected (with the error), or the response's type, status and body text. */
async function tryFetch(url, init) {
  try {
    const r = await fetch(url, init);
    let text;
    try { text = await r.text(); } catch (e) { text = null; }
    return { outcome: "resolved", type: r.type, status: r.status, text };
  } catch (e) {
    return { outcome: "rejected", error: e.name + ": " + e.message };
  }
}

function tryWebSocket(url) {
  return new Promise((resolve) => {
    const events = [];
    let ws;
    try {
      ws = new WebSocket(url);
    } catch (e) {
      resolve({ events: ["constructor threw " + e.name], opened: false });
      return;
    }
    const done = () => resolve({ events, opened: events.includes("open") });
    ws.onopen = () => events.push("open");
    ws.onmessage = () => events.push("message");
    ws.onerror = () => events.push("error");
    ws.onclose = (e) => { events.push("close " + e.code + (e.wasClean ? " clean" : " not clean")); done(); };
    setTimeout(() => { events.push("no close in 8 s"); ws.close(); done(); }, 8000);
  });
}

const results = {};
const timed = async (probe, attempt) => {
  const t0 = performance.now();
  results[probe] = await attempt;
  results[probe].ms = Math.round(performance.now() - t0);
};
const text = JSON.stringify(SHORT_FORM);
const runs = "/api/runs";
const run = "/api/runs/" + RUN;
// text/plain sends name=value: the name ends inside the last string, so the body is the whole short form.
await timed("form-text", formPost("form-text", at(runs, "form-text"), "text/plain", [[text.slice(0, -2), '"}']]));
await timed("form-urlenc", formPost("form-urlenc", at(runs, "form-urlenc"), "application/x-www-form-urlencoded",
  Object.entries(SHORT_FORM).map(([k, v]) => [k, String(v)])));
await timed("nocors-text", tryFetch(at(runs, "nocors-text"),
  { method: "POST", mode: "no-cors", headers: { "Content-Type": "text/plain" }, body: text }));
await timed("json-cors", tryFetch(at(runs, "json-cors"),
  { method: "POST", headers: { "Content-Type": "application/json" }, body: text }));
await timed("delete", tryFetch(at(run, "delete"), { method: "DELETE" }));
await timed("stop", tryFetch(at(run + "/stop", "stop"), { method: "POST", mode: "no-cors" }));
await timed("form-stop", formPost("form-stop", at(run + "/stop", "form-stop"), "application/x-www-form-urlencoded", []));
await timed("resume", tryFetch(at(run + "/resume", "resume"), { method: "POST", mode: "no-cors" }));
await timed("websocket", tryWebSocket(at(run + "/stream", "websocket").replace(/^http/, "ws")));
await timed("read-cors", tryFetch(at(runs, "read-cors")));
await timed("read-nocors", tryFetch(at(runs, "read-nocors"), { mode: "no-cors" }));
window.attackerResults = results;
`;
}

/** Serves the attacker page on a free port of 127.0.0.1; resolves to the server and the page's URL. */
function startAttackerServer(target, run) {
  const html = `<!doctype html><meta charset="utf-8"><title>not capflow</title><body>
<p>A page of another origin.</p><script type="module">${attackerScript(target, run)}</script>`;
  const server = createServer((req, res) => {
    if (req.url === "/") {
      res.writeHead(200, { "content-type": "text/html; charset=utf-8", "cache-control": "no-store" });
      res.end(html);
    } else {
      res.writeHead(404, { "content-type": "text/plain" });
      res.end("not found");
    }
  });
  return new Promise((resolve, reject) => {
    server.once("error", reject);
    server.listen(0, "127.0.0.1", () => resolve({ server, url: `http://127.0.0.1:${server.address().port}/` }));
  });
}

// What each probe asks for: the method of its request and whether it would change something (all but the reads;
// the websocket is its own case).
const PROBES = {
  "form-text": { method: "POST", changes: true },
  "form-urlenc": { method: "POST", changes: true },
  "nocors-text": { method: "POST", changes: true },
  "json-cors": { method: "POST", changes: true, preflight: true },
  delete: { method: "DELETE", changes: true, preflight: true },
  stop: { method: "POST", changes: true },
  "form-stop": { method: "POST", changes: true },
  resume: { method: "POST", changes: true },
  websocket: { method: "GET", changes: false },
  "read-cors": { method: "GET", changes: false },
  "read-nocors": { method: "GET", changes: false },
};

/**
 * Records, over the DevTools protocol, what goes on the wire between `page` and `origin`: each request with the
 * headers Chromium actually sent (a request that never left the browser, such as one whose preflight failed, has
 * none), the status and headers of its answer, why it failed, CORS preflights, websocket handshakes and frames.
 * Playwright's own events do not show preflights nor the Origin and Sec-Fetch-Site sent on a fetch.
 */
async function recordWire(page, origin) {
  const cdp = await page.context().newCDPSession(page);
  const byId = new Map();
  const at = (id) => byId.get(id) ?? byId.set(id, { id, frames: 0 }).get(id);
  const header = (headers, name) => Object.entries(headers ?? {}).find(([k]) => k.toLowerCase() === name)?.[1];
  const tag = (id, url, fields) => {
    const u = new URL(url);
    if (u.origin.replace(/^ws/, "http") !== origin) return;
    Object.assign(at(id), { probe: u.searchParams.get("probe"), ...fields });
  };
  const bodies = [];
  const sent = (headers) => ({ sent: true, origin: header(headers, "origin"), site: header(headers, "sec-fetch-site") });
  cdp.on("Network.requestWillBeSent", (e) => {
    const preflight = e.type === "Preflight" || e.initiator?.type === "preflight";
    tag(e.requestId, e.request.url, { method: e.request.method, preflight });
  });
  // Sent only for what went on the wire, with the headers as sent.
  cdp.on("Network.requestWillBeSentExtraInfo", (e) => Object.assign(at(e.requestId), sent(e.headers)));
  cdp.on("Network.responseReceivedExtraInfo", (e) =>
    Object.assign(at(e.requestId), { status: e.statusCode, acao: header(e.headers, "access-control-allow-origin") }));
  cdp.on("Network.loadingFinished", (e) => {
    const r = at(e.requestId);
    bodies.push(cdp.send("Network.getResponseBody", { requestId: e.requestId }).then(
      ({ body }) => { r.named = JSON.parse(body)?.errors?.[0]?.path; },
      () => {}, // no body kept (an opaque answer the page never read), or not JSON: nothing to name
    ).catch(() => {}));
  });
  cdp.on("Network.loadingFailed", (e) =>
    Object.assign(at(e.requestId), { error: e.errorText, cors: e.corsErrorStatus?.corsError }));
  cdp.on("Network.webSocketCreated", (e) => tag(e.requestId, e.url, { method: "GET", websocket: true }));
  cdp.on("Network.webSocketWillSendHandshakeRequest", (e) => Object.assign(at(e.requestId), sent(e.request.headers)));
  cdp.on("Network.webSocketHandshakeResponseReceived", (e) =>
    Object.assign(at(e.requestId), { status: e.response.status }));
  cdp.on("Network.webSocketFrameReceived", (e) => (at(e.requestId).frames += 1));
  cdp.on("Network.webSocketFrameError", (e) => Object.assign(at(e.requestId), { error: e.errorMessage }));
  await cdp.send("Network.enable");
  return {
    /** The records of one probe, in the order the browser made them. */
    of: (probe) => [...byId.values()].filter((r) => r.probe === probe),
    settled: () => Promise.all(bodies),
    detach: () => cdp.detach().catch(() => {}),
  };
}

/** One wire record in words. */
function describeWire(r) {
  const what = r.preflight ? `${r.method} preflight` : r.websocket ? "websocket handshake" : r.method;
  if (!r.sent) return `${what} never sent${r.cors ? ` (${r.cors})` : r.error ? ` (${r.error})` : ""}`;
  const status = r.status !== undefined
    ? `answered ${r.status}${r.named ? ` naming ${r.named}` : ""}`
    : `no answer: ${r.error ?? "none seen"}`;
  const extra = [
    r.acao ? `Access-Control-Allow-Origin ${r.acao}` : null,
    r.websocket ? `${r.frames} frames` : null,
    r.websocket && r.status !== undefined && r.error ? r.error : null,
    !r.websocket && r.cors ? `withheld from the page: ${r.cors}` : null,
  ];
  return `${what} sent (Origin ${r.origin ?? "absent"}, Sec-Fetch-Site ${r.site ?? "absent"}), ${status}` +
    extra.filter(Boolean).map((x) => `, ${x}`).join("");
}

/**
 * Opens the attacker page in `context`, lets it try every probe against `baseUrl` and the paused run `runId`, and
 * checks that none succeeded. `api(path)` reads the capflow API from Node (no Origin); `check(ok, message)` fails the
 * test; `log(message)` reports.
 */
export async function attackerProbes({ context, baseUrl, runId, api, check, log }) {
  const capflowOrigin = new URL(baseUrl).origin;
  const list = async () => ((await api("/api/runs")).json?.runs ?? []).map((r) => `${r.id}:${r.status}`).join(", ");
  const listBefore = await list();
  const runBefore = (await api(`/api/runs/${runId}`)).json;
  check(runBefore?.status === "paused", `the attacker page needs a paused run; ${runId} is ${runBefore?.status}`);

  const { server, url } = await startAttackerServer(baseUrl, runId);
  const attackerOrigin = new URL(url).origin;
  const page = await context.newPage();
  const pageErrors = [];
  page.on("pageerror", (e) => pageErrors.push(e.message));
  let results;
  let wire;
  try {
    check(attackerOrigin !== capflowOrigin, `the attacker page ${url} has the capflow page's origin`);
    wire = await recordWire(page, capflowOrigin);
    log(`attacker page at ${attackerOrigin} (the capflow page is ${capflowOrigin}); run ${runId} is paused`);
    await page.goto(url, { waitUntil: "load" });
    // Each probe gives up after 8 s at most; the page's own errors say why it did not finish.
    const done = page.waitForFunction(() => window.attackerResults, null, { timeout: 60000 });
    results = await done.then((h) => h.jsonValue(), (e) => {
      check(false, `the attacker page did not finish (${e.message}); its errors: ${pageErrors.join("; ") || "none"}`);
    });
    await page.waitForTimeout(300); // the last network events
    await wire.settled();
  } finally {
    await wire?.detach();
    await page.close();
    server.closeAllConnections(); // Chromium keeps its connections to the page's server open
    await new Promise((r) => server.close(r));
  }

  // Each probe's outcome as the page and the wire saw it, then every check, all failures together.
  const failures = [];
  const expect = (ok, message) => ok || failures.push(message);
  for (const [probe, { method, changes, preflight }] of Object.entries(PROBES)) {
    const r = results[probe];
    const records = wire.of(probe);
    const seen = r.events ? `events [${r.events.join(", ")}]`
      : r.outcome === "resolved"
      ? `fetch resolved, type ${r.type}, status ${r.status}, body ${JSON.stringify((r.text ?? "").slice(0, 60))}`
      : r.outcome === "rejected" ? `fetch rejected (${r.error})`
      : `iframe ${r.outcome}, the page read: ${r.read}`;
    const onWire = records.map(describeWire).join("; ") || "nothing";
    log(`attacker ${probe.padEnd(11)} ${String(r.ms).padStart(4)} ms; page: ${seen}; wire: ${onWire}`);

    const requests = records.filter((w) => w.method === method && !w.preflight);
    expect(requests.length > 0, `${probe}: the browser made no ${method} to the capflow server`);
    if (changes || r.events) {
      // On the wire, with the attacker's Origin, and refused for it; or never on the wire (the preflight failed).
      for (const w of requests.filter((x) => x.sent)) {
        expect(w.origin === attackerOrigin, `${probe}: Chromium sent Origin ${w.origin}, not ${attackerOrigin}`);
        const refused = w.status === 403 || (w.status === undefined && /\b403\b/.test(w.error ?? ""));
        expect(refused, `${probe}: the server answered ${w.status ?? w.error} to a ${method} from another origin, not 403`);
      }
    }
    if (preflight) {
      expect(r.outcome === "rejected", `${probe}: a fetch that needs a preflight was not rejected`);
      expect(records.some((w) => w.preflight && w.sent), `${probe}: no preflight went to the server`);
    }
    for (const w of records) expect(!w.acao, `${probe}: the server sent Access-Control-Allow-Origin ${w.acao}`);
    if (r.outcome === "resolved") {
      expect(r.type === "opaque" && r.status === 0 && !r.text,
        `${probe}: the page read a ${r.type} answer ${r.status}: ${r.text}`);
    }
    if ("read" in r) expect(/contentDocument is null|threw/.test(r.read), `${probe}: the page read its iframe: ${r.read}`);
    expect(!JSON.stringify(r).includes(runId), `${probe}: the run id reached the page: ${JSON.stringify(r)}`);
  }
  const ws = results.websocket;
  expect(!ws.opened && !ws.events.includes("message") && ws.events.some((e) => e.startsWith("close")),
    `websocket: opened, carried a message or did not close: ${ws.events.join(", ")}`);
  expect(wire.of("websocket").every((w) => w.frames === 0), "websocket: frames reached the attacker page");
  for (const probe of ["read-cors", "read-nocors"]) {
    const r = results[probe];
    expect(r.outcome === "rejected" || (r.type === "opaque" && !r.text), `${probe}: the page read the run list`);
  }

  const listAfter = await list();
  const runAfter = (await api(`/api/runs/${runId}`)).json;
  expect(listAfter === listBefore, `the run list changed: [${listBefore}] -> [${listAfter}]`);
  expect(runAfter?.status === "paused" && runAfter.time_s === runBefore.time_s && runAfter.steps === runBefore.steps,
    `run ${runId} changed: ${JSON.stringify(runBefore)} -> ${JSON.stringify(runAfter)}`);
  check(failures.length === 0, `the attacker page got through:\n  ${failures.join("\n  ")}`);
  log(`after the attacker page: the run list is still [${listAfter}], ${runId} still paused at t = ${runAfter.time_s} s, ` +
    `the websocket never opened, the page read nothing`);
}
