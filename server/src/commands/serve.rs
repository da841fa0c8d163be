//! `capflow serve`: the page and the API. In order: the state (the run manager over the data directory, which
//! queues again the runs that were waiting), the router, the bind, the URL on stdout, case C4 started when the
//! data directory has no runs yet, then serving until Ctrl-C or SIGTERM, when the runs are stopped (their
//! summaries say so) and the open streams closed (code 1001) before the process ends.

use crate::cli::ServeArgs;
use anyhow::Context;
use capflow_server::app::{self, AppState};
use capflow_server::assets;
use capflow_server::guard;
use capflow_server::runs::request::parse_submission;
use capflow_server::runs::RunManager;
use std::process::ExitCode;
use std::time::Duration;

/// How long the shutdown waits for the open streams to send their Close frame; only a client that does not read
/// takes longer than a few ms.
const STREAMS_CLOSE_WAIT: Duration = Duration::from_secs(2);

pub fn serve(args: ServeArgs) -> anyhow::Result<ExitCode> {
    if !args.addr.is_loopback() && !args.allow_remote {
        eprintln!(
            "error: {} is not a loopback address: anyone who reaches it could start runs on this machine; add \
             --allow-remote to bind it anyway",
            args.addr
        );
        return Ok(ExitCode::from(2));
    }
    if !args.allowed_hosts.is_empty() && !args.allow_remote {
        eprintln!("error: --allowed-host only applies with --allow-remote (on loopback the server answers to loopback names only)");
        return Ok(ExitCode::from(2));
    }
    if let Some(bad) = args.allowed_hosts.iter().find(|h| !guard::Policy::is_host_name(h)) {
        eprintln!("error: --allowed-host {bad:?}: give a host name or IP address without a scheme, path or port");
        return Ok(ExitCode::from(2));
    }
    if !(args.max_data_gb.is_finite() && args.max_data_gb > 0.0) {
        eprintln!("error: --max-data-gb {}: give a size in GB greater than 0", args.max_data_gb);
        return Ok(ExitCode::from(2));
    }
    if !args.addr.is_loopback() {
        tracing::warn!("binding {}: the API is open to every machine that reaches it (--allow-remote)", args.addr);
    }
    if args.allow_remote && args.allowed_hosts.is_empty() {
        tracing::warn!("any Host name is answered (--allow-remote without --allowed-host): DNS rebinding is possible");
    }
    // Each run has a thread of its own, and runs share the cores: the LU must not start threads of its own.
    faer::set_global_parallelism(faer::Par::Seq);
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let max_runs = args.max_runs.unwrap_or(cores);
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let manager = RunManager::open(&args.data_dir, max_runs)
            .with_context(|| format!("cannot open the data directory {}", args.data_dir.display()))?
            .with_max_data_gb(args.max_data_gb);
        let state = AppState::new(manager.clone());
        let router = app::router(state.clone());
        let listener = tokio::net::TcpListener::bind((args.addr, args.port))
            .await
            .with_context(|| format!("cannot bind {}:{}", args.addr, args.port))?;
        let addr = listener.local_addr()?;
        let policy = guard::Policy::new(addr, args.allow_remote, args.allowed_hosts.clone());
        outln!("capflow serving on http://{addr}/");
        tracing::info!(
            "data directory {} (at most {} GB), at most {max_runs} runs at once",
            args.data_dir.display(),
            args.max_data_gb
        );
        // On the first start only: a data folder that has runs keeps them as they are.
        if !args.no_default_run && manager.list().is_empty() {
            let c4 = parse_submission(assets::C4_SCENE).map_err(|e| anyhow::anyhow!("the C4 scene: {:?}", e.errors))?;
            match manager.submit(c4) {
                Ok(run) => tracing::info!("started case C4 as {}", run.id),
                Err(e) => tracing::warn!("case C4 not started: {e}"),
            }
        }
        tokio::select! {
            served = guard::serve(listener, router, policy) => served.context("the server stopped")?,
            () = shutdown_signal() => tracing::info!("shutting down: stopping the runs"),
        }
        tokio::task::spawn_blocking(move || manager.shutdown(Duration::from_secs(10))).await?;
        // The streams have sent the runs' final status; now their Close frames.
        let open = state.close_streams(STREAMS_CLOSE_WAIT).await;
        if open > 0 {
            tracing::warn!("{open} streams did not close within {STREAMS_CLOSE_WAIT:?}");
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// Ctrl-C, or SIGTERM on Unix.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = terminate => {}
    }
}
