//! The real `capflow serve` binary on a free loopback port, for the tests that restart, signal or kill it:
//! blocking HTTP through ureq (errors are answers, not failures), the process ended by SIGKILL, SIGTERM or
//! SIGINT. Included by `#[path]` from the server package's tests, which have the binary and ureq.
#![allow(dead_code)]

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running server.
pub struct Server {
    child: Child,
    /// `http://127.0.0.1:PORT/`.
    pub url: String,
    /// The client, which returns 4xx and 5xx answers instead of failing on them.
    pub agent: ureq::Agent,
}

impl Server {
    /// Starts `capflow serve` on `dir` without the default run, at most two runs at once.
    pub fn start(dir: &Path, log_name: &str) -> Server {
        Server::start_with(dir, log_name, &["--no-default-run", "--max-runs", "2"])
    }

    /// Starts `capflow serve --port 0 --data-dir DIR` with `args` besides; its log goes to `DIR.<log_name>`.
    pub fn start_with(dir: &Path, log_name: &str, args: &[&str]) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_capflow"));
        command.args(["serve", "--port", "0", "--data-dir"]).arg(dir).args(args);
        Server::spawn(command, dir, log_name)
    }

    /// Starts the server as `command` says and reads the URL it prints.
    pub fn spawn(mut command: Command, dir: &Path, log_name: &str) -> Server {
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

    /// `host:port`, for a websocket URL.
    pub fn authority(&self) -> &str {
        self.url.trim_start_matches("http://").trim_end_matches('/')
    }

    /// GET, the body as text.
    pub fn get(&self, path: &str) -> (u16, String) {
        let mut r = self.agent.get(format!("{}{path}", self.url)).call().unwrap();
        (r.status().as_u16(), r.body_mut().read_to_string().unwrap())
    }

    /// GET, the body as bytes.
    pub fn get_bytes(&self, path: &str) -> (u16, Vec<u8>) {
        let mut r = self.agent.get(format!("{}{path}", self.url)).call().unwrap();
        (r.status().as_u16(), r.body_mut().with_config().limit(1 << 30).read_to_vec().unwrap())
    }

    /// GET that must answer 200 with JSON.
    pub fn json(&self, path: &str) -> Value {
        let (status, body) = self.get(path);
        assert_eq!(status, 200, "{path}: {body}");
        serde_json::from_str(&body).unwrap()
    }

    /// POST a JSON body; the answer's status and JSON (`null` when it is not JSON).
    pub fn post(&self, path: &str, body: &str) -> (u16, Value) {
        let request = self.agent.post(format!("{}{path}", self.url)).header("content-type", "application/json");
        let mut r = request.send(body).unwrap();
        let text = r.body_mut().read_to_string().unwrap();
        (r.status().as_u16(), serde_json::from_str(&text).unwrap_or(Value::Null))
    }

    /// DELETE; the answer's status and body.
    pub fn delete(&self, path: &str) -> (u16, String) {
        let mut r = self.agent.delete(format!("{}{path}", self.url)).call().unwrap();
        (r.status().as_u16(), r.body_mut().read_to_string().unwrap())
    }

    /// Creates a run; its id.
    pub fn create(&self, body: &str) -> String {
        let (status, v) = self.post("api/runs", body);
        assert_eq!(status, 201, "{v}");
        v["id"].as_str().unwrap().to_string()
    }

    /// Polls the run until `done` holds (2 minutes at most).
    pub fn wait_for(&self, id: &str, done: impl Fn(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let v = self.json(&format!("api/runs/{id}"));
            if done(&v) {
                return v;
            }
            assert!(start.elapsed() < Duration::from_secs(120), "timed out: {v}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILL: nothing is written after it.
    pub fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// SIGTERM: the server stops its runs and exits; how long that took.
    pub fn terminate(self) -> Duration {
        self.signal("-TERM")
    }

    /// SIGINT (Ctrl-C): as SIGTERM.
    pub fn interrupt(self) -> Duration {
        self.signal("-INT")
    }

    /// Sends the signal and waits for the exit (30 s at most, which must be exit code 0); how long it took.
    fn signal(mut self, signal: &str) -> Duration {
        let pid = self.child.id().to_string();
        let start = Instant::now();
        assert!(Command::new("kill").args([signal, &pid]).status().unwrap().success());
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "the server exited with {status} after {signal}");
                return start.elapsed();
            }
            assert!(start.elapsed() < Duration::from_secs(30), "the server did not exit after {signal}");
            std::thread::sleep(Duration::from_millis(10));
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

/// `(id, status)` of each run of a `GET /api/runs` answer, newest first.
pub fn ids(list: &Value) -> Vec<(String, String)> {
    list["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["id"].as_str().unwrap().to_string(), r["status"].as_str().unwrap().to_string()))
        .collect()
}

/// The entries of a folder, sorted.
pub fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}
