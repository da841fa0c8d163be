//! The page end to end in real headless Chromium: starts `capflow serve` on a free port with
//! an empty data directory, runs `node tests/browser/e2e.mjs URL OUTDIR` against it and asserts that it passes.
//!
//! The script sets E and d in the page's form, starts a 1 s run on the paper mesh, waits until the membrane
//! has moved and the dp chart has 20 points, pauses, opens a page of another origin in the same browser that
//! tries to create, stop, resume and delete runs, open the stream and read the run list (`tests/browser/attacker.mjs`:
//! the server must refuse every change with 403 or the browser must not send it, and nothing may reach that page;
//! the run list and the paused run must be unchanged), resumes, downloads log.csv through the page and checks
//! it against the charts, checks the colour and arrow scales on the last frame (`tests/browser/scales.mjs`: the
//! modes and their labels, a typed range and a refused "0,5", the frame re-opened drawn pixel for pixel as it was
//! live, the canvas's colour under the probe against the colour map), checks the timeline of the run's kept
//! frames while paused and once ended (`tests/browser/timeline.mjs`: the slider against `GET
//! /api/runs/{id}/frames`, a middle frame shown and marked in the charts, play to the last frame), checks the
//! fields on the last kept frame (`tests/browser/fields.mjs`: the pressure's jump exactly at the membrane against
//! the element pressures plus p_c, speed and vorticity with their labels and maps, the membrane coloured by
//! tension against the header's range, the centroid trail), and saves `OUTDIR/page.png` (printed below: look at
//! it).
//!
//! Needs Node 20, Debian's Chromium at /usr/bin/chromium (or `CHROMIUM`) and playwright-core in
//! `tests/browser/node_modules`. `tests/browser/install.sh` installs them (`.ci/run` calls it). The test runs
//! `npm ci` itself when `node_modules` is missing or older than `package-lock.json` and npm is there; when
//! something is still missing it prints `browser test skipped: <what>; run tests/browser/install.sh` and passes,
//! so `cargo test` on a machine without a browser runs every other test, unless `CAPFLOW_REQUIRE_BROWSER=1`
//! (set by `.ci/run`) makes it fail with that message. `CAPFLOW_E2E_ALLOW_STATIC_MEMBRANE=1` passes
//! `--allow-static-membrane` (for a solver whose capsule does not move yet); it is off by default.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The server process, killed when the test ends, however it ends.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `capflow serve --port 0` and returns it with the URL from its `capflow serving on URL` line.
fn start_server(data_dir: &std::path::Path) -> (Server, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_capflow"))
        .args(["serve", "--port", "0", "--no-default-run", "--data-dir"])
        .arg(data_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start capflow serve");
    let stdout = child.stdout.take().expect("the server's stdout");
    let server = Server(child);
    let (tx, rx) = mpsc::channel();
    // Reads the URL, then keeps draining stdout so the server never blocks on a full pipe.
    std::thread::spawn(move || {
        let mut tx = Some(tx);
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            println!("server: {line}");
            if let Some(rest) = line.trim().strip_prefix("capflow serving on ") {
                if let Some(tx) = tx.take() {
                    let _ = tx.send(rest.trim().to_string());
                }
            }
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the server did not print `capflow serving on URL` within 60 s");
    (server, url)
}

/// The major version of `node`, or why there is none.
fn node_major_version() -> Result<u32, String> {
    let out = Command::new("node").arg("--version").output().map_err(|e| format!("Node 20 (no `node`: {e})"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    // `node --version` prints `v20.20.2`.
    text.trim()
        .trim_start_matches('v')
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .ok_or_else(|| format!("Node 20 (`node --version` printed {:?})", text.trim()))
}

/// Whether `node_modules` needs `npm ci`: npm writes `node_modules/.package-lock.json` last, so its absence means
/// no install (or a broken one), and a lock file newer than it means the pinned versions changed since.
fn node_modules_stale(browser_dir: &Path) -> bool {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (
        modified(&browser_dir.join("node_modules/.package-lock.json")),
        modified(&browser_dir.join("package-lock.json")),
    ) {
        (Some(installed), Some(lock)) => installed < lock,
        _ => true,
    }
}

/// Checks what the test needs, running `npm ci` when `node_modules` is missing or stale and npm is there.
/// Returns the Chromium to use, or what is still missing, in words.
fn prerequisites(browser_dir: &Path) -> Result<String, String> {
    let mut missing = Vec::new();
    match node_major_version() {
        Ok(major) if major >= 20 => {}
        Ok(major) => missing.push(format!("Node 20 (this is Node {major})")),
        Err(e) => missing.push(e),
    }
    if missing.is_empty() && node_modules_stale(browser_dir) {
        // The npm registry is reachable where the tests run; a failure is reported as the missing module.
        println!("tests/browser: npm ci --no-audit --no-fund");
        match Command::new("npm").args(["ci", "--no-audit", "--no-fund"]).current_dir(browser_dir).output() {
            Ok(out) if out.status.success() => {}
            Ok(out) => missing.push(format!(
                "playwright-core (`npm ci` in tests/browser failed, {}: {})",
                out.status,
                String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
            )),
            Err(e) => missing.push(format!("playwright-core (no `npm`: {e})")),
        }
    }
    if missing.is_empty() && !browser_dir.join("node_modules/playwright-core").exists() {
        missing.push("playwright-core (not in tests/browser/node_modules after `npm ci`)".to_string());
    }
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    if !Path::new(&chromium).exists() {
        missing.push(format!("Chromium (none at {chromium}; set CHROMIUM or apt-get install chromium)"));
    }
    if missing.is_empty() {
        Ok(chromium)
    } else {
        Err(missing.join(", "))
    }
}

#[test]
fn the_page_runs_pauses_resumes_and_downloads_in_chromium() {
    let browser_dir = root().join("tests/browser");
    let chromium = match prerequisites(&browser_dir) {
        Ok(chromium) => chromium,
        Err(missing) => {
            let message = format!("browser test skipped: {missing}; run tests/browser/install.sh");
            if std::env::var("CAPFLOW_REQUIRE_BROWSER").is_ok_and(|v| v == "1") {
                panic!("{message} (CAPFLOW_REQUIRE_BROWSER=1: a skip is a failure)");
            }
            // Straight to stderr, past the test harness's capture, so that a passing `cargo test` still says it.
            let _ = writeln!(std::io::stderr(), "{message}");
            return;
        }
    };

    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("browser-e2e");
    let _ = std::fs::remove_dir_all(&work);
    let data_dir = work.join("runs");
    let out_dir = work.join("out");
    std::fs::create_dir_all(&data_dir).unwrap();
    std::fs::create_dir_all(&out_dir).unwrap();

    let (_server, url) = start_server(&data_dir);
    let mut e2e = Command::new("node");
    e2e.current_dir(root()).env("CHROMIUM", &chromium).arg("tests/browser/e2e.mjs").arg(&url).arg(&out_dir);
    if std::env::var("CAPFLOW_E2E_ALLOW_STATIC_MEMBRANE").is_ok_and(|v| v == "1") {
        e2e.arg("--allow-static-membrane");
    }
    let output = e2e.output().expect("run node (Node 20 is needed for the browser test)");
    print!("{}", String::from_utf8_lossy(&output.stdout));
    eprint!("{}", String::from_utf8_lossy(&output.stderr));
    println!("screenshot: {}", out_dir.join("page.png").display());
    assert!(output.status.success(), "the browser test failed ({}): see its output above", output.status);
    assert!(out_dir.join("page.png").exists(), "no screenshot was saved");
}
