//! # capflow-solver
//!
//! Soft capsules squeezing through a constricted micro-channel: incompressible Navier-Stokes by Q2/P1disc finite
//! elements on a mapped quadrilateral mesh, coupled by the immersed boundary method to elastic membranes
//! (Roca, Menezes and Carvalho; Boffi and Gastaldi's finite-element IBM: the membrane force enters through the
//! test functions, no regularised delta).
//!
//! Data flows one way: [`scene`] (the JSON file) -> [`plan`] (the effects it calls for) -> the problem
//! ([`mesh`], [`fem`], [`fluid`]) -> [`run::Simulation::step`] -> observers ([`output`]).
//!
//! ```no_run
//! use capflow_solver::{run::Simulation, scene::Scene, output::RunFolder};
//! let scene = Scene::from_json_str(&std::fs::read_to_string("assets/scenes/no-capsule.json").unwrap()).unwrap();
//! let mut sim = Simulation::new(scene);
//! let mut folder = RunFolder::new("out/no-capsule", false, 0.01);
//! let outcome = sim.run(&mut [&mut folder], None);
//! println!("{:?}: peak dp {} Pa", outcome.status, outcome.peak_pressure_drop_pa);
//! ```
//!
//! Units: SI everywhere inside the solver; the scene and the logs use millimetres and seconds and say so in
//! every name.

// Element kernels index several arrays (shape values, gradients, local matrices) by the same local node or
// component number; iterator chains would hide the formulas.
#![allow(clippy::needless_range_loop)]

pub mod coupling;
pub mod fem;
pub mod fluid;
pub mod geometry;
pub mod linalg;
pub mod membrane;
pub mod mesh;
pub mod output;
pub mod plan;
pub mod run;
pub mod scene;
