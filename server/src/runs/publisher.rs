//! The observer that connects a simulation to its run: it records the progress after every step, builds and
//! publishes a frame at most [`FRAMES_PER_S`] times a second (plus the first and the last), keeps one per frame
//! interval of simulated time on disk ([`super::history`]), and holds the solver thread while the run is paused,
//! its checkpoint written first so that a restart meanwhile can resume it where it waits.

use super::{Frame, Progress, Run};
use crate::stream::simulation_frame;
use capflow_solver::run::{Observer, RunOutcome, Simulation, StepRecord, CHECKPOINT_FILE};
use std::time::{Duration, Instant};

/// The most frames built per second of wall time; more would only be dropped by the clients' screens.
pub const FRAMES_PER_S: f64 = 30.0;

/// Frames and progress of one run.
pub struct Publisher<'a> {
    run: &'a Run,
    seq: u64,
    last_frame: Option<Instant>,
    /// The step of the last frame published.
    framed_step: Option<u64>,
    step: u64,
    pressure_drop_pa: f64,
    progress: Progress,
}

impl<'a> Publisher<'a> {
    /// The publisher of `run`.
    pub fn new(run: &'a Run) -> Self {
        Publisher {
            run,
            seq: 0,
            last_frame: None,
            framed_step: None,
            step: 0,
            pressure_drop_pa: 0.0,
            progress: Progress::default(),
        }
    }

    /// Builds the frame of the simulation's state; publishes it when `live`, keeps it in the run's history when
    /// the history wants it (`last` for the run's final frame).
    fn frame(&mut self, sim: &Simulation, status: &str, live: bool, last: bool) {
        let keep = self.run.history_wants(sim.time(), last);
        if !live && !keep {
            return;
        }
        let bytes = simulation_frame(sim, self.seq, self.step, self.pressure_drop_pa, status);
        let frame = Frame { seq: self.seq, time_s: sim.time(), bytes };
        self.seq += 1;
        if keep {
            self.run.keep(&frame);
        }
        if live {
            self.run.publish(frame);
            self.last_frame = Some(Instant::now());
            self.framed_step = Some(self.step);
        }
    }

    fn publish(&mut self, sim: &Simulation, status: &str) {
        self.frame(sim, status, true, false);
    }
}

impl Observer for Publisher<'_> {
    fn started(&mut self, sim: &Simulation) -> std::io::Result<()> {
        self.publish(sim, "running");
        Ok(())
    }

    fn step(&mut self, sim: &Simulation, r: &StepRecord) -> std::io::Result<()> {
        self.step = r.step;
        self.pressure_drop_pa = r.pressure_drop_pa;
        // The solver's own record of the peak, the one the log's summary has too.
        let (peak_pressure_drop_pa, peak_time_s) = sim.peak_pressure_drop().unwrap_or((0.0, 0.0));
        self.progress = Progress { time_s: r.time_s, steps: r.step, peak_pressure_drop_pa, peak_time_s };
        self.run.record_progress(self.progress);
        let interval = Duration::from_secs_f64(1.0 / FRAMES_PER_S);
        // The last step's frame is left to `finished`, which gives it the final status.
        if !sim.is_finished() {
            let live = self.last_frame.is_none_or(|t| t.elapsed() >= interval);
            self.frame(sim, "running", live, false);
        }
        if self.run.is_pause_requested() {
            // The page shows the state the run is paused in.
            if self.framed_step != Some(self.step) {
                self.publish(sim, "paused");
            }
            // The run folder's checkpoint may be seconds older; this one is where the run waits.
            if !self.run.is_deleted() {
                if let Err(e) = sim.checkpoint().write(&self.run.dir().join(CHECKPOINT_FILE)) {
                    tracing::warn!("cannot write the checkpoint of the paused run {}: {e}", self.run.id);
                }
            }
            self.run.wait_while_paused(self.progress);
        }
        Ok(())
    }

    /// The last frame, with the final status; it repeats the time of the frame before only when the run was
    /// stopped or failed just after a frame.
    fn finished(&mut self, sim: &Simulation, outcome: &RunOutcome) -> std::io::Result<()> {
        self.frame(sim, crate::stream::final_status(outcome.status), true, true);
        Ok(())
    }
}
