//! `feny watch`: the command-line side of [`feny::watch`].

use std::net::IpAddr;
use std::path::PathBuf;

use feny::error::{Error, Result};
use feny::watch::{self, WatchOptions};

/// Arguments of `feny watch`.
#[derive(clap::Args)]
pub struct WatchArgs {
    /// The scene file (RON). It and every file it uses (meshes, MTL files) are watched.
    scene: PathBuf,
    /// The port to serve the page on (0: any free port).
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// The address to serve on. Anything but a loopback address lets other machines see the
    /// page.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// Open the page in the default browser.
    #[arg(long)]
    open: bool,
    /// Render threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// Runs until interrupted.
pub fn run(args: &WatchArgs) -> Result<()> {
    if !args.host.is_loopback() {
        eprintln!(
            "warning: serving on {}: anyone who can reach this address can see the page and the \
             rendered image of {}",
            args.host,
            args.scene.display()
        );
    }
    let running = watch::start(&WatchOptions {
        scene: args.scene.clone(),
        host: args.host,
        port: args.port,
        threads: args.threads,
    })?;
    let url = match running.addr.ip() {
        IpAddr::V6(ip) => format!("http://[{ip}]:{}/", running.addr.port()),
        IpAddr::V4(ip) => format!("http://{ip}:{}/", running.addr.port()),
    };
    // One line on stdout, so scripts (and the tests) can find the port.
    println!("feny watch: {} on {url}", args.scene.display());
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    if args.open {
        open_browser(&url)?;
    }
    running.wait();
    Ok(())
}

fn open_browser(url: &str) -> Result<()> {
    let opener = if cfg!(target_os = "macos") {
        "open"
    } else {
        "xdg-open"
    };
    std::process::Command::new(opener)
        .arg(url)
        .spawn()
        .map(drop)
        .map_err(|e| Error::Usage(format!("--open: cannot run `{opener} {url}`: {e}")))
}
