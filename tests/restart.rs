//! The real server binary. Restarts on one data directory: a run that completed and one cut off by a kill are
//! both listed after the restart (completed, interrupted: as far as its last running summary says) and their
//! logs download; ids keep increasing even
//! after the newest run is deleted; a run going when the server gets SIGTERM is stopped, and says so. And how it
//! starts: no subcommand is `serve` (environment variables read, case C4 started at once); a non-loopback
//! address is refused without `--allow-remote`.

use capflow_solver::output::log::LogTable;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Server {
    child: Child,
    url: String,
    agent: ureq::Agent,
}

impl Server {
    /// Starts `capflow serve` on a free port and reads the URL it prints.
    fn start(dir: &Path, log_name: &str) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_capflow"));
        command.args(["serve", "--port", "0", "--no-default-run", "--max-runs", "2", "--data-dir"]).arg(dir);
        Server::spawn(command, dir, log_name)
    }

    /// Starts the server as `command` says and reads the URL it prints.
    fn spawn(mut command: Command, dir: &Path, log_name: &str) -> Server {
        let log = std::fs::File::create(dir.with_extension(log_name)).unwrap();
        let mut child = command.stdout(Stdio::piped()).stderr(Stdio::from(log)).spawn().unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url = line
            .strip_prefix("capflow serving on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .trim()
            .to_string();
        assert!(url.starts_with("http://127.0.0.1:") && url.ends_with('/'), "{url}");
        let agent = ureq::Agent::config_builder().http_status_as_error(false).build().into();
        Server { child, url, agent }
    }

    fn get(&self, path: &str) -> (u16, String) {
        let mut r = self.agent.get(format!("{}{path}", self.url)).call().unwrap();
        (r.status().as_u16(), r.body_mut().read_to_string().unwrap())
    }

    fn get_bytes(&self, path: &str) -> (u16, Vec<u8>) {
        let mut r = self.agent.get(format!("{}{path}", self.url)).call().unwrap();
        (r.status().as_u16(), r.body_mut().read_to_vec().unwrap())
    }

    fn json(&self, path: &str) -> Value {
        let (status, body) = self.get(path);
        assert_eq!(status, 200, "{path}: {body}");
        serde_json::from_str(&body).unwrap()
    }

    fn post(&self, path: &str, body: &str) -> (u16, Value) {
        let request = self.agent.post(format!("{}{path}", self.url)).header("content-type", "application/json");
        let mut r = request.send(body).unwrap();
        let text = r.body_mut().read_to_string().unwrap();
        (r.status().as_u16(), serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    fn create(&self, body: &str) -> String {
        let (status, v) = self.post("api/runs", body);
        assert_eq!(status, 201, "{v}");
        v["id"].as_str().unwrap().to_string()
    }

    fn wait_for(&self, id: &str, done: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let v = self.json(&format!("api/runs/{id}"));
            if done(&v) {
                return v;
            }
            assert!(start.elapsed() < Duration::from_secs(120), "timed out: {v}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// SIGKILL: nothing is written after it.
    fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// SIGTERM: the server stops its runs and exits.
    fn terminate(mut self) {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
        let start = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            assert!(start.elapsed() < Duration::from_secs(30), "the server did not exit after SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn log_times(csv: &str) -> Vec<f64> {
    LogTable::parse(csv).unwrap().rows.iter().map(|r| r.time_s).collect()
}

fn ids(list: &Value) -> Vec<(String, String)> {
    list["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["id"].as_str().unwrap().to_string(), r["status"].as_str().unwrap().to_string()))
        .collect()
}

#[test]
fn runs_written_before_a_restart_are_listed_and_downloadable_after_it() {
    let dir: PathBuf = std::env::temp_dir().join(format!("capflow-restart-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);

    let first = Server::start(&dir, "first.log");
    let done = first.create(r#"{"name": "finished", "end_time_s": 0.03}"#);
    let cut = first.create(r#"{"name": "cut off", "end_time_s": 30}"#);
    let done_info = first.wait_for(&done, |v| v["status"] == "completed");
    first.wait_for(&cut, |v| v["steps"].as_u64().unwrap() >= 3);
    let (status, partial) = first.get(&format!("api/runs/{cut}/log.csv"));
    assert_eq!(status, 200);
    assert!(log_times(&partial).len() >= 3, "the log of a running run downloads");
    // The run folder rewrites the running summary every 2 s of wall time: wait for a rewrite after some steps.
    let summary_path = dir.join(&cut).join("summary.json");
    let read_summary = || -> Value { serde_json::from_str(&std::fs::read_to_string(&summary_path).unwrap()).unwrap() };
    let start = Instant::now();
    while read_summary()["steps"].as_u64().unwrap() == 0 {
        assert!(start.elapsed() < Duration::from_secs(60), "the running summary was never rewritten");
        std::thread::sleep(Duration::from_millis(50));
    }
    first.kill();
    let last_summary = read_summary();
    assert_eq!(last_summary["status"], "running");

    let second = Server::start(&dir, "second.log");
    let list = second.json("api/runs");
    assert_eq!(ids(&list), [(cut.clone(), "interrupted".into()), (done.clone(), "completed".into())]);
    let (c, d) = (&list["runs"][0], &list["runs"][1]);
    assert_eq!(d, &done_info, "the completed run is listed as it was");
    assert_eq!(c["name"], "cut off");
    assert!(c["reason"].as_str().unwrap().contains("server stopped"), "{c}");
    // Its log, as far as it got; the list says how far its last summary had got (at most 2 s before the kill),
    // and that is a row of the log: the step's time (to the log's 9 decimals) and the peak dp of the rows up to it.
    let (status, log) = second.get(&format!("api/runs/{cut}/log.csv"));
    assert_eq!(status, 200);
    let table = LogTable::parse(&log).unwrap();
    let times = log_times(&log);
    assert!(times.len() >= 3 && times.windows(2).all(|w| w[1] > w[0]));
    let steps = c["steps"].as_u64().unwrap();
    assert_eq!(
        (c["steps"].clone(), c["time_s"].clone()),
        (last_summary["steps"].clone(), last_summary["time_s"].clone())
    );
    assert!(steps >= 1 && steps as usize <= times.len(), "{steps} steps listed, {} in the log", times.len());
    let t = c["time_s"].as_f64().unwrap();
    assert_eq!(times[steps as usize - 1], (t * 1e9).round() / 1e9);
    assert!(t < 30.0);
    let peak = table.rows[..steps as usize].iter().map(|r| r.pressure_drop_pa).fold(f64::NEG_INFINITY, f64::max);
    let listed_peak = c["peak_pressure_drop_pa"].as_f64().unwrap();
    // The log writes dp with 10 significant digits.
    assert!((listed_peak - peak).abs() <= 1e-9 * peak.abs(), "listed peak {listed_peak} Pa, the log's {peak} Pa");
    let (status, log) = second.get(&format!("api/runs/{done}/log.csv"));
    assert_eq!(status, 200);
    assert_eq!(log_times(&log).len() as u64, d["steps"].as_u64().unwrap());
    // The zip of the interrupted run holds what was written, the summary that still says running included.
    let (status, zip) = second.get_bytes(&format!("api/runs/{cut}/run.zip"));
    assert_eq!(status, 200);
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).unwrap();
    let mut summary = String::new();
    std::io::Read::read_to_string(&mut archive.by_name(&format!("{cut}/summary.json")).unwrap(), &mut summary).unwrap();
    assert_eq!(serde_json::from_str::<Value>(&summary).unwrap()["status"], "running");
    assert!(archive.by_name(&format!("{cut}/log.csv")).is_ok() && archive.by_name(&format!("{cut}/run.json")).is_ok());
    // An interrupted run cannot be resumed.
    for action in ["pause", "resume", "stop"] {
        assert_eq!(second.post(&format!("api/runs/{cut}/{action}"), "").0, 409, "{action}");
    }

    // Ids keep increasing, even when the newest run is deleted before the next restart.
    let going = second.create(r#"{"end_time_s": 30}"#);
    let newest = second.create(r#"{"end_time_s": 0.001}"#);
    assert_eq!((going.as_str(), newest.as_str()), ("r-000003", "r-000004"));
    second.wait_for(&newest, |v| v["status"] == "completed");
    let mut r = second.agent.delete(format!("{}api/runs/{newest}", second.url)).call().unwrap();
    assert_eq!(r.status().as_u16(), 204, "{}", r.body_mut().read_to_string().unwrap());
    second.wait_for(&going, |v| v["steps"].as_u64().unwrap() >= 1);
    second.terminate();

    let third = Server::start(&dir, "third.log");
    let list = third.json("api/runs");
    assert_eq!(
        ids(&list),
        [(going.clone(), "stopped".into()), (cut.clone(), "interrupted".into()), (done.clone(), "completed".into())]
    );
    let summary = third.json(&format!("api/runs/{going}/summary.json"));
    assert_eq!(summary["status"], "stopped", "SIGTERM stops the runs, and their summaries say so");
    assert_eq!(third.create(r#"{"end_time_s": 0.001}"#), "r-000005");
    third.kill();
}

#[test]
fn no_subcommand_serves_case_c4_and_remote_addresses_need_a_flag() {
    let dir: PathBuf = std::env::temp_dir().join(format!("capflow-serve-default-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut command = Command::new(env!("CARGO_BIN_EXE_capflow"));
    command.env("CAPFLOW_PORT", "0").env("CAPFLOW_DATA_DIR", &dir).env_remove("CAPFLOW_ADDR");
    let server = Server::spawn(command, &dir, "default.log");
    let list = server.json("api/runs");
    let runs = list["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "{list}");
    let c4 = &runs[0];
    assert_eq!((c4["id"].as_str(), c4["name"].as_str()), (Some("r-000001"), Some("c4")));
    assert!(matches!(c4["status"].as_str(), Some("running" | "completed")), "{c4}");
    assert_eq!((c4["modulus_n_per_m"].as_f64(), c4["diameter_mm"].as_f64()), (Some(0.01), Some(0.7)));
    assert_eq!(c4["end_time_s"], 1.0);
    assert!(dir.join("r-000001/scene.json").exists(), "the data directory comes from CAPFLOW_DATA_DIR");
    // The page the binary serves is web/ as built in, byte for byte.
    for (path, file) in [("", "index.html"), ("app.js", "app.js")] {
        let (status, page) = server.get_bytes(path);
        assert_eq!(status, 200, "/{path}");
        let written = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../web").join(file)).unwrap();
        assert!(page == written, "/{path} is not web/{file} ({} bytes against {})", page.len(), written.len());
    }
    server.kill();

    for (args, env) in [(vec!["serve", "--addr", "0.0.0.0", "--port", "0"], None), (vec!["serve"], Some("0.0.0.0"))] {
        let mut command = Command::new(env!("CARGO_BIN_EXE_capflow"));
        command.args(&args).env("CAPFLOW_DATA_DIR", &dir);
        if let Some(addr) = env {
            command.env("CAPFLOW_ADDR", addr).env("CAPFLOW_PORT", "0");
        }
        let out = command.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?} {env:?}: {err}");
        assert!(err.contains("--allow-remote") && err.contains("0.0.0.0"), "{err}");
        assert!(out.stdout.is_empty(), "nothing is served");
    }
}
