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
    // A hundred times the paper's flow rate with the semi-implicit scheme forced at 5 ms: its explicit convection
    // is far beyond its limit (dt U^2 / nu = 2600). The first steps hold (the inflow ramps up from rest), a later
    // one blows up, and so do its halves (measured: 9 steps, failed at 0.041 s). (Newton allowed a single
    // iteration once served here; the steady and Newton steps now converge on the Stokes factor first.)
    s["inflow"]["flow_rate_mm2_per_s"] = json!(208.45);
    s["numerics"]["time_step"] = json!({"kind": "fixed", "dt_s": 0.005});
    s["numerics"]["nonlinear"]["scheme"] = json!("semi-implicit");
    let out = dir.join("run");
    let o = capflow(&["run", &write(&dir, &s), "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "failed");
    let reason = summary["reason"].as_str().unwrap();
    assert!(reason.contains("the largest speed") && reason.contains("the semi-implicit scheme"), "{reason}");
    assert!(reason.contains("numerics.time_step.dt_s"), "the reason names the field to change: {reason}");
    assert!(summary["steps"].as_u64().unwrap() > 0, "the steps before the failure are kept: {summary}");
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    assert_eq!(log.lines().count() as u64, summary["steps"].as_u64().unwrap() + 1, "every accepted step is logged");
    // Its checkpoint is the last good step's: the failed one is not in it, nor the halvings of its size.
    let checkpoint: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!((&checkpoint["steps"], &checkpoint["time_s"]), (&summary["steps"], &summary["time_s"]));
    // The size it holds for the next step is the last accepted step's (or that doubled back, after four calm
    // steps, towards 5 ms), never a halving of the failed try's.
    let last_dt: f64 = log.lines().last().unwrap().split(',').nth(2).unwrap().parse().unwrap();
    let next = checkpoint["dt_s"].as_f64().unwrap();
    let doubled = (2.0 * last_dt).min(0.005);
    assert!(
        (next - last_dt).abs() < 1e-6 * last_dt || (next - doubled).abs() < 1e-6 * doubled,
        "{next} after {last_dt}"
    );
    let tried = summary["refused_steps"].as_array().unwrap().last().unwrap()["dt_s"].as_f64().unwrap();
    assert!(next > tried, "{next} against the last refused try's {tried}");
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
    let h = 1e-3;
    for f in &frames {
        let file = f.split("file=\"").nth(1).unwrap().split('"').next().unwrap();
        let vtu = std::fs::read_to_string(out.join("vtk").join(file)).unwrap();
        assert!(vtu.contains("NumberOfPoints=\"2835\"") && vtu.contains("NumberOfCells=\"676\""), "{file}");
        let (points, u, p) = (
            vtu_f64_array(&vtu, "<Points>"),
            vtu_f64_array(&vtu, "Name=\"velocity_m_per_s\""),
            vtu_f64_array(&vtu, "Name=\"pressure_pa\""),
        );
        assert_eq!((points.len(), u.len(), p.len()), (3 * 2835, 3 * 2835, 2835), "{file}");
        assert!(u.iter().chain(&p).all(|v| v.is_finite()), "{file}");
        // The velocity is in-plane (z written as 0) and does not slip on the walls y = +-H/2 (outside the throat;
        // the throat's walls are curved, so only the straight ends are checked by their y).
        for k in 0..2835 {
            assert_eq!(u[3 * k + 2], 0.0, "{file}: node {k}");
            if (points[3 * k + 1].abs() - h / 2.0).abs() < 1e-12 {
                assert_eq!((u[3 * k], u[3 * k + 1]), (0.0, 0.0), "{file}: wall node {k}");
            }
        }
    }

    // The steady straight channel is plane Poiseuille flow, which the Q2/P1 elements hold exactly: the decoded
    // nodal velocity is the parabola u = 1.5 V (1 - (2y/H)^2), V = q/H, and the pressure is linear,
    // p = dp (1 - x/L) with dp = 12 mu q L / H^3 (p = 0 at the do-nothing outlet). What is left is the round-off
    // of the sparse direct solve, measured 8e-15 V and 4e-15 dp; 1e-10 leaves room for another ordering.
    let straight = dir.join("straight");
    let o = capflow(&[
        "run",
        root().join("assets/scenes/straight.json").to_str().unwrap(),
        "--out",
        straight.to_str().unwrap(),
        "--quiet",
        "--vtk",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pvd = std::fs::read_to_string(straight.join("vtk/series.pvd")).unwrap();
    assert!(pvd.contains("<DataSet timestep=\"0.0\" part=\"0\" file=\"frame-00000.vtu\"/>"), "{pvd}");
    let vtu = std::fs::read_to_string(straight.join("vtk/frame-00000.vtu")).unwrap();
    let (points, u, p) = (
        vtu_f64_array(&vtu, "<Points>"),
        vtu_f64_array(&vtu, "Name=\"velocity_m_per_s\""),
        vtu_f64_array(&vtu, "Name=\"pressure_pa\""),
    );
    let (l, mu, q) = (4.5e-3, 1e-3, 2.0845e-6);
    let (v, dp) = (q / h, 12.0 * mu * q * l / (h * h * h));
    let (mut u_err, mut p_err) = (0.0_f64, 0.0_f64);
    for k in 0..p.len() {
        let (x, y) = (points[3 * k], points[3 * k + 1]);
        assert!((-1e-15..=l + 1e-15).contains(&x) && y.abs() <= h / 2.0 + 1e-15, "node {k} at ({x}, {y})");
        let s = 2.0 * y / h;
        u_err = u_err.max((u[3 * k] - 1.5 * v * (1.0 - s * s)).abs()).max(u[3 * k + 1].abs());
        p_err = p_err.max((p[k] - dp * (1.0 - x / l)).abs());
    }
    println!(
        "straight channel from its .vtu: |u - parabola| <= {:.1e} V, |p - linear| <= {:.1e} dp",
        u_err / v,
        p_err / dp
    );
    assert!(u_err < 1e-10 * v, "velocity off the parabola by {u_err} m/s (V = {v} m/s)");
    assert!(p_err < 1e-10 * dp, "pressure off the linear profile by {p_err} Pa (dp = {dp} Pa)");
}

/// The Float64 values of the first inline binary `<DataArray>` of a `.vtu` at or after `marker` (`<Points>`, or
/// `Name="pressure_pa"` inside the array's own tag): base64 of a little-endian UInt64 byte count, then the
/// little-endian values (`format="binary"`, `header_type="UInt64"`), as ParaView reads them.
fn vtu_f64_array(vtu: &str, marker: &str) -> Vec<f64> {
    use base64::Engine;
    assert!(vtu.contains("header_type=\"UInt64\"") && vtu.contains("byte_order=\"LittleEndian\""));
    let at = vtu.find(marker).unwrap_or_else(|| panic!("no {marker} in the file"));
    let tag = vtu[..at].rfind("<DataArray").filter(|&t| !vtu[t..at].contains('>')).unwrap_or(at);
    let rest = &vtu[tag..];
    let open = rest.find("format=\"binary\">").unwrap_or_else(|| panic!("{marker}: not an inline binary array"));
    assert!(rest[..open].contains("type=\"Float64\""), "{marker}: not Float64");
    let body = &rest[open + "format=\"binary\">".len()..];
    let body = &body[..body.find("</DataArray>").unwrap()];
    let bytes = base64::engine::general_purpose::STANDARD.decode(body.trim()).unwrap();
    let count = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    assert_eq!(count, bytes.len() - 8, "{marker}: the header counts the payload's bytes");
    bytes[8..].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()
}

#[test]
fn a_run_whose_stderr_is_not_a_terminal_prints_progress_lines() {
    let dir = temp_dir("progress");
    let mut s = scene();
    s["numerics"]["end_time_s"] = json!(0.003);
    let out = dir.join("run");
    // `output()` pipes stdout and stderr: no terminal, so no bar is drawn and plain lines are printed instead.
    let o = capflow(&["run", &write(&dir, &s), "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("progress: ")).collect();
    assert!(!lines.is_empty(), "no progress line: {err}");
    // The first step is printed at once: its time, step and dp are those of the log's first row, to the digits
    // printed (4 decimals of a second, 5 of a pascal).
    let field = |line: &str, name: &str, end: &str| -> f64 {
        let rest = line.split(name).nth(1).unwrap_or_else(|| panic!("no {name:?} in {line:?}"));
        rest.split(end).next().unwrap().trim().parse().unwrap_or_else(|e| panic!("{name:?} in {line:?}: {e}"))
    };
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let row: Vec<f64> = log.lines().nth(1).unwrap().split(',').take(5).map(|c| c.parse().unwrap()).collect();
    let first = lines[0];
    assert_eq!(field(first, "step ", ","), 1.0, "{first}");
    assert!((field(first, "t = ", " s of") - row[0]).abs() <= 0.5e-4 + 1e-12, "{first} vs log time {}", row[0]);
    assert_eq!(field(first, " s of ", " s ("), 0.003, "{first}: the end time");
    assert!((field(first, "dp = ", " Pa") - row[4]).abs() <= 0.5e-5 + 1e-12, "{first} vs log dp {}", row[4]);
    // Later lines come a few seconds of wall time apart, never every step.
    let walls: Vec<f64> = lines.iter().map(|l| field(l, "wall ", " s")).collect();
    assert!(walls.windows(2).all(|w| w[1] - w[0] >= 2.95), "{walls:?}");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("progress:"), "progress goes to stderr, results to stdout");

    let o = capflow(&["run", &write(&dir, &s), "--out", dir.join("quiet").to_str().unwrap(), "--quiet"]);
    assert!(o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("progress:"), "--quiet prints no progress");
}

#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_output_without_a_panic() {
    use std::os::fd::OwnedFd;
    use std::os::unix::net::UnixStream;
    // The child's stdout is a socket whose other end is already closed, so its first write fails with EPIPE
    // every time, as `capflow check X | head -1` does once head has gone (a pipe could be read in time).
    let closed = || {
        let (ours, theirs) = UnixStream::pair().unwrap();
        drop(ours);
        std::process::Stdio::from(OwnedFd::from(theirs))
    };
    let dir = temp_dir("closed");
    let (straight, run) = (root().join("assets/scenes/straight.json"), dir.join("run"));
    let runs: [&[&str]; 2] = [
        &["check", straight.to_str().unwrap()],
        &["run", straight.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"],
    ];
    for args in runs {
        let o = Command::new(env!("CARGO_BIN_EXE_capflow")).args(args).stdout(closed()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked") && !err.contains("Broken pipe"), "{args:?}: {err}");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
    }
    // The run went on to its end and wrote its folder.
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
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

#[test]
fn check_prints_the_scenes_numbers_and_warns_of_a_scheme_beyond_its_limit() {
    let dir = temp_dir("numbers");
    let c4: Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("assets/scenes/c4.json")).unwrap()).unwrap();
    let check = |v: &Value| {
        let o = capflow(&["check", &write(&dir, v)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    // C4: Re = rho q / mu = 1000 * 2.0845e-6 / 1e-3; the throat's centreline speed 1.5 q / w with w = 0.43 mm;
    // dt U^2 / nu = 0.005 * (7.2715e-3)^2 / 1e-6 = 0.264; mu h / E = 1e-3 * 15.9 um / 0.01, h the height of the
    // throat's row at the wall (C4's 13 rows graded 4:1 across the 0.43 mm gap: 0.43 mm / 27).
    let out = check(&c4);
    for expected in ["Reynolds rho q / mu = 2.08", "U = 7.2715 mm/s", "dt U^2 / nu = 0.264", "mu h / E = 1.6e-6 s"] {
        assert!(out.contains(expected), "no {expected:?} in {out}");
    }
    assert!(!out.contains("warning"), "{out}");
    // The plan's membrane Courant cap: half a column (4.5 mm / 52 = 0.0865 mm) at U is 5.951e-3 s, above C4's
    // step; at ten times the flow rate (below) a tenth of it.
    assert!(out.contains("\"membrane_courant\": 0.5"), "{out}");
    assert!(out.contains("(0.0865 mm) that is 5.951e-3 s, above dt"), "{out}");
    // Ten times the flow rate: Re 20.8, dt U^2 / nu a hundred times C4's, beyond the semi-implicit scheme's
    // limit (it diverges at 0.14 s, docs/capsule.md); the warning names the setting and the step that would do.
    let mut fast = c4.clone();
    fast["inflow"]["flow_rate_mm2_per_s"] = json!(20.845);
    // C4's "auto" scheme: the plan takes the linearly implicit one there, and nothing is beyond its limit.
    let out = check(&fast);
    assert!(out.contains("\"scheme\": \"linearly-implicit\"") && !out.contains("warning"), "{out}");
    assert!(out.contains("that is 5.951e-4 s: steps shorter than dt"), "{out}");
    fast["numerics"]["nonlinear"]["scheme"] = json!("semi-implicit");
    let out = check(&fast);
    assert!(out.contains("Reynolds rho q / mu = 20.8") && out.contains("dt U^2 / nu = 26.4"), "{out}");
    assert!(out.contains("warning: the semi-implicit scheme") && out.contains("numerics.nonlinear.scheme"), "{out}");
    assert!(out.contains("below 3.8e-4 s"), "{out}");
    // The paper's explicit coupling at C4's 5 ms step, 3100 times its limit.
    let mut explicit = c4.clone();
    explicit["numerics"]["coupling"] = json!("explicit");
    let out = check(&explicit);
    assert!(out.contains("warning: the explicit coupling's step limit is about mu h / E = 1.6e-6 s"), "{out}");
    assert!(out.contains("numerics.coupling = \"implicit\""), "{out}");
    // An ellipse of 0.8 x 0.4 mm, E = 0.1 N/m, in still water: Taylor deformation D = 0.2 / 0.6 = 1/3, tension at
    // rest E = 0.1 N/m, R = sqrt(0.4 * 0.2) mm: the inertial-capillary speed sqrt(E / (rho R)) = 0.596 m/s is below
    // E / mu, so it relaxes at about 0.199 m/s with Ohnesorge mu / sqrt(rho E R) = 0.00595; dt U_r^2 / nu = 197
    // at 5 ms. The plan takes Newton's method; the semi-implicit scheme forced is warned of.
    let mut ellipse = c4.clone();
    ellipse["inflow"]["flow_rate_mm2_per_s"] = json!(0.0);
    ellipse["capsules"][0]["membrane"]["modulus_n_per_m"] = json!(0.1);
    ellipse["capsules"][0]["shape"] = json!({"kind": "ellipse", "major_axis_mm": 0.8, "minor_axis_mm": 0.4});
    let out = check(&ellipse);
    assert!(out.contains("\"scheme\": \"newton\"") && !out.contains("warning"), "{out}");
    assert!(out.contains("Ohnesorge 5.9") && out.contains("relaxation speed 19"), "{out}");
    ellipse["numerics"]["nonlinear"]["scheme"] = json!("semi-implicit");
    let out = check(&ellipse);
    assert!(out.contains("warning: a capsule relaxes from its initial shape") && out.contains("\"newton\""), "{out}");
}

#[test]
fn a_preset_by_name_replaces_the_mesh_and_the_step() {
    // `--preset draft` on C4: 26 x 7 elements graded 4:1 towards the walls and 5 ms steps, as the run folder's
    // scene records; four steps to 0.02 s.
    let dir = temp_dir("preset");
    let out = dir.join("run");
    let c4 = root().join("assets/scenes/c4.json");
    let o = capflow(&[
        "run",
        c4.to_str().unwrap(),
        "--preset",
        "draft",
        "--end-time-s",
        "0.02",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("preset draft: 26 x 7 elements, rows 4:1 towards the walls"));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let mesh = &summary["scene"]["numerics"]["mesh"];
    assert_eq!((mesh["elements_along"].as_u64(), mesh["elements_across"].as_u64()), (Some(26), Some(7)));
    assert_eq!(mesh["grading"]["wall_ratio"].as_f64(), Some(4.0));
    assert_eq!(summary["scene"]["numerics"]["time_step"]["dt_s"].as_f64(), Some(0.005));
    assert_eq!(summary["steps"].as_u64(), Some(4));
    // An unknown name is refused with the names there are.
    let o = capflow(&["run", c4.to_str().unwrap(), "--preset", "x4"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown preset \"x4\": one of draft, paper, standard, fine, reference"), "{err}");
}

#[test]
fn the_fluid_benchmark_runs_on_the_paper_mesh_whatever_mesh_the_embedded_scene_has() {
    // `capflow bench fluid` measures the paper's uniform mesh and its refinements; it once failed at once when
    // the embedded no-capsule scene took graded rows ("give either resolution or elements_along"). Its figures
    // are measurements for docs/fluid.md, not asserted; its steady Navier-Stokes dp is the uniform paper mesh's,
    // 0.2365148 Pa (docs/fluid.md's table, the same to 7 digits with Newton's LU and the defect correction).
    let o = capflow(&["bench", "fluid", "--max-refinement", "1", "--max-run-refinement", "1"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    let row = out.lines().find(|l| l.starts_with("| paper x1 (52x13) | 7698 |")).unwrap_or_else(|| panic!("{out}"));
    assert!(row.contains("| 0.2365148 |"), "{row}");
}

#[test]
fn the_capsule_benchmark_runs_c4_on_the_named_meshes_and_accounts_for_its_time() {
    // `capflow bench capsule`: C4 on each case for the given time. Its timings are measurements for the README, not
    // asserted; what is: the case's mesh and step, a completed run whose peak is `capflow run`'s on the same
    // scene (the draft preset's 26 x 7 mesh, 5 ms steps, to 0.05 s: both runs are the same computation), and
    // phase shares that add up to the whole run (the last row takes the rest, so they sum to 100% up to rounding).
    let o = capflow(&["bench", "capsule", "--cases", "draft", "--end-time-s", "0.05"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    let row = out.lines().find(|l| l.starts_with("| draft | 26 x 7 | 5 |")).unwrap_or_else(|| panic!("{out}"));
    let bench_peak: f64 = row.trim_end_matches('|').rsplit('|').next().unwrap().trim().parse().unwrap();
    let run = temp_dir("bench-capsule").join("run");
    let o = capflow(&[
        "run",
        root().join("assets/scenes/c4.json").to_str().unwrap(),
        "--preset",
        "draft",
        "--end-time-s",
        "0.05",
        "--out",
        run.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let run_peak = summary["peak_pressure_drop_pa"].as_f64().unwrap();
    assert!((bench_peak - run_peak).abs() <= 1e-4 * run_peak, "bench {bench_peak} Pa, run {run_peak} Pa");
    let shares: f64 = out
        .lines()
        .skip_while(|l| !l.starts_with("| phase |"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cell = l.split('|').nth(2).unwrap();
            cell[cell.find('(').unwrap() + 1..cell.find('%').unwrap()].parse::<f64>().unwrap()
        })
        .sum();
    // Twelve rows each rounded to a whole percent.
    assert!((shares - 100.0).abs() <= 6.0, "{shares}% in\n{out}");
}
