//! `teleop bench router`: one `teleop router` serving N cells at 1 kHz.
//!
//! For each N of `--cells`, a fresh `teleop router` child process (this very
//! binary) listens on a free loopback TCP port with its metrics endpoint. N cells
//! then run through it: each cell is a pair of Zenoh client sessions of this
//! process (the "master" and the "slave"), both connected to the router over TCP,
//! so every datagram crosses the router twice per round trip. The master side
//! publishes a 104-byte datagram (the size of the sites' wire packets) on
//! `teleop/<cell>/m2s` at 1 kHz, the slave side echoes it on `teleop/<cell>/s2m`
//! from its subscriber callback, and the master side's subscriber takes the round
//! trip from the send time stamped in the payload. The QoS are the sites' data
//! QoS: best-effort, express, congestion control `drop`, priority `real-time`.
//!
//! The sessions are in-process on purpose: 2 × 50 site processes with their 1 kHz
//! loops on a 2-core machine would measure the scheduler, not the router. Each
//! cell's master side has its own send thread (as each master site has), paced on
//! an absolute-deadline schedule (no drift), cell i's phase offset by i/N of the
//! period; the slave side echoes from Zenoh's callback, as the bare ping-pong of
//! `teleop bench sites` does.
//!
//! Figures per N: RTT p50/p99/p99.9/max, loss (datagrams of the measured window
//! never echoed within 0.5 s of the last send), the router's CPU (utime + stime
//! from `/proc/<pid>/stat` over the measured window, % of one core), the bench
//! process's own CPU, the busiest threads of each (`/proc/<pid>/task`), and how
//! late the send threads were against their deadlines. One JSON line per N on stdout, a table on stderr.

use anyhow::{Context, bail};
use serde_json::json;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use teleop_shell::clock::{monotonic_ns, sleep_until_ns};
use teleop_shell::net::{CellKeys, DataLink, ZenohSection};
use zenoh::Wait;

/// Flags of `teleop bench router`.
#[derive(clap::Args, Debug, Clone)]
pub struct RouterBenchFlags {
    /// Numbers of cells, one run (and one fresh router) each.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50")]
    pub cells: Vec<usize>,
    /// Seconds measured per run, after 1 s of warm-up.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// The router on the last CPU, this process (the cells) on the others, so
    /// that the load generator does not share the router's core.
    #[arg(long)]
    pub pin: bool,
}

/// Bytes per datagram: the sites' wire packets (TDPA 6-DOF v2: 104 B).
const DATAGRAM_BYTES: usize = 104;
/// Ticks of warm-up before the measured window.
const WARM_TICKS: u64 = 1000;
const PERIOD_NS: u64 = 1_000_000;
/// The sequence number of a readiness probe.
const PROBE: u64 = u64::MAX;
const MAGIC: &[u8; 4] = b"TLRB";

fn free_tcp_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// utime + stime of a process, in seconds.
fn cpu_seconds(pid: &str) -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .with_context(|| format!("cannot read /proc/{pid}/stat"))?;
    // The fields after the command name (which may hold spaces) in parentheses:
    // state is field 3, utime field 14, stime field 15.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .context("malformed /proc stat")?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| -> anyhow::Result<f64> {
        Ok(f.get(i).context("short /proc stat")?.parse::<u64>()? as f64)
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Ok((ticks(11)? + ticks(12)?) / hz)
}

/// utime + stime (s) of each thread of a process, by thread id, with its name.
fn thread_cpu(pid: &str) -> std::collections::BTreeMap<String, (String, f64)> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for e in dir.flatten() {
        let tid = e.file_name().to_string_lossy().into_owned();
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        let name = stat
            .split_once('(')
            .and_then(|(_, r)| r.rsplit_once(')'))
            .map_or(String::new(), |(n, _)| n.to_string());
        if let Ok(secs) = cpu_seconds(&format!("{pid}/task/{tid}")) {
            out.insert(tid, (name, secs));
        }
    }
    out
}

/// The three busiest threads over a window: "name NN %" (% of one core).
fn busiest(
    a: &std::collections::BTreeMap<String, (String, f64)>,
    b: &std::collections::BTreeMap<String, (String, f64)>,
    wall: f64,
) -> Vec<String> {
    let mut d: Vec<(f64, &str)> = b
        .iter()
        .map(|(tid, (name, s))| (s - a.get(tid).map_or(0.0, |x| x.1), name.as_str()))
        .collect();
    d.sort_by(|x, y| y.0.total_cmp(&x.0));
    d.iter()
        .take(3)
        .map(|(s, name)| format!("{name} {:.0} %", 100.0 * s / wall))
        .collect()
}

/// The CPUs this thread may run on.
fn allowed_cpus() -> anyhow::Result<Vec<usize>> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the size passed is its own.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r != 0 {
        return Err(std::io::Error::last_os_error()).context("sched_getaffinity");
    }
    // SAFETY: CPU_ISSET reads the set within its size.
    Ok((0..libc::CPU_SETSIZE as usize)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect())
}

fn cpu_set(cpus: &[usize]) -> libc::cpu_set_t {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    set
}

/// Restricts the calling thread (and the threads it starts from now on).
fn pin_self(cpus: &[usize]) -> anyhow::Result<()> {
    let set = cpu_set(cpus);
    // SAFETY: a valid set and its size.
    let r = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if r != 0 {
        return Err(std::io::Error::last_os_error()).context("sched_setaffinity");
    }
    Ok(())
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The router child: stopped (SIGTERM, then SIGKILL after 2 s) and its folder
/// removed when dropped, on success and on error alike.
struct RouterChild {
    child: Child,
    dir: PathBuf,
    port: u16,
    metrics: u16,
}

impl RouterChild {
    fn start(cpu: Option<usize>) -> anyhow::Result<Self> {
        let dir = std::env::temp_dir().join(format!(
            "teleop-bench-router-{}-{}",
            std::process::id(),
            monotonic_ns()
        ));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let (port, metrics) = (free_tcp_port()?, free_tcp_port()?);
        let cfg = dir.join("router.toml");
        std::fs::write(
            &cfg,
            format!(
                "[router]\nmetrics = \"127.0.0.1:{metrics}\"\n\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n"
            ),
        )?;
        let log = std::fs::File::create(dir.join("router.log"))?;
        let exe = std::env::current_exe().context("cannot find this executable")?;
        let mut cmd = Command::new(exe);
        if let Some(c) = cpu {
            use std::os::unix::process::CommandExt;
            let set = cpu_set(&[c]);
            // SAFETY: only sched_setaffinity (a system call, async-signal-safe)
            // runs between fork and exec.
            unsafe {
                cmd.pre_exec(move || {
                    if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0
                    {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let child = cmd
            .arg("router")
            .arg("--config")
            .arg(&cfg)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .context("cannot start `teleop router`")?;
        let mut r = RouterChild {
            child,
            dir,
            port,
            metrics,
        };
        let t0 = Instant::now();
        loop {
            if let Some(st) = r.child.try_wait()? {
                bail!("`teleop router` exited at start ({st}): {}", r.log_tail());
            }
            if r.scrape("teleop_router_up", "").is_some_and(|v| v == 1.0) {
                return Ok(r);
            }
            if t0.elapsed() > Duration::from_secs(10) {
                bail!(
                    "`teleop router` not up within 10 s (metrics 127.0.0.1:{metrics}): {}",
                    r.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn pid(&self) -> String {
        self.child.id().to_string()
    }

    /// The sum of the router's series `name` whose labels contain `label`.
    fn scrape(&self, name: &str, label: &str) -> Option<f64> {
        let m = teleop_shell::metrics::scrape(([127, 0, 0, 1], self.metrics).into())?;
        let v: Vec<f64> = m
            .iter()
            .filter(|(k, _)| {
                (k == name || k.starts_with(&format!("{name}{{"))) && k.contains(label)
            })
            .map(|(_, v)| *v)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum())
    }

    fn log_tail(&self) -> String {
        let t = std::fs::read_to_string(self.dir.join("router.log")).unwrap_or_default();
        let lines: Vec<&str> = t.lines().collect();
        lines[lines.len().saturating_sub(5)..].join(" | ")
    }
}

impl Drop for RouterChild {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
            }
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(2) {
                if let Ok(Some(_)) = self.child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// One run's figures.
struct Figures {
    cells: usize,
    samples: usize,
    rtt_us: [f64; 4],
    loss: f64,
    router_cpu: f64,
    bench_cpu: f64,
    late_us_p99: f64,
    router_threads: Vec<String>,
    bench_threads: Vec<String>,
    load_before: String,
    load_after: String,
}

fn r1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

/// The master side's record of round trips: slot `cell * ticks + seq` holds the
/// RTT in ns (0: not echoed).
struct Table {
    rtt_ns: Vec<AtomicU64>,
    ready: Vec<AtomicBool>,
    ticks: u64,
}

impl Table {
    fn on_echo(&self, b: &[u8], now: u64) {
        if b.len() != DATAGRAM_BYTES || &b[20..24] != MAGIC {
            return;
        }
        let word = |r: std::ops::Range<usize>| {
            let mut w = [0u8; 8];
            w[..r.len()].copy_from_slice(&b[r]);
            u64::from_le_bytes(w)
        };
        let (seq, t0, cell) = (word(0..8), word(8..16), word(16..20) as usize);
        if cell >= self.ready.len() {
            return;
        }
        if seq == PROBE {
            self.ready[cell].store(true, Ordering::Relaxed);
        } else if (WARM_TICKS..WARM_TICKS + self.ticks).contains(&seq) {
            let rtt = now.saturating_sub(t0).max(1);
            self.rtt_ns[cell * self.ticks as usize + (seq - WARM_TICKS) as usize]
                .store(rtt, Ordering::Relaxed);
        }
    }
}

fn datagram(cell: usize, seq: u64) -> Vec<u8> {
    let mut p = vec![0u8; DATAGRAM_BYTES];
    p[0..8].copy_from_slice(&seq.to_le_bytes());
    p[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
    p[16..20].copy_from_slice(&(cell as u32).to_le_bytes());
    p[20..24].copy_from_slice(MAGIC);
    // The rest: bytes that change with the tick, as the wire's floats and CRC do.
    let mut x = seq.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ cell as u64;
    for b in &mut p[24..] {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = x as u8;
    }
    p
}

/// N cells through one fresh router for `seconds`.
fn run_cells(n: usize, seconds: f64, router_cpu: Option<usize>) -> anyhow::Result<Figures> {
    let load_before = loadavg();
    let router = RouterChild::start(router_cpu)?;
    let ticks = (seconds * 1000.0).round() as u64;
    let table = Arc::new(Table {
        rtt_ns: (0..n as u64 * ticks).map(|_| AtomicU64::new(0)).collect(),
        ready: (0..n).map(|_| AtomicBool::new(false)).collect(),
        ticks,
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let client = ZenohSection {
        mode: "client".into(),
        connect: vec![format!("tcp/127.0.0.1:{}", router.port)],
        data_link: DataLink::Any,
        ..Default::default()
    };
    // The cells' sessions, publishers and subscribers (dropped at the end).
    let mut sessions = Vec::with_capacity(2 * n);
    let mut subscribers = Vec::with_capacity(2 * n);
    let mut publishers = Vec::with_capacity(n);
    let declared: anyhow::Result<()> = rt.block_on(async {
        let publisher = crate::bench_sites::bench_publisher::<String>;
        for cell in 0..n {
            let keys = CellKeys::new(&format!("bench-router-{cell}"));
            let slave = client.open().await?;
            let back = publisher(&slave, keys.s2m.clone()).map_err(z)?;
            subscribers.push(
                slave
                    .declare_subscriber(keys.m2s.clone())
                    .callback(move |s| {
                        let _ = back.put(s.payload().clone()).wait();
                    })
                    .wait()
                    .map_err(z)?,
            );
            let master = client.open().await?;
            let t = table.clone();
            subscribers.push(
                master
                    .declare_subscriber(keys.s2m.clone())
                    .callback(move |s| {
                        let now = monotonic_ns();
                        t.on_echo(&s.payload().to_bytes(), now);
                    })
                    .wait()
                    .map_err(z)?,
            );
            publishers.push(publisher(&master, keys.m2s.clone()).map_err(z)?);
            sessions.push(slave);
            sessions.push(master);
        }
        Ok(())
    });
    declared.with_context(|| format!("opening {n} cells' sessions through the router"))?;
    // Every cell echoes, and every session is the router's client.
    let t_up = Instant::now();
    while table.ready.iter().any(|r| !r.load(Ordering::Relaxed)) {
        if t_up.elapsed() > Duration::from_secs(15) {
            let missing = table
                .ready
                .iter()
                .filter(|r| !r.load(Ordering::Relaxed))
                .count();
            bail!("{missing} of {n} cells did not echo within 15 s");
        }
        for (cell, p) in publishers.iter().enumerate() {
            if !table.ready[cell].load(Ordering::Relaxed) {
                let _ = p.put(datagram(cell, PROBE)).wait();
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // The router's gauge is refreshed every 500 ms.
    let mut clients = None;
    let t_count = Instant::now();
    while t_count.elapsed() < Duration::from_secs(5) {
        clients = router.scrape("teleop_router_transports", "client");
        if clients == Some((2 * n) as f64) {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if clients != Some((2 * n) as f64) {
        bail!(
            "the router counts {clients:?} client sessions, expected {}",
            2 * n
        );
    }

    // The masters' send threads, one per cell as each master site has its own:
    // tick k of cell i is due at start + k ms + i/N ms.
    let rpid = router.pid();
    let start = monotonic_ns() + 50 * PERIOD_NS;
    let senders: Vec<_> = publishers
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            std::thread::Builder::new()
                .name(format!("cell-{i}"))
                .spawn(move || {
                    let _ = teleop_shell::rt::set_timer_slack(1);
                    let mut late = Vec::with_capacity(ticks as usize);
                    for k in 0..WARM_TICKS + ticks {
                        let due = start + k * PERIOD_NS + i as u64 * PERIOD_NS / n as u64;
                        sleep_until_ns(due);
                        let now = monotonic_ns();
                        let _ = p.put(datagram(i, k)).wait();
                        if k >= WARM_TICKS {
                            late.push(now.saturating_sub(due) as f64 / 1000.0);
                        }
                    }
                    (late, p)
                })
        })
        .collect::<Result<_, _>>()
        .context("cannot start the cells' send threads")?;
    let snapshot = || -> anyhow::Result<_> {
        Ok((
            monotonic_ns(),
            cpu_seconds(&rpid)?,
            cpu_seconds("self")?,
            thread_cpu(&rpid),
            thread_cpu("self"),
        ))
    };
    sleep_until_ns(start + WARM_TICKS * PERIOD_NS - PERIOD_NS / 4);
    let w0 = snapshot()?;
    let mut late = Vec::with_capacity((n as u64 * ticks) as usize);
    let mut publishers = Vec::with_capacity(n);
    for t in senders {
        let (l, p) = t
            .join()
            .map_err(|_| anyhow::anyhow!("a send thread panicked"))?;
        late.extend(l);
        publishers.push(p);
    }
    let w1 = snapshot()?;
    // The last echoes.
    std::thread::sleep(Duration::from_millis(500));
    let wall = (w1.0 - w0.0) as f64 * 1e-9;
    let router_cpu = 100.0 * (w1.1 - w0.1) / wall;
    let bench_cpu = 100.0 * (w1.2 - w0.2) / wall;
    let router_threads = busiest(&w0.3, &w1.3, wall);
    let bench_threads = busiest(&w0.4, &w1.4, wall);
    let mut rtts: Vec<f64> = table
        .rtt_ns
        .iter()
        .map(|r| r.load(Ordering::Relaxed))
        .filter(|&r| r > 0)
        .map(|r| r as f64 / 1000.0)
        .collect();
    let expected = table.rtt_ns.len();
    let loss = 1.0 - rtts.len() as f64 / expected as f64;
    rtts.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if rtts.is_empty() {
            f64::NAN
        } else {
            rtts[((rtts.len() - 1) as f64 * p).round() as usize]
        }
    };
    let rtt_us = [q(0.5), q(0.99), q(0.999), q(1.0)];
    late.sort_by(f64::total_cmp);
    let late_us_p99 = late
        .get(((late.len().max(1) - 1) as f64 * 0.99).round() as usize)
        .copied()
        .unwrap_or(f64::NAN);
    drop(publishers);
    drop(subscribers);
    rt.block_on(async {
        for s in sessions {
            let _ = s.close().await;
        }
    });
    let load_after = loadavg();
    drop(router);
    Ok(Figures {
        cells: n,
        samples: rtts.len(),
        rtt_us,
        loss,
        router_cpu,
        bench_cpu,
        late_us_p99,
        router_threads,
        bench_threads,
        load_before,
        load_after,
    })
}

/// `teleop bench router`.
pub fn run(f: RouterBenchFlags) -> anyhow::Result<()> {
    if !(f.seconds.is_finite() && (1.0..=600.0).contains(&f.seconds)) {
        bail!("--seconds must be in [1, 600], got {}", f.seconds);
    }
    if f.cells.is_empty() || f.cells.iter().any(|&n| !(1..=200).contains(&n)) {
        bail!("--cells must list numbers in [1, 200], got {:?}", f.cells);
    }
    eprintln!(
        "bench router: one `teleop router` child per run; each cell is two in-process Zenoh \
         client sessions of this process (master and slave) through it, {DATAGRAM_BYTES}-byte \
         datagrams at 1 kHz each way with the sites' data QoS (in-process: 2×N site processes \
         on this machine would measure the scheduler, not the router)"
    );
    // Pinned: the router on the last CPU, this process (all its threads, started
    // from here on) on the others.
    let router_cpu = if f.pin {
        let cpus = allowed_cpus()?;
        let (&last, rest) = cpus
            .split_last()
            .context("no CPU in this process's affinity mask")?;
        if rest.is_empty() {
            bail!("--pin needs at least 2 CPUs, this process may use {cpus:?}");
        }
        pin_self(rest)?;
        eprintln!("bench router: the router pinned to CPU {last}, the cells to CPUs {rest:?}");
        Some(last)
    } else {
        None
    };
    let mut all = Vec::new();
    for &n in &f.cells {
        eprintln!(
            "bench router: {n} cell(s), {} s measured after 1 s of warm-up (load average {})",
            f.seconds,
            loadavg()
        );
        let g = run_cells(n, f.seconds, router_cpu)?;
        outln!(
            "{}",
            json!({
                "name": format!("router {n} cells"),
                "cells": n,
                "seconds": f.seconds,
                "router_pinned_cpu": router_cpu,
                "datagrams_per_s_through_router": 2 * n * 1000,
                "samples": g.samples,
                "rtt_p50_us": r1(g.rtt_us[0]),
                "rtt_p99_us": r1(g.rtt_us[1]),
                "rtt_p999_us": r1(g.rtt_us[2]),
                "rtt_max_us": r1(g.rtt_us[3]),
                "loss_fraction": g.loss,
                "router_cpu_percent": r1(g.router_cpu),
                "bench_cpu_percent": r1(g.bench_cpu),
                "publish_late_us_p99": r1(g.late_us_p99),
                "router_busiest_threads": g.router_threads,
                "bench_busiest_threads": g.bench_threads,
                "loadavg_before": g.load_before,
                "loadavg_after": g.load_after,
            })
        );
        all.push(g);
    }
    eprintln!(
        "\n| cells | RTT p50 | p99 | p99.9 | max | loss | router CPU | bench process CPU | send late p99 | router's busiest threads | load average before → after |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for g in &all {
        eprintln!(
            "| {} | {:.1} µs | {:.1} µs | {:.1} µs | {:.1} µs | {:.4} % | {:.1} % | {:.1} % | {:.1} µs | {} | {} → {} |",
            g.cells,
            g.rtt_us[0],
            g.rtt_us[1],
            g.rtt_us[2],
            g.rtt_us[3],
            100.0 * g.loss,
            g.router_cpu,
            g.bench_cpu,
            g.late_us_p99,
            g.router_threads.join(", "),
            g.load_before,
            g.load_after
        );
    }
    if let (Some(a), Some(b)) = (all.first(), all.last())
        && all.len() > 1
    {
        let ratio = b.rtt_us[1] / a.rtt_us[1];
        eprintln!(
            "\nRTT p99 from {} to {} cells: ×{ratio:.2} (goal ≤ ×2: {})",
            a.cells,
            b.cells,
            if ratio <= 2.0 { "met" } else { "not met" }
        );
    }
    Ok(())
}
