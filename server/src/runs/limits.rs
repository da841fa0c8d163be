//! The server's limits: one set, applied to every scene it accepts, whether it came as the short form (case C4
//! with a few fields replaced) or as a whole scene. The scene format's own checks (`Scene::validate`) are for
//! `capflow run` on one's own machine; a shared server also bounds the work and the disk a request may cost, and
//! refuses inputs that would run but cannot mean anything. Every error names the field (its JSON path), the
//! value and the limit that applies on this server.
//!
//! Entry points: [`whole_scene`] (a posted scene, parsed, validated and limited), [`validate`] (a scene built
//! by the server, e.g. from the short form), [`check`] (the limits alone) and [`short_form_nulls`].

use crate::error::FieldError;
use capflow_solver::plan::Plan;
use capflow_solver::scene::{Scene, ShapeSpec, TimeStepSpec};
use serde_json::{Map, Value};

/// The longest simulated time a run of this server may ask for (s). C4's capsule leaves the channel after
/// about 1.5 s and every Table 1 case by 1.8 s; 60 s of C4 at its 5 ms step is 12,000 steps, about 5 minutes
/// of one core (41 steps/s, `capflow bench serve`). The scene format allows 10,000 s, for `capflow run`.
pub const MAX_END_TIME_S: f64 = 60.0;

/// The largest mesh a run of this server may use: the paper's mesh refined 4 times (208 x 52 elements),
/// whose LU takes about 1.3 GiB. The scene format's own limit (`scene::MAX_ELEMENTS`) is for `capflow run`.
pub const MAX_ELEMENTS: usize = 208 * 52;

/// The longest run name (characters). Every run's name is in every `GET /api/runs` answer and on the page's
/// list; 200 characters is a long sentence, and a name of 1 MB would make each list answer over 1 MB.
pub const MAX_NAME_CHARS: usize = 200;

/// The most time steps a run may take: end time / smallest step (the fixed `dt_s`, or the adaptive
/// `min_dt_s`, below which the solver gives up, so no run takes more). A million of the cheapest steps (Stokes
/// without a capsule, 770 steps/s) is 22 minutes of one core; of C4's, about 7 hours.
pub const MAX_STEPS: f64 = 1e6;

/// The most output frames a run may ask for: end time / `output.frame_interval_s`. A 60 s run at C4's 10 ms
/// interval asks for 6,000; more than 10,000 is finer than any of the solver's steps of a capsule run
/// (5 ms over 60 s is 12,000 steps at most, one frame per step).
pub const MAX_FRAMES: f64 = 1e4;

/// The most VTK frames a run may write (end time / frame interval, with `output.vtk`): one `.vtu` of the
/// paper mesh is 286 kB (measured with `capflow run --vtk` on C4), so 2,000 of them are 570 MB.
pub const MAX_VTK_FRAMES: f64 = 2000.0;

/// The most bytes of VTK output a run may write (estimated as frames x nodes x [`VTK_BYTES_PER_NODE`]): on a
/// finer mesh each frame is larger (4.4 MB on paper-x4), and 2,000 of those would fill 9 GB of the server's disk.
pub const MAX_VTK_BYTES: f64 = 1024.0 * 1024.0 * 1024.0;

/// Bytes of one `.vtu` frame per mesh node: 285,900 bytes for the paper mesh's 105 x 27 = 2,835 nodes, and
/// 1,120,330 for paper-x2's 209 x 53 = 11,077 (`capflow run --vtk`, C4 to 10 ms): 101 bytes per node.
pub const VTK_BYTES_PER_NODE: f64 = 101.0;

/// The stiffest membrane accepted (N/m). C4 to 0.1 s (`capflow run`, E replaced) gives dp(0.1 s) = 0.2498 Pa
/// at E = 1, 0.2505 at 1e2, 0.2521 at 1e3, 0.2598 at 1e4 and 0.2649 at 1e5: the capsule is already rigid for
/// this flow at E = 1 (capillary number mu U / E about 2e-6), so the drift with E is numerical error, 0.9% at
/// 1e3 and 4% at 1e4; at 1e6 dp peaks at 0.42 Pa after 15 ms, at 1e8 the run diverges, at 1e300 it fails at
/// its first step. The membrane's Laplace jump E / R (2.9e6 Pa at 1e3 for C4) then swamps the flow's 0.25 Pa.
pub const MAX_MODULUS_N_PER_M: f64 = 1e3;

/// Every server limit the (deserialized) scene breaks; empty when it keeps them all. Values that are not
/// finite or positive are left to the scene format's own checks, which name them.
pub fn check(scene: &Scene) -> Vec<FieldError> {
    let mut errors = Vec::new();
    let name = scene.name.chars().count();
    if name > MAX_NAME_CHARS {
        let start: String = scene.name.chars().take(40).collect();
        errors.push(FieldError::new(
            "name",
            format!("{start}... ({name} characters)"),
            format!("must have at most {MAX_NAME_CHARS} characters on this server"),
        ));
    }
    let end = scene.numerics.end_time_s;
    if end.is_finite() && end > MAX_END_TIME_S {
        errors.push(FieldError::new(
            "numerics.end_time_s",
            num(end),
            format!("must be at most {MAX_END_TIME_S} s on this server (use `capflow run` for longer runs)"),
        ));
    }
    let (nx, ny) = scene.numerics.mesh.elements();
    if nx.saturating_mul(ny) > MAX_ELEMENTS {
        errors.push(FieldError::new(
            "numerics.mesh",
            format!("{nx} x {ny} elements"),
            format!(
                "must have at most {MAX_ELEMENTS} elements on this server (paper-x4, 208 x 52); use `capflow run` \
                 for finer meshes"
            ),
        ));
    }
    // A steady plan is one solve and one frame, whatever the step and the frame interval say.
    let timed = end.is_finite() && end > 0.0 && !Plan::from_scene(scene).is_steady();
    if timed {
        steps(scene, end, &mut errors);
        frames(scene, end, (nx, ny), &mut errors);
    }
    for (i, capsule) in scene.capsules.iter().enumerate() {
        let e = capsule.membrane.modulus_n_per_m;
        if e.is_finite() && e > MAX_MODULUS_N_PER_M {
            errors.push(FieldError::new(
                format!("capsules[{i}].membrane.modulus_n_per_m"),
                num(e),
                format!(
                    "must be at most {} N/m on this server: a stiffer membrane is rigid for this flow already and \
                     its pressure jump swamps the flow's, so the results drift with E (4% at 1e4 N/m) and then \
                     diverge",
                    num(MAX_MODULUS_N_PER_M)
                ),
            ));
        }
        let (size, field) = match capsule.shape {
            ShapeSpec::Circle { diameter_mm } | ShapeSpec::Biconcave { diameter_mm } => (diameter_mm, "diameter_mm"),
            ShapeSpec::Ellipse { minor_axis_mm, .. } => (minor_axis_mm, "minor_axis_mm"),
        };
        let [x_m, y_m] = capsule.centre_m();
        let half_height_m = scene.channel.geometry().half_height_m(x_m);
        let height_mm = 2.0 * half_height_m * 1e3;
        let element_mm = if ny >= 2 { row_height_mm(scene, ny, height_mm, y_m / half_height_m) } else { f64::NAN };
        if ny >= 2 && size.is_finite() && size > 0.0 && element_mm.is_finite() && size < element_mm {
            errors.push(FieldError::new(
                format!("capsules[{i}].shape.{field}"),
                num(size),
                format!(
                    "must be at least one element height of the mesh where the capsule starts ({} mm: the row of \
                     its centre, of {ny} rows across the channel's {} mm there): a smaller membrane would lie \
                     inside one element, where the flow around it is not resolved and its points move as one \
                     (the log fills with NaN)",
                    num(round4(element_mm)),
                    num(round4(height_mm))
                ),
            ));
        }
    }
    errors
}

/// The height (mm) of the row of elements at relative height `s` (-1 at the lower wall, 1 at the upper) of a
/// channel `height_mm` high meshed with `ny` rows, graded as the scene says (rows graded towards the walls are
/// taller on the axis: about 4/3 of the mean for 4:1).
fn row_height_mm(scene: &Scene, ny: usize, height_mm: f64, s: f64) -> f64 {
    let rows = scene.numerics.mesh.grading.node_rows(2 * ny + 1);
    let s = if s.is_finite() { s.clamp(-1.0, 1.0) } else { 0.0 };
    let k = rows.iter().step_by(2).skip(1).position(|&top| s <= top).unwrap_or(ny - 1);
    0.5 * height_mm * (rows[2 * k + 2] - rows[2 * k])
}

/// The step limit: end time / the smallest step the scene allows.
fn steps(scene: &Scene, end: f64, errors: &mut Vec<FieldError>) {
    let (path, dt, which) = match scene.numerics.time_step {
        TimeStepSpec::Fixed { dt_s } => ("numerics.time_step.dt_s", dt_s, "the fixed step"),
        TimeStepSpec::Adaptive { min_dt_s, .. } => {
            ("numerics.time_step.min_dt_s", min_dt_s, "the smallest adaptive step, below which the solver gives up")
        }
    };
    if !(dt.is_finite() && dt > 0.0) {
        return;
    }
    let steps = end / dt;
    if steps > MAX_STEPS {
        errors.push(FieldError::new(
            path,
            num(dt),
            format!(
                "allows {} steps over numerics.end_time_s = {} s; this server runs at most {} steps (end time / {which}): \
                 use a step of at least {} s",
                num(steps.ceil()),
                num(end),
                num(MAX_STEPS),
                num(end / MAX_STEPS)
            ),
        ));
    }
}

/// The frame limits: end time / frame interval, and with VTK the number and the size of the files.
fn frames(scene: &Scene, end: f64, (nx, ny): (usize, usize), errors: &mut Vec<FieldError>) {
    let interval = scene.output.frame_interval_s;
    if !(interval.is_finite() && interval > 0.0) {
        return;
    }
    let frames = end / interval;
    let path = "output.frame_interval_s";
    let limit = |what: &str, max: f64| {
        format!(
            "asks for {} {what} over numerics.end_time_s = {} s; this server writes at most {} (end time / frame \
             interval): use an interval of at least {} s",
            num(frames.ceil()),
            num(end),
            num(max),
            num(end / max)
        )
    };
    if frames > MAX_FRAMES {
        errors.push(FieldError::new(path, num(interval), limit("frames", MAX_FRAMES)));
    } else if scene.output.vtk && frames > MAX_VTK_FRAMES {
        errors.push(FieldError::new(path, num(interval), limit("VTK frames", MAX_VTK_FRAMES)));
    } else if scene.output.vtk {
        let frame = vtk_frame_bytes((nx, ny));
        let bytes = frames.ceil() * frame;
        if bytes > MAX_VTK_BYTES {
            let most = (MAX_VTK_BYTES / frame).floor();
            errors.push(FieldError::new(
                path,
                num(interval),
                format!(
                    "asks for {} VTK frames of {nx} x {ny} elements, about {:.0} MB; this server writes at most \
                     {:.0} MB of VTK per run ({} frames of this mesh): use an interval of at least {} s",
                    num(frames.ceil()),
                    bytes / 1e6,
                    MAX_VTK_BYTES / 1e6,
                    num(most),
                    num(end / most.max(1.0))
                ),
            ));
        }
    }
}

/// Bytes of one VTK frame of a mesh of `nx` x `ny` biquadratic elements (estimated: [`VTK_BYTES_PER_NODE`] per
/// node).
fn vtk_frame_bytes((nx, ny): (usize, usize)) -> f64 {
    (2.0 * nx as f64 + 1.0) * (2.0 * ny as f64 + 1.0) * VTK_BYTES_PER_NODE
}

/// The VTK output a run of `scene` will write (bytes, estimated as for [`MAX_VTK_BYTES`]): its frames (end time
/// / frame interval, one for a steady plan) times one frame's bytes; 0 when its plan writes no VTK. The data
/// folder's limit counts it before a run is accepted (`RunManager::submit`).
pub fn vtk_bytes(scene: &Scene) -> f64 {
    let plan = Plan::from_scene(scene);
    if !plan.vtk {
        return 0.0;
    }
    let frames = if plan.is_steady() { 1.0 } else { (plan.end_time_s / plan.frame_interval_s).ceil().max(1.0) };
    frames * vtk_frame_bytes(scene.numerics.mesh.elements())
}

/// The frames a run of `scene` keeps on disk (bytes, estimated; `crate::runs::history`): one per frame interval to
/// the end time, the first and the last (two for a steady plan), each 12 bytes per mesh node, per element and per
/// membrane point (256 points allowed per capsule, as the membranes refine) and 2 kB of header; at most the
/// history's budget.
pub fn kept_frame_bytes(scene: &Scene) -> f64 {
    let plan = Plan::from_scene(scene);
    let frames = if plan.is_steady() { 2.0 } else { (plan.end_time_s / plan.frame_interval_s).ceil() + 2.0 };
    let (nx, ny) = scene.numerics.mesh.elements();
    let nodes = (2.0 * nx as f64 + 1.0) * (2.0 * ny as f64 + 1.0);
    let frame = 12.0 * (nodes + (nx * ny) as f64 + 256.0 * scene.capsules.len() as f64) + 2048.0;
    super::history::frames_bytes(frames, frame)
}

/// The scene format's errors and the server's, as one list. Where the server reports a field with the same
/// value as the format does (an end time of 1e5 s is beyond both the format's 10,000 s and the server's 60 s),
/// only the server's error is kept: it quotes the limit that applies here.
pub fn merge(format: Vec<FieldError>, server: Vec<FieldError>) -> Vec<FieldError> {
    let mut errors: Vec<FieldError> =
        format.into_iter().filter(|f| !server.iter().any(|s| s.path == f.path && s.value == f.value)).collect();
    errors.extend(server);
    errors
}

/// The scene format's checks and the server's limits on a scene built by the server (from the short form).
pub fn validate(scene: &Scene) -> Vec<FieldError> {
    let format = match scene.validate() {
        Ok(()) => Vec::new(),
        Err(e) => e.errors().iter().map(FieldError::from).collect(),
    };
    merge(format, check(scene))
}

/// A posted whole scene: parsed, checked by the scene format and by the server's limits.
///
/// # Errors
/// Every problem found; a document that does not deserialize as a scene only has its parse error (there are no
/// values to hold against the limits).
pub fn whole_scene(body: &str) -> Result<Scene, Vec<FieldError>> {
    match Scene::from_json_str(body) {
        Ok(scene) => {
            let errors = check(&scene);
            if errors.is_empty() {
                Ok(scene)
            } else {
                Err(errors)
            }
        }
        Err(e) => {
            let format = e.errors().iter().map(FieldError::from).collect();
            let server = serde_json::from_str::<Scene>(body).map(|s| check(&s)).unwrap_or_default();
            Err(merge(format, server))
        }
    }
}

/// A `null` in the short form: serde would read it as a missing field and silently keep case C4's value, so
/// each is refused by name.
pub fn short_form_nulls(object: &Map<String, Value>) -> Vec<FieldError> {
    object
        .iter()
        .filter(|(_, v)| v.is_null())
        .map(|(k, _)| {
            FieldError::new(k.as_str(), "null", "must not be null: leave the field out to keep case C4's value")
        })
        .collect()
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// A number for messages, as the scene format writes them: plain for everyday magnitudes, exponent notation
/// for tiny or huge ones (so the same value reads the same in both sets of errors, which [`merge`] relies on).
fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets;

    fn c4() -> Scene {
        Scene::from_json_str(assets::C4_SCENE).unwrap()
    }

    fn paths(errors: &[FieldError]) -> Vec<&str> {
        errors.iter().map(|e| e.path.as_str()).collect()
    }

    #[test]
    fn the_shipped_cases_keep_every_limit() {
        let mut c4 = c4();
        assert_eq!(check(&c4), []);
        // C4 at the longest end time: 12,000 steps of 5 ms, 6,000 frames of 10 ms.
        c4.numerics.end_time_s = MAX_END_TIME_S;
        assert_eq!(check(&c4), []);
        // The largest mesh and the stiffest membrane allowed.
        c4.numerics.mesh.resolution = Some(capflow_solver::scene::Resolution::PaperX4);
        c4.capsules[0].membrane.modulus_n_per_m = MAX_MODULUS_N_PER_M;
        assert_eq!(check(&c4), []);
    }

    /// An edit of C4 that breaks one limit, the field it names, its value and the limit quoted.
    type Case = (fn(&mut Scene), &'static str, &'static str, &'static str);

    #[test]
    fn each_limit_names_its_field_and_the_servers_number() {
        let cases: Vec<Case> = vec![
            (|s| s.numerics.end_time_s = 61.0, "numerics.end_time_s", "61", "60 s"),
            (
                |s| s.numerics.time_step = TimeStepSpec::Fixed { dt_s: 1e-9 },
                "numerics.time_step.dt_s",
                "1e-9",
                "1e6 steps",
            ),
            (|s| s.output.frame_interval_s = 1e-5, "output.frame_interval_s", "1e-5", "at most 10000"),
            (
                |s| {
                    s.output.vtk = true;
                    s.output.frame_interval_s = 1e-4;
                },
                "output.frame_interval_s",
                "0.0001",
                "at most 2000",
            ),
            (|s| s.name = "x".repeat(201), "name", "201 characters", "200"),
            (
                |s| s.capsules[0].membrane.modulus_n_per_m = 1e300,
                "capsules[0].membrane.modulus_n_per_m",
                "1e300",
                "1000 N/m",
            ),
            // C4 starts on the axis, in the tallest of its 13 rows graded 4:1: 0.1024 mm, about 4/3 of 1 mm / 13
            // (the map's slope, 4/3 on the axis, falls across the row).
            (
                |s| s.capsules[0].shape = ShapeSpec::Circle { diameter_mm: 1e-6 },
                "capsules[0].shape.diameter_mm",
                "1e-6",
                "0.1024 mm",
            ),
            // On the paper's uniform mesh every row is 1 mm / 13.
            (
                |s| {
                    capflow_solver::scene::Preset::Paper.apply(s);
                    s.capsules[0].shape = ShapeSpec::Circle { diameter_mm: 1e-6 };
                },
                "capsules[0].shape.diameter_mm",
                "1e-6",
                "0.0769 mm",
            ),
        ];
        for (edit, path, value, limit) in cases {
            let mut s = c4();
            edit(&mut s);
            let errors = check(&s);
            assert_eq!(paths(&errors), [path], "{errors:?}");
            assert!(errors[0].value.contains(value), "{path}: {:?}", errors[0]);
            assert!(errors[0].message.contains(limit), "{path}: {limit:?} not in {:?}", errors[0].message);
        }
    }

    #[test]
    fn the_step_bound_is_end_time_over_the_smallest_step() {
        let mut s = c4();
        s.numerics.end_time_s = 1.0;
        // Exactly a million steps is allowed, one more is not.
        s.numerics.time_step = TimeStepSpec::Fixed { dt_s: 1e-6 };
        assert_eq!(check(&s), []);
        s.numerics.time_step = TimeStepSpec::Fixed { dt_s: 0.99e-6 };
        assert_eq!(paths(&check(&s)), ["numerics.time_step.dt_s"]);
        // Adaptive: the tolerance can drive the step to min_dt_s, so that is the bound (the format's default 1e-7
        // s allows 1e7 steps in 1 s).
        s.numerics.time_step =
            TimeStepSpec::Adaptive { tolerance: 1e-4, initial_dt_s: 1e-4, min_dt_s: 1e-7, max_dt_s: 1e-2 };
        let e = check(&s);
        assert_eq!(paths(&e), ["numerics.time_step.min_dt_s"]);
        assert!(e[0].message.contains("1e7 steps") && e[0].message.contains("at least 1e-6 s"), "{e:?}");
    }

    #[test]
    fn vtk_output_is_bounded_by_size_on_fine_meshes() {
        let mut s = c4();
        s.output.vtk = true;
        s.numerics.end_time_s = 10.0;
        // 1,000 frames of the paper mesh: 290 MB.
        s.output.frame_interval_s = 0.01;
        assert_eq!(check(&s), []);
        assert_eq!(vtk_bytes(&s), 1000.0 * 105.0 * 27.0 * VTK_BYTES_PER_NODE);
        // The same on paper-x4 (417 x 105 nodes): 4.4 GB.
        s.numerics.mesh.resolution = Some(capflow_solver::scene::Resolution::PaperX4);
        let e = check(&s);
        assert_eq!(paths(&e), ["output.frame_interval_s"]);
        assert!(e[0].message.contains("1074 MB") && e[0].message.contains("4422 MB"), "{e:?}");
        assert_eq!(vtk_bytes(&s), 1000.0 * 417.0 * 105.0 * VTK_BYTES_PER_NODE);
        s.output.vtk = false;
        assert_eq!(vtk_bytes(&s), 0.0);
    }

    #[test]
    fn a_steady_scene_takes_one_step_whatever_its_step_says() {
        let mut s = Scene::from_json_str(assets::NO_CAPSULE_SCENE).unwrap();
        s.inflow.ramp.kind = capflow_solver::scene::RampKind::None;
        s.numerics.time_step = TimeStepSpec::Fixed { dt_s: 1e-9 };
        assert!(Plan::from_scene(&s).is_steady());
        assert_eq!(check(&s), []);
    }

    #[test]
    fn the_server_error_replaces_the_formats_on_the_same_value() {
        let format = vec![
            FieldError::new("numerics.end_time_s", "100000", "must be in (0, 10000] (s)"),
            FieldError::new("numerics.mesh", "10 elements along", "mesh too coarse"),
        ];
        let server = vec![
            FieldError::new("numerics.end_time_s", "100000", "must be at most 60 s on this server"),
            FieldError::new("numerics.mesh", "10 x 5000 elements", "must have at most 10816 elements"),
        ];
        let merged = merge(format, server);
        let messages: Vec<&str> = merged.iter().map(|e| e.message.as_str()).collect();
        assert_eq!(
            messages,
            ["mesh too coarse", "must be at most 60 s on this server", "must have at most 10816 elements"]
        );
    }
}
