//! The capflow web server: run simulations on their own threads, stream them to the browser, keep their folders.
//!
//! - [`app`]: the axum router (the API's table of contents) and its handlers.
//! - [`runs`]: the run manager (threads, pause/resume/stop, queue, persistence across restarts and crashes, the
//!   data folder's size limit) and what a run request may be.
//! - [`stream`]: the websocket messages (mesh JSON, binary frames) and their decoder; [`socket`]: one connection.
//! - [`picture`]: pictures of a run's kept frames (PNG, filmstrips), drawn by `capflow_render`.
//! - [`assets`]: the embedded page, scenes and reference curves.
//! - [`error`]: errors as the API answers them.
//! - [`guard`]: same-origin only (Host, Origin, Content-Type), JSON errors, the header-read timeout.
//!
//! ```no_run
//! # async fn serve() -> std::io::Result<()> {
//! use capflow_server::{app, runs::RunManager};
//! let state = app::AppState::new(RunManager::open("runs".as_ref(), 2)?);
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:8080").await?;
//! axum::serve(listener, app::router(state)).await
//! # }
//! ```

pub mod app;
pub mod assets;
pub mod error;
pub mod guard;
pub mod picture;
pub mod runs;
pub mod socket;
pub mod stream;
