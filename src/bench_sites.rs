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
    #[arg(long, default_value_t = 15.0)]
    pub duration: f64,
    /// Round trips per ping-pong baseline (at 1 kHz, after 500 of warm-up).
    #[arg(long, default_value_t = 5000)]
    pub pings: usize,
    /// Output folder.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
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

/// Raw UDP ping-pong on loopback: one echo thread, pings at 1 kHz; RTTs in µs.
fn udp_pingpong(n: usize) -> anyhow::Result<Vec<f64>> {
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

fn free_port(udp: bool) -> anyhow::Result<u16> {
    Ok(if udp {
        UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port()
    } else {
        std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port()
    })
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
}

/// Bare Zenoh ping-pong between two sessions of this process: the ping side
/// publishes from a plain thread at 1 kHz (as the sites' send thread does), the
/// pong side republishes from its subscriber callback; RTTs in µs.
fn zenoh_pingpong(n: usize, links: ZenohLinks) -> anyhow::Result<Vec<f64>> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let (tcp, udp) = (free_port(false)?, free_port(true)?);
        let (listen, connect, low) = match links {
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
            ..Default::default()
        };
        let pong = zs(listen, vec![]).open().await?;
        let ping = zs(vec![], connect).open().await?;
        let publisher = |s: &zenoh::Session, key: &'static str| {
            s.declare_publisher(key)
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .express(true)
                .reliability(Reliability::BestEffort)
                .wait()
        };
        let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
        let back = publisher(&pong, "teleop/bench/pong").map_err(z)?;
        let _echo = pong
            .declare_subscriber("teleop/bench/ping")
            .callback(move |s| {
                let _ = back.put(s.payload().to_bytes().into_owned()).wait();
            })
            .wait()
            .map_err(z)?;
        let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, u64)>(4096);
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
        let out = publisher(&ping, "teleop/bench/ping").map_err(z)?;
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
        let _ = pong.close().await;
        Ok(rtts)
    })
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

/// Datagrams per second through an ideal UDP relay at full speed (a sender thread
/// and a sink thread), and the relay's delivery-time error then.
fn relay_throughput(total: usize) -> anyhow::Result<(f64, f64, [f64; 4])> {
    use teleop_shell::relay::{Relay, RelayConfig};
    let sink = UdpSocket::bind("127.0.0.1:0")?;
    sink.set_read_timeout(Some(Duration::from_millis(300)))?;
    let sink_addr = sink.local_addr()?;
    let listen: SocketAddr = format!("127.0.0.1:{}", free_port(true)?).parse()?;
    let relay = Relay::start(RelayConfig {
        udp: vec![(listen, sink_addr)],
        tcp: vec![],
        link: teleop_net::emulator::LinkConfig::default(),
        seed: 1,
    })?;
    let recv = std::thread::spawn(move || {
        let mut b = [0u8; 2048];
        let (mut n, mut first, mut last) = (0u64, 0u64, 0u64);
        while let Ok(_k) = sink.recv(&mut b) {
            let now = monotonic_ns();
            if n == 0 {
                first = now;
            }
            last = now;
            n += 1;
        }
        (n, first, last)
    });
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(listen)?;
    let p = [7u8; PING_BYTES];
    for _ in 0..total {
        let _ = s.send(&p);
    }
    let (n, first, last) = recv.join().map_err(|_| anyhow::anyhow!("sink panicked"))?;
    let (_, err) = relay.stop();
    let secs = (last.saturating_sub(first)) as f64 * 1e-9;
    let rate = if secs > 0.0 { n as f64 / secs } else { 0.0 };
    Ok((rate, n as f64 / total as f64, err))
}

/// One loop variant: `[loop]` keys for both sites.
struct Variant {
    name: &'static str,
    keys: &'static [&'static str],
}

const VARIANTS: &[Variant] = &[
    Variant {
        name: "sleep, Linux's 50 µs timer slack",
        keys: &["timer_slack_ns = 50000"],
    },
    Variant {
        name: "sleep (default)",
        keys: &[],
    },
    Variant {
        name: "sleep-spin 50 µs",
        keys: &["wait = \"sleep-spin\"", "spin_us = 50"],
    },
    Variant {
        name: "sleep, SCHED_FIFO 10",
        keys: &["fifo_priority = 10"],
    },
    Variant {
        name: "sleep-spin 50 µs, SCHED_FIFO 10",
        keys: &[
            "wait = \"sleep-spin\"",
            "spin_us = 50",
            "fifo_priority = 10",
        ],
    },
];

fn demo_flags(
    f: &SitesBenchFlags,
    dir: &str,
    keys: &[&str],
    direct: bool,
) -> crate::demo::DemoFlags {
    crate::demo::DemoFlags {
        scheme: "wave".into(),
        channel: "csm".into(),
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
        quiet_summary: true,
    }
}

/// `teleop bench sites`.
pub fn run(f: SitesBenchFlags) -> anyhow::Result<()> {
    if !(f.duration.is_finite() && (3.0..=600.0).contains(&f.duration)) {
        bail!("--duration must be in [3, 600] s, got {}", f.duration);
    }
    if f.pings < 100 {
        bail!("--pings must be at least 100, got {}", f.pings);
    }
    std::fs::create_dir_all(&f.out)
        .with_context(|| format!("cannot create {}", f.out.display()))?;
    let mut figures = Vec::<Value>::new();
    let mut md = String::new();
    use std::fmt::Write as _;
    let machine = machine();
    let _ = writeln!(md, "Machine: {machine}\n");

    eprintln!(
        "bench sites: round trips at 1 kHz on loopback ({} each)",
        f.pings
    );
    let _ = writeln!(
        md,
        "### Round trip on loopback, 1 kHz, {PING_BYTES}-byte payloads\n\n| path | p50 | p99 | p99.9 | samples |\n|---|---|---|---|---|"
    );
    let rtt_row = |name: &str, v: Vec<f64>, figures: &mut Vec<Value>, md: &mut String| {
        let n = v.len();
        let q = quantiles(v);
        let _ = writeln!(
            md,
            "| {name} | {:.1} µs | {:.1} µs | {:.1} µs | {n} |",
            q[0], q[1], q[2]
        );
        let fig = json!({"name": format!("rtt {name}"), "p50_us": r1(q[0]), "p99_us": r1(q[1]), "p999_us": r1(q[2]), "samples": n});
        println!("{fig}");
        figures.push(fig);
        q
    };
    let udp = udp_pingpong(f.pings)?;
    rtt_row("raw UDP ping-pong", udp, &mut figures, &mut md);
    let zmulti = zenoh_pingpong(f.pings, ZenohLinks::Multilink)?;
    let zq = rtt_row(
        "bare Zenoh ping-pong, sites' links (TCP + UDP, QoS)",
        zmulti,
        &mut figures,
        &mut md,
    );
    let ztcp = zenoh_pingpong(f.pings, ZenohLinks::LowLatencyTcp)?;
    rtt_row(
        "bare Zenoh ping-pong, low-latency mode, TCP",
        ztcp,
        &mut figures,
        &mut md,
    );
    let zudp = zenoh_pingpong(f.pings, ZenohLinks::LowLatencyUdp)?;
    rtt_row(
        "bare Zenoh ping-pong, low-latency mode, UDP",
        zudp,
        &mut figures,
        &mut md,
    );
    eprintln!(
        "bench sites: the two sites straight to each other ({} s)",
        f.duration
    );
    let direct = crate::demo::run_summary(demo_flags(&f, "direct", &[], true))?;
    let q = direct.rtt_us;
    let _ = writeln!(
        md,
        "| the two sites (`teleop demo --direct`, echo RTT) | {:.1} µs | {:.1} µs | {:.1} µs | {} ticks |",
        q[0], q[1], q[2], direct.master_ticks
    );
    let added = 100.0 * (q[0] - zq[0]) / zq[0];
    let _ = writeln!(
        md,
        "\nThe sites add {added:+.0} % at p50 to the bare Zenoh ping-pong over the same links (goal ≤ 10 %)."
    );
    let fig = json!({"name": "rtt the two sites", "p50_us": r1(q[0]), "p99_us": r1(q[1]), "p999_us": r1(q[2]), "added_to_bare_zenoh_p50_percent": r1(added)});
    println!("{fig}");
    figures.push(fig);

    let _ = writeln!(
        md,
        "\n### The loop while the demo runs (both sites and the relay, `internet` profile, {} s each)\n\n| loop | jitter p50 | p99 | p99.9 | deadline misses | compute p50 | p99 | p99.9 | relay delivery error p99 | ordinary thread's 1 ms wake-up, late by p99 |\n|---|---|---|---|---|---|---|---|---|---|",
        f.duration
    );
    for (k, v) in VARIANTS.iter().enumerate() {
        eprintln!(
            "bench sites: demo with the loop as {} ({} s)",
            v.name, f.duration
        );
        let stop = Arc::new(AtomicBool::new(false));
        let c = canary(stop.clone());
        let s = crate::demo::run_summary(demo_flags(&f, &format!("loop-{k}"), v.keys, false));
        stop.store(true, Ordering::Relaxed);
        let late = quantiles(c.join().unwrap_or_default());
        let s = s?;
        let relay = s.relay_delivery_error_us.unwrap_or([f64::NAN; 3]);
        let _ = writeln!(
            md,
            "| {} | {:.1} µs | {:.1} µs | {:.1} µs | {} | {:.2} µs | {:.2} µs | {:.2} µs | {:.1} µs | {:.1} µs |",
            v.name,
            s.jitter_us_p50,
            s.jitter_us_p99,
            s.jitter_us_p999,
            s.deadline_misses,
            s.compute_us_p50,
            s.compute_us_p99,
            s.compute_us_p999,
            relay[1],
            late[1]
        );
        let fig = json!({
            "name": format!("loop {}", v.name),
            "keys": v.keys,
            "jitter_us": [r1(s.jitter_us_p50), r1(s.jitter_us_p99), r1(s.jitter_us_p999)],
            "deadline_misses": s.deadline_misses,
            "compute_us": [s.compute_us_p50, s.compute_us_p99, s.compute_us_p999],
            "device_us_p99": s.device_us_p99,
            "relay_delivery_error_us": relay,
            "canary_late_us": late,
            "passive": s.passive,
        });
        println!("{fig}");
        figures.push(fig);
    }

    eprintln!("bench sites: relay throughput");
    let total = 400_000;
    let (rate, delivered, err) = relay_throughput(total)?;
    let _ = writeln!(
        md,
        "\n### The relay alone (ideal link, {total} datagrams of {PING_BYTES} bytes sent at full speed)\n\n| figure | value |\n|---|---|\n| delivered per second | {:.0} |\n| delivered of sent | {:.1} % |\n| delivery-time error p50 / p99 / p99.9 | {:.1} / {:.1} / {:.1} µs |",
        rate,
        100.0 * delivered,
        err[0],
        err[1],
        err[2]
    );
    let fig = json!({"name": "relay throughput", "datagrams_per_s": rate.round(), "delivered_fraction": delivered, "delivery_error_us": [err[0], err[1], err[2]]});
    println!("{fig}");
    figures.push(fig);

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
