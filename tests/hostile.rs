//! A hostile client against the server: what another website, a rebound DNS name, a careless or malicious
//! scene and a slow client can do. The router runs behind `guard::serve` on a loopback port of this process,
//! with the policy `capflow serve` gives it (raw HTTP/1.1 over TCP, so every header is the test's own); the
//! flags and the header-read timeout are checked on the real binary, as tests/restart.rs starts it.
//!
//! Each refusal is checked for its status, for a JSON error in the API's shape naming the header or field and
//! the limit, and for having changed nothing (no run created, none deleted).

use capflow_server::app::{self, AppState};
use capflow_server::guard::{self, Policy};
use capflow_server::runs::RunManager;
use futures_util::StreamExt;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// The router served as `capflow serve` serves it, on 127.0.0.1 and a free port, over a fresh data directory.
async fn server(name: &str) -> (SocketAddr, PathBuf) {
    server_with(name, 2).await
}

/// The same with at most `max_runs` simulations at once (the others wait in the queue).
async fn server_with(name: &str, max_runs: usize) -> (SocketAddr, PathBuf) {
    let dir = std::env::temp_dir().join(format!("capflow-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let manager = RunManager::open(&dir, max_runs).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let router = app::router(AppState::new(manager));
    tokio::spawn(guard::serve(listener, router, Policy::new(addr, false, Vec::new())));
    (addr, dir)
}

/// An answer: status, headers (lowercase names) and body.
#[derive(Debug)]
struct Answer {
    status: u16,
    headers: HashMap<String, String>,
    body: Vec<u8>,
}

impl Answer {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    /// The body as JSON; fails the test when it is not.
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("not JSON ({e}): {} {}", self.status, self.text()))
    }

    /// The first error, after checking the answer is the API's JSON error shape.
    fn error(&self) -> Value {
        assert!(self.headers.get("content-type").is_some_and(|t| t.starts_with("application/json")), "{self:?}");
        let v = self.json();
        let e = v["errors"][0].clone();
        for field in ["path", "value", "message"] {
            assert!(e[field].is_string(), "{field} missing in {v}");
        }
        e
    }
}

fn parse_answer(raw: &[u8]) -> Answer {
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap_or_else(|| panic!("no head in {raw:?}"));
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let status = lines.next().unwrap().split(' ').nth(1).unwrap().parse().unwrap();
    let headers: HashMap<String, String> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let mut body = raw[split + 4..].to_vec();
    if headers.get("transfer-encoding").is_some_and(|t| t.contains("chunked")) {
        let (mut out, mut rest) = (Vec::new(), &body[..]);
        loop {
            let line = rest.windows(2).position(|w| w == b"\r\n").unwrap();
            let size = usize::from_str_radix(std::str::from_utf8(&rest[..line]).unwrap().trim(), 16).unwrap();
            if size == 0 {
                break;
            }
            out.extend_from_slice(&rest[line + 2..line + 2 + size]);
            rest = &rest[line + 4 + size..];
        }
        body = out;
    }
    Answer { status, headers, body }
}

/// Sends one request as written, `Connection: close` added, and reads the answer to the end.
async fn send(addr: SocketAddr, method: &str, path: &str, headers: &[(&str, &str)], body: Option<&str>) -> Answer {
    let mut request = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
    for (k, v) in headers {
        request.push_str(&format!("{k}: {v}\r\n"));
    }
    if let Some(b) = body {
        request.push_str(&format!("Content-Length: {}\r\n", b.len()));
    }
    request.push_str("\r\n");
    request.push_str(body.unwrap_or(""));
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(request.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(60), stream.read_to_end(&mut raw)).await.unwrap().unwrap();
    parse_answer(&raw)
}

/// A request as curl sends it: the right Host, no Origin, JSON when there is a body.
async fn curl(addr: SocketAddr, method: &str, path: &str, body: Option<&str>) -> Answer {
    let host = addr.to_string();
    let mut headers = vec![("Host", host.as_str())];
    if body.is_some() {
        headers.push(("Content-Type", "application/json"));
    }
    send(addr, method, path, &headers, body).await
}

async fn run_ids(addr: SocketAddr) -> Vec<String> {
    let list = curl(addr, "GET", "/api/runs", None).await.json();
    list["runs"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap().to_string()).collect()
}

fn run_folders(dir: &Path) -> usize {
    std::fs::read_dir(dir).unwrap().filter(|e| e.as_ref().unwrap().file_type().unwrap().is_dir()).count()
}

/// A quick valid run: one 1 ms step of case C4.
const QUICK: &str = r#"{"end_time_s": 0.001}"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_website_can_neither_start_nor_stop_runs() {
    let (addr, dir) = server("origin").await;
    let host = addr.to_string();
    let own = format!("http://{addr}");

    // A no-cors form post from another page: text/plain (or a form encoding), which needs no preflight.
    for kind in ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"] {
        let a = send(addr, "POST", "/api/runs", &[("Host", &host), ("Content-Type", kind)], Some(QUICK)).await;
        assert_eq!(a.status, 415, "{kind}: {}", a.text());
        let e = a.error();
        assert_eq!((e["path"].as_str(), e["value"].as_str()), (Some("Content-Type"), Some(kind)));
        assert!(e["message"].as_str().unwrap().contains("application/json"), "{e}");
    }
    // No content type at all is refused too.
    assert_eq!(send(addr, "POST", "/api/runs", &[("Host", &host)], Some(QUICK)).await.status, 415);
    // JSON from another origin, from a null origin, and a cross-site fetch that left Origin out.
    for headers in [
        vec![("Origin", "http://evil.example")],
        vec![("Origin", "http://127.0.0.1:1")],
        vec![("Origin", "null")],
        vec![("Sec-Fetch-Site", "cross-site")],
        vec![("Sec-Fetch-Site", "same-site")],
    ] {
        let mut all = vec![("Host", host.as_str()), ("Content-Type", "application/json")];
        all.extend(headers.iter().cloned());
        let a = send(addr, "POST", "/api/runs", &all, Some(QUICK)).await;
        assert_eq!(a.status, 403, "{headers:?}: {}", a.text());
        let path = headers[0].0;
        assert_eq!(a.error()["path"], path, "{headers:?}");
    }
    assert_eq!(run_ids(addr).await, Vec::<String>::new(), "no run was created");
    assert_eq!(run_folders(&dir), 0);

    // The page's own requests (its Origin, JSON) and curl's (no Origin) work.
    let a = send(
        addr,
        "POST",
        "/api/runs",
        &[("Host", &host), ("Origin", &own), ("Content-Type", "application/json; charset=utf-8")],
        Some(QUICK),
    )
    .await;
    assert_eq!(a.status, 201, "{}", a.text());
    let by_page = a.json()["id"].as_str().unwrap().to_string();
    let port = addr.port().to_string();
    let localhost = format!("localhost:{port}");
    let a = send(
        addr,
        "POST",
        "/api/runs",
        &[("Host", &localhost), ("Origin", &format!("http://{localhost}")), ("Content-Type", "application/json")],
        Some(QUICK),
    )
    .await;
    assert_eq!(a.status, 201, "the page opened as localhost: {}", a.text());
    let by_curl = curl(addr, "POST", "/api/runs", Some(QUICK)).await;
    assert_eq!(by_curl.status, 201, "{}", by_curl.text());
    let by_curl = by_curl.json()["id"].as_str().unwrap().to_string();
    assert_eq!(run_ids(addr).await.len(), 3);

    // Another page cannot stop, pause or delete them; the page and curl can.
    for (method, suffix) in [("DELETE", ""), ("POST", "/stop"), ("POST", "/pause")] {
        let path = format!("/api/runs/{by_page}{suffix}");
        let a = send(addr, method, &path, &[("Host", &host), ("Origin", "http://evil.example")], None).await;
        assert_eq!(a.status, 403, "{method} {path}: {}", a.text());
        assert_eq!(a.error()["path"], "Origin");
    }
    assert_eq!(run_ids(addr).await.len(), 3, "nothing was deleted");
    let a = send(addr, "DELETE", &format!("/api/runs/{by_page}"), &[("Host", &host), ("Origin", &own)], None).await;
    assert_eq!(a.status, 204, "{}", a.text());
    assert_eq!(curl(addr, "DELETE", &format!("/api/runs/{by_curl}"), None).await.status, 204);
    assert_eq!(run_ids(addr).await.len(), 1);
    // A GET from another origin reads nothing a browser would let that page see (no CORS headers are sent).
    let a = send(addr, "GET", "/api/health", &[("Host", &host), ("Origin", "http://evil.example")], None).await;
    assert_eq!(a.status, 200);
    assert!(!a.headers.contains_key("access-control-allow-origin"), "{:?}", a.headers);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_opens_to_the_own_page_only() {
    let (addr, _dir) = server("socket").await;
    let id = curl(addr, "POST", "/api/runs", Some(QUICK)).await.json()["id"].as_str().unwrap().to_string();
    let url = format!("ws://{addr}/api/runs/{id}/stream");
    let with_origin = |origin: &str| {
        let mut request = url.as_str().into_client_request().unwrap();
        request.headers_mut().insert("Origin", origin.parse().unwrap());
        request
    };
    match tokio_tungstenite::connect_async(with_origin("http://evil.example")).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 403);
            let body: Value = serde_json::from_slice(response.body().as_deref().unwrap()).unwrap();
            assert_eq!(body["errors"][0]["path"], "Origin", "{body}");
        }
        other => panic!("a cross-origin upgrade must be refused with 403, got {:?}", other.map(|_| ())),
    }
    for request in [with_origin(&format!("http://{addr}")), url.as_str().into_client_request().unwrap()] {
        let (mut ws, _) = tokio_tungstenite::connect_async(request).await.expect("the own page's upgrade");
        let first = tokio::time::timeout(Duration::from_secs(60), ws.next()).await.unwrap().unwrap().unwrap();
        let mesh: Value = serde_json::from_str(first.to_text().unwrap()).unwrap();
        assert_eq!((mesh["type"].as_str(), mesh["run"].as_str()), (Some("mesh"), Some(id.as_str())));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rebound_host_name_is_not_served() {
    let (addr, _dir) = server("host").await;
    curl(addr, "POST", "/api/runs", Some(QUICK)).await;
    let other_port = format!("127.0.0.1:{}", addr.port().wrapping_add(1));
    for host in ["evil.example", "evil.example:8080", &format!("evil.example:{}", addr.port()), &other_port, "[::1"] {
        for path in ["/api/runs", "/", "/api/health"] {
            let a = send(addr, "GET", path, &[("Host", host)], None).await;
            assert_eq!(a.status, 421, "{host} {path}: {}", a.text());
            let e = a.error();
            assert_eq!((e["path"].as_str(), e["value"].as_str()), (Some("Host"), Some(host)));
            assert!(!a.text().contains("r-000001"), "the run list leaked to {host}");
        }
    }
    // The rebound page's own origin does not help it: the Host is checked first.
    let evil = format!("evil.example:{}", addr.port());
    let a = send(
        addr,
        "POST",
        "/api/runs",
        &[("Host", &evil), ("Origin", &format!("http://{evil}")), ("Content-Type", "application/json")],
        Some(QUICK),
    )
    .await;
    assert_eq!(a.status, 421);
    // Loopback names on the bound port are served.
    let port = addr.port();
    for host in [format!("127.0.0.1:{port}"), format!("localhost:{port}"), format!("LocalHost:{port}")] {
        assert_eq!(send(addr, "GET", "/api/runs", &[("Host", &host)], None).await.status, 200, "{host}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_is_json_and_unknown_is_404() {
    let (addr, _dir) = server("errors").await;
    for path in ["/nope", "/api/nope", "/api/runs/r-000001/nope", "/api/runs/r-424242/stream"] {
        let a = curl(addr, "GET", path, None).await;
        assert_eq!(a.status, 404, "{path}: {}", a.text());
        a.error();
    }
    // The stream of an unknown id is 404 for a websocket client as for a plain GET.
    let e = tokio_tungstenite::connect_async(format!("ws://{addr}/api/runs/r-424242/stream")).await.unwrap_err();
    assert!(matches!(e, tokio_tungstenite::tungstenite::Error::Http(ref r) if r.status() == 404), "{e}");
    // A wrong method: 405, JSON, naming the method and what the route takes.
    for (method, path, allowed) in
        [("PUT", "/api/runs", "POST"), ("DELETE", "/api/health", "GET"), ("GET", "/api/runs/r-000001/stop", "POST")]
    {
        let a = curl(addr, method, path, None).await;
        assert_eq!(a.status, 405, "{method} {path}: {}", a.text());
        let e = a.error();
        assert_eq!((e["path"].as_str(), e["value"].as_str()), (Some("method"), Some(method)));
        assert!(e["message"].as_str().unwrap().contains("Allow"), "{e}");
        assert!(a.headers["allow"].contains(allowed), "{:?}", a.headers);
    }
    // A plain GET of a run's stream (no upgrade) and a bad query: the rejections of axum's extractors, as JSON.
    let id = curl(addr, "POST", "/api/runs", Some(QUICK)).await.json()["id"].as_str().unwrap().to_string();
    let a = curl(addr, "GET", &format!("/api/runs/{id}/stream"), None).await;
    assert!((400..500).contains(&a.status), "{}", a.text());
    assert_eq!(a.error()["path"], "Upgrade");
    let a = curl(addr, "GET", "/api/reference/no-capsule?ramp=a&ramp=b", None).await;
    assert!((400..500).contains(&a.status), "{}", a.text());
    a.error();
}

/// An edited copy of an asset scene.
fn scene(name: &str, edit: impl Fn(&mut Value)) -> String {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("assets/scenes").join(name)).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    v.to_string()
}

/// Posts `body` and checks the 422 names `path` and its message has each of `words`.
async fn refused(addr: SocketAddr, what: &str, body: &str, path: &str, words: &[&str]) -> Value {
    let a = curl(addr, "POST", "/api/runs", Some(body)).await;
    assert_eq!(a.status, 422, "{what}: {}", a.text());
    a.error();
    let v = a.json();
    let e = v["errors"].as_array().unwrap().iter().find(|e| e["path"] == path).cloned();
    let e = e.unwrap_or_else(|| panic!("{what}: no error at {path:?}: {v}"));
    for w in words {
        assert!(e["message"].as_str().unwrap().contains(w), "{what}: {w:?} not in {e}");
    }
    e
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_whole_scene_keeps_the_servers_limits() {
    let (addr, dir) = server_with("scene", 1).await;
    let c4 = |edit: &dyn Fn(&mut Value)| scene("c4.json", edit);
    // (what, body, path, words of the message: the server's limit, never the scene format's)
    let cases: Vec<(&str, String, &str, Vec<&str>)> = vec![
        (
            "end time beyond the format's limit",
            c4(&|v| v["numerics"]["end_time_s"] = json!(1e5)),
            "numerics.end_time_s",
            vec!["60 s", "this server"],
        ),
        (
            "end time beyond the server's",
            c4(&|v| v["numerics"]["end_time_s"] = json!(61)),
            "numerics.end_time_s",
            vec!["60 s"],
        ),
        (
            "6e10 fixed steps",
            c4(&|v| {
                v["numerics"]["time_step"] = json!({"kind": "fixed", "dt_s": 1e-9});
                v["numerics"]["end_time_s"] = json!(60);
            }),
            "numerics.time_step.dt_s",
            vec!["6e10 steps", "at most 1e6 steps", "6e-5 s"],
        ),
        (
            "an adaptive step allowed down to 1e-7 s over 1 s",
            scene("no-capsule.json", |_| {}),
            "numerics.time_step.min_dt_s",
            vec!["1e7 steps", "at most 1e6 steps"],
        ),
        (
            "a frame every nanosecond",
            c4(&|v| v["output"]["frame_interval_s"] = json!(1e-9)),
            "output.frame_interval_s",
            vec!["1e9 frames", "at most 10000"],
        ),
        (
            "VTK every 10 ms for 60 s",
            c4(&|v| {
                v["output"] = json!({"frame_interval_s": 0.01, "vtk": true});
                v["numerics"]["end_time_s"] = json!(60);
            }),
            "output.frame_interval_s",
            vec!["6000 VTK frames", "at most 2000"],
        ),
        ("a 1 MB name", c4(&|v| v["name"] = json!("x".repeat(1_000_000))), "name", vec!["at most 200 characters"]),
        (
            "a mesh beyond the server's",
            c4(&|v| v["numerics"]["mesh"] = json!({"resolution": "paper-x8"})),
            "numerics.mesh",
            vec!["10816", "this server"],
        ),
        (
            "a mesh beyond the format's",
            c4(&|v| v["numerics"]["mesh"] = json!({"elements_along": 5000, "elements_across": 1000})),
            "numerics.mesh",
            vec!["10816", "this server"],
        ),
        (
            "E = 1e300",
            c4(&|v| v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(1e300)),
            "capsules[0].membrane.modulus_n_per_m",
            vec!["at most 1000 N/m"],
        ),
        (
            "d = 1e-6 mm",
            c4(&|v| v["capsules"][0]["shape"]["diameter_mm"] = json!(1e-6)),
            "capsules[0].shape.diameter_mm",
            vec!["one element height", "0.1024 mm", "inside one element"],
        ),
    ];
    for (what, body, path, words) in &cases {
        let e = refused(addr, what, body, path, words).await;
        assert!(!e["message"].as_str().unwrap().contains("10000]"), "{what}: the format's limit quoted: {e}");
    }
    // The 1 MB name is not echoed back whole.
    let e = refused(addr, "a 1 MB name", &cases[6].1, "name", &[]).await;
    assert!(e["value"].as_str().unwrap().len() < 100, "{e}");
    assert_eq!(run_ids(addr).await, Vec::<String>::new());
    assert_eq!(run_folders(&dir), 0);
    // At the limits a scene is accepted: 60 s of C4 (12,000 steps, 6,000 frames) on paper-x4 with E = 1000 N/m.
    // It waits behind a run that holds the only slot, and is deleted before it starts: accepting it is the point.
    let blocker = curl(addr, "POST", "/api/runs", Some(r#"{"end_time_s": 60}"#)).await.json();
    let blocker = blocker["id"].as_str().unwrap().to_string();
    let edge = c4(&|v| {
        v["numerics"]["end_time_s"] = json!(60);
        v["numerics"]["mesh"] = json!({"resolution": "paper-x4"});
        v["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(1000);
        v["name"] = json!("e".repeat(200));
    });
    let a = curl(addr, "POST", "/api/runs", Some(&edge)).await;
    assert_eq!(a.status, 201, "{}", a.text());
    let edge = a.json();
    assert_eq!(edge["status"], "queued", "{edge}");
    for id in [edge["id"].as_str().unwrap(), &blocker] {
        assert_eq!(curl(addr, "DELETE", &format!("/api/runs/{id}"), None).await.status, 204);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_short_form_keeps_the_same_limits() {
    let (addr, dir) = server("short").await;
    // Steps and frames are C4's (5 ms, 10 ms) in the short form, within the limits at any end time it allows.
    let long_name = json!({ "name": "n".repeat(201) }).to_string();
    let cases: Vec<(&str, &str, &str, Vec<&str>)> = vec![
        ("end time beyond the format's limit", r#"{"end_time_s": 1e5}"#, "end_time_s", vec!["60 s", "this server"]),
        ("end time beyond the server's", r#"{"end_time_s": 61}"#, "end_time_s", vec!["60 s"]),
        ("a mesh beyond the server's", r#"{"resolution": "paper-x8"}"#, "resolution", vec!["10816"]),
        ("a long name", &long_name, "name", vec!["at most 200 characters"]),
        ("E = 1e300", r#"{"modulus_n_per_m": 1e300}"#, "modulus_n_per_m", vec!["at most 1000 N/m"]),
        ("d = 1e-6 mm", r#"{"diameter_mm": 1e-6}"#, "diameter_mm", vec!["one element height", "0.1024 mm"]),
        ("E null", r#"{"modulus_n_per_m": null}"#, "modulus_n_per_m", vec!["must not be null"]),
        ("d null", r#"{"diameter_mm": null, "end_time_s": 0.001}"#, "diameter_mm", vec!["must not be null"]),
    ];
    for (what, body, path, words) in &cases {
        let e = refused(addr, what, body, path, words).await;
        assert!(!e["message"].as_str().unwrap().contains("10000]"), "{what}: the format's limit quoted: {e}");
    }
    // The values the short form reports are the short form's.
    let e = refused(addr, "E", r#"{"modulus_n_per_m": 1e300}"#, "modulus_n_per_m", &[]).await;
    assert_eq!(e["value"].as_str().unwrap().parse::<f64>().unwrap(), 1e300);
    // Every field null: each is named.
    let nulls = r#"{"name": null, "modulus_n_per_m": null, "diameter_mm": null, "ramp": null, "resolution": null,
                    "preset": null, "end_time_s": null, "coupling": null}"#;
    let a = curl(addr, "POST", "/api/runs", Some(nulls)).await;
    assert_eq!(a.status, 422);
    let mut paths: Vec<String> =
        a.json()["errors"].as_array().unwrap().iter().map(|e| e["path"].as_str().unwrap().to_string()).collect();
    paths.sort();
    assert_eq!(
        paths,
        ["coupling", "diameter_mm", "end_time_s", "modulus_n_per_m", "name", "preset", "ramp", "resolution"]
    );
    assert_eq!(run_ids(addr).await, Vec::<String>::new());
    assert_eq!(run_folders(&dir), 0);
    // At the bounds: E = 1000 N/m, d just above one element height (C4 starts on the axis, in the tallest of its
    // 13 rows graded 4:1: 0.1024 mm, about 4/3 of 1 mm / 13).
    let a = curl(
        addr,
        "POST",
        "/api/runs",
        Some(r#"{"modulus_n_per_m": 1000, "diameter_mm": 0.103, "end_time_s": 0.001}"#),
    )
    .await;
    assert_eq!(a.status, 201, "{}", a.text());
}

/// `capflow serve` on a free port with `args`; killed when dropped.
struct Binary {
    child: Child,
    port: u16,
}

impl Binary {
    fn start(name: &str, args: &[&str]) -> Binary {
        let dir = std::env::temp_dir().join(format!("capflow-hostile-bin-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut child = Command::new(env!("CARGO_BIN_EXE_capflow"))
            .args(["serve", "--port", "0", "--no-default-run", "--data-dir"])
            .arg(&dir)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url = line.strip_prefix("capflow serving on http://127.0.0.1:").unwrap_or_else(|| panic!("{line:?}"));
        let port = url.trim().trim_end_matches('/').parse().unwrap();
        Binary { child, port }
    }

    /// A GET with this Host header, over a blocking socket.
    fn get(&self, host: &str) -> Answer {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        write!(s, "GET /api/runs HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n").unwrap();
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).unwrap();
        parse_answer(&raw)
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_binary_checks_the_host_by_its_flags() {
    let plain = Binary::start("plain", &[]);
    assert_eq!(plain.get(&format!("localhost:{}", plain.port)).status, 200);
    let a = plain.get("evil.example");
    assert_eq!((a.status, a.error()["path"].as_str().map(str::to_string)), (421, Some("Host".to_string())));
    drop(plain);
    // --allow-remote with names: those names on any port, and the loopback names; nothing else.
    let listed =
        Binary::start("listed", &["--allow-remote", "--allowed-host", "capflow.lab", "--allowed-host", "Lab2"]);
    for host in ["capflow.lab", "capflow.lab:443", "lab2:8080", &format!("127.0.0.1:{}", listed.port)] {
        assert_eq!(listed.get(host).status, 200, "{host}");
    }
    assert_eq!(listed.get("evil.example").status, 421);
    drop(listed);
    // --allow-remote alone: any host (documented: the network decides who reaches the server).
    let open = Binary::start("open", &["--allow-remote"]);
    assert_eq!(open.get("evil.example").status, 200);
    drop(open);
    // --allowed-host means nothing without --allow-remote, and takes a name, not a URL: both refused at start.
    for args in [vec!["--allowed-host", "capflow.lab"], vec!["--allow-remote", "--allowed-host", "http://capflow.lab/"]]
    {
        let out = Command::new(env!("CARGO_BIN_EXE_capflow"))
            .args(["serve", "--port", "0", "--no-default-run", "--data-dir"])
            .arg(std::env::temp_dir().join(format!("capflow-hostile-bin-refused-{}", std::process::id())))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--allowed-host"), "{args:?}");
    }
}

#[test]
fn half_sent_requests_are_cut_off_after_the_header_timeout() {
    let server = Binary::start("slow", &[]);
    let host = format!("127.0.0.1:{}", server.port);
    // 50 connections that send half a request head and then nothing.
    let mut slow: Vec<std::net::TcpStream> = (0..50)
        .map(|_| {
            let mut s = std::net::TcpStream::connect(("127.0.0.1", server.port)).unwrap();
            write!(s, "GET /api/runs HTTP/1.1\r\nHost: {host}\r\n").unwrap();
            s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
            s
        })
        .collect();
    let started = Instant::now();
    // Meanwhile the server answers others.
    assert_eq!(server.get(&host).status, 200);
    let mut closed_after = Vec::new();
    for s in &mut slow {
        let mut buf = [0u8; 256];
        // The connection ends without an answer (hyper writes none on a header timeout): EOF or a reset.
        match s.read(&mut buf) {
            Ok(0) | Err(_) => {}
            Ok(n) => panic!("a half-sent request got an answer: {:?}", String::from_utf8_lossy(&buf[..n])),
        }
        closed_after.push(started.elapsed());
    }
    let (first, last) = (closed_after[0], *closed_after.last().unwrap());
    // The timeout is 10 s; a second of slack either way for the scheduling of this 2-core machine.
    assert!(first >= guard::HEADER_READ_TIMEOUT - Duration::from_secs(1), "closed after {first:?}");
    assert!(last <= guard::HEADER_READ_TIMEOUT + Duration::from_secs(5), "closed after {last:?}");
}
