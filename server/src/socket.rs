//! One websocket connection to a run's stream: the mesh once, then the latest frame and every later one, and a
//! status message whenever the run's state (or place in the queue) changes.
//!
//! The socket is split into a send task and a receive task; when one ends (the client closed, or a send
//! failed) the other is aborted. The send task reads the run's latest-value channels, so a client that reads
//! slowly skips frames and one that never reads only blocks its own task: the solver never waits for it. When
//! the server shuts down, the send task sends what is pending (the runs' last frames and final status first),
//! then a Close frame, code 1001 (going away), and the connection ends.

use crate::runs::{Run, RunInfo};
use axum::extract::ws::{close_code, CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use std::sync::Arc;
use tokio::sync::watch;

/// The reason of the Close frame sent when the server shuts down.
pub const SHUTDOWN_REASON: &str = "the server is shutting down";

/// A status message: `{"type": "status", "run": id, ...RunInfo}`.
#[derive(Serialize)]
struct StatusMessage {
    #[serde(rename = "type")]
    kind: &'static str,
    run: String,
    #[serde(flatten)]
    info: RunInfo,
}

fn status_message(run: &Run) -> Option<Message> {
    let info = run.info();
    let text = serde_json::to_string(&StatusMessage { kind: "status", run: info.id.clone(), info }).ok()?;
    Some(Message::Text(text.into()))
}

/// Serves one client until it closes the connection, or `closing` turns true (the server shuts down).
pub async fn stream(socket: WebSocket, run: Arc<Run>, mut closing: watch::Receiver<bool>) {
    let (mut tx, mut rx) = socket.split();
    let mut send = tokio::spawn(async move {
        let mesh_run = run.clone();
        let mesh = tokio::task::spawn_blocking(move || mesh_run.mesh_message()).await.ok().flatten();
        let first = match mesh.map(Utf8Bytes::try_from) {
            Some(Ok(text)) => Message::Text(text),
            _ => Message::Text(
                format!(r#"{{"type":"error","run":"{}","message":"the run's scene cannot be read"}}"#, run.id).into(),
            ),
        };
        if tx.send(first).await.is_err() {
            return;
        }
        let mut frames = run.frames();
        let mut status = run.status();
        // The current frame at once (if there is one yet), then the current status.
        let current = frames.borrow_and_update().clone();
        if let Some(frame) = current {
            if tx.send(Message::Binary(frame.bytes)).await.is_err() {
                return;
            }
        }
        status.borrow_and_update();
        if let Some(m) = status_message(&run) {
            if tx.send(m).await.is_err() {
                return;
            }
        }
        loop {
            // Frames first: the last frame of a run goes out before its final status.
            let message = tokio::select! {
                biased;
                changed = frames.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    let frame = frames.borrow_and_update().clone();
                    frame.map(|f| Message::Binary(f.bytes))
                }
                changed = status.changed() => {
                    if changed.is_err() {
                        break;
                    }
                    status.borrow_and_update();
                    status_message(&run)
                }
                // (The borrow `wait_for` returns is not `Send`: dropped at once.)
                () = async { drop(closing.wait_for(|&c| c).await) } => {
                    let frame = CloseFrame { code: close_code::AWAY, reason: SHUTDOWN_REASON.into() };
                    let _ = tx.send(Message::Close(Some(frame))).await;
                    break;
                }
            };
            if let Some(m) = message {
                if tx.send(m).await.is_err() {
                    break;
                }
            }
        }
    });
    let mut recv = tokio::spawn(async move {
        while let Some(Ok(message)) = rx.next().await {
            if matches!(message, Message::Close(_)) {
                break;
            }
        }
    });
    tokio::select! {
        _ = &mut send => recv.abort(),
        _ = &mut recv => send.abort(),
    }
}
