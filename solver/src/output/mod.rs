//! What a run leaves behind: the run log (CSV, one row per step, flushed as it goes), the summary (JSON), and
//! the VTK series for ParaView. Each is an [`crate::run::Observer`], so the solver never knows who watches.

pub mod log;
pub mod vtk;

pub use log::{LogRow, LogTable, RunFolder, Summary};
