//! The HTTP API and the page, as one axum router; [`router`] reads as the API's table of contents.
//! Handlers are thin: they read the request, ask the [`RunManager`], and answer JSON (errors too, through
//! [`ApiError`]).

use crate::assets;
use crate::error::ApiError;
use crate::runs::archive::Archive;
use crate::runs::request::{self, parse_submission};
use crate::runs::{Run, RunInfo, RunManager, RunState, RunsError};
use crate::socket;
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{header, HeaderValue, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::trace::TraceLayer;

/// The largest request body accepted (bytes): a scene is a few kB.
pub const MAX_BODY_BYTES: usize = 1 << 20;

/// How long `POST .../stop` waits for the run to end before answering `stopping`: the solver checks for a stop
/// between two iterations (0.6 s measured on paper-x2 during its set-up), so a second covers all but a running
/// factorisation of the finest meshes.
const STOP_WAIT: Duration = Duration::from_secs(1);

/// What every handler shares.
#[derive(Debug)]
pub struct AppState {
    /// The runs.
    pub runs: RunManager,
    /// Set once the server shuts down: every open stream then sends a Close frame and ends. Each stream holds
    /// a receiver, so the count of receivers is the count of open streams.
    closing: watch::Sender<bool>,
    /// The pictures of kept frames (`frame.png`).
    pictures: crate::picture::Pictures,
}

impl AppState {
    /// The state over a run manager, behind an `Arc` as the router wants it.
    pub fn new(runs: RunManager) -> Arc<Self> {
        Arc::new(AppState { runs, closing: watch::Sender::new(false), pictures: Default::default() })
    }

    /// Tells every open stream to close (code 1001, going away), and waits until they have sent their Close
    /// frame and ended, or `timeout` has passed (a client that does not read can hold its stream's send); the
    /// number of streams still open then.
    pub async fn close_streams(&self, timeout: Duration) -> usize {
        self.closing.send_replace(true);
        let _ = tokio::time::timeout(timeout, self.closing.closed()).await;
        self.closing.receiver_count()
    }
}

/// The router: the API under `/api`, the page at `/`.
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/api/health", get(health))
        .route("/api/defaults", get(defaults))
        .route("/api/runs", get(list_runs).post(create_run))
        .route("/api/runs/{id}", get(get_run).delete(delete_run))
        .route("/api/runs/{id}/pause", post(pause_run))
        .route("/api/runs/{id}/resume", post(resume_run))
        .route("/api/runs/{id}/stop", post(stop_run))
        .route("/api/runs/{id}/stream", get(stream_run))
        .route("/api/runs/{id}/frames", get(list_frames))
        .route("/api/runs/{id}/frames/{index}", get(get_frame))
        .route("/api/runs/{id}/frame.png", get(frame_picture))
        .route("/api/pictures", get(pictures))
        .route("/api/runs/{id}/log.csv", get(download_log))
        .route("/api/runs/{id}/summary.json", get(download_summary))
        .route("/api/runs/{id}/scene.json", get(download_scene))
        .route("/api/runs/{id}/run.zip", get(download_zip))
        .route("/api/reference/no-capsule", get(reference))
        .route("/", get(index))
        .fallback(page_file)
        .layer(DefaultBodyLimit::disable())
        .layer(RequestBodyLimitLayer::new(MAX_BODY_BYTES))
        .layer(axum::middleware::map_response(json_payload_too_large))
        .layer(axum::middleware::from_fn(crate::guard::guard))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

impl From<RunsError> for ApiError {
    fn from(e: RunsError) -> Self {
        match &e {
            RunsError::NotFound(id) => ApiError::no_run(id),
            RunsError::Conflict { state, .. } => {
                ApiError::one(StatusCode::CONFLICT, "status", state.as_str(), e.to_string())
            }
            RunsError::QueueFull(_) => ApiError::one(StatusCode::TOO_MANY_REQUESTS, "", "", e.to_string()),
            RunsError::DataFull(_) => ApiError::one(StatusCode::INSUFFICIENT_STORAGE, "", "", e.to_string()),
            RunsError::Io { .. } => ApiError::internal("the data directory", &e),
        }
    }
}

/// tower-http answers an oversized body (known from its Content-Length) with plain text; the API answers JSON.
async fn json_payload_too_large(response: Response) -> Response {
    let is_json =
        response.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if response.status() == StatusCode::PAYLOAD_TOO_LARGE && !is_json {
        return too_large().into_response();
    }
    response
}

fn too_large() -> ApiError {
    ApiError::one(
        StatusCode::PAYLOAD_TOO_LARGE,
        "",
        "",
        format!("the request body is larger than the limit of {MAX_BODY_BYTES} bytes (1 MiB)"),
    )
}

#[derive(Serialize)]
struct Health {
    version: &'static str,
    cores: usize,
    max_concurrent_runs: usize,
}

async fn health(State(s): State<Arc<AppState>>) -> Json<Health> {
    Json(Health {
        version: env!("CARGO_PKG_VERSION"),
        cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        max_concurrent_runs: s.runs.max_active(),
    })
}

/// The short form's fields: each one's default (case C4's value) and limits, for the page's form.
async fn defaults() -> Result<Json<request::Defaults>, ApiError> {
    request::defaults().map(Json)
}

#[derive(Serialize)]
struct RunList {
    runs: Vec<RunInfo>,
}

async fn list_runs(State(s): State<Arc<AppState>>) -> Json<RunList> {
    Json(RunList { runs: s.runs.list() })
}

async fn create_run(State(s): State<Arc<AppState>>, body: Result<Bytes, BytesRejection>) -> Result<Response, ApiError> {
    let body = body.map_err(|e| match e.status() {
        StatusCode::PAYLOAD_TOO_LARGE => too_large(),
        status => ApiError::one(status, "", "", e.body_text()),
    })?;
    let text = std::str::from_utf8(&body)
        .map_err(|e| ApiError::one(StatusCode::BAD_REQUEST, "", "", format!("the body is not UTF-8: {e}")))?;
    let submission = parse_submission(text)?;
    let info = s.runs.submit(submission)?;
    let location = HeaderValue::from_str(&format!("/api/runs/{}", info.id))
        .map_err(|e| ApiError::internal("the run's location", e))?;
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], Json(info)).into_response())
}

async fn get_run(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Json<RunInfo>, ApiError> {
    Ok(Json(s.runs.get(&id)?.info()))
}

async fn delete_run(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<StatusCode, ApiError> {
    s.runs.delete(&id)?;
    Ok(StatusCode::NO_CONTENT)
}

async fn pause_run(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Json<RunInfo>, ApiError> {
    Ok(Json(s.runs.pause(&id)?))
}

async fn resume_run(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Json<RunInfo>, ApiError> {
    Ok(Json(s.runs.resume(&id)?))
}

/// Stops the run and answers once it has ended, or after [`STOP_WAIT`] with `stopping` (a factorisation that
/// cannot be interrupted is finishing).
async fn stop_run(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Json<RunInfo>, ApiError> {
    let run = s.runs.stop(&id)?;
    run.wait_until_final(STOP_WAIT).await;
    Ok(Json(run.info()))
}

/// Upgrades to the run's websocket stream (see [`crate::stream`] and [`crate::socket`]).
async fn stream_run(
    State(s): State<Arc<AppState>>,
    Path(id): Path<String>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    // The id first: an unknown run is 404 whether or not the request is an upgrade.
    let run = s.runs.get(&id)?;
    let ws = ws.map_err(|e| ApiError::one(e.status(), "Upgrade", "", e.body_text()))?;
    let closing = s.closing.subscribe();
    Ok(ws.on_upgrade(move |socket| socket::stream(socket, run, closing)))
}

/// The frames a run keeps on disk (`crate::runs::history`): one per frame interval of simulated time, for the
/// page's timeline.
#[derive(Serialize)]
struct FrameList {
    /// The interval between them (s): the scene's, or wider when its frames would not fit the budget.
    interval_s: f64,
    /// What they take on disk (bytes), and the most a run may keep.
    bytes: u64,
    budget_bytes: u64,
    frames: Vec<crate::runs::history::FrameEntry>,
}

async fn list_frames(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Json<FrameList>, ApiError> {
    let run = s.runs.get(&id)?;
    let list = tokio::task::spawn_blocking(move || {
        run.history(|h| FrameList {
            interval_s: h.interval_s(),
            bytes: h.bytes(),
            budget_bytes: h.budget(),
            frames: h.entries(),
        })
    })
    .await
    .map_err(|e| ApiError::internal("the frame history task", e))?
    .map_err(|e| ApiError::internal("cannot read the frame history", e))?;
    Ok(Json(list))
}

/// One kept frame, in the stream's binary format (`crate::stream`).
async fn get_frame(
    State(s): State<Arc<AppState>>,
    Path((id, index)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let run = s.runs.get(&id)?;
    let k: usize = index.parse().map_err(|_| {
        ApiError::one(StatusCode::BAD_REQUEST, "index", index.clone(), "a frame's index is a whole number from 0")
    })?;
    let task = run.clone();
    let read = tokio::task::spawn_blocking(move || task.history(|h| (h.read(k), h.entries().len())))
        .await
        .map_err(|e| ApiError::internal("the frame history task", e))?
        .map_err(|e| ApiError::internal("cannot read the frame history", e))?;
    if run.is_deleted() {
        return Err(deleted(&run));
    }
    match read {
        (Ok(Some(bytes)), _) => Ok((
            [
                (header::CONTENT_TYPE, HeaderValue::from_static("application/octet-stream")),
                (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
            ],
            bytes,
        )
            .into_response()),
        (Ok(None), n) => Err(ApiError::one(
            StatusCode::NOT_FOUND,
            "index",
            index,
            format!("the run keeps {n} frames, numbered 0 to {}", n.saturating_sub(1)),
        )),
        (Err(e), _) => Err(ApiError::internal("cannot read the frame", e)),
    }
}

/// 404 for a run deleted while its file was being read (the folder renamed away, or marked and going).
/// What `GET /api/runs/{id}/frame.png` takes: `t` the simulated time (s; the nearest kept frame is drawn; the
/// last when absent), `w` the width (pixels), `field` (`pressure` or `speed`), `tension` and `arrows` (`0` or `1`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PictureQuery {
    t: Option<String>,
    w: Option<String>,
    field: Option<String>,
    tension: Option<String>,
    arrows: Option<String>,
}

impl PictureQuery {
    /// The time asked for and the style, or the error naming the parameter and its limits.
    fn parse(&self) -> Result<(Option<f64>, capflow_render::Style), ApiError> {
        let bad = |name: &str, value: &str, what: String| ApiError::one(StatusCode::BAD_REQUEST, name, value, what);
        let t = match &self.t {
            None => None,
            Some(v) => match v.parse::<f64>() {
                Ok(t) if t.is_finite() && t >= 0.0 => Some(t),
                _ => return Err(bad("t", v, "a simulated time in seconds, 0 or more".into())),
            },
        };
        let max = crate::picture::MAX_API_WIDTH_PX;
        let width = match &self.w {
            None => 960,
            Some(v) => match v.parse::<u32>() {
                Ok(w) if (16..=max).contains(&w) => w,
                _ => return Err(bad("w", v, format!("a width in pixels, 16 to {max}"))),
            },
        };
        let field = match self.field.as_deref() {
            None | Some("pressure") => capflow_render::Field::Pressure,
            Some("speed") => capflow_render::Field::Speed,
            Some(v) => return Err(bad("field", v, "pressure or speed".into())),
        };
        let flag = |name: &str, v: &Option<String>, default: bool| match v.as_deref() {
            None => Ok(default),
            Some("1" | "true") => Ok(true),
            Some("0" | "false") => Ok(false),
            Some(v) => Err(bad(name, v, "0 or 1".into())),
        };
        let style = capflow_render::Style {
            width_px: width,
            field,
            tension: flag("tension", &self.tension, false)?,
            arrows: flag("arrows", &self.arrows, true)?,
            ..Default::default()
        };
        Ok((t, style))
    }
}

/// A PNG of a run's kept frame nearest to `t` (the last without it), drawn as the page draws it; its time in
/// the `X-Capflow-Frame-Time-S` header. A finished run's pictures do not change and may be cached.
async fn frame_picture(
    State(s): State<Arc<AppState>>,
    Path(id): Path<String>,
    query: Result<Query<PictureQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let run = s.runs.get(&id)?;
    let Query(query) = query.map_err(|e| {
        ApiError::one(StatusCode::BAD_REQUEST, "", "", format!("{}: t, w, field, tension, arrows", e.body_text()))
    })?;
    let (t, style) = query.parse()?;
    let final_state = run.state().is_final();
    let _turn = s.pictures.turn().await;
    let state = s.clone();
    let task = run.clone();
    let drawn = tokio::task::spawn_blocking(move || -> Result<(Vec<u8>, f64), crate::picture::PictureError> {
        use crate::picture::PictureError;
        let renderer = state.pictures.renderer()?;
        let mesh = task.mesh_message().ok_or_else(|| PictureError::Failed("the run's scene cannot be read".into()))?;
        let bytes = task
            .history(|h| h.nearest(t).map(|index| h.read(index)))
            .map_err(|e| PictureError::Failed(format!("cannot read the frame history: {e}")))?
            .ok_or(PictureError::NoFrames)?
            .map_err(|e| PictureError::Failed(format!("cannot read the kept frame: {e}")))?
            .ok_or(PictureError::NoFrames)?;
        crate::picture::png_of(renderer, &mesh, &bytes, &style).map_err(PictureError::Failed)
    })
    .await
    .map_err(|e| ApiError::internal("the picture task", e))?;
    if run.is_deleted() {
        return Err(deleted(&run));
    }
    use crate::picture::PictureError;
    match drawn {
        Ok((png, time_s)) => Ok((
            [
                (header::CONTENT_TYPE, HeaderValue::from_static("image/png")),
                (
                    header::CACHE_CONTROL,
                    HeaderValue::from_static(if final_state { "private, max-age=3600" } else { "no-store" }),
                ),
                (
                    header::HeaderName::from_static("x-capflow-frame-time-s"),
                    HeaderValue::from_str(&time_s.to_string()).unwrap_or(HeaderValue::from_static("")),
                ),
            ],
            png,
        )
            .into_response()),
        Err(PictureError::NoFrames) => {
            Err(ApiError::one(StatusCode::NOT_FOUND, "id", id, "the run keeps no frames yet"))
        }
        Err(PictureError::Unavailable(e)) => Err(ApiError::one(StatusCode::SERVICE_UNAVAILABLE, "", "", e)),
        Err(PictureError::Failed(e)) => Err(ApiError::internal("cannot draw the picture", e)),
    }
}

#[derive(Serialize)]
struct PicturesInfo {
    /// Whether `frame.png` can draw.
    available: bool,
    /// The adapter drawing them, or why there is none.
    adapter: String,
}

/// Whether the server can draw pictures (the page shows thumbnails only then): opens the renderer if needed.
async fn pictures(State(s): State<Arc<AppState>>) -> Result<Json<PicturesInfo>, ApiError> {
    let state = s.clone();
    let info = tokio::task::spawn_blocking(move || match state.pictures.renderer() {
        Ok(r) => PicturesInfo { available: true, adapter: r.adapter() },
        Err(e) => PicturesInfo { available: false, adapter: e.to_string() },
    })
    .await
    .map_err(|e| ApiError::internal("the picture task", e))?;
    Ok(Json(info))
}

fn deleted(run: &Run) -> ApiError {
    ApiError::one(StatusCode::NOT_FOUND, "id", run.id.clone(), "the run's folder has been deleted")
}

/// A file of a run folder, read when asked so that a running run's log is as far as it has got.
async fn run_file(s: &AppState, id: &str, name: &str, content_type: &'static str) -> Result<Response, ApiError> {
    let run = s.runs.get(id)?;
    let read = tokio::fs::read(run.dir().join(name)).await;
    if run.is_deleted() {
        return Err(deleted(&run));
    }
    let bytes = read.map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            let why = if run.state() == RunState::Queued { "the run is queued" } else { "the run never started" };
            ApiError::one(StatusCode::NOT_FOUND, "file", name, format!("no {name} yet: {why}"))
        } else {
            ApiError::internal(&format!("cannot read {name}"), e)
        }
    })?;
    let len = bytes.len() as u64;
    Ok(download(Body::from(bytes), len, content_type, &format!("{}-{name}", run.id)))
}

/// An attachment of `len` bytes, never cached.
fn download(body: Body, len: u64, content_type: &'static str, file_name: &str) -> Response {
    let disposition = HeaderValue::from_str(&format!("attachment; filename=\"{file_name}\""))
        .unwrap_or(HeaderValue::from_static("attachment"));
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CONTENT_DISPOSITION, disposition),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
            (header::CONTENT_LENGTH, HeaderValue::from(len)),
        ],
        body,
    )
        .into_response()
}

async fn download_log(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Response, ApiError> {
    run_file(&s, &id, "log.csv", "text/csv; charset=utf-8").await
}

async fn download_summary(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Response, ApiError> {
    run_file(&s, &id, "summary.json", "application/json").await
}

async fn download_scene(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Response, ApiError> {
    run_file(&s, &id, "scene.json", "application/json").await
}

/// The whole run folder as a zip: written to a temporary file on a blocking thread, then streamed from it
/// ([`archive`]). A run deleted before or while it is zipped is 404, never a half-read folder or a 500.
async fn download_zip(State(s): State<Arc<AppState>>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let run = s.runs.get(&id)?;
    let (dir, prefix) = (run.dir().to_path_buf(), run.id.clone());
    let written = tokio::task::spawn_blocking(move || Archive::write(&dir, &prefix))
        .await
        .map_err(|e| ApiError::internal("the zip task", e))?;
    if run.is_deleted() {
        return Err(deleted(&run));
    }
    let archive = written.map_err(|e| match e.kind() {
        // The folder of a run that is listed is gone: it was removed by hand.
        std::io::ErrorKind::NotFound => deleted(&run),
        _ => ApiError::internal("cannot zip the run folder", e),
    })?;
    let len = archive.len();
    let stream = archive.into_stream().await.map_err(|e| ApiError::internal("cannot read the zip", e))?;
    Ok(download(Body::from_stream(stream), len, "application/zip", &format!("{}.zip", run.id)))
}

#[derive(Deserialize)]
struct ReferenceQuery {
    ramp: Option<String>,
}

async fn reference(Query(q): Query<ReferenceQuery>) -> Result<Json<assets::Reference>, ApiError> {
    let ramp = q.ramp.unwrap_or_else(|| "parabolic".into());
    assets::no_capsule_reference(&ramp)
        .map(Json)
        .ok_or_else(|| ApiError::one(StatusCode::UNPROCESSABLE_ENTITY, "ramp", ramp, "must be parabolic or tanh"))
}

async fn index() -> Response {
    match assets::web_file("index.html") {
        Some(f) => web_response(f),
        None => (
            [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
            "<!doctype html><title>capflow</title><p>This build of capflow has no page (web/ was empty when it \
             was compiled); the API is at <a href=\"/api/runs\">/api/runs</a>.",
        )
            .into_response(),
    }
}

/// Any other path: a file of the page, or a JSON 404 (for the API as for the page).
async fn page_file(uri: Uri) -> Response {
    let path = uri.path().trim_start_matches('/');
    match assets::web_file(path).filter(|_| !path.starts_with("api/")) {
        Some(f) => web_response(f),
        None => ApiError::one(StatusCode::NOT_FOUND, "path", uri.path(), "no such page or API route").into_response(),
    }
}

fn web_response(f: assets::WebFile) -> Response {
    let content_type = HeaderValue::from_str(&f.content_type).unwrap_or(HeaderValue::from_static("text/plain"));
    ([(header::CONTENT_TYPE, content_type), (header::CACHE_CONTROL, HeaderValue::from_static("no-cache"))], f.bytes)
        .into_response()
}
