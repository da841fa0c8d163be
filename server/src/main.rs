//! `capflow`: the command line and the web server over the capflow solver.
//!
//! The binary is thin: it parses the command line, reads scenes, and hands them to the libraries (the solver,
//! and `capflow_server` for `serve`). Errors are reported in words with a non-zero exit code; nothing panics on
//! bad input. With no subcommand it serves the page (`capflow serve`).

#[macro_use]
mod stdout;
mod alloc;
mod cli;
mod commands;

use clap::Parser;

#[global_allocator]
static GLOBAL: alloc::CountingAllocator = alloc::CountingAllocator;

/// Mesa's software renderers print an error on every adapter search without a runtime directory (a batch job, a
/// container, CI): a private one is made for them, before any thread starts.
fn runtime_dir() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("capflow-runtime-{}", std::process::id()));
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        if std::fs::DirBuilder::new().mode(0o700).create(&dir).is_err() && !dir.is_dir() {
            return;
        }
    }
    // SAFETY: the process has one thread yet.
    unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
}

fn main() -> std::process::ExitCode {
    runtime_dir();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "capflow=info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = cli::Cli::parse();
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
