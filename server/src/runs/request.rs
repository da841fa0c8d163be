//! What `POST /api/runs` accepts: a whole scene (it has a `"version"` field) or the short form, which is laid
//! over the embedded case C4. Both are validated by the scene's own rules, then against the server's tighter
//! limits; every problem names its field (short-form fields under their short names), the value and the limit.
//! [`defaults`] describes the short form (`GET /api/defaults`) from the same scene and the same limits.

use super::limits;
use super::persist::Parameters;
use crate::assets;
use crate::error::{ApiError, FieldError};
use axum::http::StatusCode;
use capflow_solver::mesh::Grading;
use capflow_solver::scene::{CouplingKind, Preset, RampKind, Resolution, Scene, ShapeSpec, TimeStepSpec};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

// The limits live in `limits.rs`, one set for the short form and for whole scenes; named here too for callers.
pub use super::limits::{MAX_ELEMENTS, MAX_END_TIME_S, MAX_NAME_CHARS};

/// The short form of a run: E, d, ramp, resolution, end time, coupling and a name; whatever is missing keeps
/// case C4's value. The one list of the short form's fields: `GET /api/defaults` ([`defaults`]) describes each
/// (the page builds its form from that answer), and the run list's parameters ([`Parameters`]) are a short form.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShortForm {
    /// Membrane modulus E of the capsule (N/m).
    pub modulus_n_per_m: Option<f64>,
    /// Capsule diameter d (mm).
    pub diameter_mm: Option<f64>,
    /// Inflow ramp: parabolic, tanh or none.
    pub ramp: Option<RampKind>,
    /// Mesh: paper, paper-x2, paper-x4.
    pub resolution: Option<Resolution>,
    /// Mesh and time step together: a resolution preset (draft, paper, standard, fine, reference); excludes `resolution`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<Preset>,
    /// Simulated time (s).
    pub end_time_s: Option<f64>,
    /// Fluid-membrane coupling: implicit or explicit.
    pub coupling: Option<CouplingKind>,
    /// A name for the run list; empty or missing: the parameters' label.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
}

impl ShortForm {
    /// The short form that describes `scene`: its first capsule's E and diameter (of a circle or a biconcave
    /// cell), its ramp, its mesh when that is a named resolution (uniform, as the paper's), its end time and
    /// coupling; no name.
    pub fn of(scene: &Scene) -> Self {
        let capsule = scene.capsules.first();
        let mesh = &scene.numerics.mesh;
        ShortForm {
            modulus_n_per_m: capsule.map(|c| c.membrane.modulus_n_per_m),
            diameter_mm: capsule.and_then(|c| match c.shape {
                ShapeSpec::Circle { diameter_mm } | ShapeSpec::Biconcave { diameter_mm } => Some(diameter_mm),
                ShapeSpec::Ellipse { .. } => None,
            }),
            ramp: Some(scene.inflow.ramp.kind),
            resolution: mesh.resolution.filter(|_| mesh.refinement == 1 && mesh.grading == Grading::UNIFORM),
            preset: Preset::of(scene),
            end_time_s: Some(scene.numerics.end_time_s),
            coupling: Some(scene.numerics.coupling),
            name: None,
        }
    }

    /// Lays the given fields over `scene` (case C4), unchecked.
    fn apply(&self, scene: &mut Scene) -> Result<(), ApiError> {
        // An empty name is replaced by the parameters' label.
        scene.name = self.name.clone().unwrap_or_default();
        let capsule = scene.capsules.first_mut().ok_or_else(|| ApiError::internal("the C4 scene", "has no capsule"))?;
        if let Some(e) = self.modulus_n_per_m {
            capsule.membrane.modulus_n_per_m = e;
        }
        if let Some(d) = self.diameter_mm {
            capsule.shape = ShapeSpec::Circle { diameter_mm: d };
        }
        if let Some(ramp) = self.ramp {
            scene.inflow.ramp.kind = ramp;
        }
        if let Some(p) = self.preset {
            if let Some(r) = self.resolution {
                return Err(invalid(vec![FieldError::new(
                    "preset",
                    p.name(),
                    format!(
                        "give either a preset or a resolution (resolution = {}): the preset sets the mesh itself",
                        kebab(&r)
                    ),
                )]));
            }
            p.apply(scene);
        } else if let Some(r) = self.resolution {
            scene.numerics.mesh.resolution = Some(r);
            scene.numerics.mesh.elements_along = None;
            scene.numerics.mesh.elements_across = None;
            scene.numerics.mesh.refinement = 1;
            // A named resolution is the paper's uniform mesh or its refinement, whatever C4's grading.
            scene.numerics.mesh.grading = Grading::UNIFORM;
        }
        if let Some(t) = self.end_time_s {
            scene.numerics.end_time_s = t;
            // A run shorter than C4's fixed step takes one step of its whole length.
            if let TimeStepSpec::Fixed { dt_s } = &mut scene.numerics.time_step {
                if t > 0.0 && *dt_s > t {
                    *dt_s = t;
                }
            }
        }
        if let Some(c) = self.coupling {
            scene.numerics.coupling = c;
        }
        Ok(())
    }
}

/// What `GET /api/defaults` answers: the scene the short form is laid over, and each short-form field with its
/// default (that scene's value, read from the embedded `c4.json`) and what the server accepts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Defaults {
    /// The scene under the short form.
    pub base: Base,
    /// The fields, in the form's order.
    pub fields: Vec<FieldSpec>,
}

/// The scene under the short form, for the form's description of its defaults.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Base {
    /// Its name (`c4`).
    pub scene: String,
    /// Inlet height H (mm).
    pub height_mm: f64,
    /// Narrowest gap of the throat, alpha H (mm).
    pub throat_gap_mm: f64,
    /// Channel length L (mm).
    pub length_mm: f64,
    /// Where the throat is narrowest, along the channel (mm).
    pub throat_centre_mm: f64,
    /// Length of the throat (mm).
    pub throat_length_mm: f64,
    /// Where the capsule starts: its centre (mm).
    pub capsule_centre_mm: [f64; 2],
    /// Flow rate per unit depth q (mm²/s), when the scene gives it so.
    pub flow_rate_mm2_per_s: Option<f64>,
    /// Fluid density (kg/m³).
    pub density_kg_per_m3: f64,
    /// Fluid viscosity (Pa s).
    pub viscosity_pa_s: f64,
}

/// One field of the short form: its name in the request, how the form labels it, its unit and what it takes.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FieldSpec {
    /// The field's name in `POST /api/runs` (and in its errors).
    pub name: &'static str,
    /// What the form calls it.
    pub label: &'static str,
    /// Its unit, as the form shows it; `None` for choices and text.
    pub unit: Option<&'static str>,
    /// Its default and its limits.
    #[serde(flatten)]
    pub kind: FieldKind,
}

impl FieldSpec {
    /// A number that must be > 0 (as every number of the short form must), with no upper limit yet.
    fn positive(name: &'static str, label: &'static str, unit: &'static str, default: f64) -> Self {
        let kind =
            FieldKind::Number { default, min: 0.0, min_exclusive: true, max: None, max_exclusive: false, step: None };
        FieldSpec { name, label, unit: Some(unit), kind }
    }

    /// The same number field with an upper limit (`(max, exclusive)`), if any.
    fn with_max(mut self, limit: Option<(f64, bool)>) -> Self {
        if let FieldKind::Number { max, max_exclusive, .. } = &mut self.kind {
            (*max, *max_exclusive) = (limit.map(|l| l.0), limit.is_some_and(|l| l.1));
        }
        self
    }

    /// The same number field with the increment its values come in, if any.
    fn with_step(mut self, increment: Option<f64>) -> Self {
        if let FieldKind::Number { step, .. } = &mut self.kind {
            *step = increment;
        }
        self
    }

    /// A choice among `choices`, `default` first selected.
    fn choice<T: Serialize>(name: &'static str, label: &'static str, default: &T, choices: Vec<Choice>) -> Self {
        FieldSpec { name, label, unit: None, kind: FieldKind::Choice { default: kebab(default), choices } }
    }
}

/// A field's default and limits, by kind (`"type"` in the answer).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum FieldKind {
    /// A number in `(min, max]`, `[min, max)` ... as the flags say; `max` `None`: no upper limit.
    Number {
        /// The default, in the field's unit.
        default: f64,
        /// Lower limit.
        min: f64,
        /// Whether `min` itself is refused.
        min_exclusive: bool,
        /// Upper limit, if any.
        max: Option<f64>,
        /// Whether `max` itself is refused.
        max_exclusive: bool,
        /// The increment the value naturally comes in (C4's fixed time step for the end time), if any.
        step: Option<f64>,
    },
    /// One of a list.
    Choice {
        /// The default value.
        default: String,
        /// The values accepted, in order.
        choices: Vec<Choice>,
    },
    /// Free text.
    Text {
        /// The default (empty: the run is named after its parameters).
        default: String,
        /// Longest accepted text (characters).
        max_chars: usize,
    },
}

/// One accepted value of a choice field.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Choice {
    /// The value as the request spells it.
    pub value: String,
    /// What the form shows.
    pub label: String,
}

/// The short form's fields with case C4's values and the limits the validation applies: the scene format's
/// (every value > 0, a capsule that fits in the channel) and this server's ([`MAX_END_TIME_S`],
/// [`MAX_ELEMENTS`], [`MAX_NAME_CHARS`]).
///
/// # Errors
/// An internal error when the embedded C4 scene is not a valid one-capsule scene.
pub fn defaults() -> Result<Defaults, ApiError> {
    let c4 = c4_scene()?;
    let missing = |what: &str| ApiError::internal("the C4 scene", format!("has no {what}"));
    // Every field of the short form, so that a new one cannot be left out of the answer.
    // `resolution` is the API's older way to set the mesh; the form offers the presets, which set the step too.
    let ShortForm { modulus_n_per_m, diameter_mm, ramp, resolution: _, preset, end_time_s, coupling, name: _ } =
        ShortForm::of(&c4);
    let ramp_time_s = c4.inflow.ramp.time_s;
    let ramp_label = |kind: RampKind, name: &str| match kind {
        RampKind::None => format!("{name} (impulsive start)"),
        _ => format!("{name} ({ramp_time_s} s)"),
    };
    // The presets a short-form run may use (those the server's limits accept on C4's channel), each with what
    // the accuracy study measured of it on C4 (`assets/presets.json`).
    let measured = assets::presets();
    let presets: Vec<Choice> = Preset::ALL
        .into_iter()
        .filter_map(|p| {
            let mut scene = c4.clone();
            ShortForm { preset: Some(p), ..ShortForm::default() }.apply(&mut scene).ok()?;
            limits::validate(&scene)
                .is_empty()
                .then(|| Choice { value: p.name().to_string(), label: preset_label(p, measured.as_ref()) })
        })
        .collect();
    let coupling_label = |kind: CouplingKind, name: &str| match kind {
        CouplingKind::Implicit => name.to_string(),
        CouplingKind::Explicit => format!("{name} (the paper's)"),
    };
    let dt_s = match c4.numerics.time_step {
        TimeStepSpec::Fixed { dt_s } => Some(dt_s),
        TimeStepSpec::Adaptive { .. } => None,
    };
    let fields = vec![
        FieldSpec::positive(
            "modulus_n_per_m",
            "membrane modulus E",
            "N/m",
            modulus_n_per_m.ok_or_else(|| missing("capsule"))?,
        )
        .with_max(Some((limits::MAX_MODULUS_N_PER_M, false))),
        FieldSpec::positive(
            "diameter_mm",
            "capsule diameter d",
            "mm",
            diameter_mm.ok_or_else(|| missing("circular capsule"))?,
        )
        .with_max(largest_diameter_mm(&c4).map(|d| (d, true))),
        FieldSpec::choice("ramp", "inflow ramp", &ramp, choices::<RampKind>(|k, name| Some(ramp_label(k, name)))),
        FieldSpec::choice(
            "preset",
            "resolution preset",
            &preset.ok_or_else(|| missing("preset's mesh and step"))?,
            presets,
        ),
        FieldSpec::positive("end_time_s", "end time", "s", end_time_s.unwrap_or_default())
            .with_max(Some((MAX_END_TIME_S.min(capflow_solver::scene::MAX_END_TIME_S), false)))
            .with_step(dt_s),
        FieldSpec::choice(
            "coupling",
            "membrane coupling",
            &coupling,
            choices::<CouplingKind>(|k, name| Some(coupling_label(k, name))),
        ),
        FieldSpec {
            name: "name",
            label: "name",
            unit: None,
            kind: FieldKind::Text { default: String::new(), max_chars: MAX_NAME_CHARS },
        },
    ];
    let base = Base {
        scene: c4.name.clone(),
        height_mm: c4.channel.height_mm,
        throat_gap_mm: c4.channel.constriction_ratio * c4.channel.height_mm,
        length_mm: c4.channel.length_mm,
        throat_centre_mm: c4.channel.throat.centre_mm,
        throat_length_mm: c4.channel.throat.length_mm,
        capsule_centre_mm: c4.capsules.first().map_or([0.0, 0.0], |c| c.centre_mm),
        flow_rate_mm2_per_s: c4.inflow.flow_rate_mm2_per_s,
        density_kg_per_m3: c4.fluid.density_kg_per_m3,
        viscosity_pa_s: c4.fluid.viscosity_pa_s,
    };
    Ok(Defaults { base, fields })
}

/// How the form names preset `p`: its settings and, when the study measured it, its cost and error on C4, e.g.
/// "fine: 52 x 16 elements, rows 4:1 towards the walls, 2.5 ms steps (C4: about 18 s per simulated second,
/// peak within 0.22%)".
pub fn preset_label(p: Preset, measured: Option<&assets::PresetTable>) -> String {
    let row =
        measured.and_then(|t| Some((t, t.presets.iter().find(|r| r.name == p.name() && r.status == "completed")?)));
    match row {
        Some((t, r)) => format!(
            "{}: {} ({}: about {} s per simulated second, peak within {}%)",
            p.name(),
            p.describe(),
            t.case.to_uppercase(),
            significant(r.wall_s_per_simulated_s, false),
            significant(r.peak_error_pct.max(0.1), true)
        ),
        None => format!("{}: {} (not measured)", p.name(), p.describe()),
    }
}

/// Two significant digits (at most; whole numbers stay whole), for figures a person reads at a glance; rounded
/// up with `up`, so that "within" stays a bound.
fn significant(v: f64, up: bool) -> String {
    if !v.is_finite() || v <= 0.0 {
        return format!("{v}");
    }
    let digits = (1 - v.log10().floor() as i32).max(0);
    let scale = 10f64.powi(digits);
    let r = if up { (v * scale).ceil() / scale } else { (v * scale).round() / scale };
    format!("{r:.*}", digits as usize)
}

/// The embedded case C4.
fn c4_scene() -> Result<Scene, ApiError> {
    Scene::from_json_str(assets::C4_SCENE).map_err(|e| ApiError::internal("the embedded C4 scene is invalid", e))
}

/// The name of a unit enum's value as the scene file spells it (`paper-x2`, `tanh`).
pub fn kebab<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

/// The values of the unit enum `T` that `label` gives a label (`None`: not offered), in declaration order.
fn choices<T: DeserializeOwned + Copy>(label: impl Fn(T, &str) -> Option<String>) -> Vec<Choice> {
    serde_names::<T>()
        .iter()
        .filter_map(|&name| {
            let value: T = serde_json::from_value(serde_json::Value::from(name)).ok()?;
            Some(Choice { value: name.to_string(), label: label(value, name)? })
        })
        .collect()
}

/// The smallest diameter (mm) of the first capsule of `scene`, as a circle at its centre, that does not fit
/// in the channel by the scene's own check, to 9 significant digits; `None` if even the channel's length fits.
/// Bisection on [`Scene::validate`], so the limit is the check's, however the walls are shaped.
fn largest_diameter_mm(scene: &Scene) -> Option<f64> {
    let fits = |d: f64| {
        let mut s = scene.clone();
        if let Some(c) = s.capsules.first_mut() {
            c.shape = ShapeSpec::Circle { diameter_mm: d };
        }
        match s.validate() {
            Ok(()) => true,
            Err(e) => {
                !e.errors().iter().any(|e| e.path == "capsules[0].centre_mm" || e.path.starts_with("capsules[0].shape"))
            }
        }
    };
    let (mut lo, mut hi) = (0.0, scene.channel.height_mm);
    while fits(hi) {
        (lo, hi) = (hi, 2.0 * hi);
        if hi > 2.0 * scene.channel.length_mm {
            return None;
        }
    }
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    format!("{hi:.8e}").parse().ok()
}

/// A request turned into a scene, with the name and parameters the run list shows.
#[derive(Debug)]
pub struct Submission {
    /// The scene to run.
    pub scene: Scene,
    /// The run's name.
    pub name: String,
    /// The headline parameters.
    pub parameters: Parameters,
}

/// Reads a request body: 400 for malformed JSON (with line and column), 422 for a valid JSON document that is
/// not an acceptable run.
///
/// # Errors
/// [`ApiError`] listing every problem found.
pub fn parse_submission(body: &str) -> Result<Submission, ApiError> {
    let value: serde_json::Value = serde_json::from_str(body).map_err(|e| ApiError {
        status: StatusCode::BAD_REQUEST,
        errors: vec![FieldError {
            path: String::new(),
            value: String::new(),
            message: e.to_string(),
            line: Some(e.line()),
            column: Some(e.column()),
        }],
    })?;
    let Some(object) = value.as_object() else {
        return Err(invalid(vec![FieldError::new(
            "",
            short_text(&value.to_string()),
            "must be a JSON object: a scene (with \"version\") or the short form {\"modulus_n_per_m\", \"diameter_mm\", ...}",
        )]));
    };
    let (scene, short) = if object.contains_key("version") {
        (limits::whole_scene(body).map_err(invalid)?, false)
    } else {
        let nulls = limits::short_form_nulls(object);
        if !nulls.is_empty() {
            return Err(invalid(nulls));
        }
        (short_form_scene(body)?, true)
    };
    let mut errors = limits::check(&scene);
    if short {
        errors.iter_mut().for_each(|e| to_short_form(e, &scene));
    }
    if !errors.is_empty() {
        return Err(invalid(errors));
    }
    let parameters = Parameters::of(&scene);
    let name = if scene.name.trim().is_empty() { parameters.label() } else { scene.name.clone() };
    Ok(Submission { scene, name, parameters })
}

fn invalid(errors: Vec<FieldError>) -> ApiError {
    ApiError { status: StatusCode::UNPROCESSABLE_ENTITY, errors }
}

fn short_text(s: &str) -> String {
    s.chars().take(80).collect()
}

/// The scene of a short-form request: case C4 with the given fields replaced.
fn short_form_scene(body: &str) -> Result<Scene, ApiError> {
    let mut de = serde_json::Deserializer::from_str(body);
    let form: ShortForm = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let mut message = inner.to_string();
        let suffix = format!(" at line {} column {}", inner.line(), inner.column());
        if let Some(m) = message.strip_suffix(&suffix) {
            message = m.to_string();
        }
        // An unknown field is reported on the object that holds it; name the field itself.
        let path = match message.strip_prefix("unknown field `").and_then(|r| r.split('`').next()) {
            Some(field) => field.to_string(),
            None if path == "." => String::new(),
            None => path,
        };
        invalid(vec![FieldError {
            path,
            value: String::new(),
            message,
            line: Some(inner.line()),
            column: Some(inner.column()),
        }])
    })?;
    let mut scene = c4_scene()?;
    form.apply(&mut scene)?;
    scene.description = format!(
        "Case C4 of the paper with the short-form parameters of the server's form: {}",
        Parameters::of(&scene).label()
    );
    let mut errors = limits::validate(&scene);
    if let Some(d) = form.diameter_mm.filter(|_| errors.iter().any(|e| e.path == "capsules[0].centre_mm")) {
        if let (Some(max), Some(c)) = (largest_diameter_mm(&scene), scene.capsules.first()) {
            errors.push(FieldError::new(
                "capsules[0].shape.diameter_mm",
                d.to_string(),
                format!(
                    "must be less than {max} mm, the diameter of the smallest circle centred at ({}, {}) mm that \
                     does not fit in the channel",
                    c.centre_mm[0], c.centre_mm[1]
                ),
            ));
        }
    }
    if errors.is_empty() {
        Ok(scene)
    } else {
        errors.iter_mut().for_each(|e| to_short_form(e, &scene));
        Err(invalid(errors))
    }
}

/// Reports a scene error under the short-form field it came from, with that field's value, so the form can
/// show it beside the field: "does not fit in the channel" is reported on the capsule's centre, but the
/// short form only sets its diameter.
fn to_short_form(e: &mut FieldError, scene: &Scene) {
    let capsule = scene.capsules.first();
    let (short, value) = if e.path == "capsules[0].membrane.modulus_n_per_m" {
        ("modulus_n_per_m", capsule.map(|c| c.membrane.modulus_n_per_m.to_string()))
    } else if e.path.starts_with("capsules[0]") {
        let diameter = capsule.and_then(|c| match c.shape {
            ShapeSpec::Circle { diameter_mm } => Some(diameter_mm.to_string()),
            _ => None,
        });
        ("diameter_mm", diameter)
    } else if e.path == "numerics.end_time_s" {
        ("end_time_s", Some(scene.numerics.end_time_s.to_string()))
    } else if e.path.starts_with("numerics.mesh") && scene.numerics.mesh.resolution.is_none() {
        ("preset", Preset::of(scene).map(|p| p.name().to_string()))
    } else if e.path.starts_with("numerics.mesh") {
        ("resolution", scene.numerics.mesh.resolution.map(|r| kebab(&r)))
    } else if e.path.starts_with("inflow.ramp") {
        ("ramp", Some(kebab(&scene.inflow.ramp.kind)))
    } else if e.path == "numerics.coupling" {
        ("coupling", Some(kebab(&scene.numerics.coupling)))
    } else {
        return;
    };
    e.path = short.to_string();
    if let Some(v) = value {
        e.value = v;
    }
}

/// The names serde reads the unit enum or struct `T` by (its variants or its fields, renamed as the scene file
/// spells them), in declaration order: serde hands them to `deserialize_enum` and `deserialize_struct`, so the
/// list is the type's own, never retyped.
fn serde_names<T: DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{Error, Visitor};

    #[derive(Debug)]
    struct Names(&'static [&'static str]);
    impl std::fmt::Display for Names {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{:?}", self.0)
        }
    }
    impl std::error::Error for Names {}
    impl Error for Names {
        fn custom<M: std::fmt::Display>(_: M) -> Self {
            Names(&[])
        }
    }
    /// A deserializer that holds no data and answers every request with the names it was asked for.
    struct Probe;
    impl<'de> serde::Deserializer<'de> for Probe {
        type Error = Names;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Names> {
            Err(Names(&[]))
        }
        fn deserialize_enum<V: Visitor<'de>>(
            self,
            _: &'static str,
            variants: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Names> {
            Err(Names(variants))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Names> {
            Err(Names(fields))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf option unit
            unit_struct newtype_struct seq tuple tuple_struct map identifier ignored_any
        }
    }
    match T::deserialize(Probe) {
        Err(Names(names)) => names,
        Ok(_) => &[],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_empty_short_form_is_case_c4() {
        let s = parse_submission("{}").unwrap();
        let c4 = Scene::from_json_str(assets::C4_SCENE).unwrap();
        assert_eq!(s.scene.capsules, c4.capsules);
        assert_eq!(s.scene.numerics, c4.numerics);
        assert_eq!(s.parameters.form.modulus_n_per_m, Some(0.01));
        assert_eq!(s.parameters.form.diameter_mm, Some(0.7));
        // C4's mesh is the paper's element counts with graded rows: the `standard` preset, not a named
        // (uniform) resolution.
        assert_eq!(s.parameters.resolution(), "52x13");
        assert_eq!(s.parameters.form.preset, Some(Preset::Standard));
    }

    #[test]
    fn the_short_form_of_a_scene_gives_the_scene_back() {
        let body = r#"{"modulus_n_per_m": 0.05, "diameter_mm": 0.4, "ramp": "tanh", "resolution": "paper-x2",
                       "end_time_s": 0.5, "coupling": "explicit"}"#;
        let s = parse_submission(body).unwrap();
        let form = ShortForm::of(&s.scene);
        assert_eq!(form, serde_json::from_str(body).unwrap());
        let again = parse_submission(&serde_json::to_string(&form).unwrap()).unwrap();
        assert_eq!((again.scene.capsules, again.scene.numerics), (s.scene.capsules, s.scene.numerics));
    }

    #[test]
    fn the_defaults_describe_every_short_form_field_with_the_limits_the_checks_apply() {
        let d = defaults().unwrap();
        let names: Vec<&str> = d.fields.iter().map(|f| f.name).collect();
        // Every field but `resolution`, the mesh alone, which the form leaves to the presets.
        let all: Vec<&str> = serde_names::<ShortForm>().iter().copied().filter(|n| *n != "resolution").collect();
        assert_eq!(names, all);
        let field = |name: &str| &d.fields.iter().find(|f| f.name == name).unwrap().kind;
        // C4's capsule is centred 0.45 mm from the inlet, where the channel is 1 mm high: the inlet bounds it.
        let FieldKind::Number { max: Some(max), max_exclusive: true, .. } = field("diameter_mm") else { panic!() };
        assert_eq!(*max, 0.9);
        assert!(parse_submission(r#"{"diameter_mm": 0.8999}"#).is_ok());
        let e = parse_submission(r#"{"diameter_mm": 0.9}"#).unwrap_err();
        assert!(e.errors.iter().any(|e| e.message.starts_with("must be less than 0.9 mm")), "{e:?}");
        // Every preset is within the server's mesh limit; each names its settings and, as assets/presets.json
        // measured it, its cost and error on C4.
        let FieldKind::Choice { choices, default } = field("preset") else { panic!() };
        let values: Vec<&str> = choices.iter().map(|c| c.value.as_str()).collect();
        assert_eq!((values, default.as_str()), (vec!["draft", "paper", "standard", "fine", "reference"], "standard"));
        let fine = &choices[3].label;
        assert!(
            fine.starts_with("fine: 52 x 16 elements, rows 4:1 towards the walls, 2.5 ms steps (C4: about "),
            "{fine}"
        );
        assert!(fine.contains(" s per simulated second, peak within ") && fine.ends_with("%)"), "{fine}");
        let FieldKind::Choice { choices, .. } = field("ramp") else { panic!() };
        assert_eq!(choices.iter().map(|c| c.value.as_str()).collect::<Vec<_>>(), ["parabolic", "tanh", "none"]);
    }

    #[test]
    fn figures_for_the_page_keep_two_significant_digits_and_within_stays_a_bound() {
        assert_eq!(significant(0.5141, true), "0.52");
        assert_eq!(significant(20.058, false), "20");
        assert_eq!(significant(1.7549, false), "1.8");
        assert_eq!(significant(180.55, false), "181");
        assert_eq!(significant(6.1317, true), "6.2");
    }

    #[test]
    fn short_form_errors_name_the_short_field() {
        let e = parse_submission(r#"{"modulus_n_per_m": 0}"#).unwrap_err();
        assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.errors[0].path, "modulus_n_per_m");
        let e = parse_submission(r#"{"diameter_mm": 2.0}"#).unwrap_err();
        assert!(e.errors.iter().all(|e| e.path == "diameter_mm" && e.value == "2"), "{e:?}");
        assert!(e.errors.iter().any(|e| e.message.contains("does not fit")), "{e:?}");
        let e = parse_submission(r#"{"end_time_s": 100}"#).unwrap_err();
        assert_eq!(e.errors[0].path, "end_time_s");
        let e = parse_submission(r#"{"resolution": "paper-x8"}"#).unwrap_err();
        assert_eq!((e.errors[0].path.as_str(), e.errors[0].value.as_str()), ("resolution", "paper-x8"));
    }
}
