//! The resolution presets measured by the accuracy study: each preset run once, its peak against the converged
//! value, its cost per simulated second; written to `DIR/presets.json` and, by the full study, to
//! `assets/presets.json`, which the page and the README show.
//!
//! The converged value is Richardson's estimate along a diagonal: meshes graded 4:1 towards the walls refined
//! together with the step, 26 x 7 at 5 ms (the `draft` preset), 52 x 13 at 2.5 ms and 104 x 26 at 1.25 ms (the
//! `reference` preset). Mesh and step are refined together because their errors are not separable: on the paper
//! mesh a 1.25 ms step lowers C4's peak by 7.5% against 5 ms (21.21 to 19.63 Pa), on the graded 52 x 16 mesh
//! halving the 5 ms step moves it by 0.5% (18.29 to 18.20 Pa), so a step ladder on one mesh does not correct
//! another's. `--quick` has no reference run; its
//! converged value is its finest graded mesh's peak, and the report says so.

use super::Run;
use capflow_server::assets::{PresetRow, PresetTable};
use capflow_solver::scene::Preset;
use serde_json::Value;

/// The presets a study runs: all of them, or without `reference` for `--quick` (its 1.25 ms steps on 104 x 26
/// elements would take most of the quick study's two minutes alone).
pub fn presets(quick: bool) -> Vec<Preset> {
    Preset::ALL.into_iter().filter(|p| !quick || *p != Preset::Reference).collect()
}

/// The sweep case of preset `p`: its name and overrides.
pub fn case(p: Preset) -> (String, Value) {
    (format!("preset-{}", p.name()), p.overrides())
}

/// The middle level of the diagonal (see the module docs): its case name and overrides.
pub fn diagonal_middle() -> (String, Value) {
    let mesh = serde_json::json!({
        "elements_along": 52, "elements_across": 13, "refinement": 1, "grading": { "wall_ratio": 4.0 }
    });
    (
        "diagonal-2".into(),
        serde_json::json!({ "numerics.mesh": mesh, "numerics.time_step": { "kind": "fixed", "dt_s": 0.0025 } }),
    )
}

/// The converged peak from the diagonal `draft`, `middle`, `reference` (see the module docs), and the sentence
/// saying how.
pub fn converged_on_the_diagonal(draft: &Run, middle: &Run, reference: &Run) -> (f64, String) {
    let levels = format!(
        "meshes graded 4:1 refined with the step: 26 x 7 at 5 ms, 52 x 13 at 2.5 ms, 104 x 26 at 1.25 ms ({:.4} / \
         {:.4} / {:.4} Pa)",
        draft.peak_dp_pa, middle.peak_dp_pa, reference.peak_dp_pa
    );
    let ok = [draft, middle, reference].iter().all(|r| r.status == "completed");
    match super::richardson(draft.peak_dp_pa, middle.peak_dp_pa, reference.peak_dp_pa).filter(|_| ok) {
        Some((value, order)) => (value, format!("Richardson's estimate from {levels}, observed order {order:.2}")),
        None => (reference.peak_dp_pa, format!("the finest of {levels}, as their differences do not shrink by half")),
    }
}

/// The quick study's stand-in for the converged peak: its finest graded mesh's.
pub fn converged_quick(runs: &[Run]) -> (f64, String) {
    match runs.iter().rfind(|r| r.ladder == "graded") {
        Some(r) => (
            r.peak_dp_pa,
            format!(
                "the quick study's finest graded mesh's peak ({}, 5 ms steps; the full study extrapolates mesh \
                 and step together)",
                r.level
            ),
        ),
        None => (f64::NAN, "no graded mesh".into()),
    }
}

/// The table of the preset runs `runs` (those of ladder `"presets"`) against `converged`.
pub fn table(case: &str, command: String, simulated_s: f64, converged: (f64, String), runs: &[Run]) -> PresetTable {
    let rows = runs
        .iter()
        .filter(|r| r.ladder == "presets")
        .filter_map(|r| {
            let p = Preset::from_name(&r.level)?;
            Some(PresetRow {
                name: p.name().to_string(),
                settings: p.describe(),
                status: r.status.clone(),
                peak_dp_pa: r.peak_dp_pa,
                peak_error_pct: 100.0 * (r.peak_dp_pa / converged.0 - 1.0).abs(),
                wall_time_s: r.wall_time_s,
                wall_s_per_simulated_s: r.wall_time_s / simulated_s,
                peak_heap_mib: r.peak_heap_mib.is_finite().then_some(r.peak_heap_mib),
            })
        })
        .collect();
    PresetTable {
        version: 1,
        case: case.to_string(),
        command,
        simulated_s,
        converged_peak_dp_pa: converged.0,
        converged_from: converged.1,
        presets: rows,
    }
}

/// The Markdown section of the presets.
pub fn report(t: &PresetTable) -> String {
    let mut s = format!(
        "## Presets (`--preset NAME`)\n\nThe converged peak: {:.4} Pa, {}.\n\n| preset | settings | status | peak dp (Pa) | \
         peak error (%) | wall (s) | wall per simulated s (s) | peak heap (MiB) |\n|---|---|---|---|---|---|---|---|\n",
        t.converged_peak_dp_pa, t.converged_from
    );
    for r in &t.presets {
        s.push_str(&format!(
            "| {} | {} | {} | {:.4} | {:.2} | {:.1} | {:.1} | {:.1} |\n",
            r.name,
            r.settings,
            r.status,
            r.peak_dp_pa,
            r.peak_error_pct,
            r.wall_time_s,
            r.wall_s_per_simulated_s,
            r.peak_heap_mib.unwrap_or(f64::NAN)
        ));
    }
    s.push('\n');
    s
}
