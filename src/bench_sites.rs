//! `teleop bench sites`: the sites' speed on this machine, each figure against a
//! baseline measured in the same run.
//!
//! 1. Round trip on loopback at 1 kHz with packet-sized payloads: raw UDP
//!    ping-pong (the floor), bare Zenoh ping-pong (two sessions with the sites'
//!    links and QoS, and Zenoh's low-latency mode over TCP and over UDP), and the
//!    two sites themselves (`teleop demo --direct`, the echo RTT without the peer's
//!    hold).
//! 2. The loop while the whole demo runs (both sites and the relay, `internet`
//!    profile), for each wait strategy and scheduler: period jitter
//!    |period − 1 ms| p50/p99/p99.9, deadline misses, compute per tick, the relay's
//!    delivery-time error, and how late an ordinary thread of this process wakes
//!    from a 1 ms sleep meanwhile (whether the machine stays usable).
//! 3. The relay alone: datagrams per second through an ideal UDP relay at full
//!    speed, and its delivery-time error at that load.
//!
//! Prints a Markdown table and writes it, with every figure as JSON, to the output
//! folder (`sites.md`, `sites.json`).

use crate::demo::free_port;
use anyhow::{Context, bail};
use serde_json::{Value, json};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use teleop_shell::clock::{monotonic_ns, sleep_until_ns};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority, Reliability};

/// Flags of `teleop bench sites`.
#[derive(clap::Args, Debug, Clone)]
pub struct SitesBenchFlags {
    /// Seconds of each demo run (one per loop variant, plus the direct one).
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Round trips per ping-pong baseline (at 1 kHz, after 500 of warm-up).
    #[arg(long, default_value_t = 5000)]
    pub pings: usize,
    /// Rounds: every loop variant and the direct run once per round.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Output folder.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Only one part: `loop`, `rtt` or `relay` [all].
    #[arg(long)]
    pub only: Option<String>,
}

/// Payload size of the ping-pongs: a 6-DOF CSM packet of the wire format.
const PING_BYTES: usize = 96;

fn quantiles(mut v: Vec<f64>) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    [q(0.5), q(0.99), q(0.999)]
}

fn r1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

/// The CPU latency request the sites hold (`[loop] cpu_latency_us`, 0 µs by
/// default), held by the bench around each baseline so that the baselines and
/// the sites run on the same machine state (root only; `None` otherwise, and
/// then the sites cannot hold it either).
fn baseline_cpu_latency() -> Option<teleop_shell::rt::CpuLatencyRequest> {
    teleop_shell::rt::request_cpu_latency(0).ok()
}

/// Raw UDP ping-pong on loopback: one echo thread, pings at 1 kHz; RTTs in µs.
fn udp_pingpong(n: usize) -> anyhow::Result<Vec<f64>> {
    let _qos = baseline_cpu_latency();
    let echo = UdpSocket::bind("127.0.0.1:0")?;
    let echo_addr = echo.local_addr()?;
    echo.set_read_timeout(Some(Duration::from_millis(100)))?;
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let t = std::thread::spawn(move || {
        let _ = teleop_shell::rt::set_timer_slack(1);
        let mut b = [0u8; 2048];
        while !st.load(Ordering::Relaxed) {
            if let Ok((k, from)) = echo.recv_from(&mut b) {
                let _ = echo.send_to(&b[..k], from);
            }
        }
    });
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(echo_addr)?;
    s.set_read_timeout(Some(Duration::from_millis(100)))?;
    teleop_shell::rt::set_timer_slack(1)?;
    let mut rtts = Vec::with_capacity(n);
    let mut buf = [0u8; 2048];
    let mut next = monotonic_ns();
    for i in 0..n + 500 {
        sleep_until_ns(next);
        next += 1_000_000;
        let t0 = monotonic_ns();
        let mut p = [0u8; PING_BYTES];
        p[..8].copy_from_slice(&(i as u64).to_le_bytes());
        s.send(&p)?;
        // Wait for this ping's echo (a late earlier one is skipped).
        loop {
            match s.recv(&mut buf) {
                Ok(k) if k >= 8 && buf[..8] == p[..8] => {
                    if i >= 500 {
                        rtts.push((monotonic_ns() - t0) as f64 / 1000.0);
                    }
                    break;
                }
                Ok(_) => continue,
                Err(_) => break, // lost: no sample
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = t.join();
    Ok(rtts)
}

/// How the bare Zenoh ping-pong's two sessions are linked.
#[derive(Clone, Copy, Debug)]
enum ZenohLinks {
    /// The sites' design: TCP for the session, UDP (`prio=1-1;rel=0`) for the data; QoS on.
    Multilink,
    /// Zenoh's low-latency transport over one TCP link (QoS off).
    LowLatencyTcp,
    /// Zenoh's low-latency transport over one UDP link (QoS off).
    LowLatencyUdp,
    /// The secure pair: mutual TLS over QUIC, a reliable link (streams) for the
    /// session and a best-effort one (QUIC datagrams, `prio=1-1;rel=0`) for the
    /// data; QoS on.
    QuicMtls,
    /// One reliable QUIC link (mutual TLS), as a router's client has.
    QuicStream,
}

/// Bare Zenoh ping-pong between two sessions: the ping side publishes from a
/// plain thread at 1 kHz (as the sites' send thread does), the pong side
/// republishes from its subscriber callback; RTTs in µs. The pong session is in
/// this process, or with `pong_process` (multilink only) in a child process
/// (`teleop bench pong`), as the two sites are.
fn zenoh_pingpong(n: usize, links: ZenohLinks, pong_process: bool) -> anyhow::Result<Vec<f64>> {
    if pong_process && !matches!(links, ZenohLinks::Multilink) {
        bail!("a pong process is only built for the sites' links ({links:?})");
    }
    let _qos = baseline_cpu_latency();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let pki = std::env::temp_dir().join(format!("teleop-bench-pki-{}", std::process::id()));
    let tls = match links {
        ZenohLinks::QuicMtls | ZenohLinks::QuicStream => {
            crate::certs::issue_quiet(&pki, &["bench"])?;
            Some(teleop_shell::security::TlsSection {
                ca: pki.join("ca.pem"),
                cert: pki.join("bench.pem"),
                key: pki.join("bench.key"),
                verify_name: true,
            })
        }
        _ => None,
    };
    rt.block_on(async move {
        let t = &mut Vec::new();
        let (tcp, udp) = (free_port(false, t)?, free_port(true, t)?);
        let udp2 = free_port(true, t)?;
        let (listen, connect, low) = match links {
            ZenohLinks::QuicMtls => (
                vec![
                    format!("quic/127.0.0.1:{udp2}"),
                    format!("quic/127.0.0.1:{udp}?prio=1-1;rel=0"),
                ],
                vec![
                    format!("quic/127.0.0.1:{udp2}"),
                    format!("quic/127.0.0.1:{udp}?prio=1-1;rel=0"),
                ],
                false,
            ),
            ZenohLinks::QuicStream => (
                vec![format!("quic/127.0.0.1:{udp2}")],
                vec![format!("quic/127.0.0.1:{udp2}")],
                false,
            ),
            ZenohLinks::Multilink => (
                vec![
                    format!("tcp/127.0.0.1:{tcp}"),
                    format!("udp/127.0.0.1:{udp}"),
                ],
                vec![
                    format!("tcp/127.0.0.1:{tcp}"),
                    format!("udp/127.0.0.1:{udp}?prio=1-1;rel=0"),
                ],
                false,
            ),
            ZenohLinks::LowLatencyTcp => (
                vec![format!("tcp/127.0.0.1:{tcp}")],
                vec![format!("tcp/127.0.0.1:{tcp}")],
                true,
            ),
            ZenohLinks::LowLatencyUdp => (
                vec![format!("udp/127.0.0.1:{udp}")],
                vec![format!("udp/127.0.0.1:{udp}")],
                true,
            ),
        };
        let zs = |listen: Vec<String>, connect: Vec<String>| teleop_shell::net::ZenohSection {
            listen,
            connect,
            lowlatency: low,
            tls: tls.clone(),
            ..Default::default()
        };
        let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
        // The pong side: a child process, or a session of this one.
        let (child, pong, _echo) = if pong_process {
            let secs = n as f64 / 1000.0 + 60.0;
            (Some(PongChild::spawn(tcp, udp, secs)?), None, None)
        } else {
            let pong = zs(listen, vec![]).open().await?;
            let echo = pong_echo(&pong).map_err(z)?;
            (None, Some(pong), Some(echo))
        };
        let ping = zs(vec![], connect).open().await?;
        let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, u64)>(n + 1000);
        let _got = ping
            .declare_subscriber("teleop/bench/pong")
            .callback(move |s| {
                let now = monotonic_ns();
                let b = s.payload().to_bytes();
                if b.len() >= 16 {
                    let i = u64::from_le_bytes(b[..8].try_into().unwrap_or_default());
                    let t0 = u64::from_le_bytes(b[8..16].try_into().unwrap_or_default());
                    let _ = tx.try_send((i, now.saturating_sub(t0)));
                }
            })
            .wait()
            .map_err(z)?;
        let out = bench_publisher(&ping, "teleop/bench/ping").map_err(z)?;
        // Wait until the data path (the UDP link, for multilink) carries pongs.
        let t_up = std::time::Instant::now();
        loop {
            let mut p = [0u8; PING_BYTES];
            p[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
            let _ = out.put(p.to_vec()).wait();
            if rx.recv_timeout(Duration::from_millis(50)).is_ok() {
                break;
            }
            if t_up.elapsed() > Duration::from_secs(10) {
                bail!("no pong within 10 s ({links:?})");
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
        while rx.try_recv().is_ok() {}
        let rtts = tokio::task::spawn_blocking(move || {
            let _ = teleop_shell::rt::set_timer_slack(1);
            let mut next = monotonic_ns();
            for i in 1..=(n + 500) as u64 {
                sleep_until_ns(next);
                next += 1_000_000;
                let mut p = [0u8; PING_BYTES];
                p[..8].copy_from_slice(&i.to_le_bytes());
                p[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
                let _ = out.put(p.to_vec()).wait();
            }
            std::thread::sleep(Duration::from_millis(200));
            let mut rtts = Vec::with_capacity(n);
            while let Ok((i, rtt)) = rx.try_recv() {
                if i > 500 {
                    rtts.push(rtt as f64 / 1000.0);
                }
            }
            rtts
        })
        .await?;
        let _ = ping.close().await;
        if let Some(p) = pong {
            let _ = p.close().await;
        }
        if let Some(c) = child {
            c.finish()?;
        }
        Ok(rtts)
    })
    .inspect(|_| {
        let _ = std::fs::remove_dir_all(&pki);
    })
}

/// A publisher with the sites' data QoS: real-time priority, express, best
/// effort, dropped rather than blocked under congestion.
pub(crate) fn bench_publisher<K>(
    s: &zenoh::Session,
    key: K,
) -> zenoh::Result<zenoh::pubsub::Publisher<'static>>
where
    K: TryInto<zenoh::key_expr::KeyExpr<'static>>,
    <K as TryInto<zenoh::key_expr::KeyExpr<'static>>>::Error: Into<zenoh::Error>,
{
    s.declare_publisher(key)
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .reliability(Reliability::BestEffort)
        .wait()
}

/// The pong side on `s`: every ping republished from the subscriber callback.
fn pong_echo(s: &zenoh::Session) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let back = bench_publisher(s, "teleop/bench/pong")?;
    s.declare_subscriber("teleop/bench/ping")
        .callback(move |m| {
            let _ = back.put(m.payload().to_bytes().into_owned()).wait();
        })
        .wait()
}

/// Flags of `teleop bench pong` (hidden: `bench sites` starts it).
#[derive(clap::Args, Debug, Clone)]
pub struct PongFlags {
    /// TCP port to listen on (127.0.0.1).
    #[arg(long)]
    pub tcp: u16,
    /// UDP port to listen on (127.0.0.1).
    #[arg(long)]
    pub udp: u16,
    /// Seconds after which it exits by itself, whatever happens to its parent.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
}

/// `teleop bench pong`: the pong side of the bare Zenoh ping-pong in its own
/// process, so that the baseline crosses a process boundary as the two sites'
/// round trip does. Listens on the sites' links, prints `ready` once it echoes,
/// and exits when its standard input closes or after `--seconds`.
pub fn pong(f: PongFlags) -> anyhow::Result<()> {
    if !(f.seconds.is_finite() && (1.0..=3600.0).contains(&f.seconds)) {
        bail!("--seconds must be in [1, 3600], got {}", f.seconds);
    }
    let _qos = baseline_cpu_latency();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let s = teleop_shell::net::ZenohSection {
            listen: vec![
                format!("tcp/127.0.0.1:{}", f.tcp),
                format!("udp/127.0.0.1:{}", f.udp),
            ],
            ..Default::default()
        }
        .open()
        .await?;
        let _echo = pong_echo(&s).map_err(|e| anyhow::anyhow!("{e}"))?;
        {
            use std::io::Write as _;
            let mut out = std::io::stdout().lock();
            writeln!(out, "ready")?;
            out.flush()?;
        }
        // Until the parent closes our standard input (or goes away), at most
        // `--seconds`.
        let stdin_closed = tokio::task::spawn_blocking(|| {
            use std::io::Read as _;
            let mut sink = [0u8; 64];
            let mut stdin = std::io::stdin();
            while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
        });
        let _ = tokio::time::timeout(Duration::from_secs_f64(f.seconds), stdin_closed).await;
        let _ = s.close().await;
        anyhow::Ok(())
    })
}

/// A `teleop bench pong` child: killed if dropped before [`PongChild::finish`].
struct PongChild {
    child: Option<std::process::Child>,
}

impl PongChild {
    fn spawn(tcp: u16, udp: u16, seconds: f64) -> anyhow::Result<PongChild> {
        use std::io::BufRead as _;
        use std::process::{Command, Stdio};
        let exe = std::env::current_exe().context("cannot find this executable")?;
        let mut child = Command::new(exe)
            .args(["bench", "pong", "--tcp", &tcp.to_string(), "--udp"])
            .arg(udp.to_string())
            .arg("--seconds")
            .arg(format!("{seconds:.0}"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("cannot start `teleop bench pong`")?;
        let stdout = child
            .stdout
            .take()
            .context("no stdout of `teleop bench pong`")?;
        let mut me = PongChild { child: Some(child) };
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = std::io::BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        match rx.recv_timeout(Duration::from_secs(10)) {
            Ok(l) if l.trim() == "ready" => Ok(me),
            Ok(l) => {
                me.kill();
                bail!("`teleop bench pong` did not start (it said {:?})", l.trim())
            }
            Err(_) => {
                me.kill();
                bail!("`teleop bench pong` not ready within 10 s")
            }
        }
    }

    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Closes the child's input and waits for it to exit (2 s, then kills it).
    fn finish(mut self) -> anyhow::Result<()> {
        let Some(mut c) = self.child.take() else {
            return Ok(());
        };
        drop(c.stdin.take());
        let t0 = std::time::Instant::now();
        loop {
            if let Some(st) = c.try_wait()? {
                if !st.success() {
                    bail!("`teleop bench pong` exited with {st}");
                }
                return Ok(());
            }
            if t0.elapsed() > Duration::from_secs(2) {
                let _ = c.kill();
                let _ = c.wait();
                bail!("`teleop bench pong` did not exit within 2 s of its input closing");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for PongChild {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Wake-up lateness (µs) of an ordinary thread sleeping 1 ms at a time until `stop`.
fn canary(stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Vec<f64>> {
    std::thread::spawn(move || {
        let _ = teleop_shell::rt::set_timer_slack(1);
        let mut late = Vec::new();
        let mut next = monotonic_ns() + 1_000_000;
        while !stop.load(Ordering::Relaxed) {
            sleep_until_ns(next);
            let now = monotonic_ns();
            late.push(now.saturating_sub(next) as f64 / 1000.0);
            next = now + 1_000_000;
        }
        late
    })
}

/// The relay at a paced offered load: `rate` datagrams per second for `secs`, in
/// bursts every 100 µs (one `sendmmsg` each), through a 1 ms fixed-delay UDP
/// relay whose UDP threads run at SCHED_FIFO `fifo` (0: normal scheduler) to a
/// sink thread (`recvmmsg`), holding a CPU latency request of `cpu_latency_us`
/// (-1: none). Returns what reached the relay and the sink, where the rest was
/// lost, and the relay's delivery-time error quantiles.
fn relay_at(rate: f64, secs: f64, fifo: i32, cpu_latency_us: i32) -> anyhow::Result<RelayRun> {
    use teleop_shell::relay::{MultiRecv, MultiSend, Relay, RelayConfig};
    let sink = UdpSocket::bind("127.0.0.1:0")?;
    sink.set_read_timeout(Some(Duration::from_millis(300)))?;
    // 64 MiB: the sink is a normal thread beside the relay's SCHED_FIFO ones, and
    // what its socket drops while it waits for a core is not the relay's loss
    // (counted apart, `sink_dropped`).
    set_rcvbuf(&sink, 64 << 20);
    let sink_addr = sink.local_addr()?;
    let listen: SocketAddr = format!("127.0.0.1:{}", free_port(true, &mut Vec::new())?).parse()?;
    let mut link = teleop_net::emulator::LinkConfig::default();
    link.delay.mean_ms = 1.0;
    let relay = Relay::start(RelayConfig {
        udp: vec![(listen, sink_addr)],
        tcp: vec![],
        link,
        seed: 1,
        fifo_priority: fifo,
        spin_us: if fifo > 0 {
            RelayConfig::DEFAULT_SPIN_US
        } else {
            0
        },
        cpu_latency_us,
        udp_idle_s: RelayConfig::DEFAULT_UDP_IDLE_S,
        tcp_stall_s: RelayConfig::DEFAULT_TCP_STALL_S,
        deliver_corrupt: false,
    })?;
    let recv = std::thread::spawn(move || {
        let mut rx = MultiRecv::new();
        let mut n = 0u64;
        let mut last = std::time::Instant::now();
        loop {
            match rx.recv(&sink) {
                // 300 ms without a datagram: the run is over (a 0 sooner is an
                // interrupted call or an error, not the end).
                0 if last.elapsed() >= Duration::from_millis(300) => break,
                0 => {}
                k => {
                    n += k as u64;
                    last = std::time::Instant::now();
                }
            }
        }
        (n, sink)
    });
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(listen)?;
    let _ = teleop_shell::rt::set_timer_slack(1);
    let per_burst = rate / 10_000.0;
    let most = per_burst.ceil() as usize + 1;
    let burst = vec![7u8; PING_BYTES * most];
    let parts: Vec<(usize, usize)> = (0..most).map(|i| (i * PING_BYTES, PING_BYTES)).collect();
    let mut tx = MultiSend::default();
    let bursts = (secs * 10_000.0) as u64;
    let (mut sent, mut owed) = (0u64, 0.0f64);
    let mut next = monotonic_ns();
    for _ in 0..bursts {
        sleep_until_ns(next);
        next += 100_000;
        owed += per_burst;
        let k = (owed as usize).min(most);
        owed -= k as f64;
        sent += tx.send(&s, None, &burst, &parts[..k]) as u64;
    }
    let (n, sink) = recv.join().map_err(|_| anyhow::anyhow!("sink panicked"))?;
    // Read while the sink's socket is still open: the kernel's count of the
    // datagrams its full receive buffer refused.
    let sink_drops = std::fs::read_to_string("/proc/net/udp")
        .ok()
        .and_then(|t| udp_socket_drops(&t, sink_addr.port()));
    drop(sink);
    let (dirs, err) = relay.stop();
    let forward = dirs.iter().filter(|d| d.name.ends_with("->"));
    let (mut reached, mut queue_full, mut send_failed) = (0u64, 0u64, 0u64);
    for d in forward {
        reached += d.stats.sent;
        queue_full += d.stats.lost.total();
        send_failed += d.undelivered.send_failed;
    }
    let of = |k: u64| k as f64 / sent.max(1) as f64;
    Ok(RelayRun {
        reached: of(reached),
        delivered: of(n),
        relay_lost: of(queue_full),
        send_failed: of(send_failed),
        sink_dropped: sink_drops.map(of),
        error_us: err.quantiles_us,
    })
}

/// One paced run of the relay ([`relay_at`]); fractions of the datagrams sent.
struct RelayRun {
    /// Received by the relay.
    reached: f64,
    /// Received by the sink.
    delivered: f64,
    /// Dropped inside the relay's emulator (its in-flight queue full: the
    /// fixed-delay link has no other loss).
    relay_lost: f64,
    /// Handed to a send the kernel refused.
    send_failed: f64,
    /// Refused by the sink socket's full receive buffer (the kernel's per-socket
    /// count in `/proc/net/udp`; `None` where it cannot be read).
    sink_dropped: Option<f64>,
    /// Delivery-time error p50, p99, p99.9, max (µs).
    error_us: [f64; 4],
}

/// The `drops` column of the IPv4 UDP socket bound to 127.0.0.1:`port` in the
/// text of `/proc/net/udp`, which prints the address's bytes as one integer in
/// the host's byte order (`0100007F` on little-endian hosts).
fn udp_socket_drops(table: &str, port: u16) -> Option<u64> {
    let loopback = u32::from_ne_bytes([127, 0, 0, 1]);
    let want = format!("{loopback:08X}:{port:04X}");
    table.lines().skip(1).find_map(|l| {
        let mut f = l.split_whitespace();
        let local = f.nth(1)?;
        if !local.eq_ignore_ascii_case(&want) {
            return None;
        }
        l.split_whitespace().last()?.parse().ok()
    })
}

fn set_rcvbuf(s: &UdpSocket, bytes: i32) {
    use std::os::fd::AsRawFd;
    for opt in [libc::SO_RCVBUFFORCE, libc::SO_RCVBUF] {
        // SAFETY: setsockopt on an open socket with a pointer to an int of the right size.
        let r = unsafe {
            libc::setsockopt(
                s.as_raw_fd(),
                libc::SOL_SOCKET,
                opt,
                &bytes as *const i32 as *const libc::c_void,
                std::mem::size_of::<i32>() as libc::socklen_t,
            )
        };
        if r == 0 {
            break;
        }
    }
}

/// One loop variant: `[loop]` keys for both sites.
struct Variant {
    name: &'static str,
    keys: &'static [&'static str],
    /// The sites record their sessions (the demo's default).
    record: bool,
    /// The relay's SCHED_FIFO priority, spin (µs) and CPU latency request (µs,
    /// -1: none).
    relay: (i32, u32, i32),
}

const VARIANTS: &[Variant] = &[
    Variant {
        name: "sleep, normal scheduler, Linux's 50 µs timer slack",
        keys: &[
            "fifo_priority = 0",
            "wait = \"sleep\"",
            "timer_slack_ns = 50000",
        ],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "sleep, normal scheduler",
        keys: &["fifo_priority = 0", "wait = \"sleep\""],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "sleep-spin 50 µs, normal scheduler",
        keys: &["fifo_priority = 0", "wait = \"sleep-spin\""],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "sleep, SCHED_FIFO 10",
        keys: &["wait = \"sleep\""],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "sleep-spin 50 µs, SCHED_FIFO 10 (the default)",
        keys: &[],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "the default, without the CPU latency request",
        keys: &["cpu_latency_us = -1"],
        record: true,
        relay: (RELAY_DEFAULT.0, RELAY_DEFAULT.1, -1),
    },
    Variant {
        name: "the default, without the warm-up before the tick",
        keys: &["warm = false"],
        record: true,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "the default, not recording",
        keys: &[],
        record: false,
        relay: RELAY_DEFAULT,
    },
    Variant {
        name: "the default, but the send thread woken by the tick and the relay on the normal scheduler without a spin",
        keys: &["send_spin_us = 0"],
        record: true,
        relay: (0, 0, -1),
    },
];

const RELAY_DEFAULT: (i32, u32, i32) = (
    teleop_shell::relay::RelayConfig::DEFAULT_FIFO_PRIORITY,
    teleop_shell::relay::RelayConfig::DEFAULT_SPIN_US,
    0,
);

fn demo_flags(
    f: &SitesBenchFlags,
    dir: &str,
    keys: &[&str],
    direct: bool,
    record: bool,
) -> crate::demo::DemoFlags {
    crate::demo::DemoFlags {
        scheme: "wave".into(),
        channel: Some("csm".into()),
        profile: "internet".into(),
        set: vec![],
        duration: f.duration,
        out: f.out.join(dir),
        seed: 1,
        base_port: None,
        cell: format!("bench-{dir}"),
        quiet: true,
        loop_keys: keys.iter().map(|k| k.to_string()).collect(),
        direct,
        no_record: !record,
        force_scale: 0.25,
        hand: None,
        relay_fifo_priority: RELAY_DEFAULT.0,
        relay_spin_us: RELAY_DEFAULT.1,
        relay_cpu_latency_us: RELAY_DEFAULT.2,
        watchdog_ms: None,
        contact_force_max: crate::demo::Limit::DEMO_FORCE,
        tool_speed_max: crate::demo::Limit::DEMO_TOOL_SPEED,
        quiet_summary: true,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One demo run's loop figures.
struct LoopFigures {
    jitter: [f64; 3],
    misses: f64,
    compute: [f64; 3],
    device_p99: f64,
    relay_p99: f64,
    canary_p99: f64,
    passive: bool,
}

fn loop_run(f: &SitesBenchFlags, dir: &str, v: &Variant) -> anyhow::Result<LoopFigures> {
    let stop = Arc::new(AtomicBool::new(false));
    let c = canary(stop.clone());
    let mut flags = demo_flags(f, dir, v.keys, false, v.record);
    (
        flags.relay_fifo_priority,
        flags.relay_spin_us,
        flags.relay_cpu_latency_us,
    ) = v.relay;
    let s = crate::demo::run_summary(flags);
    stop.store(true, Ordering::Relaxed);
    let late = quantiles(c.join().unwrap_or_default());
    let s = s?;
    Ok(LoopFigures {
        jitter: [s.jitter_us_p50, s.jitter_us_p99, s.jitter_us_p999],
        misses: s.deadline_misses as f64,
        compute: [s.compute_us_p50, s.compute_us_p99, s.compute_us_p999],
        device_p99: s.device_us_p99,
        relay_p99: s.relay_delivery_error_us.map_or(f64::NAN, |e| e[1]),
        canary_p99: late[1],
        passive: s.passive,
    })
}

/// `teleop bench sites`.
pub fn run(f: SitesBenchFlags) -> anyhow::Result<()> {
    if !(f.duration.is_finite() && (3.0..=600.0).contains(&f.duration)) {
        bail!("--duration must be in [3, 600] s, got {}", f.duration);
    }
    if f.pings < 100 {
        bail!("--pings must be at least 100, got {}", f.pings);
    }
    if !(1..=20).contains(&f.rounds) {
        bail!("--rounds must be in [1, 20], got {}", f.rounds);
    }
    if let Some(o) = &f.only
        && !["loop", "rtt", "relay"].contains(&o.as_str())
    {
        bail!("--only must be loop, rtt or relay, got {o:?}");
    }
    let part = |p: &str| f.only.as_deref().is_none_or(|o| o == p);
    std::fs::create_dir_all(&f.out)
        .with_context(|| format!("cannot create {}", f.out.display()))?;
    let mut figures = Vec::<Value>::new();
    let mut md = String::new();
    use std::fmt::Write as _;
    let machine = machine();
    let _ = writeln!(
        md,
        "Machine: {machine}. `teleop bench sites --duration {} --pings {} --rounds {}`; each figure is the median over the rounds, the variants interleaved within a round.\n",
        f.duration, f.pings, f.rounds
    );

    // 1. The loop while the demo runs, the variants interleaved round by round so
    // that a disturbance of the machine does not fall on one variant only.
    let mut runs: Vec<Vec<LoopFigures>> = VARIANTS.iter().map(|_| Vec::new()).collect();
    let mut direct_rtt: Vec<[f64; 3]> = Vec::new();
    let mut woken_rtt: Vec<[f64; 3]> = Vec::new();
    let mut bare_rtt: Vec<[f64; 3]> = Vec::new();
    let mut bare2_rtt: Vec<[f64; 3]> = Vec::new();
    for r in 0..f.rounds {
        for (k, v) in VARIANTS.iter().enumerate().filter(|_| part("loop")) {
            eprintln!(
                "bench sites: round {}/{}: the demo with the loop as {} ({} s)",
                r + 1,
                f.rounds,
                v.name,
                f.duration
            );
            runs[k].push(loop_run(&f, &format!("loop-{k}-{r}"), v)?);
        }
        if !part("rtt") {
            continue;
        }
        // The baselines in the same round: bare Zenoh over the sites' links, its
        // two sessions in this process and in two processes (as the sites are),
        // then the two sites straight to each other, with the send thread
        // spinning for its datagram (the default) and woken by the tick.
        eprintln!(
            "bench sites: round {}/{}: bare Zenoh ping-pong in one process and across two, then the two sites straight to each other ({} s, twice)",
            r + 1,
            f.rounds,
            f.duration
        );
        bare_rtt.push(quantiles(zenoh_pingpong(
            f.pings,
            ZenohLinks::Multilink,
            false,
        )?));
        bare2_rtt.push(quantiles(zenoh_pingpong(
            f.pings,
            ZenohLinks::Multilink,
            true,
        )?));
        let d = crate::demo::run_summary(demo_flags(&f, &format!("direct-{r}"), &[], true, false))?;
        direct_rtt.push(d.rtt_us);
        let d = crate::demo::run_summary(demo_flags(
            &f,
            &format!("direct-woken-{r}"),
            &["send_spin_us = 0"],
            true,
            false,
        ))?;
        woken_rtt.push(d.rtt_us);
    }
    if part("loop") {
        let _ = writeln!(
            md,
            "### The loop while the demo runs (both sites and the relay, `internet` profile, {} s a run)\n\n| loop | jitter p50 | p99 | p99.9 | deadline misses | compute p50 | p99 | p99.9 | devices p99 | relay delivery error p99 | ordinary thread's 1 ms sleep, late by p99 |\n|---|---|---|---|---|---|---|---|---|---|---|",
            f.duration
        );
        for (v, rs) in VARIANTS.iter().zip(&runs) {
            let m = |g: &dyn Fn(&LoopFigures) -> f64| median(rs.iter().map(g).collect());
            let jitter = [
                m(&|x| x.jitter[0]),
                m(&|x| x.jitter[1]),
                m(&|x| x.jitter[2]),
            ];
            let compute = [
                m(&|x| x.compute[0]),
                m(&|x| x.compute[1]),
                m(&|x| x.compute[2]),
            ];
            let (misses, dev, relay, canary) = (
                m(&|x| x.misses),
                m(&|x| x.device_p99),
                m(&|x| x.relay_p99),
                m(&|x| x.canary_p99),
            );
            let _ = writeln!(
                md,
                "| {} | {:.1} µs | {:.1} µs | {:.1} µs | {misses:.0} | {:.2} µs | {:.2} µs | {:.2} µs | {dev:.1} µs | {relay:.1} µs | {canary:.1} µs |",
                v.name, jitter[0], jitter[1], jitter[2], compute[0], compute[1], compute[2]
            );
            let fig = json!({
                "name": format!("loop {}", v.name),
                "keys": v.keys,
                "jitter_us": jitter.map(r1),
                "jitter_us_p99_per_round": rs.iter().map(|x| r1(x.jitter[1])).collect::<Vec<_>>(),
                "deadline_misses": misses,
                "compute_us": compute,
                "device_us_p99": dev,
                "relay_delivery_error_us_p99": relay,
                "canary_late_us_p99": canary,
                "passive_every_round": rs.iter().all(|x| x.passive),
            });
            outln!("{fig}");
            figures.push(fig);
        }
    }
    if part("rtt") {
        // 2. Round trips: the ping-pongs after the demos, in this process.
        eprintln!(
            "bench sites: round trips at 1 kHz on loopback ({} each)",
            f.pings
        );
        let _ = writeln!(
            md,
            "\n### Round trip on loopback, 1 kHz, {PING_BYTES}-byte payloads\n\n| path | p50 | p99 | p99.9 | samples |\n|---|---|---|---|---|"
        );
        let mut summary_lines = String::new();
        let rtt_row = |name: &str, v: Vec<f64>, figures: &mut Vec<Value>, md: &mut String| {
            let n = v.len();
            let q = quantiles(v);
            let _ = writeln!(
                md,
                "| {name} | {:.1} µs | {:.1} µs | {:.1} µs | {n} |",
                q[0], q[1], q[2]
            );
            let fig = json!({"name": format!("rtt {name}"), "p50_us": r1(q[0]), "p99_us": r1(q[1]), "p999_us": r1(q[2]), "samples": n});
            outln!("{fig}");
            figures.push(fig);
            q
        };
        rtt_row(
            "raw UDP ping-pong",
            udp_pingpong(f.pings)?,
            &mut figures,
            &mut md,
        );
        for (name, key, v) in [
            (
                "bare Zenoh ping-pong, the sites' links (TCP + UDP, QoS), two sessions of one process, in each round",
                "rtt bare Zenoh ping-pong, the sites' links (TCP + UDP, QoS)",
                &bare_rtt,
            ),
            (
                "bare Zenoh ping-pong, the sites' links, the pong in a second process (as the sites), in each round",
                "rtt bare Zenoh ping-pong, the sites' links, two processes",
                &bare2_rtt,
            ),
        ] {
            let zq = [0, 1, 2].map(|i| median(v.iter().map(|r| r[i]).collect()));
            let _ = writeln!(
                md,
                "| {name} | {:.1} µs | {:.1} µs | {:.1} µs | {} × {} |",
                zq[0], zq[1], zq[2], f.rounds, f.pings
            );
            let fig = json!({"name": key, "p50_us": r1(zq[0]), "p99_us": r1(zq[1]), "p999_us": r1(zq[2]), "p50_us_per_round": v.iter().map(|r| r1(r[0])).collect::<Vec<_>>()});
            outln!("{fig}");
            figures.push(fig);
        }
        rtt_row(
            "bare Zenoh ping-pong, low-latency mode, TCP",
            zenoh_pingpong(f.pings, ZenohLinks::LowLatencyTcp, false)?,
            &mut figures,
            &mut md,
        );
        rtt_row(
            "bare Zenoh ping-pong, low-latency mode, UDP",
            zenoh_pingpong(f.pings, ZenohLinks::LowLatencyUdp, false)?,
            &mut figures,
            &mut md,
        );
        rtt_row(
            "bare Zenoh ping-pong, mutual TLS over QUIC (streams + datagrams, QoS)",
            zenoh_pingpong(f.pings, ZenohLinks::QuicMtls, false)?,
            &mut figures,
            &mut md,
        );
        rtt_row(
            "bare Zenoh ping-pong, mutual TLS over one QUIC stream link (a router's client)",
            zenoh_pingpong(f.pings, ZenohLinks::QuicStream, false)?,
            &mut figures,
            &mut md,
        );
        // Each round's sites against that round's bare Zenoh, then the median:
        // the goal's baseline is the ping-pong across two processes, as the
        // sites are; the one inside one process is shown beside it.
        let added = |v: &[[f64; 3]], base: &[[f64; 3]]| -> Vec<f64> {
            v.iter()
                .zip(base)
                .map(|(s, b)| 100.0 * (s[0] - b[0]) / b[0])
                .collect()
        };
        let spread = |per_round: &[f64]| {
            let mid = median(per_round.to_vec());
            let (lo, hi) = per_round
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            (mid, lo, hi)
        };
        for (name, v) in [
            (
                "the two sites (`teleop demo --direct`, echo RTT), send thread spinning (the default)",
                &direct_rtt,
            ),
            (
                "the two sites, send thread woken by the tick (`send_spin_us = 0`)",
                &woken_rtt,
            ),
        ] {
            let q = [0, 1, 2].map(|i| median(v.iter().map(|r| r[i]).collect()));
            let per_round = added(v, &bare2_rtt);
            let per_round_one = added(v, &bare_rtt);
            let (mid, lo, hi) = spread(&per_round);
            let (mid1, lo1, hi1) = spread(&per_round_one);
            let _ = writeln!(
                md,
                "| {name} | {:.1} µs | {:.1} µs | {:.1} µs | {} runs |",
                q[0], q[1], q[2], f.rounds
            );
            let _ = writeln!(
                summary_lines,
                "- {name}: p50 {mid:+.0} % of the same round's bare Zenoh ping-pong across two processes (median over the rounds; {lo:+.0} to {hi:+.0} %; goal: at most +10 %); {mid1:+.0} % ({lo1:+.0} to {hi1:+.0} %) of the one with both sessions in one process."
            );
            let fig = json!({"name": format!("rtt {name}"), "p50_us": r1(q[0]), "p99_us": r1(q[1]), "p999_us": r1(q[2]), "p50_us_per_round": v.iter().map(|r| r1(r[0])).collect::<Vec<_>>(), "added_to_bare_zenoh_p50_percent": r1(mid), "added_percent_per_round": per_round.iter().map(|&x| r1(x)).collect::<Vec<_>>(), "added_to_one_process_bare_zenoh_p50_percent": r1(mid1), "added_percent_per_round_one_process": per_round_one.iter().map(|&x| r1(x)).collect::<Vec<_>>()});
            outln!("{fig}");
            figures.push(fig);
        }
        let _ = writeln!(md, "\n{summary_lines}");
    }
    if part("relay") {
        // 3. The relay alone.
        eprintln!("bench sites: the relay at 50k, 100k, 200k and 400k datagrams/s");
        let _ = writeln!(
            md,
            "\n### The relay alone (UDP, 1 ms fixed delay, {PING_BYTES}-byte datagrams, 2 s at each offered rate)\n\n| offered | relay threads | reached the relay | delivered | lost in the relay (queue full) | send refused | dropped by the sink's full socket | delivery-time error p50 | p99 | p99.9 |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        let fifo5 = teleop_shell::relay::RelayConfig::DEFAULT_FIFO_PRIORITY;
        for (rate, fifo, qos) in [50_000.0, 100_000.0, 200_000.0, 400_000.0]
            .into_iter()
            .flat_map(|r| [(r, 0, -1), (r, fifo5, -1), (r, fifo5, 0)])
        {
            let run = relay_at(rate, 2.0, fifo, qos)?;
            let err = run.error_us;
            let spin = teleop_shell::relay::RelayConfig::DEFAULT_SPIN_US;
            let sched = match (fifo > 0, qos >= 0) {
                (false, _) => "normal".to_string(),
                (true, false) => format!("SCHED_FIFO {fifo}, spin {spin} µs"),
                (true, true) => format!(
                    "SCHED_FIFO {fifo}, spin {spin} µs, CPU latency request {qos} µs (the default)"
                ),
            };
            let _ = writeln!(
                md,
                "| {:.0} k/s | {sched} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {} | {:.1} µs | {:.1} µs | {:.1} µs |",
                rate / 1000.0,
                100.0 * run.reached,
                100.0 * run.delivered,
                100.0 * run.relay_lost,
                100.0 * run.send_failed,
                run.sink_dropped
                    .map_or("unknown".to_string(), |x| format!("{:.2} %", 100.0 * x)),
                err[0],
                err[1],
                err[2]
            );
            let fig = json!({"name": format!("relay at {} k/s, {sched}", rate / 1000.0), "fifo_priority": fifo, "cpu_latency_us": qos, "reached_fraction": run.reached, "delivered_fraction": run.delivered, "lost_in_relay_fraction": run.relay_lost, "send_refused_fraction": run.send_failed, "sink_dropped_fraction": run.sink_dropped, "delivery_error_us": [err[0], err[1], err[2]]});
            outln!("{fig}");
            figures.push(fig);
        }
    }
    std::fs::write(f.out.join("sites.md"), &md)?;
    std::fs::write(
        f.out.join("sites.json"),
        serde_json::to_string_pretty(&json!({"machine": machine, "figures": figures}))? + "\n",
    )?;
    eprintln!("\n{md}\nwritten to {}", f.out.join("sites.md").display());
    Ok(())
}

fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    format!("{cpus} CPUs, {model}, Linux {kernel}")
}

#[cfg(test)]
mod tests {
    use super::udp_socket_drops;

    #[test]
    fn a_sockets_drops_are_read_from_its_row_of_proc_net_udp() {
        let table = "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops
  120: 0100007F:A2C4 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 91234 2 0000000000000000 0
  121: 0100007F:A2C5 00000000:0000 07 00000000:0001E000 00:00000000 00000000     0        0 91235 2 0000000000000000 1733
  122: 00000000:A2C5 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 91236 2 0000000000000000 9
";
        // A little-endian host's table.
        if cfg!(target_endian = "little") {
            assert_eq!(udp_socket_drops(table, 0xA2C5), Some(1733));
            assert_eq!(udp_socket_drops(table, 0xA2C4), Some(0));
            assert_eq!(udp_socket_drops(table, 0xA2C6), None);
        }
        // This host's own table: a socket bound here has its row.
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = s.local_addr().unwrap().port();
        let own = std::fs::read_to_string("/proc/net/udp").unwrap();
        assert_eq!(udp_socket_drops(&own, port), Some(0), "{own}");
    }
}
