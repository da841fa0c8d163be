//! The HTTP API, route by route, in process (`tower::ServiceExt::oneshot` on the router, real solver threads, a
//! fresh data directory per test): runs are created, listed, paused, resumed, stopped, downloaded and deleted;
//! every kind of bad input gets its status code and an error that names the field; unknown ids are 404.

use axum::body::Body;
use axum::http::{header, Method, Request, StatusCode};
use axum::Router;
use capflow_server::app::{self, AppState};
use capflow_server::runs::RunManager;
use http_body_util::BodyExt;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tower::ServiceExt;

struct Server {
    router: Router,
    dir: PathBuf,
}

fn server(name: &str, max_runs: usize) -> Server {
    let dir = std::env::temp_dir().join(format!("capflow-api-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let manager = RunManager::open(&dir, max_runs).unwrap().with_max_queued(3);
    Server { router: app::router(AppState::new(manager)), dir }
}

struct Answer {
    status: StatusCode,
    content_type: String,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }
    fn text(&self) -> String {
        String::from_utf8(self.body.clone()).unwrap()
    }
}

impl Server {
    async fn send(&self, request: Request<Body>) -> Answer {
        let response = self.router.clone().oneshot(request).await.unwrap();
        let status = response.status();
        let headers = response.headers().clone();
        let content_type =
            headers.get(header::CONTENT_TYPE).map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
        let body = response.into_body().collect().await.unwrap().to_bytes().to_vec();
        Answer { status, content_type, headers, body }
    }

    /// A request as a client sends it: JSON when there is a body (the server refuses other content types).
    async fn call(&self, method: Method, uri: &str, body: Option<&str>) -> Answer {
        let mut request = Request::builder().method(method).uri(uri);
        if body.is_some_and(|b| !b.is_empty()) {
            request = request.header(header::CONTENT_TYPE, "application/json");
        }
        let body = body.map(|b| Body::from(b.to_string())).unwrap_or_else(Body::empty);
        self.send(request.body(body).unwrap()).await
    }

    async fn get(&self, uri: &str) -> Answer {
        self.call(Method::GET, uri, None).await
    }

    async fn post(&self, uri: &str, body: &str) -> Answer {
        self.call(Method::POST, uri, Some(body)).await
    }

    async fn create(&self, body: &str) -> Value {
        let a = self.post("/api/runs", body).await;
        assert_eq!(a.status, StatusCode::CREATED, "{}", a.text());
        a.json()
    }

    /// Polls the run until `done` holds, for at most `timeout`.
    async fn wait_for(&self, id: &str, timeout: Duration, done: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let info = self.get(&format!("/api/runs/{id}")).await.json();
            if done(&info) {
                return info;
            }
            assert!(start.elapsed() < timeout, "timed out waiting for {id}: {info}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scene(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(root().join("assets/scenes").join(name)).unwrap()).unwrap()
}

/// The rows of a log, as maps from column name to value (columns are found by name, never by position).
fn rows(csv: &str) -> Vec<std::collections::HashMap<String, f64>> {
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header.iter().zip(l.split(',')).filter_map(|(h, v)| v.parse::<f64>().ok().map(|v| (h.clone(), v))).collect()
        })
        .collect()
}

fn error_paths(v: &Value) -> Vec<String> {
    v["errors"].as_array().unwrap().iter().map(|e| e["path"].as_str().unwrap().to_string()).collect()
}

fn is_final(v: &Value) -> bool {
    !matches!(v["status"].as_str().unwrap(), "queued" | "running" | "paused" | "stopping")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_the_page_and_unknown_paths() {
    let s = server("health", 3);
    let health = s.get("/api/health").await;
    assert_eq!(health.status, StatusCode::OK);
    let h = health.json();
    assert_eq!(h["max_concurrent_runs"], 3);
    assert_eq!(h["cores"].as_u64().unwrap() as usize, std::thread::available_parallelism().unwrap().get());
    assert_eq!(h["version"], env!("CARGO_PKG_VERSION"));

    let index = s.get("/").await;
    assert_eq!(index.status, StatusCode::OK);
    assert!(index.content_type.starts_with("text/html"), "{}", index.content_type);
    // The page is the one in web/, embedded in the binary byte for byte (not the "no page" stand-in the server
    // answers when it was built without web/).
    assert_eq!(index.body, std::fs::read(root().join("web/index.html")).unwrap(), "GET / is web/index.html");
    // Its files, with the content types a browser needs for ES modules and styles.
    for (file, kind) in
        [("app.js", "javascript"), ("view.js", "javascript"), ("chart.js", "javascript"), ("style.css", "text/css")]
    {
        let a = s.get(&format!("/{file}")).await;
        assert_eq!(a.status, StatusCode::OK, "{file}");
        assert!(a.content_type.contains(kind), "{file}: {}", a.content_type);
        assert_eq!(a.body, std::fs::read(root().join("web").join(file)).unwrap(), "{file} is served as written");
    }
    for path in ["/nope.js", "/api/nope", "/api/runs/r-000001/nope"] {
        let a = s.get(path).await;
        assert_eq!(a.status, StatusCode::NOT_FOUND, "{path}");
        assert!(a.json()["errors"][0]["message"].is_string(), "{path}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_no_capsule_reference_curves() {
    let s = server("reference", 1);
    let mut peaks = Vec::new();
    for query in ["", "?ramp=parabolic", "?ramp=tanh"] {
        let a = s.get(&format!("/api/reference/no-capsule{query}")).await;
        assert_eq!(a.status, StatusCode::OK, "{query}");
        let v = a.json();
        let t: Vec<f64> = v["time_s"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let dp: Vec<f64> = v["pressure_drop_pa"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert_eq!(t.len(), dp.len());
        assert!(t.len() > 100 && t.windows(2).all(|w| w[1] > w[0]), "{query}");
        // Settles to the steady no-capsule drop of the scene's mesh (0.2365253 Pa, `capflow run assets/scenes/no-capsule.json`); overshoots it during the ramp.
        assert!((dp.last().unwrap() - 0.2365253).abs() < 1e-5, "{query}");
        let (k, peak) = dp.iter().enumerate().fold((0, f64::MIN), |m, (k, &d)| if d > m.1 { (k, d) } else { m });
        assert!(peak > 1.05 * 0.2365253, "{query}: peak {peak}");
        peaks.push((t[k], peak));
    }
    assert_eq!(peaks[0], peaks[1], "parabolic is the default");
    assert!((peaks[1].1 - 0.25467).abs() < 1e-4 && (peaks[1].0 - 0.14).abs() < 0.01, "{peaks:?}");
    assert!(peaks[2].0 < peaks[1].0, "the tanh ramp peaks earlier: {peaks:?}");
    let bad = s.get("/api/reference/no-capsule?ramp=linear").await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(error_paths(&bad.json()), ["ramp"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_are_refused_with_the_field_and_the_limit() {
    let s = server("bad", 1);
    let with = |edit: &dyn Fn(&mut Value)| {
        let mut v = scene("no-capsule.json");
        edit(&mut v);
        v.to_string()
    };
    let capsule = json!({"shape": {"kind": "circle", "diameter_mm": 0.7}, "centre_mm": [0.45, 0.0],
                         "membrane": {"modulus_n_per_m": -0.1}});
    // (what, body, status, the path of an error, words of its message)
    let cases: Vec<(&str, String, u16, &str, &[&str])> = vec![
        ("malformed JSON", r#"{"modulus_n_per_m": "#.into(), 400, "", &["EOF"]),
        ("not an object", "[1, 2]".into(), 422, "", &["object"]),
        ("unknown short-form field", r#"{"colour": "blue"}"#.into(), 422, "colour", &["unknown field"]),
        (
            "unknown scene field",
            with(&|v| v["fluid"]["colour"] = json!("blue")),
            422,
            "fluid.colour",
            &["unknown field"],
        ),
        ("wrong type", r#"{"modulus_n_per_m": "stiff"}"#.into(), 422, "modulus_n_per_m", &["invalid type"]),
        ("E = 0", r#"{"modulus_n_per_m": 0}"#.into(), 422, "modulus_n_per_m", &["> 0"]),
        (
            "E < 0 in a scene",
            with(&|v| v["capsules"] = json!([capsule])),
            422,
            "capsules[0].membrane.modulus_n_per_m",
            &["> 0"],
        ),
        ("capsule too large", r#"{"diameter_mm": 1.2}"#.into(), 422, "diameter_mm", &["does not fit"]),
        ("unknown resolution", r#"{"resolution": "paper-x64"}"#.into(), 422, "resolution", &["unknown variant"]),
        ("resolution beyond the server's limit", r#"{"resolution": "paper-x8"}"#.into(), 422, "resolution", &["10816"]),
        ("unknown preset", r#"{"preset": "x4"}"#.into(), 422, "preset", &["unknown variant"]),
        (
            "a preset and a resolution",
            r#"{"preset": "fine", "resolution": "paper-x2"}"#.into(),
            422,
            "preset",
            &["give either a preset or a resolution (resolution = paper-x2)"],
        ),
        (
            "absurd mesh in a scene",
            with(&|v| v["numerics"]["mesh"] = json!({"elements_along": 5000, "elements_across": 1000})),
            422,
            "numerics.mesh",
            &["10816"],
        ),
        ("end time beyond the server's limit", r#"{"end_time_s": 61}"#.into(), 422, "end_time_s", &["60 s"]),
        (
            "end time beyond the scene limit",
            with(&|v| v["numerics"]["end_time_s"] = json!(1e5)),
            422,
            "numerics.end_time_s",
            &["60 s"],
        ),
        ("end time 0", r#"{"end_time_s": 0}"#.into(), 422, "end_time_s", &["(0,"]),
        ("unknown ramp", r#"{"ramp": "linear"}"#.into(), 422, "ramp", &["unknown variant"]),
    ];
    for (what, body, status, path, words) in cases {
        let a = s.post("/api/runs", &body).await;
        assert_eq!(a.status.as_u16(), status, "{what}: {}", a.text());
        assert!(a.content_type.starts_with("application/json"), "{what}");
        let v = a.json();
        let e = v["errors"].as_array().unwrap().iter().find(|e| e["path"] == path);
        let e = e.unwrap_or_else(|| panic!("{what}: no error at {path:?}: {v}"));
        for w in words {
            assert!(e["message"].as_str().unwrap().contains(w), "{what}: {w:?} not in {e}");
        }
    }
    // The short form's errors carry the short form's values (the fit is checked on the capsule's centre).
    let a = s.post("/api/runs", r#"{"diameter_mm": 5}"#).await.json();
    assert!(a["errors"].as_array().unwrap().iter().all(|e| e["path"] == "diameter_mm" && e["value"] == "5"), "{a}");
    let a = s.post("/api/runs", r#"{"modulus_n_per_m": -0.5}"#).await.json();
    assert_eq!(
        (a["errors"][0]["path"].as_str(), a["errors"][0]["value"].as_str()),
        (Some("modulus_n_per_m"), Some("-0.5"))
    );
    // Malformed JSON names line and column.
    let a = s.post("/api/runs", "{\n  \"version\": 1,\n  \"channel\": {,\n}").await;
    assert_eq!(a.status, StatusCode::BAD_REQUEST);
    let e = &a.json()["errors"][0];
    assert_eq!((e["line"].as_u64(), e["column"].as_u64()), (Some(3), Some(15)), "{e}");
    // Type errors in a scene keep their position too.
    let a = s.post("/api/runs", &with(&|v| v["fluid"]["colour"] = json!("blue"))).await;
    assert!(a.json()["errors"][0]["line"].as_u64().is_some());
    // Invalid UTF-8.
    let json = |r: axum::http::request::Builder| r.header(header::CONTENT_TYPE, "application/json");
    let request = json(Request::post("/api/runs")).body(Body::from(vec![b'{', 0xff, b'}'])).unwrap();
    assert_eq!(s.send(request).await.status, StatusCode::BAD_REQUEST);
    // A body over 1 MiB: refused from its Content-Length, and when it arrives in chunks without one.
    let big = format!("{{\"name\": \"{}\"}}", "x".repeat(1 << 20));
    let request =
        json(Request::post("/api/runs")).header(header::CONTENT_LENGTH, big.len()).body(Body::from(big.clone()));
    let a = s.send(request.unwrap()).await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(a.json()["errors"][0]["message"].as_str().unwrap().contains("1 MiB"));
    let chunks: Vec<Result<Vec<u8>, std::io::Error>> =
        big.as_bytes().chunks(64 << 10).map(|c| Ok(c.to_vec())).collect();
    let request = json(Request::post("/api/runs")).body(Body::from_stream(futures_util::stream::iter(chunks))).unwrap();
    let a = s.send(request).await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(a.json()["errors"].is_array());
    // A body just under the limit is read (and refused for its content: a name that long).
    let long_name = format!("{{\"name\": \"{}\"}}", "x".repeat(1000));
    assert_eq!(error_paths(&s.post("/api/runs", &long_name).await.json()), ["name"]);
    // Nothing was created.
    assert_eq!(s.get("/api/runs").await.json()["runs"], json!([]));
    let folders: Vec<_> =
        std::fs::read_dir(&s.dir).unwrap().filter(|e| e.as_ref().unwrap().file_type().unwrap().is_dir()).collect();
    assert!(folders.is_empty(), "{folders:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_from_creation_to_deletion() {
    let s = server("life", 2);
    let created = s.post("/api/runs", r#"{"name": "short", "end_time_s": 0.03, "modulus_n_per_m": 0.02}"#).await;
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.text());
    let info = created.json();
    let id = info["id"].as_str().unwrap().to_string();
    assert_eq!(id, "r-000001");
    assert_eq!(created.headers[header::LOCATION], "/api/runs/r-000001");
    assert!(matches!(info["status"].as_str().unwrap(), "running" | "completed"), "{info}");
    assert_eq!((info["modulus_n_per_m"].as_f64(), info["diameter_mm"].as_f64()), (Some(0.02), Some(0.7)));
    assert_eq!((info["ramp"].as_str(), info["resolution"].as_str()), (Some("parabolic"), Some("52x13")));
    assert_eq!(info["end_time_s"], 0.03);
    assert_eq!(info["name"], "short");

    let done = s.wait_for(&id, Duration::from_secs(120), is_final).await;
    assert_eq!(done["status"], "completed", "{done}");
    assert!((done["time_s"].as_f64().unwrap() - 0.03).abs() < 1e-9, "{done}");
    let steps = done["steps"].as_u64().unwrap();
    assert!(steps >= 3, "{done}");
    assert!(done["reason"].as_str().unwrap().contains("end time"), "{done}");
    let listed = s.get("/api/runs").await.json();
    assert_eq!(listed["runs"].as_array().unwrap().len(), 1);
    assert_eq!(listed["runs"][0], done);

    // The log: one row per step, time increasing to the end time, its peak the run's.
    let log = s.get(&format!("/api/runs/{id}/log.csv")).await;
    assert_eq!(log.status, StatusCode::OK);
    assert!(log.content_type.starts_with("text/csv"), "{}", log.content_type);
    assert!(log.headers[header::CONTENT_DISPOSITION].to_str().unwrap().contains("r-000001-log.csv"));
    let rows = rows(&log.text());
    assert_eq!(rows.len() as u64, steps);
    let times: Vec<f64> = rows.iter().map(|r| r["time_s"]).collect();
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
    assert!((times.last().unwrap() - 0.03).abs() < 1e-8);
    let peak = rows.iter().map(|r| r["pressure_drop_pa"]).fold(f64::MIN, f64::max);
    let reported = done["peak_pressure_drop_pa"].as_f64().unwrap();
    assert!((peak - reported).abs() <= 1e-8 * reported && peak > 0.1, "{peak} vs {reported}");
    let summary = s.get(&format!("/api/runs/{id}/summary.json")).await;
    assert_eq!(summary.content_type, "application/json");
    let summary = summary.json();
    assert_eq!((summary["status"].as_str(), summary["steps"].as_u64()), (Some("completed"), Some(steps)));
    let scene = s.get(&format!("/api/runs/{id}/scene.json")).await.json();
    assert_eq!(scene["numerics"]["end_time_s"], 0.03);
    assert_eq!(scene["capsules"][0]["membrane"]["modulus_n_per_m"], 0.02);
    assert_eq!(scene["capsules"][0]["shape"]["diameter_mm"], 0.7);

    // The zip holds the whole folder, the same bytes as the single downloads; with its checkpoint, `capflow run
    // --resume` takes the run further where it is unpacked.
    let zip = s.get(&format!("/api/runs/{id}/run.zip")).await;
    assert_eq!((zip.status, zip.content_type.as_str()), (StatusCode::OK, "application/zip"));
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip.body.clone())).unwrap();
    let mut names: Vec<String> = archive.file_names().map(|n| n.unwrap().to_string()).collect();
    names.sort();
    assert_eq!(
        names,
        ["checkpoint.json", "frames.bin", "log.csv", "run.json", "scene.json", "summary.json"]
            .map(|f| format!("r-000001/{f}"))
    );
    let mut zipped_log = String::new();
    std::io::Read::read_to_string(&mut archive.by_name("r-000001/log.csv").unwrap(), &mut zipped_log).unwrap();
    assert_eq!(zipped_log, log.text());
    assert_eq!(archive.by_name("r-000001/log.csv").unwrap().compression(), zip::CompressionMethod::Deflated);

    // A finished run can be neither paused, resumed nor stopped.
    for action in ["pause", "resume", "stop"] {
        let a = s.post(&format!("/api/runs/{id}/{action}"), "").await;
        assert_eq!(a.status, StatusCode::CONFLICT, "{action}");
        let e = &a.json()["errors"][0];
        assert_eq!((e["path"].as_str(), e["value"].as_str()), (Some("status"), Some("completed")), "{action}");
        assert!(e["message"].as_str().unwrap().contains(action));
    }

    // DELETE removes it and its folder.
    assert!(s.dir.join(&id).join("log.csv").exists());
    let deleted = s.call(Method::DELETE, &format!("/api/runs/{id}"), None).await;
    assert_eq!(deleted.status, StatusCode::NO_CONTENT);
    assert!(!s.dir.join(&id).exists());
    assert_eq!(s.get(&format!("/api/runs/{id}")).await.status, StatusCode::NOT_FOUND);
    assert_eq!(s.get(&format!("/api/runs/{id}/log.csv")).await.status, StatusCode::NOT_FOUND);
    assert_eq!(s.call(Method::DELETE, &format!("/api/runs/{id}"), None).await.status, StatusCode::NOT_FOUND);
    assert_eq!(s.get("/api/runs").await.json()["runs"], json!([]));
    // Ids are never reused.
    assert_eq!(s.create(r#"{"end_time_s": 0.001}"#).await["id"], "r-000002");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_whole_scene_runs_as_given() {
    let s = server("scene", 1);
    // The straight channel in Stokes flow: one steady solve, plane Poiseuille flow.
    let info = s.create(&scene("straight.json").to_string()).await;
    let id = info["id"].as_str().unwrap();
    assert_eq!((info["modulus_n_per_m"].clone(), info["ramp"].as_str()), (Value::Null, Some("none")));
    let done = s.wait_for(id, Duration::from_secs(60), is_final).await;
    assert_eq!((done["status"].as_str(), done["steps"].as_u64()), (Some("completed"), Some(1)), "{done}");
    let exact = 12.0 * 1e-3 * 2.0845e-6 * 4.5e-3 / 1e-9;
    let dp = done["peak_pressure_drop_pa"].as_f64().unwrap();
    assert!((dp - exact).abs() < 1e-8 * exact, "dp {dp} vs {exact}");
    let summary = s.get(&format!("/api/runs/{id}/summary.json")).await.json();
    assert_eq!(summary["counters"]["solves"], 1);
    assert_eq!(done["name"], "straight");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pause_resume_and_stop() {
    let s = server("pause", 1);
    let id = s.create(r#"{"end_time_s": 5}"#).await["id"].as_str().unwrap().to_string();
    s.wait_for(&id, Duration::from_secs(60), |v| v["steps"].as_u64().unwrap() >= 2).await;
    let paused = s.post(&format!("/api/runs/{id}/pause"), "").await;
    assert_eq!(paused.status, StatusCode::OK);
    assert_eq!(paused.json()["status"], "paused");
    assert_eq!(s.post(&format!("/api/runs/{id}/pause"), "").await.status, StatusCode::CONFLICT);
    // The step in progress ends; then nothing moves.
    tokio::time::sleep(Duration::from_millis(800)).await;
    let before = s.get(&format!("/api/runs/{id}")).await.json();
    tokio::time::sleep(Duration::from_millis(800)).await;
    let after = s.get(&format!("/api/runs/{id}")).await.json();
    assert_eq!(after["status"], "paused");
    assert_eq!((before["steps"].clone(), before["time_s"].clone()), (after["steps"].clone(), after["time_s"].clone()));
    let log_rows = rows(&s.get(&format!("/api/runs/{id}/log.csv")).await.text()).len() as u64;
    assert_eq!(log_rows, after["steps"].as_u64().unwrap(), "the log is downloadable while the run is paused");

    let resumed = s.post(&format!("/api/runs/{id}/resume"), "").await;
    assert_eq!((resumed.status, resumed.json()["status"].as_str()), (StatusCode::OK, Some("running")));
    assert_eq!(s.post(&format!("/api/runs/{id}/resume"), "").await.status, StatusCode::CONFLICT);
    let steps = after["steps"].as_u64().unwrap();
    s.wait_for(&id, Duration::from_secs(60), |v| v["steps"].as_u64().unwrap() > steps).await;

    let stopped = s.post(&format!("/api/runs/{id}/stop"), "").await;
    assert_eq!(stopped.status, StatusCode::OK);
    let stopped = stopped.json();
    assert_eq!(stopped["status"], "stopped", "{stopped}");
    assert!(stopped["reason"].as_str().unwrap().contains("stopped on request"));
    assert!(stopped["time_s"].as_f64().unwrap() < 5.0);
    let summary = s.get(&format!("/api/runs/{id}/summary.json")).await.json();
    assert_eq!((summary["status"].as_str(), summary["steps"].as_u64()), (Some("stopped"), stopped["steps"].as_u64()));
    for action in ["pause", "resume", "stop"] {
        assert_eq!(s.post(&format!("/api/runs/{id}/{action}"), "").await.status, StatusCode::CONFLICT, "{action}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn runs_beyond_the_limit_wait_in_a_queue() {
    let s = server("queue", 1);
    let a = s.create(r#"{"end_time_s": 5}"#).await;
    let b = s.create(r#"{"end_time_s": 0.01}"#).await;
    let c = s.create(r#"{"end_time_s": 0.01}"#).await;
    let d = s.create(r#"{"end_time_s": 0.01}"#).await;
    // Three wait: the queue (of 3 in these tests) is full.
    let full = s.post("/api/runs", r#"{"end_time_s": 0.01}"#).await;
    assert_eq!(full.status, StatusCode::TOO_MANY_REQUESTS, "{}", full.text());
    assert!(full.json()["errors"][0]["message"].as_str().unwrap().contains("3 runs are waiting"));
    let [a, b, c, d] = [a, b, c, d].map(|v| v["id"].as_str().unwrap().to_string());
    for (id, place) in [(&b, 1), (&c, 2), (&d, 3)] {
        let info = s.get(&format!("/api/runs/{id}")).await.json();
        assert_eq!((info["status"].as_str(), info["queue_position"].as_u64()), (Some("queued"), Some(place)));
    }
    assert_eq!(s.get(&format!("/api/runs/{a}")).await.json()["queue_position"], Value::Null);
    // Nothing to download before it starts; a queued run cannot be paused.
    let log = s.get(&format!("/api/runs/{b}/log.csv")).await;
    assert_eq!(log.status, StatusCode::NOT_FOUND);
    assert!(log.json()["errors"][0]["message"].as_str().unwrap().contains("queued"));
    assert_eq!(s.post(&format!("/api/runs/{b}/pause"), "").await.status, StatusCode::CONFLICT);
    // Stopping or deleting a queued run moves the others up.
    let stopped = s.post(&format!("/api/runs/{b}/stop"), "").await.json();
    assert_eq!((stopped["status"].as_str(), stopped["queue_position"].clone()), (Some("stopped"), Value::Null));
    assert_eq!(s.get(&format!("/api/runs/{c}")).await.json()["queue_position"], 1);
    assert_eq!(s.call(Method::DELETE, &format!("/api/runs/{c}"), None).await.status, StatusCode::NO_CONTENT);
    assert_eq!(s.get(&format!("/api/runs/{d}")).await.json()["queue_position"], 1);
    // When the running one ends, the next starts and completes.
    assert_eq!(s.post(&format!("/api/runs/{a}/stop"), "").await.json()["status"], "stopped");
    let done = s.wait_for(&d, Duration::from_secs(60), is_final).await;
    assert_eq!(done["status"], "completed", "{done}");
    // Newest first.
    let ids: Vec<String> = s.get("/api/runs").await.json()["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_str().unwrap().into())
        .collect();
    assert_eq!(ids, [d.clone(), b.clone(), a.clone()]);
    assert!(!s.dir.join(&c).exists());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_ids_are_404() {
    let s = server("ids", 1);
    for id in ["r-999999", "r-", "nonsense", "..%2F..%2Fetc", "r-1%2F..", "r-00000000000000000000000001"] {
        for (method, suffix) in [
            (Method::GET, ""),
            (Method::DELETE, ""),
            (Method::POST, "/pause"),
            (Method::POST, "/resume"),
            (Method::POST, "/stop"),
            (Method::GET, "/log.csv"),
            (Method::GET, "/summary.json"),
            (Method::GET, "/scene.json"),
            (Method::GET, "/run.zip"),
        ] {
            let a = s.call(method.clone(), &format!("/api/runs/{id}{suffix}"), None).await;
            assert_eq!(a.status, StatusCode::NOT_FOUND, "{method} {id}{suffix}");
            let e = &a.json()["errors"][0];
            assert_eq!(e["path"], "id", "{method} {id}{suffix}");
            assert_eq!(e["message"], "no run with this id");
        }
    }
}

/// `GET /api/defaults`: each short-form field's default is case C4's value as `assets/scenes/c4.json` has it, and
/// each upper limit it gives is the one the server enforces: a short-form run at the limit (just under it when
/// the limit itself is refused) is accepted, and one a little over it is refused, naming the field and quoting
/// the limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn defaults_are_c4s_values_and_their_upper_limits_are_enforced() {
    let s = server("defaults", 1);
    let a = s.get("/api/defaults").await;
    assert_eq!((a.status, a.content_type.as_str()), (StatusCode::OK, "application/json"));
    let d = a.json();
    let c4 = scene("c4.json");
    let fields = d["fields"].as_array().unwrap();
    let field = |name: &str| fields.iter().find(|f| f["name"] == name).unwrap_or_else(|| panic!("no {name}: {d}"));
    let from_file = [
        ("modulus_n_per_m", &c4["capsules"][0]["membrane"]["modulus_n_per_m"]),
        ("diameter_mm", &c4["capsules"][0]["shape"]["diameter_mm"]),
        ("ramp", &c4["inflow"]["ramp"]["kind"]),
        // C4's mesh (the paper's element counts, rows graded 4:1) and 5 ms step are the `standard` preset.
        ("preset", &serde_json::Value::from("standard")),
        ("end_time_s", &c4["numerics"]["end_time_s"]),
        ("coupling", &c4["numerics"]["coupling"]),
    ];
    for (name, value) in from_file {
        assert_eq!(&field(name)["default"], value, "{name}");
    }
    // The name is not C4's: an empty one names the run after its parameters.
    assert_eq!(field("name")["default"], "");
    assert_eq!(fields.len(), from_file.len() + 1, "{d}");
    for f in fields.iter().filter(|f| f["type"] == "choice") {
        assert!(f["choices"].as_array().unwrap().iter().any(|c| c["value"] == f["default"]), "{f}");
    }
    assert_eq!(d["base"]["scene"], c4["name"]);
    assert_eq!(d["base"]["flow_rate_mm2_per_s"], c4["inflow"]["flow_rate_mm2_per_s"]);
    // The geometry the form's preview draws.
    assert_eq!(d["base"]["length_mm"], c4["channel"]["length_mm"]);
    assert_eq!(d["base"]["throat_centre_mm"], c4["channel"]["throat"]["centre_mm"]);
    assert_eq!(d["base"]["throat_length_mm"], c4["channel"]["throat"]["length_mm"]);
    assert_eq!(d["base"]["capsule_centre_mm"], c4["capsules"][0]["centre_mm"]);

    let mut limited = Vec::new();
    for f in fields {
        let name = f["name"].as_str().unwrap();
        let (at, over, limit) = match f["type"].as_str().unwrap() {
            "number" => {
                let Some(max) = f["max"].as_f64() else { continue };
                let at = if f["max_exclusive"] == true { max * (1.0 - 1e-6) } else { max };
                (json!(at), json!(max * 1.01), max.to_string())
            }
            "text" => {
                let max = f["max_chars"].as_u64().unwrap() as usize;
                (json!("x".repeat(max)), json!("x".repeat(max + 1)), max.to_string())
            }
            _ => continue,
        };
        // One step of C4 unless the end time is the field tried.
        let body = |value: &Value| {
            let mut b = json!({ "end_time_s": 0.005 });
            b[name] = value.clone();
            b.to_string()
        };
        let accepted = s.post("/api/runs", &body(&at)).await;
        assert_eq!(accepted.status, StatusCode::CREATED, "{name} = {at}: {}", accepted.text());
        let id = accepted.json()["id"].as_str().unwrap().to_string();
        assert_eq!(s.call(Method::DELETE, &format!("/api/runs/{id}"), None).await.status, StatusCode::NO_CONTENT);
        let refused = s.post("/api/runs", &body(&over)).await;
        assert_eq!(refused.status, StatusCode::UNPROCESSABLE_ENTITY, "{name}: {}", refused.text());
        let errors = refused.json()["errors"].as_array().unwrap().clone();
        assert!(
            errors.iter().any(|e| e["path"] == name && e["message"].as_str().unwrap().contains(&format!(" {limit} "))),
            "{name} = {over}: no error naming {name} and quoting its limit {limit}: {errors:?}"
        );
        limited.push(name.to_string());
    }
    // The modulus (the server's stiffest membrane), the diameter (the capsule must fit in the channel), the end
    // time and the name have upper limits.
    assert_eq!(limited, ["modulus_n_per_m", "diameter_mm", "end_time_s", "name"]);
}

#[tokio::test]
async fn a_stop_shows_stopping_until_the_solver_reaches_its_next_check() {
    // C4 on the paper mesh x2: its set-up (the reference solve's LU factorisations, about 0.3 s each) cannot be
    // cut inside a factorisation, so a stop asked at its start is `stopping` until the next check, then
    // `stopped`. The manager is called directly, as the handler does, without the handler's one-second wait.
    let dir = std::env::temp_dir().join(format!("capflow-api-stopping-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let manager = RunManager::open(&dir, 1).unwrap();
    let body = r#"{"resolution": "paper-x2", "end_time_s": 0.5, "name": "stopping"}"#;
    let info = manager.submit(capflow_server::runs::request::parse_submission(body).unwrap()).unwrap();
    assert_eq!(info.status, capflow_server::runs::RunState::Running);
    let run = manager.stop(&info.id).unwrap();
    assert_eq!(run.info().status, capflow_server::runs::RunState::Stopping, "{:?}", run.info());
    // Stopping is not an end: no second stop, pause or resume.
    assert!(manager.stop(&info.id).is_err() && manager.pause(&info.id).is_err() && manager.resume(&info.id).is_err());
    assert_eq!(run.wait_until_final(Duration::from_secs(30)).await, capflow_server::runs::RunState::Stopped);
    assert_eq!(run.info().steps, 0, "{:?}", run.info());
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_keeps_one_frame_per_interval_on_disk_and_serves_them_after_a_restart() {
    let s = server("history", 2);
    let id = s.create(r#"{"end_time_s": 0.1}"#).await["id"].as_str().unwrap().to_string();
    let done = s.wait_for(&id, Duration::from_secs(120), is_final).await;
    assert_eq!(done["status"], "completed", "{done}");
    let list = s.get(&format!("/api/runs/{id}/frames")).await;
    assert_eq!(list.status, StatusCode::OK, "{}", list.text());
    let list = list.json();
    // C4's scene keeps a frame every 10 ms: t = 0, 0.01, ..., 0.1 s, each at its step (5 ms steps).
    assert_eq!(list["interval_s"], 0.01);
    let frames = list["frames"].as_array().unwrap();
    let times: Vec<f64> = frames.iter().map(|f| f["time_s"].as_f64().unwrap()).collect();
    assert_eq!(times.len(), 11, "{times:?}");
    for (k, (f, t)) in frames.iter().zip(&times).enumerate() {
        assert!((t - 0.01 * k as f64).abs() < 1e-9, "{times:?}");
        assert_eq!((f["index"].as_u64(), f["step"].as_u64()), (Some(k as u64), Some(2 * k as u64)), "{f}");
    }
    let bytes: u64 = frames.iter().map(|f| f["bytes"].as_u64().unwrap() + 4).sum();
    assert_eq!(list["bytes"].as_u64(), Some(bytes));
    assert_eq!(std::fs::metadata(s.dir.join(&id).join("frames.bin")).unwrap().len(), bytes);
    // Each frame in the stream's format: its header's time and step are the list's; the mesh's nodes each have a
    // pressure and a velocity; the capsule's outline is there.
    for k in [0usize, 4, 10] {
        let a = s.get(&format!("/api/runs/{id}/frames/{k}")).await;
        assert_eq!((a.status, a.content_type.as_str()), (StatusCode::OK, "application/octet-stream"));
        let f = capflow_server::stream::decode_frame(&a.body).unwrap();
        assert!((f.header.time_s - times[k]).abs() < 1e-12 && f.header.step == 2 * k as u64, "{:?}", f.header);
        assert_eq!(f.array("pressure_pa").unwrap().len(), 105 * 27);
        assert_eq!(f.array("velocity_mm_per_s").unwrap().len(), 2 * 105 * 27);
        assert!(f.array("capsule1_mm").is_some_and(|c| c.len() >= 48));
        assert_eq!(f.header.status, if k == 10 { "completed" } else { "running" });
    }
    // Past the end, and not a number.
    let past = s.get(&format!("/api/runs/{id}/frames/11")).await;
    assert_eq!(past.status, StatusCode::NOT_FOUND);
    assert_eq!(past.json()["errors"][0]["message"], "the run keeps 11 frames, numbered 0 to 10");
    let bad = s.get(&format!("/api/runs/{id}/frames/-1")).await;
    assert_eq!((bad.status, error_paths(&bad.json())), (StatusCode::BAD_REQUEST, vec!["index".to_string()]));
    assert_eq!(s.get("/api/runs/r-000099/frames").await.status, StatusCode::NOT_FOUND);

    // A restart reads the history back from the folder: the same list, the same bytes.
    let last = s.get(&format!("/api/runs/{id}/frames/10")).await.body;
    let again = Server { router: app::router(AppState::new(RunManager::open(&s.dir, 2).unwrap())), dir: s.dir.clone() };
    assert_eq!(again.get(&format!("/api/runs/{id}/frames")).await.json(), list);
    assert_eq!(again.get(&format!("/api/runs/{id}/frames/10")).await.body, last);
}

/// Whether pictures can be drawn here; without an adapter the picture tests pass with a line saying why, unless
/// `CAPFLOW_REQUIRE_GPU` is set (by `.ci/run`).
async fn pictures_available(s: &Server) -> bool {
    let info = s.get("/api/pictures").await.json();
    if info["available"] == true {
        return true;
    }
    assert!(std::env::var_os("CAPFLOW_REQUIRE_GPU").is_none(), "CAPFLOW_REQUIRE_GPU is set: {info}");
    eprintln!("picture test skipped: {}; run tests/install.sh", info["adapter"]);
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_kept_frame_is_served_as_a_png_drawn_as_the_renderer_draws_it() {
    let s = server("picture", 2);
    let id = s.create(r#"{"end_time_s": 0.05}"#).await["id"].as_str().unwrap().to_string();
    let done = s.wait_for(&id, Duration::from_secs(120), is_final).await;
    assert_eq!(done["status"], "completed", "{done}");
    // Parameters are checked before anything is drawn, each error naming its parameter.
    for (query, path) in [
        ("w=8", "w"),
        ("w=5000", "w"),
        ("t=-1", "t"),
        ("t=soon", "t"),
        ("field=vorticity", "field"),
        ("tension=2", "tension"),
    ] {
        let a = s.get(&format!("/api/runs/{id}/frame.png?{query}")).await;
        assert_eq!((a.status, error_paths(&a.json())), (StatusCode::BAD_REQUEST, vec![path.to_string()]), "{query}");
    }
    let unknown = s.get(&format!("/api/runs/{id}/frame.png?colour=red")).await;
    assert_eq!(unknown.status, StatusCode::BAD_REQUEST, "{}", unknown.text());
    assert_eq!(s.get("/api/runs/r-000099/frame.png").await.status, StatusCode::NOT_FOUND);
    if !pictures_available(&s).await {
        return;
    }
    let a = s.get(&format!("/api/runs/{id}/frame.png?t=0.021&w=400&tension=1")).await;
    assert_eq!(
        (a.status, a.content_type.as_str()),
        (StatusCode::OK, "image/png"),
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    // The nearest kept frame: 0.02 s.
    assert_eq!(a.headers["x-capflow-frame-time-s"], "0.02");
    assert_eq!(a.headers[header::CACHE_CONTROL], "private, max-age=3600");
    // The same bytes as the renderer's own picture of that frame, on the mesh the stream sends.
    let frame = s.get(&format!("/api/runs/{id}/frames/2")).await.body;
    let run_dir = s.dir.join(&id);
    let scene =
        capflow_solver::scene::Scene::from_json_str(&std::fs::read_to_string(run_dir.join("scene.json")).unwrap())
            .unwrap();
    let mesh = scene.numerics.mesh.build(&scene.channel.geometry());
    let mesh_json = serde_json::to_vec(&capflow_server::stream::MeshMessage::new(&id, &mesh)).unwrap();
    let renderer = capflow_render::Renderer::new().unwrap();
    let style = capflow_render::Style { width_px: 400, tension: true, ..Default::default() };
    let (png, time_s) = capflow_server::picture::png_of(&renderer, &mesh_json, &frame, &style).unwrap();
    assert_eq!(time_s, 0.02);
    assert!(a.body == png, "the served picture differs from the renderer's");
    // Without t, the last frame.
    let last = s.get(&format!("/api/runs/{id}/frame.png?w=160")).await;
    let last_time: f64 = last.headers["x-capflow-frame-time-s"].to_str().unwrap().parse().unwrap();
    assert_eq!(last.status, StatusCode::OK);
    assert!((last_time - 0.05).abs() < 1e-12, "{last_time}");
}
