//! The finite elements: quadrature rules, the Q2/P1disc reference element with its isoparametric map, and
//! assembly into a fixed sparsity pattern.

pub mod assembly;
pub mod element;
pub mod quadrature;

pub use assembly::{RowMatrix, SparsityPattern, SymmetricElimination};
pub use element::{map_point, MappedPoint, PressureBasis, P1_MODES, Q2_NODES};
pub use quadrature::SquareRule;
