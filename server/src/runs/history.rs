//! The frames a run keeps on disk, so that the page can play back a run that has ended, or go back in one that
//! runs, after a restart too.
//!
//! The live stream sends the latest frame only (at most [`super::publisher::FRAMES_PER_S`] a second of wall
//! time); the history keeps one frame per `output.frame_interval_s` of simulated time (the scene's own interval,
//! 10 ms for the Table 1 scenes), the first and the last, in `frames.bin` in the run folder: each frame as the
//! stream sends it (`crate::stream`), behind its length as a `u32` (little-endian). The file is only appended
//! to, and is read back at start-up by walking the lengths; a frame cut short by a crash is dropped and the file
//! cut back to the last whole one.
//!
//! *What it costs*: a frame is 12 bytes per mesh node (pressure and two velocity components, `f32`), 12 per element
//! (its own linear pressure), 12 per membrane point (its position and its segment's tension) and a header of about 2 kB: 45 kB on the paper mesh, so C4's
//! second of flow keeps 101 frames, 4.6 MB.
//! Each run has a budget ([`FRAME_BUDGET_BYTES`]): when the first frame shows that one per interval to the end time
//! would not fit in nine tenths of it, the interval is widened to fit, so a long run on a fine mesh keeps frames
//! evenly over its whole time, more thinly, and never passes the budget. The data folder's limit counts a run's
//! frames before it is accepted ([`frames_bytes`]).

use super::Frame;
use crate::stream::frame_time;
use bytes::Bytes;
use serde::Serialize;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The file of a run's frames, in its folder.
pub const FRAMES_FILE: &str = "frames.bin";

/// The most bytes of frames one run keeps (200 MB): C4's second on paper-x4 (16 times the paper mesh's nodes,
/// 0.66 MB a frame) keeps one frame every 10 ms, 67 MB.
pub const FRAME_BUDGET_BYTES: u64 = 200_000_000;

/// One kept frame, as `GET /api/runs/{id}/frames` lists it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrameEntry {
    /// Its place in the history, from 0 (what `GET /api/runs/{id}/frames/{index}` asks for).
    pub index: usize,
    /// Simulated time (s).
    pub time_s: f64,
    /// Accepted steps by then.
    pub step: u64,
    /// Size of the frame (bytes).
    pub bytes: u64,
}

/// A run's kept frames: the file, and where each frame is in it.
#[derive(Debug)]
pub struct FrameHistory {
    path: PathBuf,
    /// Each frame's entry and its offset in the file (after its length).
    entries: Vec<(FrameEntry, u64)>,
    /// The file's length (bytes).
    len: u64,
    budget: u64,
    /// The scene's frame interval (s).
    base_interval_s: f64,
    /// The run's end time (s).
    end_time_s: f64,
}

impl FrameHistory {
    /// The history in `dir` (empty when there is none yet) of a run to `end_time_s`, for frames every `interval_s`
    /// of simulated time (or more, to fit) and at most `budget` bytes. A frame cut short at the end of the file is
    /// dropped, and the file cut back.
    ///
    /// # Errors
    /// When the file exists but cannot be read or cut back.
    pub fn open(dir: &Path, interval_s: f64, end_time_s: f64, budget: u64) -> io::Result<Self> {
        Self::scan(dir, interval_s, end_time_s, budget, true)
    }

    /// The whole frames in `dir`'s history, for reading only: a frame being written at the end is left out and
    /// the file is not touched (another process may be appending to it).
    ///
    /// # Errors
    /// When the file exists but cannot be read.
    pub fn read_only(dir: &Path) -> io::Result<Self> {
        Self::scan(dir, 0.0, 0.0, u64::MAX, false)
    }

    fn scan(dir: &Path, interval_s: f64, end_time_s: f64, budget: u64, cut: bool) -> io::Result<Self> {
        let path = dir.join(FRAMES_FILE);
        let mut history =
            FrameHistory { path, entries: Vec::new(), len: 0, budget, base_interval_s: interval_s, end_time_s };
        let mut file = match File::open(&history.path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(history),
            file => file?,
        };
        let end = file.metadata()?.len();
        let mut at = 0u64;
        while at + 4 <= end {
            let mut len = [0u8; 4];
            file.seek(SeekFrom::Start(at))?;
            file.read_exact(&mut len)?;
            let n = u64::from(u32::from_le_bytes(len));
            if at + 4 + n > end {
                break;
            }
            // The header only: its length, then the JSON.
            let mut head = vec![0u8; (n as usize).min(64 * 1024)];
            file.read_exact(&mut head)?;
            let Some((time_s, step)) = frame_time(&head) else { break };
            let index = history.entries.len();
            history.entries.push((FrameEntry { index, time_s, step, bytes: n }, at + 4));
            at += 4 + n;
        }
        if cut && at != end {
            OpenOptions::new().write(true).open(&history.path)?.set_len(at)?;
        }
        history.len = at;
        Ok(history)
    }

    /// The frames kept, in time order.
    pub fn entries(&self) -> Vec<FrameEntry> {
        self.entries.iter().map(|e| e.0).collect()
    }

    /// The bytes of frames kept.
    pub fn bytes(&self) -> u64 {
        self.len
    }

    /// The budget (bytes).
    pub fn budget(&self) -> u64 {
        self.budget
    }

    /// The interval between kept frames (s): the scene's, or, when one frame per interval to the end time would
    /// take more than nine tenths of the budget (judged by the first frame's size), the interval that fits.
    pub fn interval_s(&self) -> f64 {
        match self.entries.first() {
            None => self.base_interval_s,
            Some((first, _)) => {
                let fitted = self.end_time_s * (first.bytes + 4) as f64 / (0.9 * self.budget as f64);
                self.base_interval_s.max(fitted)
            }
        }
    }

    /// Whether a frame at `time_s` is to be kept: the first, and then one per interval. `last` frames (the end of
    /// a run) are kept whenever they fit in the budget.
    pub fn wants(&self, time_s: f64, last: bool) -> bool {
        match self.entries.last() {
            None => true,
            // A steady run's solved frame comes at the time of its first; it is kept beside it.
            Some((e, _)) if last => time_s >= e.time_s,
            // Within a millionth of the interval, as the steps' times carry round-off.
            Some((e, _)) => time_s >= e.time_s + self.interval_s() * (1.0 - 1e-6),
        }
    }

    /// Drops the frames after `time_s` (a run resumed from a checkpoint older than its last frame goes on from
    /// there).
    ///
    /// # Errors
    /// When the file cannot be cut back.
    pub fn truncate_after(&mut self, time_s: f64) -> io::Result<()> {
        let keep = self.entries.iter().take_while(|e| e.0.time_s <= time_s).count();
        if keep == self.entries.len() {
            return Ok(());
        }
        let at = self.entries[keep].1 - 4;
        OpenOptions::new().write(true).open(&self.path)?.set_len(at)?;
        self.entries.truncate(keep);
        self.len = at;
        Ok(())
    }

    /// Appends `frame` unless it would pass the budget; returns whether it was kept.
    ///
    /// # Errors
    /// When the file cannot be written; the history is then as it was.
    pub fn append(&mut self, frame: &Frame) -> io::Result<bool> {
        let n = frame.bytes.len() as u64;
        if self.len + 4 + n > self.budget || n > u64::from(u32::MAX) {
            return Ok(false);
        }
        let mut file = OpenOptions::new().create(true).append(true).open(&self.path)?;
        let mut record = Vec::with_capacity(4 + frame.bytes.len());
        record.extend_from_slice(&(n as u32).to_le_bytes());
        record.extend_from_slice(&frame.bytes);
        if let Err(e) = file.write_all(&record) {
            // Whatever part was written is cut off again, so the file stays a list of whole frames.
            let _ = file.set_len(self.len);
            return Err(e);
        }
        let step = frame_time(&frame.bytes).map_or(0, |t| t.1);
        let index = self.entries.len();
        self.entries.push((FrameEntry { index, time_s: frame.time_s, step, bytes: n }, self.len + 4));
        self.len += 4 + n;
        Ok(true)
    }

    /// The index of the kept frame nearest in time to `time_s` (the later of two as near), or the last frame
    /// without a time; `None` without frames.
    pub fn nearest(&self, time_s: Option<f64>) -> Option<usize> {
        let Some(t) = time_s else { return self.entries.len().checked_sub(1) };
        self.entries
            .iter()
            .map(|e| e.0)
            .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()).then(b.index.cmp(&a.index)))
            .map(|e| e.index)
    }

    /// The frame at `index`, as the stream sends it; `None` past the end.
    ///
    /// # Errors
    /// When the file cannot be read.
    pub fn read(&self, index: usize) -> io::Result<Option<Bytes>> {
        let Some(&(entry, offset)) = self.entries.get(index) else { return Ok(None) };
        let mut file = File::open(&self.path)?;
        file.seek(SeekFrom::Start(offset))?;
        let mut bytes = vec![0u8; entry.bytes as usize];
        file.read_exact(&mut bytes)?;
        Ok(Some(Bytes::from(bytes)))
    }
}

/// The observer that keeps a run's frames on disk without a server (`capflow run`): the first, one per frame
/// interval and the last, as the server's runs keep them, so that `capflow render` and the reports can draw any
/// run. A frame that cannot be written ends the history with a warning; the run goes on.
pub struct FrameKeeper {
    history: Option<FrameHistory>,
    seq: u64,
    step: u64,
    pressure_drop_pa: f64,
}

impl FrameKeeper {
    /// The keeper of run folder `dir` for `sim`: a history started afresh for a new run (`resumed` false: the
    /// frames of an earlier run in the folder are removed), or cut back to the simulation's time for a resumed one.
    ///
    /// # Errors
    /// When the old file cannot be removed or read.
    pub fn open(dir: &Path, sim: &capflow_solver::run::Simulation, resumed: bool) -> io::Result<Self> {
        if !resumed {
            match std::fs::remove_file(dir.join(FRAMES_FILE)) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
                _ => {}
            }
        }
        std::fs::create_dir_all(dir)?;
        let mut history = FrameHistory::open(dir, sim.plan.frame_interval_s, sim.end_time(), FRAME_BUDGET_BYTES)?;
        history.truncate_after(sim.time())?;
        Ok(FrameKeeper { history: Some(history), seq: 0, step: 0, pressure_drop_pa: 0.0 })
    }

    /// The bytes of frames kept so far.
    pub fn bytes(&self) -> u64 {
        self.history.as_ref().map_or(0, FrameHistory::bytes)
    }

    fn keep(&mut self, sim: &capflow_solver::run::Simulation, status: &str, last: bool) {
        let Some(history) = self.history.as_mut() else { return };
        if !history.wants(sim.time(), last) {
            return;
        }
        let bytes = crate::stream::simulation_frame(sim, self.seq, self.step, self.pressure_drop_pa, status);
        self.seq += 1;
        if let Err(e) = history.append(&Frame { seq: self.seq, time_s: sim.time(), bytes }) {
            eprintln!("capflow: warning: cannot write {}, no more frames are kept: {e}", history.path.display());
            self.history = None;
        }
    }
}

impl capflow_solver::run::Observer for FrameKeeper {
    fn started(&mut self, sim: &capflow_solver::run::Simulation) -> io::Result<()> {
        self.keep(sim, "running", false);
        Ok(())
    }

    fn step(&mut self, sim: &capflow_solver::run::Simulation, r: &capflow_solver::run::StepRecord) -> io::Result<()> {
        self.step = r.step;
        self.pressure_drop_pa = r.pressure_drop_pa;
        // The last step's frame is left to `finished`, which gives it the final status.
        if !sim.is_finished() {
            self.keep(sim, "running", false);
        }
        Ok(())
    }

    fn finished(
        &mut self,
        sim: &capflow_solver::run::Simulation,
        outcome: &capflow_solver::run::RunOutcome,
    ) -> io::Result<()> {
        self.keep(sim, crate::stream::final_status(outcome.status), true);
        Ok(())
    }
}

/// The bytes of frames a run of `frames` frames of `frame_bytes` each would keep: at most the budget.
pub fn frames_bytes(frames: f64, frame_bytes: f64) -> f64 {
    (frames * (frame_bytes + 4.0)).min(FRAME_BUDGET_BYTES as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::{encode_frame, FrameHeader};

    fn frame(time_s: f64, values: usize) -> Frame {
        let header = FrameHeader { time_s, step: (time_s * 1000.0) as u64, ..FrameHeader::default() };
        Frame { seq: 0, time_s, bytes: encode_frame(header, &[("pressure_pa", &vec![1.5; values])]) }
    }

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("capflow-history-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn frames_are_kept_once_per_interval_and_read_back_after_a_restart() {
        let dir = temp("interval");
        let mut h = FrameHistory::open(&dir, 0.01, 1.0, FRAME_BUDGET_BYTES).unwrap();
        let mut kept = Vec::new();
        for k in 0..=100 {
            let t = k as f64 * 0.004; // a frame offered every 4 ms, one kept every 10 ms: at 0, 12, 24, ... ms
            if h.wants(t, k == 100) && h.append(&frame(t, 10)).unwrap() {
                kept.push(t);
            }
        }
        let times: Vec<f64> = h.entries().iter().map(|e| e.time_s).collect();
        assert_eq!(times, kept);
        assert_eq!(times.len(), 35, "{times:?}"); // 0, 0.012, ..., 0.396 every 12 ms, and the last at 0.4
        assert!(times.windows(2).take(33).all(|w| (w[1] - w[0] - 0.012).abs() < 1e-12), "{times:?}");
        assert_eq!(*times.last().unwrap(), 0.4);
        // Read back from disk: the same entries, and each frame's bytes as they were appended.
        let again = FrameHistory::open(&dir, 0.01, 1.0, FRAME_BUDGET_BYTES).unwrap();
        assert_eq!(again.entries(), h.entries());
        let third = again.read(2).unwrap().unwrap();
        assert_eq!(third, frame(times[2], 10).bytes);
        assert_eq!(again.read(35).unwrap(), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_frame_cut_short_is_dropped_and_a_resumed_run_goes_on_from_its_checkpoint() {
        let dir = temp("torn");
        let mut h = FrameHistory::open(&dir, 0.01, 1.0, FRAME_BUDGET_BYTES).unwrap();
        for k in 0..5 {
            h.append(&frame(k as f64 * 0.01, 10)).unwrap();
        }
        let whole = h.bytes();
        // A crash in the middle of the sixth frame.
        let mut f = OpenOptions::new().append(true).open(dir.join(FRAMES_FILE)).unwrap();
        f.write_all(&frame(0.05, 10).bytes[..30]).unwrap();
        drop(f);
        let mut h = FrameHistory::open(&dir, 0.01, 1.0, FRAME_BUDGET_BYTES).unwrap();
        assert_eq!((h.entries().len(), h.bytes()), (5, whole));
        assert_eq!(std::fs::metadata(dir.join(FRAMES_FILE)).unwrap().len(), whole);
        // Resumed from a checkpoint at t = 0.025 s: the frames after it go; the next is kept at once.
        h.truncate_after(0.025).unwrap();
        assert_eq!(h.entries().iter().map(|e| e.time_s).collect::<Vec<_>>(), [0.0, 0.01, 0.02]);
        assert!(h.wants(0.03, false) && h.append(&frame(0.03, 10)).unwrap());
        let again = FrameHistory::open(&dir, 0.01, 1.0, FRAME_BUDGET_BYTES).unwrap();
        assert_eq!(again.entries().iter().map(|e| e.time_s).collect::<Vec<_>>(), [0.0, 0.01, 0.02, 0.03]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_run_whose_frames_would_not_fit_keeps_them_more_thinly_over_its_whole_time() {
        let dir = temp("budget");
        let size = frame(0.0, 100).bytes.len() as u64 + 4;
        let budget = 40 * size;
        // 10 s at the scene's 10 ms would be 1000 frames; 36 fit in nine tenths of the budget.
        let mut h = FrameHistory::open(&dir, 0.01, 10.0, budget).unwrap();
        let steps = 10_000;
        for k in 0..=steps {
            let t = k as f64 * 0.001;
            if h.wants(t, k == steps) {
                h.append(&frame(t, 100)).unwrap();
            }
        }
        assert!(h.bytes() <= budget, "{} of {budget}", h.bytes());
        assert!((h.interval_s() - 10.0 / 36.0).abs() < 1e-12, "{}", h.interval_s());
        let times: Vec<f64> = h.entries().iter().map(|e| e.time_s).collect();
        // Evenly, every 278 ms (the next millisecond offered), to the end.
        assert!(times.windows(2).take(times.len() - 2).all(|w| (w[1] - w[0] - 0.278).abs() < 1e-9), "{times:?}");
        assert_eq!((times.len(), *times.last().unwrap()), (37, 10.0), "{times:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
