//! `capflow sweep` as a user meets it: a small sweep (the straight channel without and with a capsule, 0.05 s)
//! runs on two threads and leaves a results table with a row per case and finite numbers, the no-capsule case
//! with zero extra pressure, and figures that name the cases; `--report-only` rebuilds the same table from the
//! folders; a bad sweep file is refused with the field at fault.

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
    let d = std::env::temp_dir().join(format!("capflow-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Two cases on the straight channel (Stokes, no ramp): without a capsule (one steady solve) and with a capsule
/// added by an override, on a fixed 5 ms step.
fn small_sweep(dir: &Path) -> PathBuf {
    let scene = root().join("assets/scenes/straight.json");
    let sweep = json!({
        "version": 1,
        "name": "small",
        "cases": [
            {"name": "straight", "scene": scene},
            {"name": "straight-capsule", "scene": scene, "overrides": {
                "capsules": [{"shape": {"kind": "circle", "diameter_mm": 0.6}, "centre_mm": [1.0, 0.0],
                              "membrane": {"modulus_n_per_m": 0.01}}],
                "numerics.time_step": {"kind": "fixed", "dt_s": 0.005}
            }}
        ]
    });
    let p = dir.join("small.json");
    std::fs::write(&p, sweep.to_string()).unwrap();
    p
}

/// results.csv as a list of maps column -> cell.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    (header, rows)
}

fn cell<'a>(header: &[String], row: &'a [String], column: &str) -> &'a str {
    let i = header.iter().position(|h| h == column).unwrap_or_else(|| panic!("no column {column}: {header:?}"));
    &row[i]
}

fn number(header: &[String], row: &[String], column: &str) -> f64 {
    let v: f64 = cell(header, row, column).parse().unwrap_or_else(|e| panic!("{column} of {row:?}: {e}"));
    assert!(v.is_finite(), "{column} of {row:?} is {v}");
    v
}

#[test]
fn a_small_sweep_writes_its_table_and_figures() {
    let dir = temp_dir("small");
    let sweep = small_sweep(&dir);
    let out = dir.join("out");
    let args =
        ["sweep", sweep.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "2", "--end-time-s", "0.05"];
    let o = capflow(&args);
    assert!(o.status.success(), "exit {:?}\n{}", o.status.code(), String::from_utf8_lossy(&o.stderr));

    // The report shows each case's filmstrip, drawn from the frames the case kept; without a graphics adapter it
    // says why there are none (and CI, with CAPFLOW_REQUIRE_GPU, must draw them).
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("## Filmstrips"), "{md}");
    if md.contains("Not drawn: no graphics adapter") {
        assert!(std::env::var_os("CAPFLOW_REQUIRE_GPU").is_none(), "CAPFLOW_REQUIRE_GPU is set: {md}");
        eprintln!("filmstrips skipped: no graphics adapter; run tests/install.sh");
    } else {
        for case in ["straight", "straight-capsule"] {
            assert!(md.contains(&format!("![{case}](filmstrips/{case}.png)")), "{md}");
            assert!(out.join(case).join("frames.bin").exists(), "{case} kept no frames");
            let png = std::fs::read(out.join("filmstrips").join(format!("{case}.png"))).unwrap();
            // The PNG's IHDR: width then height, big-endian, after the 8-byte signature and the chunk's 8 bytes.
            let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
            assert_eq!((&png[1..4], width), (&b"PNG"[..], 960), "{case}");
        }
    }

    let (header, rows) = read_csv(&out.join("results.csv"));
    for column in [
        "case",
        "status",
        "peak_dp_pa",
        "peak_time_s",
        "extra_dp_vs_no_capsule_run_pa",
        "extra_dp_vs_no_capsule_run_time_s",
        "extra_dp_vs_steady_pa",
        "final_area_change_pct",
        "max_abs_area_change_pct",
        "final_dp_vs_no_capsule_pct",
        "steps",
        "rejected_steps",
        "mean_step_wall_ms",
        "numeric_factorisations",
        "wall_time_s",
    ] {
        assert!(header.iter().any(|h| h == column), "no column {column} in {header:?}");
    }
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let (plain, capsule) = (&rows[0], &rows[1]);
    assert_eq!(cell(&header, plain, "case"), "straight");
    assert_eq!(cell(&header, capsule, "case"), "straight-capsule");
    for row in &rows {
        assert_eq!(cell(&header, row, "status"), "completed");
        assert_eq!(cell(&header, row, "baseline"), "straight");
        for column in ["peak_dp_pa", "peak_time_s", "extra_dp_vs_no_capsule_run_pa", "final_dp_vs_no_capsule_pct"] {
            number(&header, row, column);
        }
        assert!(number(&header, row, "steps") >= 1.0);
        assert!(number(&header, row, "numeric_factorisations") >= 1.0);
        assert!(number(&header, row, "wall_time_s") > 0.0);
        assert!(number(&header, row, "mean_step_wall_ms") > 0.0);
    }
    for row in &rows {
        // The mean step is the wall time over the steps, to the digits written.
        let (wall, steps) = (number(&header, row, "wall_time_s"), number(&header, row, "steps"));
        let mean = number(&header, row, "mean_step_wall_ms");
        assert!((mean - 1e3 * wall / steps).abs() < 1e-9 * mean, "{row:?}");
    }
    // The straight channel is exact Poiseuille flow, dp = 12 mu q L / H^3 (results.csv keeps 6 decimals of a
    // pascal here), found by one steady solve at t = 0: one step, one factorisation; it is its own baseline.
    let poiseuille = 12.0 * 1e-3 * 2.0845e-6 * 4.5e-3 / 1e-9;
    assert!((number(&header, plain, "peak_dp_pa") - poiseuille).abs() < 1e-8 * poiseuille);
    assert_eq!(number(&header, plain, "peak_time_s"), 0.0);
    assert_eq!((number(&header, plain, "steps"), number(&header, plain, "numeric_factorisations")), (1.0, 1.0));
    assert_eq!(number(&header, plain, "extra_dp_vs_no_capsule_run_pa"), 0.0);
    assert_eq!(number(&header, plain, "final_dp_vs_no_capsule_pct"), 0.0);
    for column in ["final_area_change_pct", "max_abs_area_change_pct", "extra_dp_vs_steady_pa"] {
        assert_eq!(cell(&header, plain, column), "", "no capsule, no {column}");
    }
    // The capsule: 10 steps of 5 ms, each with its own factorisation (the membrane moves, so the coupled matrix
    // changes every step: the whole matrix at the first step, the membranes' window at the others), and one
    // elimination of the fluid's slabs for the recurring step (crate::linalg::slabs).
    assert_eq!(number(&header, capsule, "steps"), 10.0);
    // The straight channel's capsule needs no step refused (its summary's counter).
    assert_eq!(number(&header, capsule, "rejected_steps"), 0.0);
    assert_eq!(number(&header, capsule, "numeric_factorisations"), 11.0);
    assert_eq!(number(&header, capsule, "end_time_s"), 0.05);
    // Its baseline is the steady Poiseuille run, constant in time, so the extra dp against that run is the peak
    // minus the Poiseuille dp, and the same as the extra dp against one steady solve (the solver's number).
    let (peak, extra) =
        (number(&header, capsule, "peak_dp_pa"), number(&header, capsule, "extra_dp_vs_no_capsule_run_pa"));
    assert!((extra - (peak - poiseuille)).abs() < 1e-8, "extra {extra} Pa, peak {peak} Pa");
    assert!((number(&header, capsule, "extra_dp_vs_steady_pa") - extra).abs() < 1e-8);
    assert_eq!(number(&header, capsule, "extra_dp_vs_no_capsule_run_time_s"), number(&header, capsule, "peak_time_s"));
    // Measured (this test's command): the peak, 2.1789 Pa, is at the first step (t = 5 ms), while the flow and the
    // membrane settle; at 0.05 s the capsule (0.6 mm in the 1 mm channel) adds 5.135% to the Poiseuille dp. The
    // run is deterministic; 2% leaves room for changes of detail in the coupling, not for a different result.
    assert_eq!(number(&header, capsule, "peak_time_s"), 0.005);
    assert!((peak / 2.1789 - 1.0).abs() < 0.02, "peak dp {peak} Pa, measured 2.1789 Pa");
    let final_extra = number(&header, capsule, "final_dp_vs_no_capsule_pct");
    assert!((final_extra / 5.135 - 1.0).abs() < 0.02, "final dp {final_extra}% above Poiseuille, measured 5.135%");
    // The area: the capsule pressure holds the end-of-step area exactly, and no points are inserted in 10 steps,
    // so what is left is round-off, measured 1.3e-13%; the exact constraint made up 8.5e-7% over the run.
    let (final_area, max_area) =
        (number(&header, capsule, "final_area_change_pct"), number(&header, capsule, "max_abs_area_change_pct"));
    assert!(max_area < 1e-10 && final_area.abs() <= max_area, "area change {final_area}%, largest {max_area}%");
    assert!(number(&header, capsule, "restored_area_pct") < 1e-5);

    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| straight-capsule | completed |"), "{md}");
    assert!(md.contains("Total sweep wall time"), "{md}");
    // plotters writes each text on a line of its own between <text ...> and </text>.
    let texts = |svg: &str| -> Vec<String> {
        let text = std::fs::read_to_string(out.join(svg)).unwrap_or_else(|e| panic!("{svg}: {e}"));
        assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{svg}");
        text.lines().map(|l| l.trim().to_string()).collect()
    };
    let has = |lines: &[String], s: &str| lines.iter().any(|l| l == s);
    let dp = texts("dp.svg");
    for label in ["straight", "straight-capsule", "pressure drop dp (Pa)", "time t (s)"] {
        assert!(has(&dp, label), "dp.svg has no {label:?}");
    }
    let area = texts("area.svg");
    assert!(has(&area, "straight-capsule") && has(&area, "area change of capsule 1 (%)"));
    assert!(!has(&area, "straight"), "the no-capsule case has no area curve");

    // The report again from the folders, without running: the same table.
    std::fs::remove_file(out.join("results.csv")).unwrap();
    let o = capflow(&["sweep", sweep.to_str().unwrap(), "--out", out.to_str().unwrap(), "--report-only"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header2, rows2) = read_csv(&out.join("results.csv"));
    assert_eq!((header2, rows2), (header, rows));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_sweep_file_names_the_field() {
    let dir = temp_dir("bad");
    let scene = root().join("assets/scenes/straight.json");
    let cases: Vec<(Value, &[&str])> = vec![
        (json!({"version": 1, "cases": [{"name": "a", "scene": scene, "colour": 1}]}), &["cases[0]", "colour"]),
        (json!({"version": 2, "cases": [{"name": "a", "scene": scene}]}), &["version", "must be 1"]),
        (json!({"version": 1, "cases": [{"name": "a/b", "scene": scene}]}), &["cases[0].name"]),
        (json!({"version": 1, "cases": [{"name": "a", "scene": "nowhere.json"}]}), &["cases[0].scene", "nowhere"]),
        (
            json!({"version": 1, "cases": [{"name": "a", "scene": scene, "overrides": {"inflow.ramp.kindd": "tanh"}}]}),
            &["cases[0].scene", "inflow.ramp", "kindd"],
        ),
        (
            json!({"version": 1, "cases": [{"name": "a", "scene": scene,
                   "overrides": {"channel.constriction_ratio": 1.5}}]}),
            &["cases[0].scene", "channel.constriction_ratio", "1.5"],
        ),
        (
            json!({"version": 1, "cases": [{"name": "a", "scene": scene, "baseline": "b"}]}),
            &["cases[0].baseline", "\"b\""],
        ),
        (
            json!({"version": 1, "cases": [{"name": "a", "scene": scene}],
                   "figures": [{"file": "x.svg", "quantity": "pressure-drop", "cases": ["z"]}]}),
            &["figures[0].cases[0]", "\"z\""],
        ),
    ];
    for (k, (sweep, expected)) in cases.iter().enumerate() {
        let p = dir.join(format!("bad-{k}.json"));
        std::fs::write(&p, sweep.to_string()).unwrap();
        let o = capflow(&["sweep", p.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k}: {err}");
        for e in *expected {
            assert!(err.contains(e), "case {k}: {e:?} not in {err}");
        }
    }
    assert!(!dir.join("out").exists(), "nothing is run or written for an invalid sweep");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_cost_figure_puts_each_run_at_its_wall_time_and_error() {
    // Three runs of one scene at 10, 5 and 2.5 ms form one series whose reference is the last (finest): the
    // figure names the reference with its peak, as results.csv has it, and marks the two coarser runs.
    let dir = temp_dir("cost");
    let scene = root().join("assets/scenes/straight.json");
    let capsule = json!([{"shape": {"kind": "circle", "diameter_mm": 0.6}, "centre_mm": [1.0, 0.0],
                          "membrane": {"modulus_n_per_m": 0.01}}]);
    let case = |name: &str, dt: f64| {
        json!({"name": name, "scene": scene, "overrides": {
            "capsules": capsule, "numerics.time_step": {"kind": "fixed", "dt_s": dt}, "inflow.ramp.kind": "parabolic"}})
    };
    let sweep = json!({
        "version": 1,
        "cases": [case("dt10", 0.01), case("dt5", 0.005), case("dt2.5", 0.0025)],
        "figures": [{"file": "cost.svg", "quantity": "peak-error-vs-wall-time", "cases": ["dt10", "dt5", "dt2.5"]}]
    });
    let p = dir.join("cost.json");
    std::fs::write(&p, sweep.to_string()).unwrap();
    let out = dir.join("out");
    let o = capflow(&["sweep", p.to_str().unwrap(), "--out", out.to_str().unwrap(), "--end-time-s", "0.1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&out.join("results.csv"));
    let peaks: Vec<f64> = rows.iter().map(|r| number(&header, r, "peak_dp_pa")).collect();
    let svg = std::fs::read_to_string(out.join("cost.svg")).unwrap();
    let lines: Vec<&str> = svg.lines().map(str::trim).collect();
    assert!(lines.contains(&"against dt2.5"), "no reference in the legend");
    assert!(lines.contains(&format!("its peak {:.4} Pa", peaks[2]).as_str()), "peak {} not in the legend", peaks[2]);
    for name in ["dt10", "dt5"] {
        assert!(lines.contains(&name), "{name} is not marked");
    }
    assert!(!lines.contains(&"dt2.5"), "the reference has no error to mark");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `capflow study WHAT --quick --jobs 2 --out OUT` from the repository root, where the studies find
/// `assets/`, and asserts that it succeeded.
fn quick_study(what: &str, out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_capflow"))
        .current_dir(root())
        .args(["study", what, "--quick", "--jobs", "2", "--out", out.to_str().unwrap()])
        .output()
        .expect("run capflow");
    assert!(o.status.success(), "exit {:?}\n{}", o.status.code(), String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_quick_stability_study_lists_every_hard_case_and_why_the_failed_ones_stopped() {
    // `capflow study stability --quick`: the hard cases of assets/sweeps/stability.json to 0.5 s, past C4's
    // peak at the throat. Each completes or fails with a reason that names what to change; none leaves a
    // non-finite number in the table.
    let dir = temp_dir("study");
    let out = dir.join("out");
    quick_study("stability", &out);
    let (header, rows) = read_csv(&out.join("results.csv"));
    let sweep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("assets/sweeps/stability.json")).unwrap()).unwrap();
    let names: Vec<&str> = sweep["cases"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(rows.iter().map(|r| cell(&header, r, "case")).collect::<Vec<_>>(), names);
    let report = std::fs::read_to_string(out.join("results.md")).unwrap();
    let status = |case: &str| cell(&header, rows.iter().find(|r| cell(&header, r, "case") == case).unwrap(), "status");
    for row in &rows {
        let (case, status) = (cell(&header, row, "case"), cell(&header, row, "status"));
        assert!(status == "completed" || status == "failed", "{case}: {status}");
        for column in ["peak_dp_pa", "max_abs_area_change_pct", "steps", "rejected_steps", "wall_time_s"] {
            let v = number(&header, row, column);
            assert!(v.is_finite(), "{case}: {column} = {v}");
        }
        if status == "completed" {
            assert_eq!(number(&header, row, "end_time_s"), 0.5, "{case}");
        } else {
            // The reasons are listed under the table, each naming a setting of the scene to change.
            let line = report.lines().find(|l| l.starts_with(&format!("- {case} (failed)"))).expect("a reason");
            assert!(line.contains("numerics."), "{line}");
        }
    }
    // What must hold: the Table 1 case and the stiffer E = 0.1, 1 and 10 N/m ones complete with their area held
    // (the two stiffest squeezed through the throat's narrowest part by 0.5 s, with the grad-div term the plan
    // puts in the elements they cross), and so do both ellipses relaxing in still water; the paper's explicit
    // coupling at 5 ms fails naming its limit; ten times the flow rate completes with the scheme the plan
    // chooses, and with the semi-implicit one forced fails naming the scheme to use.
    for case in ["C4", "E0.1", "E1", "E10", "Re20", "ellipse-in-water", "relaxed-ellipse"] {
        assert_eq!(status(case), "completed", "{case}");
    }
    for case in ["E1", "E10"] {
        let row = rows.iter().find(|r| cell(&header, r, "case") == case).unwrap();
        assert!(number(&header, row, "max_abs_area_change_pct") < 1e-2, "{case}");
    }
    let c4 = rows.iter().find(|r| cell(&header, r, "case") == "C4").unwrap();
    // Each step ends at the initial area exactly; what is left is the refinement's, which inserts points on the
    // cubic through their neighbours (measured 1.03e-3% to 0.5 s).
    assert!(number(&header, c4, "max_abs_area_change_pct") < 2e-3);
    // The study's C4 is the Table 1 case itself: its peak is the one docs/capsule.md lists (18.75 Pa).
    assert!((number(&header, c4, "peak_dp_pa") - 18.75).abs() < 0.01, "C4's peak as in the Table 1 sweep");
    assert_eq!(status("explicit-coupling"), "failed");
    assert!(report.lines().any(|l| l.starts_with("- explicit-coupling (failed)") && l.contains("mu h / E")));
    assert_eq!(status("Re20-semi-implicit"), "failed");
    assert!(report
        .lines()
        .any(|l| l.starts_with("- Re20-semi-implicit (failed)") && l.contains("\"linearly-implicit\"")));
}

#[test]
fn the_quick_accuracy_study_shows_the_error_falling_along_each_ladder() {
    // `capflow study accuracy --quick`: C4 to 0.45 s, past its peak, with the step (5 / 2.5 / 1.25 ms), the
    // membrane's point spacing (0.5 / 0.25 / 0.125 of an element) and the mesh (24 x 6 / 48 x 12 / 96 x 24,
    // uniform and graded towards the walls) each halved, and the presets but `reference`. Measured 151 s on one
    // core (`capflow study accuracy --quick --jobs 1`).
    let dir = temp_dir("accuracy");
    let out = dir.join("out");
    quick_study("accuracy", &out);
    let (header, rows) = read_csv(&out.join("accuracy.csv"));
    assert_eq!(rows.len(), 16, "four ladders of three levels and four presets");
    let report = std::fs::read_to_string(out.join("accuracy.md")).unwrap();
    let errors = |ladder: &str| -> Vec<f64> {
        let these: Vec<&Vec<String>> = rows.iter().filter(|r| cell(&header, r, "ladder") == ladder).collect();
        assert_eq!(these.len(), 3, "{ladder}");
        these
            .iter()
            .map(|r| {
                assert_eq!(cell(&header, r, "status"), "completed", "{ladder}");
                for column in ["peak_dp_pa", "peak_time_s", "final_centroid_x_mm", "dp_at_0.3_s_pa", "wall_time_s"] {
                    assert!(number(&header, r, column).is_finite(), "{ladder}: {column}");
                }
                number(&header, r, "peak_error_pct")
            })
            .collect()
    };
    // The step and the uniform mesh: each halving brings the peak closer to the ladder's estimate (measured: step
    // 2.58 / 0.52 / 0.10%, uniform mesh 112 / 11 / 1.1%).
    for ladder in ["step", "mesh"] {
        let e = errors(ladder);
        assert!(e[0] > e[1] && e[1] >= e[2], "{ladder}: errors {e:?}");
    }
    // The membrane's point spacing from half to an eighth of an element moves the peak by less than 1% (measured
    // 18.63 / 18.81 / 18.75 Pa: 0.96%); its differences do not shrink, so the ladder has no estimate.
    let peaks = |ladder: &str| -> Vec<f64> {
        rows.iter().filter(|r| cell(&header, r, "ladder") == ladder).map(|r| number(&header, r, "peak_dp_pa")).collect()
    };
    let points = peaks("points");
    let (lo, hi) = points.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    assert!(hi / lo - 1.0 < 0.01, "point spacing: peaks {points:?}");
    // Rows graded 4:1 towards the walls, where the capsule's films are: against C4's converged peak as the full
    // study measured it (assets/presets.json, 18.16 Pa, extrapolated along graded meshes refined with the step),
    // the graded ladder's error falls at every level (measured 16 / 5.2 / 0.03%) and each graded mesh is closer
    // than the uniform one of the same element count (uniform 124 / 17 / 7.0%): the grading's whole point. (The
    // quick uniform ladder's own estimate, 19.22 Pa, is from meshes still coarse for the films.)
    let converged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("assets/presets.json")).unwrap()).unwrap();
    let converged = converged["converged_peak_dp_pa"].as_f64().unwrap();
    let off = |p: &f64| (p / converged - 1.0).abs();
    let (uniform, graded): (Vec<f64>, Vec<f64>) =
        (peaks("mesh").iter().map(off).collect(), peaks("graded").iter().map(off).collect());
    assert!(graded[0] > graded[1] && graded[1] > graded[2], "graded against {converged} Pa: {graded:?}");
    for k in 0..3 {
        assert!(graded[k] < 0.6 * uniform[k], "level {k}: graded {} against uniform {}", graded[k], uniform[k]);
    }
    // The step and the uniform mesh have an estimate with an observed order of at least 1 (measured 2.32 and
    // 3.35); the points and the graded meshes none of their own.
    let orders: Vec<f64> = report
        .lines()
        .filter_map(|l| l.split("observed order ").nth(1))
        .filter_map(|rest| rest.split(')').next().unwrap().parse().ok())
        .collect();
    assert_eq!(orders.len(), 2, "{report}");
    assert!(orders.iter().all(|p| *p >= 1.0), "orders {orders:?}");
    // The step ladder's estimate (from 5 / 2.5 / 1.25 ms, measured 18.282 Pa) agrees with a run at 0.625 ms,
    // 18.312 Pa (`capflow run` of c4.json with numerics.time_step.dt_s = 0.000625, to 0.45 s).
    let step_estimate: f64 = report
        .lines()
        .find(|l| l.starts_with("Richardson's estimate of the peak"))
        .and_then(|l| l.split(": ").nth(1))
        .and_then(|v| v.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!((step_estimate / 18.312 - 1.0).abs() < 0.01, "{step_estimate}");
    assert!(report.contains("step 2.58") && report.contains("points 0.00"), "{report}");
    // The presets (all but `reference`, which --quick leaves out) against the quick study's finest graded
    // mesh: fine is the closest, then standard, draft and the paper's set-up (measured 0.18%, 3.2%, 9.4% and
    // 16.8%); each row names its settings and cost.
    let presets: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("presets.json")).unwrap()).unwrap();
    let rows = presets["presets"].as_array().unwrap();
    let error = |name: &str| {
        let row = rows.iter().find(|r| r["name"] == name).unwrap_or_else(|| panic!("no {name}: {presets}"));
        assert_eq!(row["status"], "completed", "{name}");
        assert!(row["wall_s_per_simulated_s"].as_f64().unwrap() > 0.0, "{name}");
        assert!(row["settings"].as_str().unwrap().contains("elements"), "{name}");
        row["peak_error_pct"].as_f64().unwrap()
    };
    let (draft, paper, standard, fine) = (error("draft"), error("paper"), error("standard"), error("fine"));
    assert!(
        fine < standard && standard < draft && draft < paper,
        "preset errors: draft {draft}%, paper {paper}%, standard {standard}%, fine {fine}%"
    );
    assert_eq!(rows.len(), 4, "{presets}");
    assert!(report.contains("## Presets"), "{report}");
    let svg = std::fs::read_to_string(out.join("accuracy.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    for label in ["step", "points", "mesh", "Pareto front"] {
        assert!(svg.lines().any(|l| l.trim() == label), "{label} is not in the legend");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_handed_to_slurm_writes_its_script_and_says_when_sbatch_is_missing() {
    let dir = temp_dir("slurm-script");
    let sweep = small_sweep(&dir);
    let out = dir.join("out");
    let (s, o) = (sweep.to_str().unwrap(), out.to_str().unwrap());
    // Without --submit the script is only written: one array task per case, each a capflow run into the folder
    // the local pool would write.
    let written = capflow(&["sweep", s, "--out", o, "--scheduler", "slurm", "--time-limit", "30", "--memory", "2G"]);
    assert!(written.status.success(), "{}", String::from_utf8_lossy(&written.stderr));
    let script = std::fs::read_to_string(out.join("slurm/sweep.sbatch")).unwrap();
    for line in ["#SBATCH --array=0,1", "#SBATCH --time=30", "#SBATCH --mem=2G", "#SBATCH --cpus-per-task=1"] {
        assert!(script.lines().any(|l| l == line), "no {line:?} in\n{script}");
    }
    let run_line = format!(
        " run '{}' --out '{}' --quiet ;;",
        out.join("slurm/scenes/1.json").display(),
        out.join("straight-capsule").display()
    );
    assert!(script.contains(&run_line), "{script}");
    let scene: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("slurm/scenes/1.json")).unwrap()).unwrap();
    assert_eq!(scene["capsules"][0]["shape"]["diameter_mm"], 0.6);
    // Values that would be shell are refused by name; sbatch missing from PATH is said in words.
    let bad = capflow(&["sweep", s, "--out", o, "--scheduler", "slurm", "--partition", "a;rm -rf /"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--partition \"a;rm -rf /\": a partition's name"));
    let no_sbatch = Command::new(env!("CARGO_BIN_EXE_capflow"))
        .args(["sweep", s, "--out", o, "--scheduler", "slurm", "--submit"])
        .env("PATH", dir.join("empty-path"))
        .output()
        .unwrap();
    assert_eq!(no_sbatch.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&no_sbatch.stderr).contains("sbatch is not installed"), "{:?}", no_sbatch);
    // Nothing submitted yet: every case is missing.
    let status = capflow(&["sweep", s, "--out", o, "--status"]);
    assert_eq!(status.status.code(), Some(3));
    assert_eq!(String::from_utf8_lossy(&status.stdout).matches("| missing |").count(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}
