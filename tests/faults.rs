//! The real server binary under faults: stops and shutdowns that land in a long set-up, deletes cut short by a
//! kill, downloads of runs that are being deleted, a full data folder, and streams open when the server stops.

#[path = "common/mod.rs"]
mod common;
#[path = "common/served.rs"]
mod served;

use serde_json::{json, Value};
use served::Server;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

/// A fresh data folder for one test.
fn data_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("capflow-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Case C4 as a whole scene on the paper-x2 mesh (104 x 26): its first step, the no-capsule reference solve
/// (Newton, LU) and the first factorisations, takes about 2 s of one core.
fn fine_c4() -> String {
    let mut scene = common::scene_json("c4.json");
    common::set(&mut scene, "numerics.mesh", json!({"resolution": "paper-x2", "refinement": 1}));
    scene.to_string()
}

/// Waits until `path` exists (1 minute at most).
fn wait_for_file(path: &Path) {
    let start = Instant::now();
    while !path.exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits until the run is in its first step: the solver writes its first summary, the first frame is built
/// (some 40 ms on paper-x2), then the first step begins, which takes about 2 s; 300 ms after the summary
/// appeared the run is well inside it.
fn wait_for_the_first_step(dir: &Path, id: &str) {
    wait_for_file(&dir.join(id).join("summary.json"));
    std::thread::sleep(Duration::from_millis(300));
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Held by the tests that time a stop, so that their fine-mesh runs do not share the cores with each other.
static TIMED: Mutex<()> = Mutex::new(());

fn timed() -> MutexGuard<'static, ()> {
    TIMED.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The bound on how long a stop that lands in the set-up may take. Between two iterations the solver checks
/// the stop; what it cannot cut is one factorisation, 0.3 s for the LU of paper-x2 on this 2-core machine
/// (docs/fluid.md); 0.6 s were measured from the request to the answer. The bound leaves room for a build
/// sharing the cores. Without the check the stop waits for the whole first step, about 2 s, and the run
/// ends with one step; the tests also assert that it ends with none.
const STOP_BOUND: Duration = Duration::from_secs(2);

#[test]
fn a_stop_cuts_the_set_up_of_a_fine_mesh_short() {
    let _timed = timed();
    let dir = data_dir("stop");
    let server = Server::start(&dir, "stop.log");
    let id = server.create(&fine_c4());
    wait_for_the_first_step(&dir, &id);
    let asked = Instant::now();
    let (status, run) = server.post(&format!("api/runs/{id}/stop"), "");
    let took = asked.elapsed();
    assert_eq!(status, 200, "{run}");
    assert_eq!(run["status"], "stopped", "{run}");
    assert!(took < STOP_BOUND, "the stop took {took:?}: {run}");
    assert_eq!(run["steps"], 0, "{run}");
    assert_eq!(run["reason"], "stopped on request at t = 0.000000 s, during a step", "{run}");
    let summary = read_json(&dir.join(&id).join("summary.json"));
    assert_eq!((summary["status"].as_str(), summary["steps"].as_u64()), (Some("stopped"), Some(0)), "{summary}");
    server.kill();
}

#[test]
fn a_shutdown_cuts_the_set_up_of_a_fine_mesh_short() {
    let _timed = timed();
    let dir = data_dir("shutdown");
    let server = Server::start(&dir, "shutdown.log");
    let id = server.create(&fine_c4());
    wait_for_the_first_step(&dir, &id);
    let took = server.interrupt();
    // The bound above, and the exit of the process.
    assert!(took < STOP_BOUND + Duration::from_secs(1), "the server took {took:?} to exit after SIGINT");
    let summary = read_json(&dir.join(&id).join("summary.json"));
    let reason = "the server shut down: stopped on request at t = 0.000000 s, during a step";
    assert_eq!(
        (summary["status"].as_str(), summary["steps"].as_u64(), summary["reason"].as_str()),
        (Some("stopped"), Some(0), Some(reason)),
        "{summary}"
    );
    assert_eq!(summary["scene"]["numerics"]["mesh"]["resolution"], "paper-x2", "the rest of the summary is kept");
    let again = Server::start(&dir, "shutdown-again.log");
    let run = again.json(&format!("api/runs/{id}"));
    assert_eq!((run["status"].as_str(), run["reason"].as_str()), (Some("stopped"), Some(reason)), "{run}");
    again.kill();
}
