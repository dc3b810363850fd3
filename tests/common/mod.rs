//! Helpers of the end-to-end tests: real `teleop` processes, real Zenoh sessions
//! on loopback, free ports, Prometheus scrapes. Every child is killed when its
//! guard drops, so a failing test leaves no process behind.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const TELEOP: &str = env!("CARGO_BIN_EXE_teleop");

/// A child process killed on drop.
pub struct Proc {
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    pub fn spawn(dir: &Path, name: &str, args: &[&str]) -> Proc {
        Proc::spawn_with(Command::new(TELEOP), dir, name, args)
    }
    /// `cmd ARGS` (a `teleop` run through a wrapper such as `ip netns exec`).
    pub fn spawn_with(mut cmd: Command, dir: &Path, name: &str, args: &[&str]) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let f = std::fs::File::create(&log).unwrap();
        let child = cmd
            .args(args)
            .stdin(Stdio::null())
            .stdout(f.try_clone().unwrap())
            .stderr(f)
            .env("NO_COLOR", "1")
            .spawn()
            .expect("spawn teleop");
        Proc { child, log }
    }
    pub fn signal(&self, sig: i32) {
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    /// SIGINT and wait (SIGKILL after 5 s).
    pub fn stop(mut self) -> String {
        self.signal(libc::SIGINT);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.log_text()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A loopback port free now for UDP or TCP, never the same twice in this test
/// binary ([`teleop_shell::ports::free_loopback_port`]: below the ephemeral range,
/// which a parallel test's sockets could take it from).
fn free_port(udp: bool) -> u16 {
    static TAKEN: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());
    let mut taken = TAKEN.lock().unwrap_or_else(|e| e.into_inner());
    teleop_shell::ports::free_loopback_port(udp, &mut taken).expect("a free loopback port")
}

pub fn free_tcp() -> u16 {
    free_port(false)
}

pub fn free_udp() -> u16 {
    free_port(true)
}

/// A test's scratch folder under the system's temporary directory, removed when
/// the guard drops after a passing test (hundreds of megabytes of recordings and
/// lab output a run otherwise leaves behind), kept after a failing one, or always
/// with `TELEOP_KEEP_TEST_DIRS=1`, for its logs.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TempDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for its logs: {}", self.0.display());
        } else if std::env::var_os("TELEOP_KEEP_TEST_DIRS").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

pub fn tempdir(name: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("teleop-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

/// Prometheus text of `port`'s /metrics, as (series, value) pairs.
pub fn scrape(port: u16) -> Option<Vec<(String, f64)>> {
    teleop_shell::metrics::scrape(([127, 0, 0, 1], port).into())
}

/// The sum of the series of `name` whose labels contain `label`.
pub fn metric(m: &[(String, f64)], name: &str, label: &str) -> f64 {
    m.iter()
        .filter(|(k, _)| (k == name || k.starts_with(&format!("{name}{{"))) && k.contains(label))
        .map(|(_, v)| *v)
        .sum()
}

/// Polls `cond` on `port`'s metrics every 100 ms until it holds or `timeout` passes.
pub fn wait_metrics(port: u16, timeout: Duration, cond: impl Fn(&[(String, f64)]) -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Some(m) = scrape(port)
            && cond(&m)
        {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// A pair of site configs on loopback, peer to peer (no relay).
pub struct Pair {
    pub dir: TempDir,
    pub master_cfg: PathBuf,
    pub slave_cfg: PathBuf,
    pub master_metrics: u16,
    pub slave_metrics: u16,
    pub slave_tcp: u16,
    pub slave_udp: u16,
}

pub fn pair(name: &str, scheme: &str, preset: &str, extra_slave: &str) -> Pair {
    let dir = tempdir(name);
    let (tcp, udp, mm, sm) = (free_tcp(), free_udp(), free_tcp(), free_tcp());
    let cell = format!("{name}{}", std::process::id());
    let common = format!(
        "[loop]\nrate_hz = 1000\n\n[scheme]\nkind = {scheme:?}\n\n[supervisor]\nforce_scale = 0.25\n\n"
    );
    let slave = format!(
        "[site]\ncell = {cell:?}\nmetrics = \"127.0.0.1:{sm}\"\nseries = {:?}\n\n{common}[zenoh]\nlisten = [\"tcp/127.0.0.1:{tcp}\", \"udp/127.0.0.1:{udp}\"]\n\n{extra_slave}\n",
        dir.join("slave.csv").display().to_string()
    );
    let master = format!(
        "[site]\ncell = {cell:?}\nmetrics = \"127.0.0.1:{mm}\"\nseries = {:?}\n\n{common}[zenoh]\nconnect = [\"tcp/127.0.0.1:{tcp}\", \"udp/127.0.0.1:{udp}?prio=1-1;rel=0#exit_on_failure=false\"]\n\n[operator]\npreset = {preset:?}\n",
        dir.join("master.csv").display().to_string()
    );
    let slave_cfg = dir.join("slave.toml");
    let master_cfg = dir.join("master.toml");
    std::fs::write(&slave_cfg, slave).unwrap();
    std::fs::write(&master_cfg, master).unwrap();
    Pair {
        dir,
        master_cfg,
        slave_cfg,
        master_metrics: mm,
        slave_metrics: sm,
        slave_tcp: tcp,
        slave_udp: udp,
    }
}

/// `teleop demo` with `args` into a fresh folder; returns the folder and summary.json.
pub fn demo(name: &str, args: &[&str]) -> (TempDir, serde_json::Value, String) {
    let dir = tempdir(name);
    let out = Command::new(TELEOP)
        .arg("demo")
        .arg("--out")
        .arg(&dir)
        .arg("--quiet")
        .arg("--cell")
        .arg(format!("{name}{}", std::process::id()))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run teleop demo");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "teleop demo {args:?} failed:\n{text}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    (dir, summary, text)
}

/// `teleop certs --out DIR ARGS` (a CA reused from DIR when there is one).
pub fn teleop_certs(dir: &Path, args: &[&str]) {
    let out = Command::new(TELEOP)
        .arg("certs")
        .arg("--out")
        .arg(dir)
        .args(args)
        .output()
        .expect("run teleop certs");
    assert!(
        out.status.success(),
        "teleop certs {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `CLOCK_MONOTONIC` in ns (the clock of the sites' series).
#[allow(unused_imports)]
pub use teleop_shell::clock::monotonic_ns;

/// One end-to-end test at a time per test binary: each runs several real-time
/// processes, and two vCPUs shared by more would measure the machine, not teleop.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// `$TELEOP_PYTHON` (the venv `scripts/test` makes, with eclipse-zenoh and mcap);
/// `None` (the test skips, saying why) when unset, a failure when `CI=true`.
pub fn python(test: &str) -> Option<String> {
    match std::env::var("TELEOP_PYTHON") {
        Ok(p) if !p.is_empty() => {
            assert!(
                Path::new(&p).exists(),
                "TELEOP_PYTHON={p} does not exist: run scripts/test"
            );
            Some(p)
        }
        _ => {
            let msg = "TELEOP_PYTHON is unset: run scripts/test, which makes the Python \
                       environment (target/pyenv: eclipse-zenoh, mcap) and sets it";
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("{msg} (CI=true: not skipped)");
            }
            eprintln!("{test} skipped: {msg}");
            None
        }
    }
}
