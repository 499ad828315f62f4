//! `feny watch`: re-render a scene on every save and show it in a browser page.
//!
//! Three threads share one [`Shared`] state: the file watcher marks a save, the render loop
//! loads the scene and renders a coarse pass, then the full one (a newer save stops the pass in
//! progress and skips the rest), and the HTTP server streams each new state to the page as a
//! server-sent event. The page fetches the term buffers of each frame and sums them itself, so
//! a light can be recoloured there without a new render.
//!
//! The last stage of the data flow: it calls `scene`, `flat`, `render` and `film`, and nothing
//! calls it but the CLI.

pub mod files;
pub mod frame;
pub mod server;

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, SystemTime};

use crate::error::{Error, Result};
use crate::scene::{self, Scene};
pub use frame::{Frame, Pass, render_pass};

/// How to run `feny watch`.
#[derive(Debug, Clone)]
pub struct WatchOptions {
    /// The scene file.
    pub scene: PathBuf,
    /// The address to serve on (127.0.0.1 unless asked otherwise).
    pub host: IpAddr,
    /// The port (0: any free one).
    pub port: u16,
    /// Render threads (0: all cores).
    pub threads: usize,
}

/// A scene error as the page shows it: the CLI's exact text, plus its location.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorView {
    /// What `feny render` prints for it (`Error::report()`).
    pub report: String,
    /// `file:line:column: message` for located errors, else the report's first line.
    pub headline: String,
    /// 1-based line and column, for located errors.
    pub location: Option<(usize, usize)>,
    /// What to do, if known.
    pub help: Option<String>,
}

impl ErrorView {
    /// The page's view of `error`.
    pub fn of(error: &Error) -> ErrorView {
        let report = error.report();
        match error {
            Error::Located(d) => ErrorView {
                headline: d.to_string(),
                location: Some((d.line, d.column)),
                help: d.help.clone(),
                report,
            },
            _ => ErrorView {
                headline: report.lines().next().unwrap_or_default().to_string(),
                location: None,
                help: None,
                report,
            },
        }
    }
}

/// What the page is shown: the latest frame and the latest error, if the last save broke the
/// scene (the frame is then the last good one).
#[derive(Debug, Default)]
pub struct State {
    /// Bumped on every change, so event streams know when to send.
    pub version: u64,
    /// The latest frame and its id (ids increase with every pass).
    pub frame: Option<(u64, Arc<Frame>)>,
    /// The error of the last load, if it failed.
    pub error: Option<ErrorView>,
    /// When the save that led to the current frame was seen (ms since the Unix epoch).
    pub changed_at_ms: f64,
    /// Time from seeing the save to the frame being ready (load + render), in ms.
    pub ready_ms: f64,
}

/// The state, with a condition variable that wakes the event streams.
#[derive(Debug, Default)]
pub struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    /// Locks the state (a panic in another thread leaves it usable: it is plain data).
    pub fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn update(&self, f: impl FnOnce(&mut State)) {
        let mut state = self.lock();
        f(&mut state);
        state.version += 1;
        drop(state);
        self.changed.notify_all();
    }

    /// Waits until the version differs from `seen`, or `timeout` passes; returns the version.
    pub fn wait_change(&self, seen: u64, timeout: Duration) -> u64 {
        let state = self.lock();
        let (state, _) = self
            .changed
            .wait_timeout_while(state, timeout, |s| s.version == seen)
            .unwrap_or_else(|p| p.into_inner());
        state.version
    }
}

/// A running `feny watch`.
pub struct Watch {
    /// Where the page is served.
    pub addr: SocketAddr,
    /// The state the page shows.
    pub shared: Arc<Shared>,
    render_thread: std::thread::JoinHandle<()>,
}

impl Watch {
    /// Blocks while the watch runs (until the process ends).
    pub fn wait(self) {
        let _ = self.render_thread.join();
    }
}

/// Starts serving, watching and rendering; returns once the server is listening.
pub fn start(options: &WatchOptions) -> Result<Watch> {
    // Fail early, with the CLI's message, when the scene file cannot be read at all.
    std::fs::metadata(&options.scene)
        .map_err(|e| Error::io(&options.scene, "cannot read the scene file", e))?;
    let shared = Arc::new(Shared::default());
    let addr = server::spawn(SocketAddr::new(options.host, options.port), shared.clone())?;

    // A save marks the render in progress stale and wakes the loop.
    let pending = Arc::new(AtomicBool::new(false));
    let (saved_tx, saved_rx) = mpsc::channel::<SystemTime>();
    let watcher = {
        let pending = pending.clone();
        files::FileWatcher::new(move || {
            pending.store(true, Ordering::SeqCst);
            let _ = saved_tx.send(SystemTime::now());
        })?
    };
    watcher.set_files(&files::used_files(&options.scene, None));

    let loop_shared = shared.clone();
    let scene = options.scene.clone();
    let threads = options.threads;
    let render_thread = std::thread::Builder::new()
        .name("feny-watch-render".into())
        .spawn(move || render_loop(&scene, threads, &loop_shared, &watcher, &pending, saved_rx))
        .map_err(|e| Error::Usage(format!("cannot start the render thread: {e}")))?;
    Ok(Watch {
        addr,
        shared,
        render_thread,
    })
}

/// Loads the scene as `feny render` would for a still (animated to time 0).
pub fn load_scene(path: &Path) -> Result<Scene> {
    let mut scene = scene::load(path)?;
    crate::anim::animate_scene(&mut scene, 0.0);
    crate::anim::check_camera(&scene.world).map_err(|message| Error::File {
        path: path.to_path_buf(),
        message,
    })?;
    scene::check_resolution(scene.settings.width, scene.settings.height).map_err(|message| {
        Error::File {
            path: path.to_path_buf(),
            message,
        }
    })?;
    Ok(scene)
}

fn epoch_ms(t: SystemTime) -> f64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// Renders on start and after every save, until the watcher goes away.
fn render_loop(
    scene_path: &Path,
    threads: usize,
    shared: &Shared,
    watcher: &files::FileWatcher,
    pending: &Arc<AtomicBool>,
    saved: mpsc::Receiver<SystemTime>,
) {
    let mut next_id = 0u64;
    let mut saved_at = SystemTime::now();
    let mut used = files::used_files(scene_path, None);
    loop {
        // Load (or show why not).
        pending.store(false, Ordering::SeqCst);
        match load_scene(scene_path) {
            Err(e) => {
                // Keep watching the last good scene's files too: the fix may be in one of them
                // (a mesh file that is missing or broken).
                if !used.iter().any(|p| p == scene_path) {
                    used.push(scene_path.to_path_buf());
                }
                watcher.set_files(&used);
                let view = ErrorView::of(&e);
                shared.update(|s| s.error = Some(view));
            }
            Ok(scene) => {
                used = files::used_files(scene_path, Some(&scene));
                watcher.set_files(&used);
                // Progressive passes; a newer save stops the one in progress and skips the rest.
                for pass in [Pass::Coarse, Pass::Full] {
                    if pending.load(Ordering::SeqCst) {
                        break;
                    }
                    let Some(frame) = render_pass(&scene, pass, threads, pending) else {
                        break;
                    };
                    let frame = Arc::new(frame);
                    next_id += 1;
                    let id = next_id;
                    let ready_ms = epoch_ms(SystemTime::now()) - epoch_ms(saved_at);
                    shared.update(|s| {
                        s.frame = Some((id, frame));
                        s.error = None;
                        s.changed_at_ms = epoch_ms(saved_at);
                        s.ready_ms = ready_ms;
                    });
                }
            }
        }

        // Wait for the next save; editors write in several steps, so gather them briefly.
        let next = if pending.load(Ordering::SeqCst) {
            saved.try_recv().ok()
        } else {
            None
        };
        saved_at = match next.map_or_else(|| saved.recv(), Ok) {
            Ok(t) => t,
            Err(_) => return,
        };
        std::thread::sleep(Duration::from_millis(2));
        while saved.try_recv().is_ok() {}
    }
}
