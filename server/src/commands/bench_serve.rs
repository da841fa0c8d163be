//! `capflow bench serve`: what the stream costs the solver. One process runs a real server on a loopback port
//! and, for two scenes, the same run with no client, with 1 and 5 clients that read every frame, and with one
//! client that never reads (its receive buffer shrunk so the server's sends block at once). It reports the
//! solver's steps per second (from the run's own wall time) and the frames per second delivered to a client.
//! Configurations are interleaved and repeated; the table shows the fastest of the repeats, the one least
//! disturbed by other load on the machine.

use anyhow::Context;
use capflow_server::app::{self, AppState};
use capflow_server::assets;
use capflow_server::runs::persist::Parameters;
use capflow_server::runs::request::Submission;
use capflow_server::runs::RunManager;
use capflow_server::stream::decode_frame;
use capflow_solver::scene::Scene;
use futures_util::StreamExt;
use std::future::IntoFuture;
use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// The configurations: clients reading every frame, and whether one more client never reads.
const CONFIGS: [(usize, bool); 4] = [(0, false), (1, false), (5, false), (0, true)];

#[derive(Clone, Copy, Debug)]
struct Measure {
    steps: u64,
    solver_wall_s: f64,
    frames_built: u64,
    frames_to_first_client: u64,
}

fn scenes() -> anyhow::Result<Vec<(&'static str, Scene)>> {
    let mut fast: serde_json::Value = serde_json::from_str(assets::NO_CAPSULE_SCENE)?;
    fast["fluid"]["model"] = "stokes".into();
    fast["numerics"]["time_step"] = serde_json::json!({"kind": "fixed", "dt_s": 0.001});
    // Long enough for more frames (about 34 kB each) than the kernel buffers of a client that never reads.
    fast["numerics"]["end_time_s"] = 3.0.into();
    let mut c4: serde_json::Value = serde_json::from_str(assets::C4_SCENE)?;
    c4["numerics"]["end_time_s"] = 0.3.into();
    let parse = |v: serde_json::Value| Scene::from_json_str(&v.to_string()).map_err(|e| anyhow::anyhow!("{e}"));
    Ok(vec![
        ("no capsule, Stokes, fixed dt = 1 ms, 3 s (cheap steps)", parse(fast)?),
        ("C4 (moving capsule), Navier-Stokes, dt = 5 ms, 0.3 s", parse(c4)?),
    ])
}

pub fn serve(repeats: usize) -> anyhow::Result<ExitCode> {
    faer::set_global_parallelism(faer::Par::Seq);
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let dir = std::env::temp_dir().join(format!("capflow-bench-serve-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // One run at a time, so that runs never share the cores.
        let manager = RunManager::open(&dir, 1)?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        tokio::spawn(axum::serve(listener, app::router(AppState::new(manager.clone()))).into_future());
        let scenes = scenes()?;
        outln!(
            "capflow bench serve: one run at a time on its own thread, clients on loopback ({} repeats, fastest shown)\n",
            repeats.max(1)
        );
        let mut best: Vec<Vec<Option<Measure>>> = vec![vec![None; CONFIGS.len()]; scenes.len()];
        for _ in 0..repeats.max(1) {
            for (s, (_, scene)) in scenes.iter().enumerate() {
                for (c, &(readers, stalled)) in CONFIGS.iter().enumerate() {
                    let m = measure(&manager, addr, scene, readers, stalled).await?;
                    let slot = &mut best[s][c];
                    if slot.is_none_or(|b| m.solver_wall_s < b.solver_wall_s) {
                        *slot = Some(m);
                    }
                }
            }
        }
        outln!(
            "| scene | clients | steps | solver wall s | steps/s | vs no client | frames built | frames/s to one client |"
        );
        outln!("|---|---|---|---|---|---|---|---|");
        for (s, (name, _)) in scenes.iter().enumerate() {
            let base = best[s][0].map(|m| m.steps as f64 / m.solver_wall_s).unwrap_or(f64::NAN);
            for (c, &(readers, stalled)) in CONFIGS.iter().enumerate() {
                let Some(m) = best[s][c] else { continue };
                let rate = m.steps as f64 / m.solver_wall_s;
                let clients = if stalled { "1 that never reads".to_string() } else { readers.to_string() };
                let delivered = if readers > 0 {
                    format!("{:.1}", m.frames_to_first_client as f64 / m.solver_wall_s)
                } else {
                    "-".to_string()
                };
                outln!(
                    "| {name} | {clients} | {} | {:.2} | {rate:.1} | {:.3} | {} | {delivered} |",
                    m.steps,
                    m.solver_wall_s,
                    rate / base,
                    m.frames_built
                );
            }
        }
        outln!(
            "\nframes/s to one client: binary frames received by the first reading client over the solver's wall \
             time (at most 30 are built per second, plus the first and the last)."
        );
        let _ = std::fs::remove_dir_all(&dir);
        Ok(ExitCode::SUCCESS)
    })
}

async fn measure(
    manager: &RunManager,
    addr: SocketAddr,
    scene: &Scene,
    readers: usize,
    stalled: bool,
) -> anyhow::Result<Measure> {
    let submission = Submission { scene: scene.clone(), name: "bench".into(), parameters: Parameters::of(scene) };
    let info = manager.submit(submission)?;
    let url = format!("ws://{addr}/api/runs/{}/stream", info.id);
    let never_reads = if stalled { Some(connect_without_reading(addr, &url).await?) } else { None };
    let clients: Vec<_> = (0..readers).map(|_| tokio::spawn(read_every_frame(url.clone()))).collect();
    let run = manager.get(&info.id)?;
    run.wait_until_final(Duration::from_secs(3600)).await;
    let mut frames_to_first_client = 0;
    for (k, client) in clients.into_iter().enumerate() {
        let frames = client.await??;
        if k == 0 {
            frames_to_first_client = frames;
        }
    }
    drop(never_reads);
    let frames_built = run.frames().borrow().as_ref().map_or(0, |f| f.seq + 1);
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(run.dir().join("summary.json"))?)?;
    let solver_wall_s = summary["wall_time_s"].as_f64().context("summary without wall_time_s")?;
    let m = Measure { steps: run.info().steps, solver_wall_s, frames_built, frames_to_first_client };
    manager.delete(&info.id)?;
    Ok(m)
}

/// Reads the stream to the run's final status; returns the number of frames received.
async fn read_every_frame(url: String) -> anyhow::Result<u64> {
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await?;
    let mut frames = 0;
    while let Some(message) = ws.next().await {
        match message? {
            Message::Binary(bytes) => {
                if frames == 0 {
                    decode_frame(&bytes).map_err(|e| anyhow::anyhow!("a bad frame: {e}"))?;
                }
                frames += 1;
            }
            Message::Text(text) => {
                let v: serde_json::Value = serde_json::from_str(&text)?;
                let status = v["status"].as_str().unwrap_or("");
                if v["type"] == "status" && !matches!(status, "queued" | "running" | "paused" | "stopping") {
                    break;
                }
            }
            _ => {}
        }
    }
    Ok(frames)
}

/// A websocket client with a 4 kB receive buffer that never reads after the handshake.
async fn connect_without_reading(
    addr: SocketAddr,
    url: &str,
) -> anyhow::Result<tokio_tungstenite::WebSocketStream<tokio::net::TcpStream>> {
    let socket = tokio::net::TcpSocket::new_v4()?;
    socket.set_recv_buffer_size(4096)?;
    let stream = socket.connect(addr).await?;
    let (ws, _) = tokio_tungstenite::client_async(url, stream).await?;
    Ok(ws)
}
