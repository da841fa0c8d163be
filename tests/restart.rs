//! The real server binary. Restarts on one data directory: a run that completed and one cut off by a kill are
//! both listed after the restart (completed, interrupted: as far as its last running summary says, which is
//! rewritten to say `interrupted`) and their logs download; ids keep increasing even after the newest run is
//! deleted; a run going when the server gets SIGTERM is interrupted, and says so. An interrupted run resumes
//! from its checkpoint, and its log is then that of a run never interrupted, to the last digit. Queued runs are
//! queued again and run, paused ones come back paused (after a kill or SIGTERM) and continue from their
//! checkpoint when resumed, or, without one, run again from t = 0. And how it starts: no subcommand is `serve`
//! (environment variables read, case C4 started when the data directory has no runs, and only then); a
//! non-loopback address is refused without `--allow-remote`.

#[path = "common/served.rs"]
mod served;

use capflow_solver::output::log::LogTable;
use serde_json::{json, Value};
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
    let cut_listed = c.clone();
    assert_eq!(d, &done_info, "the completed run is listed as it was");
    assert_eq!(c["name"], "cut off");
    let reason = c["reason"].as_str().unwrap();
    assert!(reason.contains("server stopped") && reason.contains("resuming continues it from its checkpoint at t = "));
    // On disk its summary now says so too, the rest of it (how far it got, the scene) as it was.
    let rewritten = read_summary();
    assert_eq!(
        (rewritten["status"].as_str(), rewritten["reason"].as_str()),
        (Some("interrupted"), c["reason"].as_str())
    );
    for key in ["steps", "time_s", "peak_pressure_drop_pa", "scene", "plan", "problem"] {
        assert_eq!(rewritten[key], last_summary[key], "{key}");
    }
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
    // The zip of the interrupted run holds what was written, and the summary as rewritten.
    let (status, zip) = second.get_bytes(&format!("api/runs/{cut}/run.zip"));
    assert_eq!(status, 200);
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).unwrap();
    let mut summary = String::new();
    std::io::Read::read_to_string(&mut archive.by_name(&format!("{cut}/summary.json")).unwrap(), &mut summary).unwrap();
    assert_eq!(serde_json::from_str::<Value>(&summary).unwrap(), rewritten);
    assert!(archive.by_name(&format!("{cut}/log.csv")).is_ok() && archive.by_name(&format!("{cut}/run.json")).is_ok());
    // An interrupted run can be neither paused nor stopped (it can be resumed: see the test below).
    for action in ["pause", "stop"] {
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
        [
            (going.clone(), "interrupted".into()),
            (cut.clone(), "interrupted".into()),
            (done.clone(), "completed".into())
        ]
    );
    let summary = third.json(&format!("api/runs/{going}/summary.json"));
    assert_eq!(summary["status"], "interrupted", "SIGTERM interrupts the runs, and their summaries say so");
    let reason = summary["reason"].as_str().unwrap();
    assert!(reason.starts_with("the server shut down: stopped on request"), "{summary}");
    assert!(reason.ends_with("; resuming continues it from its checkpoint"), "{summary}");
    // Read back a second time, the interrupted run is as the first restart left it.
    assert_eq!(list["runs"][1], cut_listed);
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
    // Case C4 is started on the first start only: started again on the same data directory, the server lists the
    // same one run: cut off by the kill (interrupted), completed, or, killed before its first summary, queued
    // again and running.
    let mut command = Command::new(env!("CARGO_BIN_EXE_capflow"));
    command.env("CAPFLOW_PORT", "0").env("CAPFLOW_DATA_DIR", &dir).env_remove("CAPFLOW_ADDR");
    let again = Server::spawn(command, &dir, "default-again.log");
    let list = again.json("api/runs");
    let [(id, status)] = &ids(&list)[..] else { panic!("one run: {list}") };
    assert_eq!(id, "r-000001");
    assert!(matches!(status.as_str(), "interrupted" | "completed" | "running"), "{list}");
    again.kill();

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

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Pauses the run once it has taken `steps` steps; the run as the pause answered.
fn pause_after(server: &Server, id: &str, steps: u64) -> Value {
    server.wait_for(id, |v| v["steps"].as_u64().unwrap() >= steps);
    let (status, run) = server.post(&format!("api/runs/{id}/pause"), "");
    assert_eq!((status, run["status"].as_str()), (200, Some("paused")), "{run}");
    run
}

/// Waits until the thread of a paused run has recorded where it waits (`run.json`), and returns that.
fn recorded_pause(dir: &Path, id: &str) -> Value {
    let start = Instant::now();
    let read = || read_json(&dir.join(id).join("run.json"))["paused"].clone();
    loop {
        let paused = read();
        if paused.is_object() {
            // The pause request records where the run was; the thread then ends the step it is in (a few ms
            // here) and records where it waits, which may be one step on: the record is settled once it has not
            // changed for 300 ms.
            let mut settled = paused;
            let mut since = Instant::now();
            while since.elapsed() < Duration::from_millis(300) {
                std::thread::sleep(Duration::from_millis(20));
                let now = read();
                if now != settled {
                    (settled, since) = (now, Instant::now());
                }
            }
            return settled;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "the pause of {id} was never recorded");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn queued_runs_run_after_a_restart_and_paused_runs_come_back_paused() {
    let dir: PathBuf = std::env::temp_dir().join(format!("capflow-restart-queue-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let one_slot = ["--no-default-run", "--max-runs", "1"];
    let completed = |v: &Value| v["status"] == "completed";
    // C4 at 5 ms steps: 100 steps to 0.5 s (some 2.5 s of one core), 10 to 0.05 s.

    // One slot: a is paused (and keeps its slot), b and c wait; then a kill.
    let first = Server::start_with(&dir, "queue-first.log", &one_slot);
    let a = first.create(r#"{"name": "paused, then killed", "end_time_s": 0.5}"#);
    pause_after(&first, &a, 2);
    let b = first.create(r#"{"end_time_s": 0.05}"#);
    let c = first.create(r#"{"end_time_s": 0.05}"#);
    let positions = |s: &Server| [&b, &c].map(|id| s.json(&format!("api/runs/{id}"))["queue_position"].clone());
    assert_eq!(positions(&first), [1, 2]);
    let at = recorded_pause(&dir, &a);
    let listed = first.json(&format!("api/runs/{a}"));
    assert_eq!((&at["steps"], &at["time_s"]), (&listed["steps"], &listed["time_s"]), "{at} {listed}");
    // The pause wrote a checkpoint where the run waits.
    let checkpoint = read_json(&dir.join(&a).join("checkpoint.json"));
    assert_eq!((&checkpoint["steps"], &checkpoint["time_s"]), (&at["steps"], &at["time_s"]));
    first.kill();
    // As a run of a capflow that kept no checkpoints: after the restart, resumed, it runs again from t = 0.
    std::fs::remove_file(dir.join(&a).join("checkpoint.json")).unwrap();

    // a is paused where it waited; b and c are queued again, and run (a has no thread to hold the slot).
    let second = Server::start_with(&dir, "queue-second.log", &one_slot);
    let run = second.json(&format!("api/runs/{a}"));
    assert_eq!((&run["status"], &run["steps"], &run["time_s"]), (&json!("paused"), &at["steps"], &at["time_s"]));
    let reason = run["reason"].as_str().unwrap();
    let steps = at["steps"].as_u64().unwrap();
    assert!(reason.contains(&format!("after {steps} steps")) && reason.contains("no checkpoint"), "{reason}");
    assert!(reason.contains("again from t = 0"), "{reason}");
    assert_eq!(read_json(&dir.join(&a).join("summary.json"))["status"], "paused");
    for id in [&b, &c] {
        let run = second.wait_for(id, completed);
        assert_eq!(run["steps"], 10, "{run}");
    }
    // d is paused and e waits behind it; a resumed waits too, for a slot, to run again from t = 0.
    let d = second.create(r#"{"name": "paused, then SIGTERM", "end_time_s": 0.5}"#);
    pause_after(&second, &d, 2);
    let e = second.create(r#"{"end_time_s": 0.05}"#);
    let (status, run) = second.post(&format!("api/runs/{a}/resume"), "");
    assert_eq!(
        (status, &run["status"], &run["steps"], &run["queue_position"]),
        (200, &json!("queued"), &json!(0), &json!(2))
    );
    assert!(run["reason"].as_str().unwrap().contains("runs again from t = 0"), "{run}");
    assert!(!dir.join(&a).join("log.csv").exists(), "its old log is gone");
    let at = recorded_pause(&dir, &d);
    second.terminate();

    // After SIGTERM: d paused where it waited, a and e queued again; both run to their end.
    let third = Server::start_with(&dir, "queue-third.log", &one_slot);
    let run = third.json(&format!("api/runs/{d}"));
    assert_eq!((&run["status"], &run["steps"], &run["time_s"]), (&json!("paused"), &at["steps"], &at["time_s"]));
    let resume = format!("resuming continues it from its checkpoint at t = {:.6} s", at["time_s"].as_f64().unwrap());
    assert!(run["reason"].as_str().unwrap().ends_with(&resume), "{run}");
    let run = third.wait_for(&a, completed);
    assert_eq!(run["steps"], 100, "a ran all of its steps again: {run}");
    let (status, log) = third.get(&format!("api/runs/{a}/log.csv"));
    assert_eq!(status, 200);
    let times = log_times(&log);
    assert_eq!((times.len(), times[0], times[99]), (100, 0.005, 0.5), "one log, from the first step on");
    third.wait_for(&e, completed);
    // A paused run read back can be stopped: it ends where it waited.
    let (status, run) = third.post(&format!("api/runs/{d}/stop"), "");
    assert_eq!((status, &run["status"], &run["steps"]), (200, &json!("stopped"), &at["steps"]), "{run}");
    assert_eq!(read_json(&dir.join(&d).join("summary.json"))["status"], "stopped");
    third.kill();
    let fourth = Server::start_with(&dir, "queue-fourth.log", &one_slot);
    assert_eq!(
        ids(&fourth.json("api/runs")),
        [&e, &d, &c, &b, &a].map(|id| (id.clone(), if id == &d { "stopped" } else { "completed" }.to_string()))
    );
    fourth.kill();
}

/// The log's rows as text cells, the wall time (which no two runs share) left out.
fn log_cells(csv: &str) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    let wall = lines.next().unwrap().split(',').position(|c| c == "wall_time_s").unwrap();
    lines.map(|l| l.split(',').enumerate().filter(|(k, _)| *k != wall).map(|(_, c)| c.to_string()).collect()).collect()
}

#[test]
fn an_interrupted_run_resumes_from_its_checkpoint_and_writes_the_log_of_one_never_interrupted() {
    let dir: PathBuf = std::env::temp_dir().join(format!("capflow-restart-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = ["--no-default-run"];
    // C4 to 0.3 s: 60 steps of 5 ms, some 3 s of one core.
    let submission = r#"{"name": "cut off twice", "end_time_s": 0.3}"#;

    // Killed once it has a checkpoint (its first is written after its first step).
    let first = Server::start_with(&dir, "resume-first.log", &args);
    let a = first.create(submission);
    let checkpoint_path = dir.join(&a).join("checkpoint.json");
    let start = Instant::now();
    while !checkpoint_path.exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint was written");
        std::thread::sleep(Duration::from_millis(5));
    }
    first.kill();
    let checkpoint = read_json(&checkpoint_path);
    let (at, steps) = (checkpoint["time_s"].as_f64().unwrap(), checkpoint["steps"].as_u64().unwrap());
    assert!((1..60).contains(&steps), "{checkpoint}");

    // Interrupted, resumable from there; resumed, it goes on from there.
    let second = Server::start_with(&dir, "resume-second.log", &args);
    let run = second.json(&format!("api/runs/{a}"));
    assert_eq!(run["status"], "interrupted");
    let reason = run["reason"].as_str().unwrap();
    assert!(reason.ends_with(&format!("resuming continues it from its checkpoint at t = {at:.6} s")), "{reason}");
    let (status, run) = second.post(&format!("api/runs/{a}/resume"), "");
    assert_eq!(status, 200, "{run}");
    assert!(matches!(run["status"].as_str(), Some("running" | "queued")), "{run}");
    assert_eq!((&run["steps"], &run["time_s"]), (&json!(steps), &checkpoint["time_s"]), "{run}");
    let resumed = format!("resumed from the checkpoint at t = {at:.6} s after {steps} steps");
    assert_eq!(run["reason"].as_str(), Some(resumed.as_str()), "{run}");
    second.wait_for(&a, |v| v["steps"].as_u64().unwrap() >= steps + 3);
    // Then SIGTERM: interrupted again, its checkpoint the last step before the shutdown.
    second.terminate();
    let summary = read_json(&dir.join(&a).join("summary.json"));
    assert_eq!(summary["status"], "interrupted", "{summary}");
    assert_eq!(
        (&summary["steps"], &summary["time_s"]),
        (&read_json(&checkpoint_path)["steps"], &read_json(&checkpoint_path)["time_s"])
    );

    // Resumed again, it completes; a run of the same scene never interrupted writes the same log.
    let third = Server::start_with(&dir, "resume-third.log", &args);
    assert_eq!(third.json(&format!("api/runs/{a}"))["status"], "interrupted");
    assert_eq!(third.post(&format!("api/runs/{a}/resume"), "").0, 200);
    let b = third.create(submission);
    let completed = |v: &Value| v["status"] == "completed";
    let (run_a, run_b) = (third.wait_for(&a, completed), third.wait_for(&b, completed));
    for key in ["steps", "time_s", "peak_pressure_drop_pa", "peak_time_s"] {
        assert_eq!(run_a[key], run_b[key], "{key}");
    }
    let (log_a, log_b) = (third.get(&format!("api/runs/{a}/log.csv")).1, third.get(&format!("api/runs/{b}/log.csv")).1);
    let (cells_a, cells_b) = (log_cells(&log_a), log_cells(&log_b));
    assert_eq!(cells_a.len(), 60);
    for (k, (x, y)) in cells_a.iter().zip(&cells_b).enumerate() {
        assert_eq!(x, y, "row {} of the resumed run's log differs from the uninterrupted run's", k + 1);
    }
    third.kill();
}
