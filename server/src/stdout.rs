//! The commands' output on stdout, where a reader that has gone (`capflow check X | head -1`) is the end of the
//! output rather than a panic: `println!` panics when the write fails, and Rust ignores SIGPIPE, so a closed
//! pipe is a failed write. SIGPIPE is left ignored on purpose: `capflow serve` writes to sockets, where a
//! client that disconnects must be an error on that connection, not the end of the server.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once stdout has failed; nothing more is written to it.
static CLOSED: AtomicBool = AtomicBool::new(false);

/// Writes `args` and a newline to stdout and flushes. Once a write has failed (a closed pipe, or any other
/// error, which is reported once on stderr) this and every later call write nothing, so a command goes on with
/// its work (a run still writes its folder) and exits with its own code.
pub fn line(args: std::fmt::Arguments) {
    if CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    let written = out.write_fmt(args).and_then(|()| out.write_all(b"\n")).and_then(|()| out.flush());
    if let Err(e) = written {
        CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            // Not the reader going away: say so, but a command's results are in its files, so go on.
            let _ = writeln!(std::io::stderr(), "warning: cannot write to stdout ({e}); output stops here");
        }
    }
}

/// `println!` for the commands' results: the same arguments, through [`line`], so a closed stdout ends the
/// output instead of panicking.
macro_rules! outln {
    () => {
        $crate::stdout::line(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::stdout::line(format_args!($($arg)*))
    };
}
