//! `teleop watch --cell NAME`: a live terminal view of a running cell, usable over
//! SSH. It opens its own Zenoh session (a client of a site by default), subscribes
//! to the two state documents (`teleop/<cell>/state` from the slave,
//! `teleop/<cell>/state/master` from the master) and to the sites' liveliness
//! tokens (`teleop/<cell>/alive/*`), and redraws a two-column table a few times a
//! second with plain ANSI sequences (cursor home, clear to end of line). When
//! stdout is not a terminal, or with `--plain`, it prints one `key=value` line per
//! refresh instead. `--once` prints one frame as soon as both sites have sent a
//! sample (or `--timeout` passed with at least one) and exits.
//!
//! On a terminal, stdin is put in non-canonical mode without echo (libc termios)
//! so a single `q` quits; Ctrl-C, SIGTERM, SIGHUP and SIGQUIT quit as well, and
//! every exit path (errors and panics included, through a drop guard) puts the
//! terminal back as it was and shows the cursor again.

use anyhow::{Context, bail};
use serde::Deserialize;
use serde_json::Value;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use teleop_shell::net::{CellKeys, ZenohSection, valid_cell};
use teleop_shell::site::SiteSection;

/// Where the shipped slave configuration (`examples/sites/slave.toml`) listens.
const DEFAULT_CONNECT: &str = "tcp/127.0.0.1:7447";

/// Flags of `teleop watch`.
#[derive(clap::Args, Debug, Clone)]
pub struct WatchFlags {
    /// The cell to watch (keys `teleop/<cell>/…`); with --config, defaults to the
    /// file's `[site] cell`.
    #[arg(long)]
    pub cell: Option<String>,
    /// A site's TOML configuration: its `[zenoh]` section is reused (timeouts,
    /// lease, transport options), and the watcher connects to where that site
    /// listens and to what it connects to (0.0.0.0 read as 127.0.0.1, TCP preferred).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Zenoh endpoint to connect to (repeatable) [tcp/127.0.0.1:7447 when neither
    /// this, --listen nor --config is given].
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable) [none].
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh mode [client when there is an endpoint to connect to, else peer].
    #[arg(long, value_parser = ["peer", "client"])]
    pub mode: Option<String>,
    /// One plain line per refresh, no escape sequences (the default when stdout is
    /// not a terminal).
    #[arg(long)]
    pub plain: bool,
    /// Print one frame once both sites have sent a state sample (or --timeout
    /// passed with at least one), then exit; none at all is an error.
    #[arg(long)]
    pub once: bool,
    /// Seconds --once waits for the sites' samples; without --config, also how long
    /// the --connect endpoints are tried.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Seconds between refreshes [0.25 on a terminal, 1 in plain mode].
    #[arg(long)]
    pub interval: Option<f64>,
    /// A site whose newest state sample is older than this (s) is shown stale.
    #[arg(long, default_value_t = 1.0)]
    pub stale: f64,
    /// Mutual TLS (`quic/` endpoints): the deployment's CA certificate. With
    /// --cert and --key, an observer's (`teleop certs --observer NAME`): what the
    /// cell's access control lets observers read is the state, nothing else.
    #[arg(long, requires_all = ["cert", "key"])]
    pub ca: Option<PathBuf>,
    /// This watcher's certificate (with --ca).
    #[arg(long, requires_all = ["ca", "key"])]
    pub cert: Option<PathBuf>,
    /// Its private key (with --ca).
    #[arg(long, requires_all = ["ca", "cert"])]
    pub key: Option<PathBuf>,
}

/// `teleop watch`.
pub fn run(flags: WatchFlags) -> anyhow::Result<()> {
    for (name, v, min) in [
        ("--timeout", Some(flags.timeout), 0.0),
        ("--interval", flags.interval, 0.02),
        ("--stale", Some(flags.stale), 0.0),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v > min && v <= 86_400.0)
        {
            bail!("{name} must be a number of seconds in ({min}, 86400], got {v}");
        }
    }
    let (zenoh, cell) = session_section(&flags)?;
    // Zenoh panics in a current-thread runtime.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(watch(&flags, &zenoh, &cell))
}

/// The `[zenoh]` section the watcher opens its session with, and the cell.
fn session_section(flags: &WatchFlags) -> anyhow::Result<(ZenohSection, String)> {
    let (mut z, file_cell) = match &flags.config {
        Some(path) => {
            let (z, cell) = from_site_config(path)?;
            (z, Some(cell))
        }
        None => {
            let timeout_ms = (flags.timeout * 1000.0).round().max(1.0) as u64;
            let z = ZenohSection {
                connect_timeout_ms: timeout_ms,
                ..ZenohSection::default()
            };
            (z, None)
        }
    };
    if !flags.connect.is_empty() {
        z.connect = flags.connect.clone();
    }
    if !flags.listen.is_empty() {
        z.listen = flags.listen.clone();
    }
    if z.connect.is_empty() && z.listen.is_empty() {
        z.connect = vec![DEFAULT_CONNECT.into()];
    }
    if let (Some(ca), Some(cert), Some(key)) = (&flags.ca, &flags.cert, &flags.key) {
        z.tls = Some(teleop_shell::security::TlsSection {
            ca: ca.clone(),
            cert: cert.clone(),
            key: key.clone(),
            verify_name: true,
        });
    }
    // A watcher is no party of the cell: the cell's access control is the
    // sites' (and the router's), not its own.
    z.access = None;
    z.mode = match &flags.mode {
        Some(m) => m.clone(),
        None if z.connect.is_empty() => "peer".into(),
        None => "client".into(),
    };
    if let Err((key, msg)) = z.validate() {
        let flag = match key.as_str() {
            "zenoh.connect" => "--connect",
            "zenoh.listen" => "--listen",
            "zenoh.mode" => "--mode",
            _ => key.as_str(),
        };
        bail!("{}", msg.replace(key.as_str(), flag));
    }
    let cell = match (&flags.cell, file_cell) {
        (Some(c), _) => c.clone(),
        (None, Some(c)) => c,
        (None, None) => bail!("which cell? give --cell NAME (or --config SITE.toml)"),
    };
    if !valid_cell(&cell) {
        bail!("invalid cell name {cell:?}: a cell is 1–64 characters of A–Z a–z 0–9 _ -");
    }
    Ok((z, cell))
}

/// What the watcher reads of a site's configuration; every other section is the
/// site's business and ignored here.
#[derive(Deserialize)]
struct SiteFile {
    #[serde(default)]
    site: SiteSection,
    #[serde(default)]
    zenoh: ZenohSection,
}

/// A site's `[zenoh]` section, validated as the site validates it, turned into a
/// watcher's: no listening, connecting to the site's own endpoints; and its cell.
fn from_site_config(path: &Path) -> anyhow::Result<(ZenohSection, String)> {
    let (file, source): (SiteFile, String) = teleop_shell::config::load(path)?;
    let fail =
        |(key, msg): (String, String)| teleop_shell::config::invalid(path, &source, &key, msg);
    file.zenoh.validate().map_err(fail)?;
    if !valid_cell(&file.site.cell) {
        return Err(fail((
            "site.cell".into(),
            format!(
                "site.cell must be 1–64 characters of A–Z a–z 0–9 _ -, got {:?}",
                file.site.cell
            ),
        ))
        .into());
    }
    let mut z = file.zenoh;
    z.connect = site_targets(&z.listen, &z.connect);
    z.listen.clear();
    Ok((z, file.site.cell))
}

/// Where to reach a site from its own endpoints: what it listens on (an
/// unspecified address is reached on loopback) and what it connects to, without
/// their link metadata and configuration (`?prio=…;rel=0`, `#…`: a watcher needs
/// one ordinary link). TCP endpoints are kept before UDP ones, and UDP ones only
/// when there is nothing else.
fn site_targets(listen: &[String], connect: &[String]) -> Vec<String> {
    let mut all: Vec<String> = Vec::new();
    // A best-effort QUIC endpoint (QUIC datagrams) carries no session of its own.
    for e in listen
        .iter()
        .chain(connect)
        .filter(|e| !(e.starts_with("quic/") && e.contains("rel=0")))
    {
        let bare = e.split(['?', '#']).next().unwrap_or(e);
        let t = match bare.split_once('/') {
            Some((proto, addr)) => {
                let addr = if let Some(port) = addr.strip_prefix("0.0.0.0:") {
                    format!("127.0.0.1:{port}")
                } else if let Some(port) = addr.strip_prefix("[::]:") {
                    format!("[::1]:{port}")
                } else {
                    addr.to_string()
                };
                format!("{proto}/{addr}")
            }
            None => bare.to_string(),
        };
        if !all.contains(&t) {
            all.push(t);
        }
    }
    let reliable: Vec<String> = all
        .iter()
        .filter(|e| !e.starts_with("udp/"))
        .cloned()
        .collect();
    if reliable.is_empty() { all } else { reliable }
}

/// Which site.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Site {
    Master = 0,
    Slave = 1,
}

impl Site {
    fn name(self) -> &'static str {
        match self {
            Site::Master => "master",
            Site::Slave => "slave",
        }
    }
}

/// What has been heard of one site.
#[derive(Default, Clone)]
struct SiteSeen {
    /// The newest state document.
    doc: Option<Value>,
    /// When it arrived (this host's clock: the document's `t_ns` is the sender's).
    at: Option<Instant>,
    /// State samples received, and those that were not a JSON object.
    samples: u64,
    bad: u64,
    /// The liveliness token: `None` never seen, then present or gone.
    alive: Option<bool>,
}

type Seen = Arc<Mutex<[SiteSeen; 2]>>;

fn lock(seen: &Seen) -> std::sync::MutexGuard<'_, [SiteSeen; 2]> {
    seen.lock().unwrap_or_else(|e| e.into_inner())
}

async fn watch(flags: &WatchFlags, z: &ZenohSection, cell: &str) -> anyhow::Result<()> {
    let keys = CellKeys::new(cell);
    let session = z
        .open()
        .await
        .with_context(|| format!("cell {cell}: cannot watch"))?;
    let seen: Seen = Arc::default();
    let zerr = |what: &str, e: zenoh::Error| anyhow::anyhow!("cell {cell}: {what}: {e}");
    let mut subs = Vec::new();
    for (key, site) in [
        (&keys.state_master, Site::Master),
        (&keys.state, Site::Slave),
    ] {
        let seen = seen.clone();
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let doc = serde_json::from_slice::<Value>(&sample.payload().to_bytes())
                    .ok()
                    .filter(Value::is_object);
                let mut s = lock(&seen);
                let v = &mut s[site as usize];
                v.samples += 1;
                match doc {
                    Some(d) => {
                        v.doc = Some(d);
                        v.at = Some(Instant::now());
                    }
                    None => v.bad += 1,
                }
            })
            .await
            .map_err(|e| zerr(&format!("subscribing to {key}"), e))?;
        subs.push(sub);
    }
    let alive_seen = seen.clone();
    let alive_key = format!("{}/*", keys.alive);
    let alive_sub = session
        .liveliness()
        .declare_subscriber(alive_key.clone())
        .history(true)
        .callback(move |sample| {
            let site = match sample.key_expr().as_str().rsplit('/').next() {
                Some("master") => Site::Master,
                Some("slave") => Site::Slave,
                _ => return,
            };
            let present = sample.kind() == zenoh::sample::SampleKind::Put;
            lock(&alive_seen)[site as usize].alive = Some(present);
        })
        .await
        .map_err(|e| zerr(&format!("subscribing to the liveliness of {alive_key}"), e))?;

    let quit = Arc::new(AtomicBool::new(false));
    {
        use tokio::signal::unix::{SignalKind, signal};
        for kind in [
            SignalKind::interrupt(),
            SignalKind::terminate(),
            SignalKind::hangup(),
            SignalKind::quit(),
        ] {
            let mut s = signal(kind).context("cannot install a signal handler")?;
            let q = quit.clone();
            tokio::spawn(async move {
                s.recv().await;
                q.store(true, Ordering::Relaxed);
            });
        }
    }

    let tty = std::io::stdout().is_terminal() && !flags.plain;
    let view = View {
        cell: cell.to_string(),
        link: describe(z),
        stale: Duration::from_secs_f64(flags.stale),
        started: Instant::now(),
    };
    let result = if flags.once {
        once(flags, &view, &seen, &quit, tty, z).await
    } else {
        live(flags, &view, &seen, &quit, tty).await
    };
    drop(subs);
    drop(alive_sub);
    let _ = session.close().await;
    result
}

/// The session in a few words, for the header.
fn describe(z: &ZenohSection) -> String {
    let mut s = format!("zenoh {}", z.mode);
    if !z.connect.is_empty() {
        s += &format!(" -> {}", z.connect.join(", "));
    }
    if !z.listen.is_empty() {
        s += &format!(" listening {}", z.listen.join(", "));
    }
    s
}

async fn once(
    flags: &WatchFlags,
    view: &View,
    seen: &Seen,
    quit: &AtomicBool,
    tty: bool,
    z: &ZenohSection,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs_f64(flags.timeout);
    loop {
        let heard = lock(seen).clone().map(|s| s.doc.is_some());
        if heard.iter().all(|h| *h) || Instant::now() >= deadline {
            break;
        }
        if quit.load(Ordering::Relaxed) {
            bail!("cell {}: interrupted before any state sample", view.cell);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let snap = lock(seen).clone();
    if snap.iter().all(|s| s.doc.is_none()) {
        let keys = CellKeys::new(&view.cell);
        bail!(
            "cell {}: no state from the master or the slave within {} s (nothing on {} or {}; {})",
            view.cell,
            flags.timeout,
            keys.state_master,
            keys.state,
            describe(z)
        );
    }
    let now = Instant::now();
    let text = if tty {
        view.table(&snap, now, [None, None]).join("\n") + "\n"
    } else {
        view.line(&snap, now, [None, None]) + "\n"
    };
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to stdout")
}

async fn live(
    flags: &WatchFlags,
    view: &View,
    seen: &Seen,
    quit: &AtomicBool,
    tty: bool,
) -> anyhow::Result<()> {
    let interval = Duration::from_secs_f64(flags.interval.unwrap_or(if tty { 0.25 } else { 1.0 }));
    // Restores the terminal when dropped, whatever the way out.
    let mut term = Terminal::new(tty);
    let mut rates = Rates::default();
    let mut out = std::io::stdout();
    loop {
        let snap = lock(seen).clone();
        let now = Instant::now();
        let hz = rates.update(&snap, now);
        let text = if tty {
            let (cols, rows) = term.size();
            let mut frame = String::from("\x1b[H");
            for l in view.table(&snap, now, hz).iter().take(rows) {
                frame.extend(l.chars().take(cols));
                frame.push_str("\x1b[K\n");
            }
            frame.push_str("\x1b[J");
            frame
        } else {
            view.line(&snap, now, hz) + "\n"
        };
        out.write_all(text.as_bytes())
            .and_then(|()| out.flush())
            .context("cannot write to stdout")?;
        let next = Instant::now() + interval;
        loop {
            if quit.load(Ordering::Relaxed) || term.quit_key() {
                return Ok(());
            }
            let left = next.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            tokio::time::sleep(left.min(Duration::from_millis(20))).await;
        }
    }
}

/// State samples per second of each site, from the counts between two frames.
#[derive(Default)]
struct Rates {
    last: Option<(Instant, [u64; 2])>,
    hz: [Option<f64>; 2],
}

impl Rates {
    fn update(&mut self, snap: &[SiteSeen; 2], now: Instant) -> [Option<f64>; 2] {
        let counts = [snap[0].samples, snap[1].samples];
        if let Some((t, c)) = self.last {
            let dt = (now - t).as_secs_f64();
            if dt >= 0.5 {
                for i in 0..2 {
                    self.hz[i] = Some(counts[i].saturating_sub(c[i]) as f64 / dt);
                }
                self.last = Some((now, counts));
            }
        } else {
            self.last = Some((now, counts));
        }
        self.hz
    }
}

/// The terminal while watching: stdin non-canonical without echo (when it is a
/// terminal), the cursor hidden; both restored on drop.
struct Terminal {
    tty: bool,
    saved: Option<libc::termios>,
    keys: bool,
}

impl Terminal {
    fn new(tty: bool) -> Terminal {
        let mut t = Terminal {
            tty,
            saved: None,
            keys: tty && std::io::stdin().is_terminal(),
        };
        if t.keys {
            // SAFETY: tcgetattr/tcsetattr on fd 0 with a termios we own.
            unsafe {
                let mut tio: libc::termios = std::mem::zeroed();
                if libc::tcgetattr(0, &mut tio) == 0 {
                    t.saved = Some(tio);
                    tio.c_lflag &= !(libc::ICANON | libc::ECHO);
                    tio.c_cc[libc::VMIN] = 1;
                    tio.c_cc[libc::VTIME] = 0;
                    libc::tcsetattr(0, libc::TCSANOW, &tio);
                }
            }
        }
        if tty {
            // Hide the cursor, clear the screen once; frames then redraw in place.
            let mut out = std::io::stdout();
            let _ = out
                .write_all(b"\x1b[?25l\x1b[2J")
                .and_then(|()| out.flush());
        }
        t
    }

    /// Columns and rows of the terminal (large when unknown).
    fn size(&self) -> (usize, usize) {
        // SAFETY: TIOCGWINSZ fills a winsize we own.
        let mut ws: libc::winsize = unsafe { std::mem::zeroed() };
        let ok = unsafe { libc::ioctl(1, libc::TIOCGWINSZ, &mut ws) } == 0;
        if ok && ws.ws_col > 0 && ws.ws_row > 0 {
            // One column and one row spare: a full last line would scroll.
            (
                (ws.ws_col as usize).saturating_sub(1).max(1),
                (ws.ws_row as usize).saturating_sub(1).max(1),
            )
        } else {
            (usize::MAX, usize::MAX)
        }
    }

    /// `q`, `Q` or Ctrl-C (the byte, should the terminal not make it a signal)
    /// waiting on stdin; never blocks.
    fn quit_key(&mut self) -> bool {
        if !self.keys {
            return false;
        }
        let mut pfd = libc::pollfd {
            fd: 0,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: poll on one pollfd we own, no wait.
        if unsafe { libc::poll(&mut pfd, 1, 0) } <= 0 {
            return false;
        }
        if pfd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0
            && pfd.revents & libc::POLLIN == 0
        {
            self.keys = false;
            return false;
        }
        let mut buf = [0u8; 64];
        // SAFETY: read into a buffer we own, at most its length.
        let n = unsafe { libc::read(0, buf.as_mut_ptr().cast(), buf.len()) };
        if n <= 0 {
            // End of input (or an error): stop reading keys, keep watching.
            self.keys = false;
            return false;
        }
        buf[..n as usize]
            .iter()
            .any(|b| matches!(b, b'q' | b'Q' | 0x03))
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        if self.tty {
            let mut out = std::io::stdout();
            let _ = out.write_all(b"\x1b[?25h").and_then(|()| out.flush());
        }
        if let Some(tio) = self.saved.take() {
            // SAFETY: puts back the termios read at start.
            unsafe {
                libc::tcsetattr(0, libc::TCSANOW, &tio);
            }
        }
    }
}

/// How frames are drawn.
struct View {
    cell: String,
    link: String,
    stale: Duration,
    started: Instant,
}

/// The channel's energy S = E_in − E_out: what entered at the master's port minus
/// what left at the slave's (≥ 0 for a passive channel, as `teleop demo` reckons it), from the
/// two sites' newest state samples (not paired by time: the figure lags by up to a
/// sample period, 10 ms at the default 100 Hz). `-` until both sites have sent one.
fn channel_energy(snap: &[SiteSeen; 2]) -> String {
    let e = |v: &SiteSeen| v.doc.as_ref().and_then(|d| d["port_energy_j"].as_f64());
    match (e(&snap[0]), e(&snap[1])) {
        (Some(m), Some(s)) => format!("{:.4} J", m - s),
        _ => "-".into(),
    }
}

/// One row: the label on a terminal, the key in plain lines, and the value.
struct Row {
    label: &'static str,
    key: &'static str,
    value: String,
}

const LABEL_W: usize = 18;
const COL_W: usize = 26;

impl View {
    /// The frame on a terminal: a header and one column per site.
    fn table(&self, snap: &[SiteSeen; 2], now: Instant, hz: [Option<f64>; 2]) -> Vec<String> {
        let m = self.rows(&snap[0], now, hz[0]);
        let s = self.rows(&snap[1], now, hz[1]);
        let mut lines = vec![
            format!(
                "teleop watch  cell {}  {:.0} s  ({})",
                self.cell,
                (now - self.started).as_secs_f64(),
                self.link
            ),
            String::new(),
            format!("{:LABEL_W$}{:COL_W$}{}", "", "master", "slave"),
        ];
        for (a, b) in m.iter().zip(&s) {
            lines.push(format!("{:LABEL_W$}{:COL_W$}{}", a.label, a.value, b.value));
        }
        lines.push(format!(
            "{:LABEL_W$}{}",
            "channel energy S",
            channel_energy(snap)
        ));
        lines.push(String::new());
        lines.push("q or Ctrl-C quits".into());
        lines
    }

    /// One plain line: `cell=… t=… channel_energy=… | master key=value … | slave key=value …`.
    fn line(&self, snap: &[SiteSeen; 2], now: Instant, hz: [Option<f64>; 2]) -> String {
        let e: String = channel_energy(snap).split_whitespace().collect();
        let mut l = format!(
            "cell={} t={:.1}s channel_energy={e}",
            self.cell,
            (now - self.started).as_secs_f64()
        );
        for (site, seen) in [Site::Master, Site::Slave].into_iter().zip(snap) {
            l += &format!(" | {}", site.name());
            for r in self.rows(seen, now, hz[site as usize]) {
                let v: String = r.value.split_whitespace().collect();
                l += &format!(" {}={}", r.key, v);
            }
        }
        l
    }

    fn rows(&self, v: &SiteSeen, now: Instant, hz: Option<f64>) -> Vec<Row> {
        let row = |label, key, value: String| Row { label, key, value };
        let alive = match v.alive {
            None => "absent",
            Some(true) => "alive",
            Some(false) => "gone",
        };
        let age = match v.at {
            None => "never".to_string(),
            Some(t) => {
                let a = now.saturating_duration_since(t);
                if a > self.stale {
                    format!("stale ({:.1} s)", a.as_secs_f64())
                } else {
                    format!("{:.0} ms", a.as_secs_f64() * 1000.0)
                }
            }
        };
        let mut samples = match hz {
            Some(h) => format!("{} ({h:.0} Hz)", v.samples),
            None => v.samples.to_string(),
        };
        if v.bad > 0 {
            samples += &format!(" ({} bad)", v.bad);
        }
        let null = Value::Null;
        let d = v.doc.as_ref().unwrap_or(&null);
        // Received text, printed: control characters (a terminal's escape
        // sequences among them) shown escaped, and at most 64 characters.
        let text = |k: &str| printable(d[k].as_str().unwrap_or("-"));
        let num = |x: &Value, unit: &str, digits: usize| match x.as_f64() {
            Some(x) => format!("{x:.digits$}{unit}"),
            None => "-".into(),
        };
        let int = |x: &Value| match x.as_u64() {
            Some(n) => n.to_string(),
            None => "-".into(),
        };
        let yes_no = |x: &Value, yes: &str| match x.as_bool() {
            Some(true) => yes.to_string(),
            Some(false) => "no".into(),
            None => "-".into(),
        };
        let norms = |x: &Value, lin: &str, rot: &str| match x.as_array() {
            Some(a) if a.len() == 6 => {
                let f: Vec<f64> = a.iter().map(|e| e.as_f64().unwrap_or(f64::NAN)).collect();
                let n = |s: &[f64]| s.iter().map(|e| e * e).sum::<f64>().sqrt();
                format!("{:.2} {lin}, {:.3} {rot}", n(&f[..3]), n(&f[3..]))
            }
            _ => "-".into(),
        };
        let loss = match d["loss"].as_f64() {
            Some(l) => format!("{:.2} %", 100.0 * l),
            None => "-".into(),
        };
        let p = &d["packets"];
        vec![
            row("liveliness", "alive", alive.into()),
            row("last state", "age", age),
            row("state samples", "samples", samples),
            row("link", "link", text("link")),
            row("mode", "mode", text("mode")),
            row("session", "session", text("session")),
            row("e-stop", "estop", yes_no(&d["estop"], "LATCHED")),
            row("rtt", "rtt", num(&d["rtt_ms"], " ms", 1)),
            row(
                "newest packet age",
                "since_packet",
                num(&d["since_packet_ms"], " ms", 1),
            ),
            row("loss", "loss", loss),
            row("jitter buffer", "fill", num(&d["buffer_fill"], "", 2)),
            row("port energy", "energy", num(&d["port_energy_j"], " J", 4)),
            row(
                "passivity margin",
                "margin",
                num(&d["passivity_margin_j"], " J", 4),
            ),
            row(
                "tracking error",
                "error",
                norms(&d["tracking_error"], "cm", "rad"),
            ),
            row("force", "force", norms(&d["force"], "N", "Nm")),
            row("contact", "contact", yes_no(&d["contact"], "yes")),
            row("deadline misses", "misses", int(&d["deadline_misses"])),
            row("packets sent", "sent", int(&p["sent"])),
            row("        accepted", "accepted", int(&p["accepted"])),
            row("        lost", "lost", int(&p["lost"])),
            row("        refused", "refused", int(&p["refused"])),
            row("tick", "tick", int(&d["tick"])),
        ]
    }
}

/// `s` safe to print on a terminal: control characters escaped (`\u{1b}`), cut
/// to 64 characters with `…`.
fn printable(s: &str) -> String {
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i == 64 {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn received_text_is_printed_without_control_characters() {
        assert_eq!(printable("engaged"), "engaged");
        assert_eq!(
            printable("\u{1b}[2J\u{1b}]0;owned\u{7}x"),
            "\\u{1b}[2J\\u{1b}]0;owned\\u{7}x"
        );
        let long = "a".repeat(100);
        assert_eq!(printable(&long), format!("{}…", "a".repeat(64)));
    }

    #[test]
    fn a_sites_endpoints_become_a_watchers_connect_list() {
        let slave = [
            "tcp/0.0.0.0:7447".to_string(),
            "udp/0.0.0.0:7448".to_string(),
        ];
        assert_eq!(site_targets(&slave, &[]), ["tcp/127.0.0.1:7447"]);
        let master = [
            "tcp/10.0.0.2:7447".to_string(),
            "udp/10.0.0.2:7448?prio=1-1;rel=0#exit_on_failure=false".to_string(),
        ];
        assert_eq!(site_targets(&[], &master), ["tcp/10.0.0.2:7447"]);
        let udp_only = ["udp/[::]:7448?prio=1-1;rel=0".to_string()];
        assert_eq!(site_targets(&udp_only, &[]), ["udp/[::1]:7448"]);
    }
}
