//! Errors as the API answers them: a status code and a list of problems, each naming the field (its JSON path),
//! the value and what is allowed. Handlers return `Result<_, ApiError>` and use `?`.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

/// One problem: which field, which value, what is wrong; line and column for malformed JSON.
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct FieldError {
    /// JSON path of the field, e.g. `capsules[0].membrane.modulus_n_per_m` or `modulus_n_per_m`; "" for the
    /// document as a whole.
    pub path: String,
    /// The offending value as text ("" when there is none).
    pub value: String,
    /// What is wrong and what is allowed.
    pub message: String,
    /// Line in the request body (1-based), for parse errors.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    /// Column (1-based), for parse errors.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub column: Option<usize>,
}

impl FieldError {
    /// A problem without a position.
    pub fn new(path: impl Into<String>, value: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError { path: path.into(), value: value.into(), message: message.into(), line: None, column: None }
    }
}

impl From<&capflow_solver::scene::SceneError> for FieldError {
    fn from(e: &capflow_solver::scene::SceneError) -> Self {
        FieldError {
            path: e.path.clone(),
            value: e.value.clone(),
            message: e.message.clone(),
            line: e.line,
            column: e.column,
        }
    }
}

/// An error response: `{"errors": [FieldError, ...]}` with its status code.
#[derive(Clone, Debug)]
pub struct ApiError {
    /// The HTTP status.
    pub status: StatusCode,
    /// The problems.
    pub errors: Vec<FieldError>,
}

impl ApiError {
    /// One problem with the given status.
    pub fn one(status: StatusCode, path: &str, value: impl Into<String>, message: impl Into<String>) -> Self {
        ApiError { status, errors: vec![FieldError::new(path, value, message)] }
    }

    /// 404 for an id that names no run.
    pub fn no_run(id: &str) -> Self {
        Self::one(StatusCode::NOT_FOUND, "id", id, "no run with this id")
    }

    /// 500 for a failure of the server itself (a full disk), with the cause.
    pub fn internal(what: &str, e: impl std::fmt::Display) -> Self {
        Self::one(StatusCode::INTERNAL_SERVER_ERROR, "", "", format!("{what}: {e}"))
    }
}

#[derive(Serialize)]
struct ErrorBody<'a> {
    errors: &'a [FieldError],
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(ErrorBody { errors: &self.errors })).into_response()
    }
}
