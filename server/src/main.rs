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

fn main() -> std::process::ExitCode {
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
