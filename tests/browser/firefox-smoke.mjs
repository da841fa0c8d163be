// A manual smoke test of the page in Firefox (Debian's firefox-esr), not run by CI: Playwright drives only its
// own Firefox builds, so this speaks Firefox's built-in Marionette protocol (length-prefixed JSON over TCP).
//
//   node tests/browser/firefox-smoke.mjs URL OUT.png
//
// It opens the page, waits for frames, checks that the channel canvas is painted in the colour map, that the
// page reported no error (window.capflow.snapshot().pageErrors), and saves a screenshot.

import { spawn } from "node:child_process";
import { mkdtempSync, rmSync, writeFileSync } from "node:fs";
import { connect } from "node:net";
import { tmpdir } from "node:os";
import path from "node:path";

const [url, out] = process.argv.slice(2);
if (!url || !out) {
  console.error("usage: node firefox-smoke.mjs URL OUT.png");
  process.exit(2);
}
const FIREFOX = process.env.FIREFOX ?? "/usr/bin/firefox-esr";
const PORT = 28000 + Math.floor(Math.random() * 1000);

/** A Marionette connection: `send(command, params)` resolves to the result or rejects with the error. */
function marionette(port) {
  return new Promise((resolve, reject) => {
    const socket = connect(port, "127.0.0.1");
    let buffer = Buffer.alloc(0);
    let id = 0;
    const pending = new Map();
    let greeted = false;
    socket.on("error", reject);
    socket.on("data", (data) => {
      buffer = Buffer.concat([buffer, data]);
      for (;;) {
        const colon = buffer.indexOf(":");
        if (colon < 0) return;
        const n = Number(buffer.subarray(0, colon).toString());
        if (buffer.length < colon + 1 + n) return;
        const message = JSON.parse(buffer.subarray(colon + 1, colon + 1 + n).toString());
        buffer = buffer.subarray(colon + 1 + n);
        if (!greeted) {
          greeted = true;
          resolve({
            send(command, params = {}) {
              const msgId = ++id;
              const body = JSON.stringify([0, msgId, command, params]);
              socket.write(`${Buffer.byteLength(body)}:${body}`);
              return new Promise((ok, fail) => pending.set(msgId, { ok, fail }));
            },
            close: () => socket.destroy(),
          });
          continue;
        }
        const [, msgId, error, result] = message;
        const p = pending.get(msgId);
        pending.delete(msgId);
        if (error) p?.fail(new Error(`${error.error}: ${error.message}`));
        else p?.ok(result);
      }
    });
  });
}

const profile = mkdtempSync(path.join(tmpdir(), "capflow-firefox-"));
writeFileSync(path.join(profile, "user.js"), [
  `user_pref("marionette.port", ${PORT});`,
  'user_pref("app.update.enabled", false);',
  'user_pref("browser.shell.checkDefaultBrowser", false);',
  'user_pref("datareporting.policy.dataSubmissionEnabled", false);',
  'user_pref("toolkit.telemetry.reportingpolicy.firstRun", false);',
  'user_pref("network.captive-portal-service.enabled", false);',
  'user_pref("browser.safebrowsing.update.enabled", false);',
].join("\n"));
const firefox = spawn(FIREFOX, ["--headless", "--marionette", "--no-remote", "--profile", profile], { stdio: "ignore" });

let client;
let status = 1;
try {
  for (let k = 0; k < 100 && !client; k++) {
    await new Promise((r) => setTimeout(r, 200));
    client = await marionette(PORT).catch(() => null);
  }
  if (!client) throw new Error("Firefox's Marionette did not answer");
  await client.send("WebDriver:NewSession", { capabilities: { alwaysMatch: { acceptInsecureCerts: true } } });
  await client.send("WebDriver:SetWindowRect", { width: 1400, height: 1000 });
  await client.send("WebDriver:Navigate", { url });
  const js = (script) => client.send("WebDriver:ExecuteScript", { script, args: [] }).then((r) => r.value);
  let state;
  for (let k = 0; k < 100; k++) {
    state = await js("return window.capflow ? window.capflow.snapshot() : null;");
    if (state && state.framesReceived > 0) break;
    await new Promise((r) => setTimeout(r, 200));
  }
  if (!state || state.framesReceived === 0) throw new Error(`no frame reached the page: ${JSON.stringify(state)}`);
  await new Promise((r) => setTimeout(r, 1000));
  const coverage = await js(`
    const canvas = document.querySelector("#channel");
    const d = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let colourful = 0;
    for (let k = 0; k < d.length; k += 4) if (d[k + 3] > 0 && Math.max(d[k], d[k + 1], d[k + 2]) - Math.min(d[k], d[k + 1], d[k + 2]) > 40) colourful++;
    return colourful / (d.length / 4);`);
  state = await js("return window.capflow.snapshot();");
  const shot = await client.send("WebDriver:TakeScreenshot", { full: true });
  writeFileSync(out, Buffer.from(shot.value, "base64"));
  console.log(`firefox: run ${state.runId} ${state.status}, ${state.framesReceived} frames, ${state.dp.t.length} dp points, ` +
    `${(100 * coverage).toFixed(0)} % of the channel in colour, page errors: ${state.pageErrors.length}; screenshot ${out}`);
  if (coverage < 0.3) throw new Error("the channel is not painted");
  if (state.pageErrors.length > 0) throw new Error(`page errors: ${state.pageErrors.join("; ")}`);
  status = 0;
} catch (err) {
  console.error(`firefox smoke test: FAIL: ${err.message}`);
} finally {
  client?.close();
  firefox.kill();
  await new Promise((r) => setTimeout(r, 500));
  rmSync(profile, { recursive: true, force: true });
  process.exit(status);
}
