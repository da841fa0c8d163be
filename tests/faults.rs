//! The real server binary under faults: stops and shutdowns that land in a long set-up, deletes cut short by a
//! kill, downloads of runs that are being deleted (and zips streamed from a temporary file), a full data
//! folder, and streams open when the server stops.

#[path = "common/mod.rs"]
mod common;
#[path = "common/served.rs"]
mod served;

use futures_util::StreamExt;
use serde_json::{json, Value};
use served::Server;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::Message;

/// A fresh data folder for one test.
fn data_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("capflow-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Case C4 as a whole scene on the paper-x2 mesh (104 x 26): its first step, the no-capsule reference solve
/// (Newton, LU) and the first factorisations, takes about 2 s of one core.
/// C4 on paper-x2 with Newton's scheme: its first step is three Newton iterations, an LU of the bordered system
/// each (1.4 s in all, measured with `capflow run`), long enough for a stop to land inside it. With the scene's
/// semi-implicit scheme the first step is one symmetric factorisation and takes 0.36 s.
fn fine_c4() -> String {
    let mut scene = common::scene_json("c4.json");
    common::set(&mut scene, "numerics.mesh", json!({"resolution": "paper-x2", "refinement": 1}));
    common::set(&mut scene, "numerics.nonlinear.scheme", json!("newton"));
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
/// (some 40 ms on paper-x2), then the first step begins, which takes about 1.4 s ([`fine_c4`]); 300 ms after the
/// summary appeared the run is well inside it.
fn wait_for_the_first_step(dir: &Path, id: &str) {
    wait_for_file(&dir.join(id).join("summary.json"));
    std::thread::sleep(Duration::from_millis(300));
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Held by the tests that run the fine mesh, so that the ones that time a stop do not share the cores with
/// another fine-mesh run.
static TIMED: Mutex<()> = Mutex::new(());

fn timed() -> MutexGuard<'static, ()> {
    TIMED.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The bound on how long a stop that lands in the set-up may take. Between two iterations the solver checks
/// the stop; what it cannot cut is one factorisation, 0.3 s for the LU of paper-x2 on this 2-core machine
/// (docs/fluid.md); 0.6 s were measured from the request to the answer. The bound leaves room for a build
/// sharing the cores. Without the check the stop waits for the whole first step, about 1.4 s, and the run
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
    assert_eq!(status, 200, "{run}");
    // The answer comes after at most a second: `stopped`, or `stopping` when the machine is slow enough that the
    // solver has not reached its next check yet; then it ends soon after.
    let run = match run["status"].as_str() {
        Some("stopping") => server.wait_for(&id, |v| v["status"] != "stopping"),
        _ => run,
    };
    let took = asked.elapsed();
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
    // Interrupted, with a checkpoint of where it got (its start): it can be resumed after a restart.
    let reason = "the server shut down: stopped on request at t = 0.000000 s, during a step; resuming continues it \
                  from its checkpoint";
    assert_eq!(
        (summary["status"].as_str(), summary["steps"].as_u64(), summary["reason"].as_str()),
        (Some("interrupted"), Some(0), Some(reason)),
        "{summary}"
    );
    assert_eq!(summary["scene"]["numerics"]["mesh"]["resolution"], "paper-x2", "the rest of the summary is kept");
    let again = Server::start(&dir, "shutdown-again.log");
    let run = again.json(&format!("api/runs/{id}"));
    assert_eq!((run["status"].as_str(), run["reason"].as_str()), (Some("interrupted"), Some(reason)), "{run}");
    again.kill();
}

fn completed(v: &Value) -> bool {
    v["status"] == "completed"
}

#[test]
fn a_run_deleted_while_it_runs_stays_deleted_after_a_kill() {
    let _timed = timed();
    let dir = data_dir("delete");
    let server = Server::start(&dir, "delete.log");
    let kept = server.create(r#"{"name": "kept", "end_time_s": 0.01}"#);
    server.wait_for(&kept, completed);
    let id = server.create(&fine_c4());
    wait_for_the_first_step(&dir, &id);
    let (status, body) = server.delete(&format!("api/runs/{id}"));
    assert_eq!(status, 204, "{body}");
    // At once: the run's thread is still in its set-up (it needs one factorisation to see the stop), so its
    // folder is still there; only the mark written before the answer says it is deleted.
    server.kill();
    let folder = dir.join(&id);
    assert!(!folder.exists() || folder.join("deleted").exists(), "{:?}", served::entries(&folder));
    let again = Server::start(&dir, "delete-again.log");
    assert_eq!(served::ids(&again.json("api/runs")), [(kept.clone(), "completed".to_string())]);
    assert_eq!(again.get(&format!("api/runs/{id}")).0, 404);
    assert_eq!(served::entries(&dir), ["last-id".to_string(), kept], "the deleted folder is gone");
    // Ids are not handed out twice.
    assert_eq!(again.create(r#"{"end_time_s": 0.01}"#), "r-000003");
    again.kill();
}

/// The answer to a zip download: 200 with an archive that holds the run's log, or 404 JSON naming the id.
fn check_zip_answer(status: u16, body: &[u8], id: &str) {
    match status {
        200 => {
            let mut archive = zip::ZipArchive::new(std::io::Cursor::new(body)).expect("a whole zip");
            assert!(archive.by_name(&format!("{id}/log.csv")).is_ok());
        }
        404 => {
            let v: Value = serde_json::from_slice(body).expect("a JSON 404");
            assert_eq!(v["errors"][0]["path"], "id", "{v}");
            assert_eq!(v["errors"][0]["value"], id, "{v}");
        }
        other => panic!("{other} for the zip of {id}: {}", String::from_utf8_lossy(body)),
    }
}

#[test]
fn the_zip_of_a_deleted_run_is_404_json_never_500() {
    let dir = data_dir("zip-delete");
    let server = Server::start(&dir, "zip-delete.log");
    let runs: Vec<String> = (0..6).map(|_| server.create(r#"{"end_time_s": 0.05}"#)).collect();
    for id in &runs {
        server.wait_for(id, completed);
    }
    // After the delete.
    assert_eq!(server.delete(&format!("api/runs/{}", runs[0])).0, 204);
    let (status, body) = server.get_bytes(&format!("api/runs/{}/run.zip", runs[0]));
    assert_eq!(status, 404);
    check_zip_answer(status, &body, &runs[0]);
    // A listed run whose folder has gone (as it goes during a delete).
    std::fs::remove_dir_all(dir.join(&runs[1])).unwrap();
    let (status, body) = server.get_bytes(&format!("api/runs/{}/run.zip", runs[1]));
    assert_eq!(status, 404);
    check_zip_answer(status, &body, &runs[1]);
    let v: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(v["errors"][0]["message"], "the run's folder has been deleted");
    // During the delete: downloads on another thread until the run is gone, the delete in between. The
    // delete waits for the first download to be answered, not for a fixed time, so that on a loaded machine the
    // delete cannot come before any download has begun.
    let shared = &server;
    for id in &runs[2..] {
        let answers = std::thread::scope(|scope| {
            let (first_answered, wait_for_first) = std::sync::mpsc::channel();
            let downloads = scope.spawn(move || {
                let mut answers = Vec::new();
                loop {
                    let (status, body) = shared.get_bytes(&format!("api/runs/{id}/run.zip"));
                    check_zip_answer(status, &body, id);
                    answers.push(status);
                    let _ = first_answered.send(());
                    if status == 404 {
                        return answers;
                    }
                }
            });
            wait_for_first.recv().unwrap();
            assert_eq!(server.delete(&format!("api/runs/{id}")).0, 204);
            downloads.join().unwrap()
        });
        assert!(answers.len() >= 2 && answers[0] == 200, "{id}: {answers:?}");
    }
    server.kill();
}

#[test]
fn the_zip_is_the_folder_as_downloaded_and_leaves_no_temporary_file() {
    let dir = data_dir("zip");
    let server = Server::start(&dir, "zip.log");
    // With VTK frames, so the zip is larger than a socket's buffers (some 50 frames of 0.3 MB).
    let mut scene = common::scene_json("c4.json");
    common::set(&mut scene, "numerics.end_time_s", json!(0.25));
    common::set(&mut scene, "output.frame_interval_s", json!(0.005));
    common::set(&mut scene, "output.vtk", json!(true));
    let id = server.create(&scene.to_string());
    server.wait_for(&id, completed);
    let url = format!("{}api/runs/{id}/run.zip", server.url);
    let mut r = server.agent.get(&url).call().unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let length: usize = r.headers()["content-length"].to_str().unwrap().parse().unwrap();
    let zip = r.body_mut().with_config().limit(1 << 30).read_to_vec().unwrap();
    assert_eq!(zip.len(), length);
    assert!(length > 1 << 20, "{length} bytes");
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).unwrap();
    for file in ["log.csv", "summary.json", "scene.json"] {
        let mut zipped = Vec::new();
        std::io::Read::read_to_end(&mut archive.by_name(&format!("{id}/{file}")).unwrap(), &mut zipped).unwrap();
        let (status, downloaded) = server.get_bytes(&format!("api/runs/{id}/{file}"));
        assert_eq!(status, 200);
        assert!(zipped == downloaded, "{file}: {} bytes zipped, {} downloaded", zipped.len(), downloaded.len());
    }
    let frames = archive.file_names().filter(|n| n.as_ref().unwrap().ends_with(".vtu")).count();
    assert_eq!(frames, 50, "one per 5 ms step to 0.25 s");
    assert_eq!(served::entries(&dir), ["last-id".to_string(), id.clone()], "the temporary zip is removed");
    // A client that goes away after the first bytes: the temporary file goes with its stream.
    let mut r = server.agent.get(&url).call().unwrap();
    let mut first = [0u8; 2];
    std::io::Read::read_exact(&mut r.body_mut().as_reader(), &mut first).unwrap();
    assert_eq!(&first, b"PK");
    drop(r);
    let start = Instant::now();
    while served::entries(&dir).len() > 2 {
        assert!(start.elapsed() < Duration::from_secs(10), "{:?}", served::entries(&dir));
        std::thread::sleep(Duration::from_millis(20));
    }
    server.kill();
}

/// The bytes of the files under `dir`, as the server counts them.
fn folder_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                folder_bytes(&e.path())
            } else {
                e.metadata().unwrap().len()
            }
        })
        .sum()
}

#[test]
fn a_full_data_folder_refuses_new_runs_with_507() {
    let dir = data_dir("full");
    // 150 kB: room for the first run's kept frames (142 kB estimated: 3 frames of the paper mesh's 2835 nodes and
    // 676 elements), not for its folder once it has run (its checkpoint alone is about 560 kB).
    let server = Server::start_with(&dir, "full.log", &["--no-default-run", "--max-data-gb", "0.00015"]);
    let first = server.create(r#"{"end_time_s": 0.01}"#);
    server.wait_for(&first, completed);
    let used = folder_bytes(&dir);
    assert!(used > 150_000, "{used} bytes");
    let (status, v) = server.post("api/runs", r#"{"end_time_s": 0.01}"#);
    assert_eq!(status, 507, "{v}");
    let message = format!(
        "the data folder holds {:.1} kB, more than this server's limit of 150.0 kB (--max-data-gb 0.00015); \
         delete runs to make room",
        used as f64 / 1e3
    );
    assert_eq!(v["errors"][0]["message"], message.as_str(), "{v}");
    assert_eq!(served::ids(&server.json("api/runs")).len(), 1, "nothing was created");
    assert_eq!(served::entries(&dir), ["last-id".to_string(), first.clone()]);
    // Deleting makes room again.
    assert_eq!(server.delete(&format!("api/runs/{first}")).0, 204);
    server.create(r#"{"end_time_s": 0.01}"#);
    server.kill();

    // 10 MB, and an empty folder: a run whose VTK frames would take more is refused, the same run without them
    // is not. C4 to 1 s every 10 ms: 100 frames of 105 x 27 nodes at 101 bytes a node, 28.6 MB; the frames it keeps
    // for the page's timeline, 102 of 12 bytes a node, an element and a membrane point and 2 kB, 4.8 MB.
    let dir = data_dir("full-vtk");
    let server = Server::start_with(&dir, "full-vtk.log", &["--no-default-run", "--max-data-gb", "0.01"]);
    let mut scene = common::scene_json("c4.json");
    common::set(&mut scene, "output.vtk", json!(true));
    let (status, v) = server.post("api/runs", &scene.to_string());
    assert_eq!(status, 507, "{v}");
    assert_eq!(
        v["errors"][0]["message"],
        "the data folder holds 0 bytes of this server's limit of 10.0 MB (--max-data-gb 0.01), and this run's VTK \
         output would add about 28.6 MB and its kept frames about 4.8 MB; delete runs to make room, or ask for fewer \
         VTK frames"
    );
    common::set(&mut scene, "output.vtk", json!(false));
    let (status, v) = server.post("api/runs", &scene.to_string());
    assert_eq!(status, 201, "{v}");
    server.kill();
    // A limit that is no size is refused at start.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_capflow"))
        .args(["serve", "--port", "0", "--max-data-gb", "0", "--data-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-data-gb 0"));
}

/// What a stream client saw until its connection ended: the last status message, and the Close frame.
async fn read_to_the_close(url: String) -> (Value, Option<CloseFrame>) {
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let mut last_status = Value::Null;
    let mut frames = 0;
    let read = async {
        while let Some(message) = ws.next().await {
            match message {
                Ok(Message::Text(t)) => {
                    let v: Value = serde_json::from_str(&t).unwrap();
                    if v["type"] == "status" {
                        last_status = v;
                    }
                }
                Ok(Message::Binary(_)) => frames += 1,
                Ok(Message::Close(frame)) => return frame,
                Ok(_) => {}
                Err(e) => panic!("the stream failed before a Close frame: {e}"),
            }
        }
        None
    };
    let close = tokio::time::timeout(Duration::from_secs(60), read).await.expect("the stream ends");
    assert!(frames >= 1, "{frames} frames");
    (last_status, close)
}

#[test]
fn open_streams_get_a_close_frame_when_the_server_shuts_down() {
    let dir = data_dir("close");
    let server = Server::start(&dir, "close.log");
    let id = server.create(r#"{"end_time_s": 30}"#);
    server.wait_for(&id, |v| v["steps"].as_u64().unwrap() >= 1);
    let url = format!("ws://{}/api/runs/{id}/stream", server.authority());
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let clients: Vec<_> = (0..2).map(|_| runtime.spawn(read_to_the_close(url.clone()))).collect();
    // Both connected and reading: the run's frames reach them.
    std::thread::sleep(Duration::from_millis(300));
    let took = server.terminate();
    assert!(took < Duration::from_secs(5), "the shutdown took {took:?}");
    for client in clients {
        let (status, close) = runtime.block_on(client).unwrap();
        let close = close.expect("a Close frame with a code");
        assert_eq!((close.code, close.reason.as_str()), (CloseCode::Away, "the server is shutting down"));
        // Before it, the run's final status.
        assert_eq!(status["status"], "interrupted", "{status}");
        assert!(status["reason"].as_str().unwrap().starts_with("the server shut down: "), "{status}");
    }
}
