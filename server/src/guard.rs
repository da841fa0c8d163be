//! Same-origin only: the server answers its own page and clients such as curl, never another website.
//!
//! A browser lets any page send requests to any address, loopback included: a "simple" cross-origin POST
//! (`Content-Type: text/plain`, no preflight) reaches the handler, and a websocket opens to any origin. A page
//! can also have its own name resolve to 127.0.0.1 (DNS rebinding) and then read the answers as if they were
//! its own. [`guard`], one middleware layer on the router, refuses all three, in this order:
//!
//! 1. **Host** (421): the `Host` header must name the address the server is bound to or a loopback name
//!    (`localhost`, `127.0.0.1`, `[::1]`, any loopback IP literal) with the bound port (80 when the header has
//!    none). A rebound name such as `evil.example` fails here. With `--allow-remote` the names given by
//!    `--allowed-host` (any port, so a proxy in front may use its own) are accepted too, and when none is given
//!    any host is: a server open to a network is reached under names this one cannot know, and who may reach
//!    it is then the network's business; `--allowed-host` closes the rebinding hole again. A request without
//!    `Host` (HTTP/1.0, or the router called in process) has nothing to check; browsers always send one.
//! 2. **Origin** (403), on every state-changing request (any method but GET, HEAD and OPTIONS) and on the
//!    websocket upgrade: `Origin`, when present, must be the server's own origin, `http://` + the `Host` the
//!    request was sent to (`https://` too with `--allow-remote`, for a TLS proxy in front); `null` (a sandboxed
//!    frame, a file) is refused. A request without `Origin` is not from a page's script or form (browsers send
//!    it on every cross-origin POST, DELETE and websocket), so curl-like clients keep working. A
//!    `Sec-Fetch-Site` other than `same-origin` or `none` is refused as well, for browsers that leave `Origin`
//!    out.
//! 3. **Content-Type** (415): a request with a body must say `application/json` (parameters such as
//!    `charset=utf-8` allowed). The content types a page may send without a preflight (`text/plain`, forms) are
//!    therefore never read.
//!
//! Every error leaves the router as JSON in the API's shape (`{"errors": [{"path", "value", "message"}]}`):
//! the guard also rewrites the plain-text or empty answers of axum and tower-http (405 with its `Allow` header,
//! extractor rejections) after the handler. [`serve`] runs the router with [`HEADER_READ_TIMEOUT`], which
//! `axum::serve` cannot set: a connection that has not sent its whole request head by then is closed without an
//! answer (hyper writes none), so half-sent requests do not pile up.

use crate::error::ApiError;
use axum::body::HttpBody;
use axum::extract::Request;
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

/// How long a client may take to send a request's line and headers (s). A browser sends them in one packet;
/// 10 s is ample for a remote client on a slow link (a request head is under 8 kB), and a client that holds
/// hundreds of connections half-sent is cut off after it.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);

/// The longest error body of axum or tower-http quoted in the JSON error (bytes); theirs are one line.
const MAX_QUOTED_BODY: usize = 4096;

/// Which `Host` names the server answers to (see the module's documentation).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Policy {
    /// The bound address and port; `None` when unknown (the router used without [`serve`]).
    bound: Option<SocketAddr>,
    /// `--allow-remote`.
    allow_remote: bool,
    /// `--allowed-host` names, lowercase.
    allowed_hosts: Vec<String>,
}

impl Policy {
    /// The policy of a server bound to `bound`: loopback names and the bound address on its port, and with
    /// `allow_remote` also `allowed_hosts` (any host when that is empty).
    pub fn new(bound: SocketAddr, allow_remote: bool, allowed_hosts: Vec<String>) -> Self {
        let allowed_hosts = allowed_hosts.into_iter().map(|h| h.to_ascii_lowercase()).collect();
        Policy { bound: Some(bound), allow_remote, allowed_hosts }
    }

    /// The policy when the router runs without one (in process, or under `axum::serve`): loopback names on
    /// any port, since the port is not known there.
    pub fn loopback() -> Self {
        Policy { bound: None, allow_remote: false, allowed_hosts: Vec::new() }
    }

    /// True when `name` is a host name or IP literal (IPv6 in brackets) without a port, as `--allowed-host`
    /// takes it.
    pub fn is_host_name(name: &str) -> bool {
        split_authority(name).is_some_and(|(_, port)| port.is_none())
    }

    /// True when `authority` (`host` or `host:port`, as in `Host` or an origin) is a name this server answers to.
    pub fn accepts_host(&self, authority: &str) -> bool {
        let Some((host, port)) = split_authority(authority) else { return false };
        if self.allow_remote && self.allowed_hosts.is_empty() {
            return true;
        }
        if self.allow_remote && self.allowed_hosts.contains(&host) {
            return true;
        }
        let port_ok = self.bound.is_none_or(|b| port.unwrap_or(80) == b.port());
        let name_ok = match host.trim_start_matches('[').trim_end_matches(']').parse::<IpAddr>() {
            Ok(ip) => ip.is_loopback() || self.bound.is_some_and(|b| b.ip() == ip),
            Err(_) => host == "localhost",
        };
        port_ok && name_ok
    }

    /// Checks a request's headers against the three rules; the error to answer when one is broken.
    ///
    /// # Errors
    /// 421 for the `Host`, 403 for the `Origin` (or `Sec-Fetch-Site`), 415 for the `Content-Type`.
    pub fn admit(&self, method: &Method, headers: &HeaderMap, has_body: bool) -> Result<(), ApiError> {
        let host = match headers.get(header::HOST).map(HeaderValue::to_str) {
            None => None,
            Some(Ok(h)) if self.accepts_host(h) => Some(h),
            Some(h) => {
                let value = h.unwrap_or("(not text)");
                return Err(ApiError::one(
                    StatusCode::MISDIRECTED_REQUEST,
                    "Host",
                    value,
                    format!("this server does not answer to this host name: {}", self.host_rule()),
                ));
            }
        };
        let safe = matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
        if !safe || is_websocket_upgrade(headers) {
            self.check_origin(headers, host)?;
        }
        if has_body {
            let content_type = headers.get(header::CONTENT_TYPE).map(|v| v.to_str().unwrap_or("(not text)"));
            let essence = content_type.and_then(|c| c.split(';').next()).map(str::trim);
            if !essence.is_some_and(|e| e.eq_ignore_ascii_case("application/json")) {
                return Err(ApiError::one(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "Content-Type",
                    content_type.unwrap_or(""),
                    "a request with a body must have Content-Type: application/json",
                ));
            }
        }
        Ok(())
    }

    fn check_origin(&self, headers: &HeaderMap, host: Option<&str>) -> Result<(), ApiError> {
        let forbidden =
            |path: &str, value: &str, why: String| Err(ApiError::one(StatusCode::FORBIDDEN, path, value, why));
        if let Some(site) = headers.get("sec-fetch-site").map(|v| v.to_str().unwrap_or("(not text)")) {
            if !(site.eq_ignore_ascii_case("same-origin") || site.eq_ignore_ascii_case("none")) {
                return forbidden(
                    "Sec-Fetch-Site",
                    site,
                    "the browser says this request comes from another site; this server only accepts its own page's"
                        .into(),
                );
            }
        }
        let Some(origin) = headers.get(header::ORIGIN) else { return Ok(()) };
        let origin = origin.to_str().unwrap_or("(not text)");
        let schemes: &[&str] = if self.allow_remote { &["http", "https"] } else { &["http"] };
        let authority = origin
            .split_once("://")
            .filter(|(scheme, _)| schemes.iter().any(|s| s.eq_ignore_ascii_case(scheme)))
            .map(|(_, rest)| rest);
        let own = match (authority, host) {
            (Some(a), Some(h)) => a.eq_ignore_ascii_case(h),
            (Some(a), None) => self.accepts_host(a),
            (None, _) => false,
        };
        if own {
            return Ok(());
        }
        let expected = host.map_or_else(|| "this server's own".to_string(), |h| format!("http://{h}"));
        forbidden(
            "Origin",
            origin,
            format!(
                "requests that change state, and the stream, are only accepted from this server's own page \
                 (Origin {expected}) or from clients that send no Origin"
            ),
        )
    }

    fn host_rule(&self) -> String {
        let port = self.bound.map_or_else(|| "its port".to_string(), |b| b.port().to_string());
        let bound = self.bound.map_or_else(String::new, |b| format!(", {}", b.ip()));
        let mut rule = format!("it answers to localhost, 127.0.0.1, [::1]{bound} on port {port}");
        if self.allow_remote {
            rule.push_str(&format!(" and to {} (--allowed-host)", self.allowed_hosts.join(", ")));
        }
        rule
    }
}

/// `host[:port]` as (lowercase host, brackets kept for IPv6; port); `None` when it is not an authority.
fn split_authority(authority: &str) -> Option<(String, Option<u16>)> {
    let (host, port) = if authority.starts_with('[') {
        let end = authority.find(']')?;
        let (host, rest) = authority.split_at(end + 1);
        match rest {
            "" => (host, None),
            _ => (host, Some(rest.strip_prefix(':')?)),
        }
    } else {
        match authority.rsplit_once(':') {
            Some((host, port)) => (host, Some(port)),
            None => (authority, None),
        }
    };
    let valid = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_' | '[' | ']' | ':');
    if host.is_empty() || !host.chars().all(valid) {
        return None;
    }
    let port = match port {
        Some(p) if !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) => Some(p.parse().ok()?),
        Some(_) => return None,
        None => None,
    };
    Some((host.to_ascii_lowercase(), port))
}

fn is_websocket_upgrade(headers: &HeaderMap) -> bool {
    headers
        .get_all(header::UPGRADE)
        .iter()
        .any(|v| v.to_str().is_ok_and(|v| v.split(',').any(|p| p.trim().eq_ignore_ascii_case("websocket"))))
}

/// The middleware: admits the request by the [`Policy`] in its extensions ([`Policy::loopback`] when there is
/// none), then makes sure whatever error the router answers is JSON.
pub async fn guard(request: Request, next: Next) -> Response {
    let policy = request.extensions().get::<Policy>().cloned().unwrap_or_else(Policy::loopback);
    // A body of known length 0 is no body; a streamed one of unknown length counts.
    let has_body = request.body().size_hint().exact() != Some(0);
    if let Err(e) = policy.admit(request.method(), request.headers(), has_body) {
        return e.into_response();
    }
    let (method, path) = (request.method().clone(), request.uri().path().to_string());
    let response = next.run(request).await;
    json_error(response, &method, &path).await
}

/// An error answer that is not JSON (axum's 405, an extractor's plain-text rejection) as the API's JSON error,
/// with the same status and headers.
async fn json_error(response: Response, method: &Method, path: &str) -> Response {
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().get(..16).is_some_and(|t| t.eq_ignore_ascii_case(b"application/json")));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, MAX_QUOTED_BODY).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text).trim().to_string();
    let error = if status == StatusCode::METHOD_NOT_ALLOWED {
        // axum adds the `Allow` header outside this layer, after the rewrite.
        let message = format!("{path} does not take {method}: the Allow header lists the methods it takes");
        ApiError::one(status, "method", method.as_str(), message)
    } else {
        let message = if text.is_empty() { status.canonical_reason().unwrap_or("error").to_string() } else { text };
        ApiError::one(status, "", "", message)
    };
    let mut json = error.into_response();
    parts.headers.remove(header::CONTENT_TYPE);
    parts.headers.remove(header::CONTENT_LENGTH);
    for (name, value) in &parts.headers {
        json.headers_mut().insert(name, value.clone());
    }
    json
}

/// Serves `router` on `listener` under `policy` (HTTP/1.1 with upgrades, for the websocket stream) until the
/// future is dropped, closing connections whose request head takes longer than [`HEADER_READ_TIMEOUT`].
///
/// # Errors
/// None in practice: a failed accept (too many open files) is logged and retried.
pub async fn serve(listener: tokio::net::TcpListener, router: Router, policy: Policy) -> std::io::Result<()> {
    let app = router.layer(axum::Extension(policy));
    loop {
        let (stream, remote) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(e) => {
                // Out of file descriptors, most likely: wait for some to close rather than spin.
                tracing::warn!("cannot accept a connection: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let service = TowerToHyperService::new(app.clone());
        tokio::spawn(async move {
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder.timer(TokioTimer::new()).header_read_timeout(HEADER_READ_TIMEOUT);
            let connection = builder.serve_connection(TokioIo::new(stream), service).with_upgrades();
            if let Err(e) = connection.await {
                tracing::debug!("connection from {remote}: {e}");
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy() -> Policy {
        Policy::new("127.0.0.1:8080".parse().unwrap(), false, Vec::new())
    }

    #[test]
    fn hosts_are_loopback_names_on_the_bound_port() {
        let p = policy();
        for ok in ["127.0.0.1:8080", "localhost:8080", "LOCALHOST:8080", "[::1]:8080", "127.0.0.2:8080"] {
            assert!(p.accepts_host(ok), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "evil.example",
            "127.0.0.1:8081",
            "localhost",
            "localhost.:8080",
            "127.0.0.1.evil.example:8080",
            "10.0.0.1:8080",
            "",
            "localhost:80a",
            "[::1]x:8080",
            "local host:8080",
        ] {
            assert!(!p.accepts_host(bad), "{bad}");
        }
        // Port 80 is implied by a Host without one.
        assert!(Policy::new("127.0.0.1:80".parse().unwrap(), false, vec![]).accepts_host("localhost"));
    }

    #[test]
    fn remote_hosts_need_allow_remote_and_are_listed_or_any() {
        let bound = "0.0.0.0:8080".parse().unwrap();
        let listed = Policy::new(bound, true, vec!["Capflow.Lab".into()]);
        assert!(listed.accepts_host("capflow.lab:8080") && listed.accepts_host("capflow.lab:443"));
        assert!(listed.accepts_host("localhost:8080"));
        assert!(!listed.accepts_host("evil.example:8080"));
        assert!(Policy::new(bound, true, vec![]).accepts_host("evil.example:8080"));
        assert!(!Policy::new(bound, false, vec!["capflow.lab".into()]).accepts_host("capflow.lab:8080"));
    }

    #[test]
    fn origins_must_be_the_host_the_request_went_to() {
        let p = policy();
        let mut h = HeaderMap::new();
        h.insert(header::HOST, HeaderValue::from_static("localhost:8080"));
        assert!(p.admit(&Method::POST, &h, false).is_ok(), "no Origin: a client such as curl");
        for (origin, ok) in [
            ("http://localhost:8080", true),
            ("http://LOCALHOST:8080", true),
            ("http://127.0.0.1:8080", false),
            ("https://localhost:8080", false),
            ("http://evil.example", false),
            ("http://localhost:8080.evil.example", false),
            ("null", false),
        ] {
            h.insert(header::ORIGIN, HeaderValue::from_static(origin));
            let r = p.admit(&Method::DELETE, &h, false);
            assert_eq!(r.is_ok(), ok, "{origin}");
            if let Err(e) = r {
                assert_eq!((e.status, e.errors[0].path.as_str()), (StatusCode::FORBIDDEN, "Origin"));
            }
            // A GET that is no upgrade reads nothing a page could not read of its own.
            assert!(p.admit(&Method::GET, &h, false).is_ok(), "{origin}");
        }
        h.insert(header::UPGRADE, HeaderValue::from_static("websocket"));
        assert_eq!(p.admit(&Method::GET, &h, false).unwrap_err().status, StatusCode::FORBIDDEN);
    }

    #[test]
    fn bodies_must_be_json() {
        let p = policy();
        let mut h = HeaderMap::new();
        assert_eq!(p.admit(&Method::POST, &h, true).unwrap_err().status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        for (kind, ok) in [
            ("text/plain", false),
            ("application/x-www-form-urlencoded", false),
            ("multipart/form-data; boundary=x", false),
            ("application/jsonp", false),
            ("application/json", true),
            ("Application/JSON; charset=utf-8", true),
        ] {
            h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
            assert_eq!(p.admit(&Method::POST, &h, true).is_ok(), ok, "{kind}");
        }
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain"));
        assert!(p.admit(&Method::POST, &h, false).is_ok(), "an empty POST (pause, stop) has no body to type");
    }
}
