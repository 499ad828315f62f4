//! The HTTP side of `feny watch`: the page, its event stream and the current frame's buffers.
//!
//! Routes are matched as exact strings, never mapped to paths, so nothing on disk can be
//! reached: `GET /` (the page), `GET /events` (server-sent events), `GET /frame/<id>` (the
//! term buffers of the current frame). Everything else is a 404.

use std::io::Write;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use serde_json::json;
use tiny_http::{Header, Method, Request, Response, StatusCode};

use super::frame::{self, Frame};
use super::{Shared, State};
use crate::error::{Error, Result};
use crate::scene::{Encoding, Mode};

/// The page: one HTML file with its script and style inline.
pub const PAGE: &str = include_str!("page.html");

/// At most this many event streams at once (each holds a thread).
const MAX_STREAMS: usize = 32;

/// Binds `addr` and serves from a thread of its own; returns the bound address.
pub fn spawn(addr: SocketAddr, shared: Arc<Shared>) -> Result<SocketAddr> {
    let server = tiny_http::Server::http(addr)
        .map_err(|e| Error::Usage(format!("cannot listen on {addr}: {e}")))?;
    let bound = server
        .server_addr()
        .to_ip()
        .ok_or_else(|| Error::Usage(format!("cannot listen on {addr}: not an IP address")))?;
    let streams = Arc::new(AtomicUsize::new(0));
    std::thread::Builder::new()
        .name("feny-watch-http".into())
        .spawn(move || {
            for request in server.incoming_requests() {
                let shared = shared.clone();
                let streams = streams.clone();
                // Each request on its own thread: an event stream lives as long as its page.
                let _ = std::thread::Builder::new()
                    .name("feny-watch-request".into())
                    .spawn(move || handle(request, bound, &shared, &streams));
            }
        })
        .map_err(|e| Error::Usage(format!("cannot start the server thread: {e}")))?;
    Ok(bound)
}

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// The page.
    Page,
    /// The event stream.
    Events,
    /// A frame's buffers, by id.
    Frame(u64),
}

/// The route of a request target, exactly; `None` for anything else.
pub fn route(target: &str) -> Option<Route> {
    // The query string is the page's cache-buster only.
    let path = target.split_once('?').map_or(target, |(p, _)| p);
    match path {
        "/" | "/index.html" => Some(Route::Page),
        "/events" => Some(Route::Events),
        _ => {
            let id = path.strip_prefix("/frame/")?;
            if id.is_empty() || id.len() > 19 || !id.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            id.parse().ok().map(Route::Frame)
        }
    }
}

/// A header from the server's own constant ASCII strings (never from a request).
fn header(name: &'static str, value: &'static str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("constant ASCII header")
}

fn text(status: u16, body: &str) -> Response<std::io::Cursor<Vec<u8>>> {
    Response::from_string(body)
        .with_status_code(StatusCode(status))
        .with_header(header("Content-Type", "text/plain; charset=utf-8"))
}

/// Whether the Host header names this server as the page would (stops DNS rebinding: a page
/// on another site that resolves its name to 127.0.0.1 sends its own name as Host).
fn host_allowed(request: &Request, bound: SocketAddr) -> bool {
    if !bound.ip().is_loopback() {
        return true;
    }
    let port = bound.port();
    request
        .headers()
        .iter()
        .find(|h| h.field.equiv("Host"))
        .is_some_and(|h| {
            let host = h.value.as_str();
            [
                format!("127.0.0.1:{port}"),
                format!("localhost:{port}"),
                format!("[::1]:{port}"),
            ]
            .iter()
            .any(|ok| ok == host)
        })
}

fn handle(request: Request, bound: SocketAddr, shared: &Shared, streams: &AtomicUsize) {
    let result = if !matches!(request.method(), Method::Get | Method::Head) {
        request.respond(text(405, "only GET"))
    } else if !host_allowed(&request, bound) {
        request.respond(text(403, "unexpected Host header"))
    } else {
        match route(request.url()) {
            None => request.respond(text(404, "not found")),
            Some(Route::Page) => request.respond(
                Response::from_string(PAGE)
                    .with_header(header("Content-Type", "text/html; charset=utf-8"))
                    .with_header(header("Cache-Control", "no-store")),
            ),
            Some(Route::Frame(id)) => {
                let current = shared.lock().frame.clone();
                match current {
                    Some((current, frame)) if current == id => {
                        let length = frame.buffers.len();
                        let body = std::io::Cursor::new(Bytes(frame.buffers.clone()));
                        request.respond(Response::new(
                            StatusCode(200),
                            vec![
                                header("Content-Type", "application/octet-stream"),
                                header("Cache-Control", "no-store"),
                            ],
                            body,
                            Some(length),
                            None,
                        ))
                    }
                    _ => request.respond(text(404, "not the current frame")),
                }
            }
            Some(Route::Events) => {
                if streams.fetch_add(1, Ordering::SeqCst) >= MAX_STREAMS {
                    streams.fetch_sub(1, Ordering::SeqCst);
                    request.respond(text(503, "too many pages open"))
                } else {
                    stream_events(request, shared);
                    streams.fetch_sub(1, Ordering::SeqCst);
                    Ok(())
                }
            }
        }
    };
    // A page that went away mid-response is not an error worth reporting.
    let _ = result;
}

/// Shared bytes as a `Read`able body without copying them.
struct Bytes(Arc<Vec<u8>>);

impl AsRef<[u8]> for Bytes {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

/// Sends the state now and after every change, until the page goes away.
fn stream_events(request: Request, shared: &Shared) {
    let mut out = request.into_writer();
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
                Connection: keep-alive\r\n\r\n";
    if out
        .write_all(head.as_bytes())
        .and_then(|()| out.flush())
        .is_err()
    {
        return;
    }
    let mut sent = u64::MAX;
    loop {
        let version = shared.wait_change(sent, Duration::from_secs(15));
        let message = if version == sent {
            // A comment keeps proxies and the browser from timing the stream out.
            ": idle\n\n".to_string()
        } else {
            sent = version;
            format!("event: state\ndata: {}\n\n", state_json(&shared.lock()))
        };
        if out
            .write_all(message.as_bytes())
            .and_then(|()| out.flush())
            .is_err()
        {
            return;
        }
    }
}

/// The state as the page reads it.
pub fn state_json(state: &State) -> serde_json::Value {
    let error = state.error.as_ref().map(|e| {
        json!({
            "report": e.report,
            "headline": e.headline,
            "line": e.location.map(|l| l.0),
            "column": e.location.map(|l| l.1),
            "help": e.help,
        })
    });
    let frame = state
        .frame
        .as_ref()
        .map(|(id, f)| frame_json(*id, f, state.changed_at_ms, state.ready_ms));
    json!({ "frame": frame, "error": error })
}

fn frame_json(id: u64, f: &Frame, changed_at_ms: f64, ready_ms: f64) -> serde_json::Value {
    let rgb = |v: glam::Vec3| [v.x, v.y, v.z];
    let lights: Vec<_> = f
        .light_names
        .iter()
        .zip(&f.lights)
        .map(|(name, l)| {
            json!({
                "name": name,
                "kind": l.kind,
                "ambient": rgb(l.ambient),
                "diffuse": rgb(l.diffuse),
                "specular": rgb(l.specular),
            })
        })
        .collect();
    let rays = f.stats.rays.primary + f.stats.rays.shadow + f.stats.rays.secondary;
    // The thresholds as bit patterns: the page rebuilds the exact f32s from them.
    let thresholds: Vec<u32> = frame::encoding_thresholds(f.encoding)
        .iter()
        .map(|t| t.to_bits())
        .collect();
    json!({
        "id": id,
        "pass": f.pass.name(),
        "width": f.width,
        "height": f.height,
        "full_width": f.full_width,
        "full_height": f.full_height,
        "samples": f.samples,
        "mode": match f.mode { Mode::Cast => "ray casting", Mode::Trace => "ray tracing" },
        "encoding": match f.encoding { Encoding::Srgb => "srgb", Encoding::Direct => "direct" },
        "slots": f.slots(),
        "fixed_slots": crate::slots::FIXED_SLOTS,
        "lights": lights,
        "render_ms": f.stats.elapsed.as_secs_f64() * 1e3,
        "rays": rays,
        "changed_at_ms": changed_at_ms,
        "ready_ms": ready_ms,
        "threshold_bits": thresholds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_three_routes_exist() {
        assert_eq!(route("/"), Some(Route::Page));
        assert_eq!(route("/?x=1"), Some(Route::Page));
        assert_eq!(route("/events"), Some(Route::Events));
        assert_eq!(route("/frame/12"), Some(Route::Frame(12)));
        for bad in [
            "/../Cargo.toml",
            "/%2e%2e/Cargo.toml",
            "/frame/../../etc/passwd",
            "/frame/%2e%2e",
            "/frame/",
            "/frame/1/2",
            "/frame/-1",
            "/frame/99999999999999999999",
            "//etc/passwd",
            "/etc/passwd",
            "/events/../",
            "scenes/showcase.ron",
        ] {
            assert_eq!(route(bad), None, "{bad}");
        }
    }
}
