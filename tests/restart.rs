//! The real server binary. Restarts on one data directory: a run that completed and one cut off by a kill are
//! both listed after the restart (completed, interrupted: as far as its last running summary says) and their
//! logs download; ids keep increasing even
//! after the newest run is deleted; a run going when the server gets SIGTERM is stopped, and says so. And how it
//! starts: no subcommand is `serve` (environment variables read, case C4 started at once); a non-loopback
//! address is refused without `--allow-remote`.

#[path = "common/served.rs"]
mod served;

use capflow_solver::output::log::LogTable;
use serde_json::Value;
use served::{ids, Server};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn log_times(csv: &str) -> Vec<f64> {
    LogTable::parse(csv).unwrap().rows.iter().map(|r| r.time_s).collect()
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
    let (status, body) = second.delete(&format!("api/runs/{newest}"));
    assert_eq!(status, 204, "{body}");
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
