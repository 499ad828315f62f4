//! Helpers for the `feny watch` tests: the real binary, raw HTTP, server-sent events and a
//! minimal WebDriver client for headless Chromium (plain HTTP + JSON to chromedriver).
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// A running `feny watch`, ended on drop.
pub struct WatchProcess {
    child: Child,
    /// Where it serves.
    pub addr: SocketAddr,
    /// Set once the test is done with the process, so the watchdog leaves it alone.
    ended: Arc<AtomicBool>,
}

/// How long one `feny watch` may serve a test before the watchdog kills it. A test that waits
/// on a wedged server then fails on the closed connection instead of hanging the suite.
const WATCHDOG: Duration = Duration::from_secs(180);

/// Kills `pid` with SIGKILL after [`WATCHDOG`] unless `ended` is set first.
fn watchdog(pid: u32, ended: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        let start = Instant::now();
        while start.elapsed() < WATCHDOG {
            if ended.load(Ordering::SeqCst) {
                return;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        if !ended.load(Ordering::SeqCst) {
            eprintln!(
                "feny watch (pid {pid}) still serving after {WATCHDOG:?}: killed by the test watchdog"
            );
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
    });
}

impl WatchProcess {
    /// Starts `feny watch SCENE --port 0` and waits for its address line.
    pub fn start(scene: &Path) -> WatchProcess {
        let mut child = Command::new(env!("CARGO_BIN_EXE_feny"))
            .args(["watch", "--port", "0"])
            .arg(scene)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start feny watch");
        let ended = Arc::new(AtomicBool::new(false));
        watchdog(child.id(), ended.clone());
        let stdout = child.stdout.take().expect("piped stdout");
        let mut line = String::new();
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read the address line");
        let url = line.trim().rsplit(" on ").next().expect("an `on URL` line");
        let addr = url
            .trim_start_matches("http://")
            .trim_end_matches('/')
            .parse()
            .unwrap_or_else(|_| panic!("an address in {line:?}"));
        WatchProcess { child, addr, ended }
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }
}

impl Drop for WatchProcess {
    fn drop(&mut self) {
        self.ended.store(true, Ordering::SeqCst);
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A response: status, headers (lower-case names), body.
pub struct Response {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

/// One HTTP/1.1 request, written as given (no normalisation of `target`), `Connection: close`.
pub fn request(addr: SocketAddr, method: &str, target: &str, host: &str, body: &[u8]) -> Response {
    let mut stream = TcpStream::connect(addr).expect("connect");
    stream
        .set_read_timeout(Some(Duration::from_secs(60)))
        .expect("timeout");
    let head = format!(
        "{method} {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).expect("send");
    stream.write_all(body).expect("send body");
    read_response(&mut stream)
}

/// Reads one response: up to its Content-Length, the end of its chunks, or the end of the
/// connection (a server may keep it open despite `Connection: close`).
fn read_response(stream: &mut TcpStream) -> Response {
    let mut raw = Vec::new();
    let mut buf = [0u8; 65536];
    loop {
        let n = stream.read(&mut buf).expect("read response");
        raw.extend_from_slice(&buf[..n]);
        if let Some(end) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&raw[..end]).to_ascii_lowercase();
            let length = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok());
            let chunked = head.contains("transfer-encoding: chunked");
            let complete = match length {
                Some(len) => raw.len() >= end + 4 + len,
                None if chunked => raw.ends_with(b"0\r\n\r\n"),
                None => n == 0,
            };
            if complete {
                break;
            }
        }
        if n == 0 {
            break;
        }
    }
    parse_response(&raw)
}

/// `GET target` with the right Host header.
pub fn get(addr: SocketAddr, target: &str) -> Response {
    request(addr, "GET", target, &addr.to_string(), b"")
}

fn parse_response(raw: &[u8]) -> Response {
    let end = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("end of headers");
    let head = String::from_utf8_lossy(&raw[..end]);
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|s| s.parse().ok())
        .expect("status line");
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let mut body = raw[end + 4..].to_vec();
    if headers
        .iter()
        .any(|(k, v)| k == "transfer-encoding" && v.contains("chunked"))
    {
        body = dechunk(&body);
    }
    Response {
        status,
        headers,
        body,
    }
}

fn dechunk(mut data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(eol) = data.windows(2).position(|w| w == b"\r\n") else {
            return out;
        };
        let size_text = String::from_utf8_lossy(&data[..eol]);
        let size = usize::from_str_radix(size_text.split(';').next().unwrap_or("0").trim(), 16)
            .unwrap_or(0);
        if size == 0 {
            return out;
        }
        out.extend_from_slice(&data[eol + 2..eol + 2 + size]);
        data = &data[eol + 2 + size + 2..];
    }
}

/// The `state` events of `/events`, one JSON value at a time.
pub struct Events {
    reader: BufReader<TcpStream>,
}

impl Events {
    /// Opens the stream.
    pub fn open(addr: SocketAddr) -> Events {
        let mut stream = TcpStream::connect(addr).expect("connect");
        stream
            .set_read_timeout(Some(Duration::from_secs(60)))
            .expect("timeout");
        write!(stream, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").expect("send");
        let mut reader = BufReader::new(stream);
        let mut line = String::new();
        reader.read_line(&mut line).expect("status line");
        assert!(line.starts_with("HTTP/1.1 200"), "{line}");
        loop {
            line.clear();
            reader.read_line(&mut line).expect("header");
            if line == "\r\n" {
                break;
            }
        }
        Events { reader }
    }

    /// The next state (at most 60 s).
    pub fn next(&mut self) -> Value {
        self.next_by(Instant::now() + EVENT_LIMIT, "any state")
    }

    /// The next state, failing once `deadline` has passed: the server's idle comments
    /// arrive between states, so the deadline is checked after each line read.
    fn next_by(&mut self, deadline: Instant, what: &str) -> Value {
        let mut line = String::new();
        loop {
            line.clear();
            let n = self.reader.read_line(&mut line).expect("event line");
            assert!(n > 0, "the event stream ended");
            if let Some(data) = line.strip_prefix("data: ") {
                return serde_json::from_str(data).expect("event JSON");
            }
            assert!(
                Instant::now() < deadline,
                "no state with {what} within 60 s"
            );
        }
    }

    /// Skips states until `accept` holds for one, which it returns (at most 60 s).
    pub fn until(&mut self, what: &str, accept: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + EVENT_LIMIT;
        loop {
            let state = self.next_by(deadline, what);
            if accept(&state) {
                return state;
            }
            assert!(
                Instant::now() < deadline,
                "no state with {what} within 60 s"
            );
        }
    }
}

/// How long a test waits for an event.
const EVENT_LIMIT: Duration = Duration::from_secs(60);

/// Writes a file the way editors that save in place do.
pub fn save(path: &Path, text: &str) {
    std::fs::write(path, text).expect("save the scene");
}

/// Why the browser tests cannot run here, if they cannot.
pub fn browser_missing() -> Option<String> {
    let missing: Vec<&str> = ["chromium", "chromedriver"]
        .into_iter()
        .filter(|b| find_binary(b).is_none())
        .collect();
    (!missing.is_empty()).then(|| format!("not on PATH: {}", missing.join(", ")))
}

/// A program on PATH.
pub fn find_binary(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// A headless Chromium session through chromedriver, closed (with the driver) on drop.
pub struct Browser {
    driver: Child,
    addr: SocketAddr,
    session: String,
    _profile: PathBuf,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

impl Browser {
    /// Starts chromedriver and a headless Chromium with a fresh profile, `width`×`height`.
    pub fn start(profile: PathBuf, width: u32, height: u32) -> Browser {
        let port = free_port();
        let driver = Command::new(find_binary("chromedriver").expect("chromedriver"))
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let addr: SocketAddr = ([127, 0, 0, 1], port).into();
        let start = Instant::now();
        while TcpStream::connect(addr).is_err() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let mut browser = Browser {
            driver,
            addr,
            session: String::new(),
            _profile: profile.clone(),
        };
        let args = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            &format!("--window-size={width},{height}"),
            &format!("--user-data-dir={}", profile.display()),
        ];
        let binary = find_binary("chromium").expect("chromium");
        let created = browser.call(
            "POST",
            "/session",
            json!({"capabilities": {"alwaysMatch": {
                "browserName": "chrome",
                "goog:chromeOptions": {"binary": binary, "args": args},
            }}}),
        );
        browser.session = created["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {created}"))
            .to_string();
        browser
    }

    fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let body = if method == "GET" || method == "DELETE" {
            Vec::new()
        } else {
            body.to_string().into_bytes()
        };
        let r = request(self.addr, method, path, &self.addr.to_string(), &body);
        let value: Value = serde_json::from_slice(&r.body).unwrap_or(Value::Null);
        assert!(
            r.status == 200,
            "WebDriver {method} {path}: {} {value}",
            r.status
        );
        value["value"].clone()
    }

    fn session_path(&self, tail: &str) -> String {
        format!("/session/{}{tail}", self.session)
    }

    /// Loads a page.
    pub fn goto(&self, url: &str) {
        self.call("POST", &self.session_path("/url"), json!({ "url": url }));
    }

    /// Runs `script` (a function body; `arguments` holds `args`) and returns its value.
    pub fn eval(&self, script: &str, args: Value) -> Value {
        self.call(
            "POST",
            &self.session_path("/execute/sync"),
            json!({"script": script, "args": args}),
        )
    }

    /// Polls `script` until it returns something other than null or false (at most 60 s).
    pub fn wait_for(&self, what: &str, script: &str, args: Value) -> Value {
        let start = Instant::now();
        loop {
            let v = self.eval(script, args.clone());
            if !(v.is_null() || v == Value::Bool(false)) {
                return v;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "timed out waiting for {what}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The WebDriver id of the element with this CSS selector.
    pub fn find(&self, css: &str) -> String {
        let v = self.call(
            "POST",
            &self.session_path("/element"),
            json!({"using": "css selector", "value": css}),
        );
        v.as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str)
            .unwrap_or_else(|| panic!("no element {css}: {v}"))
            .to_string()
    }

    /// Types keys into an element, as a user would (`\u{E012}`: arrow left).
    pub fn send_keys(&self, element: &str, keys: &str) {
        self.call(
            "POST",
            &self.session_path(&format!("/element/{element}/value")),
            json!({ "text": keys }),
        );
    }

    /// A PNG screenshot of the window.
    pub fn screenshot(&self) -> Vec<u8> {
        let v = self.call("GET", &self.session_path("/screenshot"), Value::Null);
        base64_decode(v.as_str().expect("base64 screenshot"))
    }

    /// The canvas's RGBA bytes, as the page drew them.
    pub fn canvas_rgba(&self) -> (u32, u32, Vec<u8>) {
        let v = self.eval(
            "const c = document.getElementById('image');
             const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
             let s = '';
             for (let i = 0; i < d.length; i += 0x8000) s += String.fromCharCode.apply(null, d.subarray(i, i + 0x8000));
             return [c.width, c.height, btoa(s)];",
            json!([]),
        );
        let w = v[0].as_u64().expect("width") as u32;
        let h = v[1].as_u64().expect("height") as u32;
        (w, h, base64_decode(v[2].as_str().expect("pixels")))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // Ending the session quits Chromium; killing chromedriver alone would orphan it.
        if !self.session.is_empty() {
            let (addr, path, host) = (self.addr, self.session_path(""), self.addr.to_string());
            let ended = std::panic::catch_unwind(|| request(addr, "DELETE", &path, &host, b""));
            if !matches!(ended, Ok(Response { status: 200, .. })) {
                eprintln!("warning: could not end the WebDriver session {path}");
            }
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Standard base64 (with padding) to bytes.
pub fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c}"),
        }
    };
    let bytes: Vec<u8> = text.bytes().filter(|&c| c != b'=' && c != b'\n').collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut acc = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            acc |= value(c) << (18 - 6 * i);
        }
        let n = chunk.len() * 6 / 8;
        out.extend_from_slice(&acc.to_be_bytes()[1..1 + n]);
    }
    out
}
