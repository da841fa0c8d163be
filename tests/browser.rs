//! The page end to end in real headless Chromium (issue 4, test 5): starts `capflow serve` on a free port with
//! an empty data directory, runs `node tests/browser/e2e.mjs URL OUTDIR` against it and asserts that it passes.
//!
//! The script sets E and d in the page's form, starts a 0.5 s run on the paper mesh, waits until the membrane
//! has moved and the dp chart has 20 points, pauses and resumes, downloads log.csv through the page and checks
//! it against the charts, and saves `OUTDIR/page.png` (printed below: look at it).
//!
//! Needs Node 20, Debian's Chromium at /usr/bin/chromium (or `CHROMIUM`) and `(cd tests/browser && npm ci)`;
//! `.ci/run` installs all three. `CAPFLOW_E2E_ALLOW_STATIC_MEMBRANE=1` passes `--allow-static-membrane` (for a
//! solver whose capsule does not move yet); it is off by default.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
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

#[test]
fn the_page_runs_pauses_resumes_and_downloads_in_chromium() {
    let browser_dir = root().join("tests/browser");
    assert!(
        browser_dir.join("node_modules/playwright-core").exists(),
        "playwright-core is not installed: run `(cd tests/browser && npm ci)` (.ci/run does)"
    );
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        std::path::Path::new(&chromium).exists(),
        "no Chromium at {chromium}: `apt-get install chromium` (.ci/run does) or set CHROMIUM"
    );

    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("browser-e2e");
    let _ = std::fs::remove_dir_all(&work);
    let data_dir = work.join("runs");
    let out_dir = work.join("out");
    std::fs::create_dir_all(&data_dir).unwrap();
    std::fs::create_dir_all(&out_dir).unwrap();

    let (_server, url) = start_server(&data_dir);
    let mut e2e = Command::new("node");
    e2e.current_dir(root()).arg("tests/browser/e2e.mjs").arg(&url).arg(&out_dir);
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
