//! `capflow run --resume DIR`: a run continued from its checkpoint writes the log the uninterrupted run writes,
//! to the last digit, whether it was ended early by its end time or killed; a folder without a checkpoint, a
//! scene that is not the checkpoint's, a checkpoint of another version are refused with the file and the
//! reason; a run at its end has nothing to do.
//!
//! C4 to 0.3 s (60 fixed steps of 5 ms, some 3 s of one core): the capsule has entered the throat, the membrane
//! refined to about 380 points, in the reach of the wall repulsion.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn capflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_capflow")).args(args).output().expect("run capflow")
}

fn c4() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/c4.json").display().to_string()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("capflow-resume-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// Runs `args`, which must succeed; its stderr.
fn succeeds(args: &[&str]) -> String {
    let o = capflow(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {err}");
    err
}

/// The log's rows as text cells, the wall time (which no two runs share) left out.
fn log_cells(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|c| *c == "wall_time_s").unwrap();
    lines.map(|l| l.split(',').enumerate().filter(|(k, _)| *k != wall).map(|(_, c)| c.to_string()).collect()).collect()
}

/// Asserts that the log in `dir` is `expected` row for row, cell for cell (the wall time aside).
fn assert_same_log(dir: &Path, expected: &[Vec<String>]) {
    let rows = log_cells(dir);
    assert_eq!(rows.len(), expected.len(), "{}: rows", dir.display());
    for (k, (a, b)) in rows.iter().zip(expected).enumerate() {
        assert_eq!(a, b, "{}: row {} differs from the uninterrupted run's", dir.display(), k + 1);
    }
}

/// Asserts that two summaries agree on what the run computed: status, steps, time, peak, final and extra
/// pressure, the capsules' figures (not the wall time, nor the work counters, which count a resume's
/// factorisations made again).
fn assert_same_summary(dir: &Path, expected: &Value) {
    let s = read_json(&dir.join("summary.json"));
    for key in [
        "status",
        "steps",
        "time_s",
        "peak_pressure_drop_pa",
        "peak_time_s",
        "final_pressure_drop_pa",
        "extra_pressure_pa",
        "extra_pressure_time_s",
        "reference_pressure_drop_pa",
        "capsules",
    ] {
        assert_eq!(s[key], expected[key], "{}: {key}", dir.display());
    }
}

#[test]
fn a_resumed_run_writes_the_log_of_the_uninterrupted_run_to_the_last_digit() {
    let dir = temp_dir("same-log");
    let (full, half, killed) = (dir.join("full"), dir.join("half"), dir.join("killed"));
    let path = |p: &Path| p.display().to_string();
    succeeds(&["run", &c4(), "--end-time-s", "0.3", "--out", &path(&full), "--quiet"]);
    let expected = log_cells(&full);
    let summary = read_json(&full.join("summary.json"));
    assert_eq!((expected.len(), &summary["status"]), (60, &Value::from("completed")));

    // To half the time, then resumed to the whole of it.
    succeeds(&["run", &c4(), "--end-time-s", "0.15", "--out", &path(&half), "--quiet"]);
    let checkpoint = read_json(&half.join("checkpoint.json"));
    assert_eq!((&checkpoint["steps"], &checkpoint["version"]), (&Value::from(30), &Value::from(1)));
    let err = succeeds(&["run", "--resume", &path(&half), "--end-time-s", "0.3", "--quiet"]);
    assert!(err.contains("from its checkpoint at t = 0.150000 s (step 30) to 0.3 s"), "{err}");
    assert_same_log(&half, &expected);
    assert_same_summary(&half, &summary);
    // The wall time goes on from the first part's.
    let walls: Vec<f64> = std::fs::read_to_string(half.join("log.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(9).unwrap().parse().unwrap())
        .collect();
    assert!(walls.windows(2).all(|w| w[1] >= w[0]), "{walls:?}");
    assert_eq!(read_json(&half.join("scene.json"))["numerics"]["end_time_s"], 0.3, "the scene as run now");
    // At its end, there is nothing to do, and the folder is left as it is.
    let log = std::fs::read(half.join("log.csv")).unwrap();
    let o = capflow(&["run", "--resume", &path(&half)]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("nothing to do") && out.contains("at t = 0.300000 s, the end time 0.3 s"), "{out}");
    assert_eq!(std::fs::read(half.join("log.csv")).unwrap(), log);

    // Killed once its first checkpoint is written (after its first step, so the kill comes long before its end),
    // then resumed: the rows the killed run wrote after the checkpoint are done again.
    let mut child = Command::new(env!("CARGO_BIN_EXE_capflow"))
        .args(["run", &c4(), "--end-time-s", "0.3", "--out", &path(&killed), "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !killed.join("checkpoint.json").exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "no checkpoint was written");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // The killed run's summary says how far it got: where its checkpoint is.
    let (cut, checkpoint) = (read_json(&killed.join("summary.json")), read_json(&killed.join("checkpoint.json")));
    assert_eq!(cut["status"], "running");
    let steps = checkpoint["steps"].as_u64().unwrap();
    assert!((1..60).contains(&steps), "{steps}");
    assert_eq!((&cut["steps"], &cut["time_s"]), (&checkpoint["steps"], &checkpoint["time_s"]));
    assert!(cut["peak_pressure_drop_pa"].as_f64().unwrap() > 0.0 && cut["counters"]["solves"].as_u64() > Some(0));
    // As a kill may leave it: rows after the checkpoint, the last one cut short.
    let rows = log_cells(&killed).len();
    assert!(rows as u64 >= steps);
    let mut log = std::fs::OpenOptions::new().append(true).open(killed.join("log.csv")).unwrap();
    std::io::Write::write_all(
        &mut log,
        format!("{}\n{}", expected[rows].join(","), &expected[rows + 1].join(",")[..30]).as_bytes(),
    )
    .unwrap();
    succeeds(&["run", "--resume", &path(&killed), "--quiet"]);
    assert_same_log(&killed, &expected);
    assert_same_summary(&killed, &summary);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_resumed_among_the_steps_the_courant_cap_halved_writes_the_uninterrupted_log() {
    // C2 springs back past the throat at 0.47-0.49 s in steps of 2.5 ms, its fixed 5 ms halved by the membrane
    // Courant cap. Whether a step there is halved, and whether it may grow back, depends on the last step's size,
    // which the checkpoint keeps: resumed among the halved steps, the run steps as it did uninterrupted.
    let dir = temp_dir("capped");
    let (full, half) = (dir.join("full"), dir.join("half"));
    let path = |p: &Path| p.display().to_string();
    let c2 = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/c2.json").display().to_string();
    succeeds(&["run", &c2, "--end-time-s", "0.5", "--out", &path(&full), "--quiet"]);
    let expected = log_cells(&full);
    let dt = |row: &[String]| row[2].parse::<f64>().unwrap();
    // The end of the second 2.5 ms step in a row: the run is cut there, the next step halved again.
    let k = (1..expected.len())
        .find(|&k| dt(&expected[k]) == 2.5e-3 && dt(&expected[k - 1]) == 2.5e-3)
        .expect("two halved steps in a row");
    assert_eq!(dt(&expected[k + 1]), 2.5e-3, "the step after the cut is halved too");
    let cut = expected[k][0].clone();
    succeeds(&["run", &c2, "--end-time-s", &cut, "--out", &path(&half), "--quiet"]);
    assert_eq!(log_cells(&half), expected[..=k], "cut at {cut} s");
    succeeds(&["run", "--resume", &path(&half), "--end-time-s", "0.5", "--quiet"]);
    assert_same_log(&half, &expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_resume_is_refused_with_the_file_and_the_reason() {
    let dir = temp_dir("refused");
    let run = dir.join("run");
    let path = |p: &Path| p.display().to_string();
    // Two steps.
    succeeds(&["run", &c4(), "--end-time-s", "0.01", "--out", &path(&run), "--quiet"]);
    let refused = |args: &[&str], expected: &[&str]| {
        let o = capflow(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        for e in expected {
            assert!(err.contains(e), "{args:?}: {e:?} not in {err}");
        }
    };
    let copy = |name: &str| {
        let to = dir.join(name);
        std::fs::create_dir_all(&to).unwrap();
        for f in ["scene.json", "checkpoint.json", "log.csv", "summary.json"] {
            std::fs::copy(run.join(f), to.join(f)).unwrap();
        }
        to
    };

    std::fs::create_dir_all(dir.join("empty")).unwrap();
    refused(&["run", "--resume", &path(&dir.join("empty"))], &["has no scene.json"]);
    let none = copy("no-checkpoint");
    std::fs::remove_file(none.join("checkpoint.json")).unwrap();
    refused(&["run", "--resume", &path(&none)], &["there is no checkpoint", "no-checkpoint/checkpoint.json"]);

    let other = copy("other-scene");
    let mut scene = read_json(&other.join("scene.json"));
    scene["capsules"][0]["membrane"]["modulus_n_per_m"] = 0.02.into();
    std::fs::write(other.join("scene.json"), scene.to_string()).unwrap();
    refused(
        &["run", "--resume", &path(&other), "--end-time-s", "0.02"],
        &["other-scene/scene.json does not match", "capsules[0].membrane.modulus_n_per_m: 0.02 against 0.01"],
    );

    let version = copy("version");
    let mut checkpoint = read_json(&version.join("checkpoint.json"));
    checkpoint["version"] = 7.into();
    std::fs::write(version.join("checkpoint.json"), checkpoint.to_string()).unwrap();
    refused(&["run", "--resume", &path(&version), "--end-time-s", "0.02"], &["format version 7", "reads version 1"]);
    std::fs::write(version.join("checkpoint.json"), "{\"steps\": 3").unwrap();
    refused(&["run", "--resume", &path(&version)], &["version/checkpoint.json is not a capflow checkpoint"]);

    refused(&["run", "--resume", &path(&run), "--end-time-s", "0.005"], &["the end time 0.005 s is before"]);
    refused(&["run", &c4(), "--resume", &path(&run)], &["cannot be used with"]);
    // The folder refused is as it was; it resumes.
    succeeds(&["run", "--resume", &path(&run), "--end-time-s", "0.02", "--quiet"]);
    assert_eq!(log_cells(&run).len(), 4);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_resumed_run_continues_its_vtk_series() {
    let dir = temp_dir("vtk");
    let (full, half) = (dir.join("full"), dir.join("half"));
    let path = |p: &Path| p.display().to_string();
    // C4 writes a frame every 0.01 s from its first step on (0.005 s, 0.015 s, ...) and one at its end: a run
    // ended at 0.015 s has the frames of the run to 0.025 s up to there.
    succeeds(&["run", &c4(), "--end-time-s", "0.025", "--vtk", "--out", &path(&full), "--quiet"]);
    succeeds(&["run", &c4(), "--end-time-s", "0.015", "--vtk", "--out", &path(&half), "--quiet"]);
    succeeds(&["run", "--resume", &path(&half), "--end-time-s", "0.025", "--vtk", "--quiet"]);
    let files = |d: &Path| {
        let mut names: Vec<String> = std::fs::read_dir(d.join("vtk"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    let names = files(&full);
    assert_eq!(names.len(), 7, "three frames of the flow and the membrane, and the index: {names:?}");
    assert_eq!(files(&half), names);
    for name in &names {
        let (a, b) = (std::fs::read(full.join("vtk").join(name)).unwrap(), std::fs::read(half.join("vtk").join(name)));
        assert!(a == b.unwrap(), "vtk/{name} differs");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
