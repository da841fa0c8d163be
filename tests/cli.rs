//! The command line as a user meets it: a run writes its folder; every bad input is refused with a message
//! that names the field and the limit, with exit code 2 and no panic; a failed run keeps its log and says why.

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn capflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_capflow")).args(args).output().expect("run capflow")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("capflow-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene() -> Value {
    serde_json::from_str(&std::fs::read_to_string(root().join("assets/scenes/no-capsule.json")).unwrap()).unwrap()
}

fn write(dir: &Path, v: &Value) -> String {
    let p = dir.join("scene.json");
    std::fs::write(&p, v.to_string()).unwrap();
    p.display().to_string()
}

#[test]
fn a_steady_run_writes_its_log_and_summary() {
    let dir = temp_dir("steady");
    let out = dir.join("run");
    let o = capflow(&[
        "run",
        root().join("assets/scenes/straight.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let mut lines = log.lines();
    assert!(lines.next().unwrap().starts_with("time_s,step,dt_s,inflow_velocity_mm_per_s,pressure_drop_pa"));
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let dp: f64 = row[4].parse().unwrap();
    let exact = 12.0 * 1e-3 * 2.0845e-6 * 4.5e-3 / 1e-9;
    assert!((dp - exact).abs() < 1e-8 * exact, "dp {dp} vs {exact}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["counters"]["solves"], 1);
    assert!(out.join("scene.json").exists());
}

/// A change to a valid scene that makes it invalid.
type Edit = Box<dyn Fn(&mut Value)>;

#[test]
fn bad_inputs_are_refused_with_the_field_and_the_limit() {
    let dir = temp_dir("bad");
    let capsule = json!({"shape": {"kind": "circle", "diameter_mm": 0.7}, "centre_mm": [0.45, 0.0],
                         "membrane": {"modulus_n_per_m": 0.01}});
    let cases: Vec<(&str, Edit, &[&str])> = vec![
        (
            "alpha > 1",
            Box::new(|s| s["channel"]["constriction_ratio"] = json!(1.3)),
            &["channel.constriction_ratio", "1.3", "(0, 1]"],
        ),
        ("viscosity 0", Box::new(|s| s["fluid"]["viscosity_pa_s"] = json!(0.0)), &["fluid.viscosity_pa_s", "> 0"]),
        ("density < 0", Box::new(|s| s["fluid"]["density_kg_per_m3"] = json!(-1.0)), &["fluid.density_kg_per_m3"]),
        ("end time 0", Box::new(|s| s["numerics"]["end_time_s"] = json!(0.0)), &["numerics.end_time_s"]),
        ("unknown field", Box::new(|s| s["fluid"]["colour"] = json!("blue")), &["colour", "line"]),
        (
            "missing field",
            Box::new(|s| {
                s["channel"].as_object_mut().unwrap().remove("height_mm");
            }),
            &["channel.height_mm"],
        ),
        ("throat outside", Box::new(|s| s["channel"]["throat"]["centre_mm"] = json!(4.4)), &["channel.throat"]),
        (
            "absurd mesh",
            Box::new(|s| {
                s["numerics"]["mesh"] = json!({"elements_along": 5000, "elements_across": 1000});
            }),
            &["numerics.mesh", "100000"],
        ),
        (
            "mesh too coarse",
            Box::new(|s| {
                s["numerics"]["mesh"] = json!({"elements_along": 8, "elements_across": 4});
            }),
            &["numerics.mesh", "throat"],
        ),
        (
            "E <= 0",
            {
                let c = capsule.clone();
                Box::new(move |s| {
                    let mut c = c.clone();
                    c["membrane"]["modulus_n_per_m"] = json!(-0.1);
                    s["capsules"] = json!([c]);
                })
            },
            &["capsules[0].membrane.modulus_n_per_m"],
        ),
        (
            "capsule too big",
            {
                let c = capsule.clone();
                Box::new(move |s| {
                    let mut c = c.clone();
                    c["shape"]["diameter_mm"] = json!(1.2);
                    s["capsules"] = json!([c]);
                })
            },
            &["capsules[0]", "does not fit"],
        ),
    ];
    for (what, edit, needles) in cases {
        let mut s = scene();
        edit(&mut s);
        let o = capflow(&["run", &write(&dir, &s), "--out", dir.join("never").to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: exit code {:?}, stderr {err}", o.status.code());
        assert!(!err.contains("panicked"), "{what}: {err}");
        for n in needles {
            assert!(err.contains(n), "{what}: the message should name {n:?}: {err}");
        }
        assert!(!dir.join("never").exists(), "{what}: nothing is written for an invalid scene");
    }
    // Malformed JSON names line and column.
    std::fs::write(dir.join("broken.json"), "{\n  \"version\": 1,\n  \"channel\": {,\n}").unwrap();
    let o = capflow(&["check", dir.join("broken.json").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("line 3") && err.contains("column"), "{err}");
    // A missing file is an error in words, not a panic.
    let o = capflow(&["run", "/nonexistent/scene.json"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read the scene"));
}

#[test]
fn a_failed_run_keeps_its_log_and_says_why() {
    let dir = temp_dir("failed");
    let mut s = scene();
    // A fixed step with Newton allowed a single iteration at a tolerance it cannot meet in one: the first
    // steps converge (the flow is tiny), a later one does not, and a fixed step cannot be shortened.
    s["numerics"]["time_step"] = json!({"kind": "fixed", "dt_s": 0.02});
    s["numerics"]["nonlinear"] = json!({"scheme": "newton", "tolerance": 1e-12, "max_iterations": 1});
    let out = dir.join("run");
    let o = capflow(&["run", &write(&dir, &s), "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    let reason = summary["reason"].as_str().unwrap();
    assert!(reason.contains("Newton") && reason.contains("did not converge"), "{reason}");
    assert!(reason.contains("numerics.time_step.dt_s"), "the reason names the field to change: {reason}");
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    assert_eq!(log.lines().count() as u64, summary["steps"].as_u64().unwrap() + 1, "every accepted step is logged");
}

#[test]
fn vtk_output_is_a_series_paraview_can_open() {
    let dir = temp_dir("vtk");
    let mut s = scene();
    s["numerics"]["end_time_s"] = json!(0.003);
    s["output"]["frame_interval_s"] = json!(0.001);
    let out = dir.join("run");
    let o = capflow(&["run", &write(&dir, &s), "--out", out.to_str().unwrap(), "--quiet", "--vtk"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pvd = std::fs::read_to_string(out.join("vtk/series.pvd")).unwrap();
    let frames: Vec<&str> = pvd.lines().filter(|l| l.contains("<DataSet")).collect();
    // One frame per millisecond at least (the first step is shorter than the interval), and the last time.
    assert!(frames.len() >= 3, "{pvd}");
    for f in &frames {
        let file = f.split("file=\"").nth(1).unwrap().split('"').next().unwrap();
        let vtu = std::fs::read_to_string(out.join("vtk").join(file)).unwrap();
        assert!(vtu.contains("NumberOfPoints=\"2835\"") && vtu.contains("NumberOfCells=\"676\""), "{file}");
        assert!(vtu.contains("Name=\"velocity_m_per_s\"") && vtu.contains("Name=\"pressure_pa\""));
    }
}

#[test]
fn check_lists_every_problem_of_a_scene() {
    // An unknown field used to stop the parsing and hide the range checks: all three problems are listed, each
    // with its path, value and limit.
    let dir = temp_dir("check-all");
    let mut s = scene();
    s["fluid"]["colour"] = json!("blue");
    s["channel"]["constriction_ratio"] = json!(1.3);
    s["capsules"] = json!([{"shape": {"kind": "circle", "diameter_mm": 0.3}, "centre_mm": [0.6, 0.0],
                            "membrane": {"modulus_n_per_m": -0.1}}]);
    let o = capflow(&["check", &write(&dir, &s)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("(3 problems)"), "{err}");
    let lines: Vec<&str> = err.lines().skip(1).map(str::trim).collect();
    assert_eq!(lines.len(), 3, "{err}");
    assert!(lines[0].starts_with("line 1, column ") && lines[0].contains("fluid.colour = \"blue\": unknown field"));
    assert_eq!(lines[1], "channel.constriction_ratio = 1.3: must be in (0, 1] (throat gap / inlet height)");
    assert_eq!(lines[2], "capsules[0].membrane.modulus_n_per_m = -0.1: must be > 0 (N/m)");
    assert!(o.stdout.is_empty(), "no plan for an invalid scene");
}
