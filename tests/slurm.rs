//! Sweeps on a Slurm cluster: a one-node Slurm that the test starts itself (Debian's `slurm-wlm` and `munge`,
//! installed by `tests/install.sh`; daemons run as root, stopped at the end). A three-case sweep handed to it as a
//! job array gives the local pool's `results.csv` to round-off (the daemons on free ports of their own); a case whose task is cancelled shows as failed,
//! and `--resume` resubmits it alone and it completes.
//!
//! Without root, Slurm or munge the test passes with the line `slurm test skipped: ...`; `CAPFLOW_REQUIRE_SLURM=1`
//! (set by `.ci/run`) makes it fail instead.

use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A one-node cluster: its configuration (in `SLURM_CONF` for every client) and its daemons.
struct Cluster {
    conf: PathBuf,
    daemons: Vec<Child>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for d in &mut self.daemons {
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}

fn sh(cmd: &str) -> Output {
    Command::new("sh").args(["-c", cmd]).output().expect("sh")
}

fn missing() -> Option<String> {
    if sh("id -u").stdout != b"0\n" {
        return Some("not root (the daemons need it)".into());
    }
    for tool in ["/usr/sbin/slurmctld", "/usr/sbin/slurmd", "/usr/sbin/munged", "/usr/bin/sbatch"] {
        if !Path::new(tool).exists() {
            return Some(format!("{tool} is missing; run tests/install.sh"));
        }
    }
    None
}

/// Starts munge (when it is not running) and a one-node Slurm whose files live in `dir`.
fn start(dir: &Path) -> Cluster {
    // A munge daemon of its own (its key, socket and files in `dir`), so that nothing is left running and no
    // other user of munge on the machine is touched.
    std::fs::create_dir_all(dir).unwrap();
    let key = dir.join("munge.key");
    let made =
        sh(&format!("dd if=/dev/urandom bs=1 count=1024 of={k} 2>/dev/null && chmod 400 {k}", k = key.display()));
    assert!(made.status.success(), "cannot make the munge key: {}", String::from_utf8_lossy(&made.stderr));
    let socket = dir.join("munge.socket");
    let munged = Command::new("/usr/sbin/munged")
        .args(["--foreground", "--force"])
        .arg(format!("--socket={}", socket.display()))
        .arg(format!("--key-file={}", key.display()))
        .arg(format!("--pid-file={}", dir.join("munged.pid").display()))
        .arg(format!("--log-file={}", dir.join("munged.log").display()))
        .arg(format!("--seed-file={}", dir.join("munged.seed").display()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("munged");
    let start = Instant::now();
    while !socket.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "munged made no socket; see {}",
            dir.join("munged.log").display()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let host = String::from_utf8(sh("hostname -s").stdout).unwrap().trim().to_string();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mem_mb = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| m.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|kb| kb.parse::<u64>().ok()))
        .map_or(4000, |kb| kb / 1024 - 1000);
    for sub in ["state", "slurmd"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let d = dir.display();
    // Ports of their own, so that two test runs on one machine do not meet.
    let free_port = || std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (ctld_port, slurmd_port) = (free_port(), free_port());
    let sock = socket.display();
    let conf = dir.join("slurm.conf");
    std::fs::write(
        &conf,
        format!(
            "ClusterName=capflowtest\nSlurmctldHost={host}\nSlurmctldPort={ctld_port}\nSlurmdPort={slurmd_port}\nSlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nAuthInfo=socket={sock}\n\
             CredType=cred/munge\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\nJobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
             MpiDefault=none\nReturnToService=2\nSlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
             SlurmdSpoolDir={d}/slurmd\nStateSaveLocation={d}/state\nSlurmctldLogFile={d}/slurmctld.log\n\
             SlurmdLogFile={d}/slurmd.log\nNodeName={host} CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN\n\
             PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n"
        ),
    )
    .unwrap();
    std::fs::write(dir.join("cgroup.conf"), "CgroupPlugin=cgroup/v1\nIgnoreSystemd=yes\n").unwrap();
    let daemon = |exe: &str| {
        Command::new(exe)
            .args(["-D", "-f"])
            .arg(&conf)
            .env("SLURM_CONF", &conf)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{exe}: {e}"))
    };
    let mut cluster = Cluster { conf: conf.clone(), daemons: vec![munged, daemon("/usr/sbin/slurmctld")] };
    std::thread::sleep(Duration::from_millis(500));
    cluster.daemons.push(daemon("/usr/sbin/slurmd"));
    let start = Instant::now();
    loop {
        let o = Command::new("sinfo").args(["-h", "-o", "%T"]).env("SLURM_CONF", &conf).output().unwrap();
        if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "the node is not idle after 60 s: {o:?}; logs in {d}");
        std::thread::sleep(Duration::from_millis(300));
    }
    cluster
}

impl Cluster {
    fn capflow(&self, args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_capflow")).args(args).env("SLURM_CONF", &self.conf).output().expect("capflow")
    }

    /// `capflow sweep ... --status` until every case is completed, for at most `timeout`.
    fn wait_completed(&self, sweep: &Path, out: &Path, timeout: Duration) -> String {
        let start = Instant::now();
        loop {
            let o = self.capflow(&["sweep", sweep.to_str().unwrap(), "--out", out.to_str().unwrap(), "--status"]);
            let text = String::from_utf8_lossy(&o.stdout).to_string();
            if o.status.success() {
                return text;
            }
            assert!(!text.contains("| failed |"), "a case failed:\n{text}");
            assert!(start.elapsed() < timeout, "not done after {timeout:?}:\n{text}");
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    fn squeue_empty(&self) -> bool {
        let o = Command::new("squeue").args(["-h"]).env("SLURM_CONF", &self.conf).output().unwrap();
        o.stdout.is_empty()
    }
}

fn write_sweep(dir: &Path, name: &str, cases: serde_json::Value) -> PathBuf {
    let p = dir.join(format!("{name}.json"));
    std::fs::write(&p, json!({"version": 1, "name": name, "cases": cases}).to_string()).unwrap();
    p
}

/// results.csv's header and rows.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines().map(|l| l.split(',').map(String::from).collect::<Vec<_>>());
    (lines.next().unwrap(), lines.collect())
}

#[test]
fn a_sweep_on_slurm_gives_the_local_pools_results_and_resumes_a_cancelled_case() {
    if let Some(why) = missing() {
        assert!(std::env::var_os("CAPFLOW_REQUIRE_SLURM").is_none(), "CAPFLOW_REQUIRE_SLURM is set: {why}");
        eprintln!("slurm test skipped: {why}");
        return;
    }
    let dir = std::env::temp_dir().join(format!("capflow-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cluster = start(&dir.join("cluster"));
    let c4 = root().join("assets/scenes/c4.json");
    let straight = root().join("assets/scenes/straight.json");
    let sweep = write_sweep(
        &dir,
        "three",
        json!([
            {"name": "straight", "scene": straight},
            {"name": "c4-a", "scene": c4, "overrides": {"numerics.end_time_s": 0.03}},
            {"name": "c4-b", "scene": c4, "overrides": {"numerics.end_time_s": 0.02, "capsules.0.membrane.modulus_n_per_m": 0.05}}
        ]),
    );
    // A submission Slurm refuses (no such partition) prints Slurm's own message.
    let o = cluster.capflow(&[
        "sweep",
        sweep.to_str().unwrap(),
        "--out",
        dir.join("refused").to_str().unwrap(),
        "--scheduler",
        "slurm",
        "--submit",
        "--partition",
        "nosuch",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("error: sbatch refused") && stderr.contains("sbatch: error:"), "{stderr}");
    let (local, slurm) = (dir.join("local"), dir.join("slurm"));
    let o = cluster.capflow(&["sweep", sweep.to_str().unwrap(), "--out", local.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let s = sweep.to_str().unwrap();
    let o = cluster.capflow(&["sweep", s, "--out", slurm.to_str().unwrap(), "--scheduler", "slurm", "--submit"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stdout.contains("submitted job "),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let script = std::fs::read_to_string(slurm.join("slurm/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0,1,2") && script.contains("#SBATCH --cpus-per-task=1"), "{script}");
    assert!(script.contains("# case 1 c4-a: 7698 unknowns, expected "), "{script}");
    let status = cluster.wait_completed(&sweep, &slurm, Duration::from_secs(300));
    assert_eq!(status.matches("| completed |").count(), 3, "{status}");
    let o = cluster.capflow(&["sweep", s, "--out", slurm.to_str().unwrap(), "--report-only"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // The same table: every cell equal to round-off, but the wall times and heap peaks (measured, not computed).
    let ((h1, r1), (h2, r2)) = (csv(&local.join("results.csv")), csv(&slurm.join("results.csv")));
    assert_eq!(h1, h2);
    assert_eq!(r1.len(), 3);
    let measured = |c: &str| c.contains("wall") || c.contains("heap") || c.contains("memory");
    for (a, b) in r1.iter().zip(&r2) {
        for ((c, x), y) in h1.iter().zip(a).zip(b) {
            if measured(c) {
                continue;
            }
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(x), Ok(y)) => assert!((x - y).abs() <= 1e-9 * x.abs().max(1e-12), "{c}: local {x}, slurm {y}"),
                _ => assert_eq!(x, y, "{c}"),
            }
        }
    }

    // A case cancelled while it runs shows as failed; --resume resubmits it alone and it completes.
    let two = write_sweep(
        &dir,
        "two",
        json!([
            {"name": "quick", "scene": c4, "overrides": {"numerics.end_time_s": 0.01}},
            {"name": "long", "scene": c4, "overrides": {"numerics.end_time_s": 0.4}}
        ]),
    );
    let (t, out2) = (two.to_str().unwrap(), dir.join("two-out"));
    let o = cluster.capflow(&["sweep", t, "--out", out2.to_str().unwrap(), "--scheduler", "slurm", "--submit"]);
    let job: String = String::from_utf8_lossy(&o.stdout).split("submitted job ").nth(1).unwrap().trim().to_string();
    let start = Instant::now();
    while !std::fs::read_to_string(out2.join("long/log.csv")).is_ok_and(|l| l.lines().count() > 3) {
        assert!(start.elapsed() < Duration::from_secs(120), "the long case did not start");
        std::thread::sleep(Duration::from_millis(200));
    }
    let o = Command::new("scancel").arg(format!("{job}_1")).env("SLURM_CONF", &cluster.conf).output().unwrap();
    assert!(o.status.success(), "scancel: {o:?}");
    let start = Instant::now();
    while !cluster.squeue_empty() {
        assert!(start.elapsed() < Duration::from_secs(60), "the cancelled task is still queued");
        std::thread::sleep(Duration::from_millis(200));
    }
    let o = cluster.capflow(&["sweep", t, "--out", out2.to_str().unwrap(), "--status"]);
    let status = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(o.status.code(), Some(3), "{status}");
    assert!(status.contains("| quick | completed |") && status.contains("| long | failed |"), "{status}");
    let o = cluster.capflow(&["sweep", t, "--out", out2.to_str().unwrap(), "--scheduler", "slurm", "--resume"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("submitted job "), "{o:?}");
    let script = std::fs::read_to_string(out2.join("slurm/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=1\n") && !script.contains("  0) exec"), "{script}");
    let status = cluster.wait_completed(&two, &out2, Duration::from_secs(300));
    assert!(status.contains("| long | completed |"), "{status}");
    let jobs = std::fs::read_to_string(out2.join("slurm/jobs.txt")).unwrap();
    assert_eq!(jobs.lines().count(), 2, "{jobs}");
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
