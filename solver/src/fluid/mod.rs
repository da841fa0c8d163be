//! Incompressible flow: the paper's eqs. (1), (2), (7)-(9) by Q2/P1disc finite elements.
//!
//! * [`problem`]: the discrete problem, its operators and boundary values, and the outputs (pressure drop,
//!   flow rate, divergence moments).
//! * [`boundary`]: the inflow profile with its ramp, moving walls, the do-nothing outlet.
//! * [`solve`]: one steady solve or one implicit time step (Stokes, Oseen, Newton).
//! * [`time`]: variable-step BDF2, its predictor and error estimate, the step controller.
//! * [`norms`]: error norms against an exact solution, for verification.

pub mod boundary;
pub mod norms;
pub mod problem;
pub mod solve;
pub mod time;

pub use boundary::{BoundaryData, ChannelFlow};
pub use problem::{Convection, FluidParameters, FluidProblem};
pub use solve::{FluidSolver, NonlinearSettings, SolveError, SolveReport, StepSystem};
