//! `teleop netem`: the link emulator of `teleop-net`, run on real time between two
//! hosts' Zenoh endpoints.
//!
//! UDP: for each `listen → forward` pair the relay binds `listen`; each client
//! address that sends to it gets its own upstream socket connected to `forward`
//! and its own pair of seeded emulators (client → forward, forward → client), so
//! both directions see the configured delay, loss, duplication, reordering,
//! corruption, rate limit and blackouts. TCP: each accepted connection is
//! spliced to `forward` with the configured mean delay only (a reliable byte
//! stream cannot lose); it carries Zenoh's own session and declaration traffic
//! beside the lossy UDP link (docs/links.md).
//!
//! Timing: a datagram is handed to the emulator when it arrives (emulator time is
//! the relay's monotonic clock); a delivery thread per direction sleeps on a
//! condition variable until the emulator's next due time and sends what is due.
//! The delivery-time error (sent at − due at) is measured per delivery and
//! reported in the statistics and metrics.

use prometheus::{Histogram, HistogramOpts, IntGaugeVec, Opts, Registry};
use std::collections::{HashMap, VecDeque};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use teleop_net::emulator::config::MAX_DATAGRAM_LIMIT;
use teleop_net::emulator::{LinkConfig, LinkEmulator, LinkStats};

/// A relay's configuration.
#[derive(Debug, Clone)]
pub struct RelayConfig {
    /// UDP `listen → forward` pairs.
    pub udp: Vec<(SocketAddr, SocketAddr)>,
    /// TCP `listen → forward` pairs (delay only).
    pub tcp: Vec<(SocketAddr, SocketAddr)>,
    /// The emulated link, the same model each way (seeded apart).
    pub link: LinkConfig,
    /// Seed.
    pub seed: u64,
    /// SCHED_FIFO priority of the UDP receive and delivery threads (1 ..= 99),
    /// or 0 for the normal scheduler. Without the privilege the relay warns once
    /// and runs them on the normal scheduler. Below the sites' loops (10) by
    /// default, so a relay on the sites' host never delays their ticks.
    pub fifo_priority: i32,
    /// A delivery thread spins this long (µs, 0 ..= 500) before a due time
    /// instead of sleeping through it, when it has not spun in the last ten
    /// times as long: the wake-up of an idle virtual CPU is tens of µs late.
    pub spin_us: u32,
    /// CPU latency QoS request held while the relay runs (µs), -1 ..= 100 000,
    /// or -1 for none: as the sites' `[loop] cpu_latency_us`, so the delivery
    /// threads wake from idle CPUs on time. Without the privilege (root), one
    /// warning.
    pub cpu_latency_us: i32,
    /// A UDP client from which nothing came and to which nothing went for this
    /// long (s), with nothing in flight, is forgotten: its threads and upstream
    /// socket end, and its counters join its listener's `expired` totals. A
    /// restarted site comes from a new port; without this, dead clients would
    /// fill [`MAX_UDP_CLIENTS`] and the relay would refuse the next. In [1, 1e7]
    /// (a shorter time would forget live clients between their datagrams).
    pub udp_idle_s: f64,
    /// A TCP connection whose receiver has taken nothing for this long (s)
    /// while data wait for it (a stopped or hung process: its window stays
    /// shut) is closed both ways, as a middlebox drops a dead flow; without
    /// this, it would hold its threads, buffers and one of the
    /// [`MAX_TCP_CONNECTIONS`] for good while its peer reconnects beside it.
    /// In [1, 1e7].
    pub tcp_stall_s: f64,
    /// Deliver the datagrams the corruption impairment flipped a bit of. A
    /// relay between hosts drops them by default, as the receiver's kernel
    /// drops a UDP datagram whose checksum fails (Linux netem corrupts after
    /// the checksum, so the receiver never sees them either); delivered, they
    /// reach the application as a checksum that missed the error would let
    /// them (and one such datagram makes Zenoh close its UDP link).
    pub deliver_corrupt: bool,
}

impl RelayConfig {
    /// The default idle time after which a UDP client is forgotten (s): Zenoh's
    /// keep-alives come several times a lease, so a live link is never idle
    /// this long.
    pub const DEFAULT_UDP_IDLE_S: f64 = 60.0;
    /// The default time after which a TCP connection whose receiver takes
    /// nothing is closed (s): ten of Zenoh's 1 s leases, so the peers have long
    /// given the link up.
    pub const DEFAULT_TCP_STALL_S: f64 = 10.0;
    /// The default SCHED_FIFO priority of the relay's UDP threads.
    pub const DEFAULT_FIFO_PRIORITY: i32 = 5;
    /// The default spin before a due time (µs).
    pub const DEFAULT_SPIN_US: u32 = 20;
}

/// One emulated direction and its counters.
struct Direction {
    name: String,
    emu: Mutex<LinkEmulator>,
    wake: Condvar,
    /// What the delivery thread sleeps until (ns since the relay's epoch; 0: it
    /// is not sleeping), written under `emu`'s lock: a new datagram due no earlier
    /// needs no wake-up, which saves a futex call per datagram at high rates.
    sleeping_until_ns: AtomicU64,
    /// Datagrams the emulator delivered whose send failed (counted as delivered
    /// by the emulator, which cannot know).
    send_failed: AtomicU64,
    /// Datagrams the emulator delivered with a bit flipped that were not sent
    /// (`deliver_corrupt` off: the receiver's UDP checksum would drop them).
    checksum_dropped: AtomicU64,
    /// When a datagram last came in or was taken out to be sent (ns since the
    /// relay's epoch; written under `emu`'s lock).
    last_ns: AtomicU64,
    /// Its client expired: its threads end and it takes no more datagrams
    /// (set under `emu`'s lock).
    closed: AtomicBool,
}

/// The totals of a listener's expired UDP clients, one per direction.
struct RetiredDirection {
    /// `udp <listen> expired ->` or `<-`.
    name: String,
    stats: LinkStats,
    undelivered: Undelivered,
    after_expiry: u64,
}

/// Datagrams the emulator delivered that did not go out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Undelivered {
    /// Their send failed.
    pub send_failed: u64,
    /// They had a bit flipped and were dropped as the receiver's UDP checksum
    /// would drop them (unless `deliver_corrupt`).
    pub checksum_dropped: u64,
}

impl Direction {
    fn undelivered(&self) -> Undelivered {
        Undelivered {
            send_failed: self.send_failed.load(Ordering::Relaxed),
            checksum_dropped: self.checksum_dropped.load(Ordering::Relaxed),
        }
    }
}

/// Every listener's expired totals.
type Retired = Mutex<Vec<RetiredDirection>>;

/// Adds an expired client's direction to its listener's totals.
fn retire(r: &Retired, name: String, stats: &LinkStats, u: Undelivered, after_expiry: u64) {
    let Ok(mut r) = r.lock() else { return };
    match r.iter_mut().find(|t| t.name == name) {
        Some(t) => {
            t.stats.absorb(stats);
            t.undelivered.send_failed += u.send_failed;
            t.undelivered.checksum_dropped += u.checksum_dropped;
            t.after_expiry += after_expiry;
        }
        None => r.push(RetiredDirection {
            name,
            stats: stats.clone(),
            undelivered: u,
            after_expiry,
        }),
    }
}

/// Statistics of a direction at the end.
#[derive(Debug, Clone)]
pub struct DirectionReport {
    /// `udp <listen> <client> →` or `←`.
    pub name: String,
    /// The emulator's counters.
    pub stats: LinkStats,
    /// Of `stats.delivered`, the datagrams that did not go out.
    pub undelivered: Undelivered,
    /// Datagrams from the forward side that came for a client just forgotten,
    /// while its upstream socket closed (an expired total's only; not in
    /// `stats`).
    pub after_expiry: u64,
}

/// Relay metrics.
#[derive(Clone)]
pub struct RelayMetrics {
    /// The registry.
    pub registry: Registry,
    datagrams: IntGaugeVec,
    delivery_error: Histogram,
    tcp_bytes: IntGaugeVec,
    tcp_stalled: prometheus::IntCounter,
    refused: prometheus::IntCounterVec,
}

/// The outcomes of `teleop_netem_datagrams_total`.
const OUTCOMES: [&str; 9] = [
    "sent",
    "delivered",
    "lost",
    "duplicated",
    "reordered",
    "corrupted",
    "send_failed",
    "checksum_dropped",
    "after_expiry",
];

impl RelayMetrics {
    /// Sets a direction's datagram gauges.
    fn set_datagrams(&self, name: &str, s: &LinkStats, u: Undelivered, after_expiry: u64) {
        let values = [
            s.sent,
            s.delivered,
            s.lost.total(),
            s.duplicated,
            s.reordered,
            s.corrupted,
            u.send_failed,
            u.checksum_dropped,
            after_expiry,
        ];
        for (outcome, v) in OUTCOMES.iter().zip(values) {
            self.datagrams
                .with_label_values(&[name, outcome])
                .set(v as i64);
        }
    }

    /// Drops a direction's datagram gauges (an expired client's).
    fn forget_datagrams(&self, name: &str) {
        for outcome in OUTCOMES {
            let _ = self.datagrams.remove_label_values(&[name, outcome]);
        }
    }

    fn new() -> Self {
        let registry = Registry::new();
        let datagrams = IntGaugeVec::new(
            Opts::new(
                "teleop_netem_datagrams_total",
                "Datagrams through the relay by direction and outcome",
            ),
            &["direction", "outcome"],
        )
        .unwrap();
        let delivery_error = Histogram::with_opts(
            HistogramOpts::new(
                "teleop_netem_delivery_error_seconds",
                "Actual minus scheduled delivery time of each datagram",
            )
            .buckets(vec![
                1e-6, 5e-6, 1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 5e-3,
            ]),
        )
        .unwrap();
        let tcp_bytes = IntGaugeVec::new(
            Opts::new(
                "teleop_netem_tcp_bytes_total",
                "Bytes spliced through the TCP relay by direction",
            ),
            &["direction"],
        )
        .unwrap();
        registry.register(Box::new(datagrams.clone())).unwrap();
        registry.register(Box::new(delivery_error.clone())).unwrap();
        let tcp_stalled = prometheus::IntCounter::new(
            "teleop_netem_tcp_stalled_total",
            "TCP connections closed because their receiver took nothing for the stall time",
        )
        .unwrap();
        let refused = prometheus::IntCounterVec::new(
            Opts::new(
                "teleop_netem_refused_total",
                "What the relay itself dropped, by listener and reason: UDP datagrams (udp_clients_full, udp_upstream_failed, udp_threads_failed) and TCP connections (tcp_connections_full, tcp_upstream_failed)",
            ),
            &["listener", "reason"],
        )
        .unwrap();
        registry.register(Box::new(tcp_bytes.clone())).unwrap();
        registry.register(Box::new(tcp_stalled.clone())).unwrap();
        registry.register(Box::new(refused.clone())).unwrap();
        RelayMetrics {
            registry,
            datagrams,
            delivery_error,
            tcp_bytes,
            tcp_stalled,
            refused,
        }
    }
}

/// A running relay.
pub struct Relay {
    stop: Arc<AtomicBool>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
    directions: Arc<Mutex<Vec<Arc<Direction>>>>,
    retired: Arc<Retired>,
    errors: Arc<Mutex<ErrorStats>>,
    /// Its metrics.
    pub metrics: RelayMetrics,
    /// The CPU latency request, held until the relay is dropped.
    _cpu_latency: Option<crate::rt::CpuLatencyRequest>,
}

/// Delivery-time errors (ns): every one in a log-linear histogram (quantiles
/// within 0.8 %, the maximum exact, in fixed memory however long the run), and
/// when the worst one was due.
struct ErrorStats {
    ns: teleop_net::emulator::DelayHistogram,
    worst_ns: u64,
    worst_due: Duration,
}

impl Default for ErrorStats {
    fn default() -> Self {
        ErrorStats {
            ns: teleop_net::emulator::DelayHistogram::new(),
            worst_ns: 0,
            worst_due: Duration::ZERO,
        }
    }
}

struct Ctx {
    stop: Arc<AtomicBool>,
    threads: Arc<Mutex<Vec<JoinHandle<()>>>>,
    directions: Arc<Mutex<Vec<Arc<Direction>>>>,
    retired: Arc<Retired>,
    errors: Arc<Mutex<ErrorStats>>,
    metrics: RelayMetrics,
    epoch: Instant,
    udp_idle: Duration,
    tcp_stall: Duration,
    /// The link as built and checked at start (its trace read once).
    proto: LinkEmulator,
    seed: u64,
    fifo_priority: i32,
    fifo_warned: Arc<AtomicBool>,
    spin: Duration,
    deliver_corrupt: bool,
}

impl Ctx {
    /// A relay thread; `realtime`: a UDP receive or delivery thread, run under
    /// SCHED_FIFO when the configuration asks for it and the process may.
    /// Whether it started; a thread that cannot start is logged, and its
    /// closure dropped unrun (so guards it holds run).
    fn spawn_thread(
        &self,
        name: String,
        realtime: bool,
        f: impl FnOnce() + Send + 'static,
    ) -> bool {
        let prio = if realtime { self.fifo_priority } else { 0 };
        let warned = self.fifo_warned.clone();
        // Delivery on time needs wake-ups on time: no 50 µs timer slack.
        let f = move || {
            let _ = crate::rt::set_timer_slack(1);
            if prio > 0 {
                let param = libc::sched_param {
                    sched_priority: prio,
                };
                // SAFETY: a valid param for the calling thread.
                let r = unsafe {
                    libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
                };
                if r != 0 && !warned.swap(true, Ordering::Relaxed) {
                    tracing::warn!(
                        "netem: cannot use SCHED_FIFO priority {prio} ({}); the relay's threads run on the normal scheduler and deliver later under load (grant CAP_SYS_NICE or an rtprio limit, or pass --fifo-priority 0)",
                        std::io::Error::from_raw_os_error(r)
                    );
                }
            }
            f()
        };
        match std::thread::Builder::new().name(name.clone()).spawn(f) {
            Ok(h) => {
                if let Ok(mut t) = self.threads.lock() {
                    // Those of ended connections and clients go (detached,
                    // they are done), so churn does not grow the list.
                    t.retain(|h| !h.is_finished());
                    t.push(h);
                }
                true
            }
            Err(e) => {
                tracing::error!("netem: cannot start thread {name}: {e}");
                false
            }
        }
    }

    /// A UDP receive or delivery thread (real-time when configured).
    fn spawn(&self, name: String, f: impl FnOnce() + Send + 'static) -> bool {
        self.spawn_thread(name, true, f)
    }

    /// A TCP splice thread (normal scheduler: delay only, Zenoh's session traffic).
    fn spawn_normal(&self, name: String, f: impl FnOnce() + Send + 'static) -> bool {
        self.spawn_thread(name, false, f)
    }
}

/// The relay's own copy of the link: it carries any UDP datagram (65 507
/// bytes, whatever the lab's `max_datagram` says), except that one larger than
/// a bottleneck's whole queue (`rate.queue_bytes`: 32 kB on `mobile-bad`,
/// 64 kB on `wifi`) could never pass it, so there the largest datagram is the
/// queue's size and a larger one is lost as oversize, as the bottleneck would
/// drop it.
fn relay_link(link: &LinkConfig) -> LinkConfig {
    let mut link = link.clone();
    let mut max = MAX_DATAGRAM_LIMIT;
    if let Some(rate) = &link.rate {
        max = max.min(
            usize::try_from(rate.queue_bytes)
                .unwrap_or(usize::MAX)
                .max(1),
        );
    }
    link.max_datagram = link.max_datagram.max(max);
    link
}

impl Relay {
    /// Binds every listen address and starts the threads. A bad address or a port
    /// in use is an error naming it.
    pub fn start(cfg: RelayConfig) -> std::io::Result<Relay> {
        let link = relay_link(&cfg.link);
        // Check the model once, so a bad config fails here and not per client.
        let proto = LinkEmulator::new(link.clone(), cfg.seed).map_err(|e| {
            std::io::Error::other(format!(
                "{e} (the relay carries any UDP datagram, so its max_datagram is {} bytes)",
                link.max_datagram
            ))
        })?;
        if !(0..=99).contains(&cfg.fifo_priority) {
            return Err(std::io::Error::other(format!(
                "the relay's SCHED_FIFO priority must be 0 (off) or 1..=99, got {}",
                cfg.fifo_priority
            )));
        }
        if cfg.spin_us > 500 {
            return Err(std::io::Error::other(format!(
                "the relay's spin before a due time must be in [0, 500] µs, got {}",
                cfg.spin_us
            )));
        }
        if !(cfg.udp_idle_s >= 1.0 && cfg.udp_idle_s <= 1e7) {
            return Err(std::io::Error::other(format!(
                "the relay's UDP client idle time must be in [1, 1e7] s, got {}",
                cfg.udp_idle_s
            )));
        }
        if !(cfg.tcp_stall_s >= 1.0 && cfg.tcp_stall_s <= 1e7) {
            return Err(std::io::Error::other(format!(
                "the relay's TCP stall time must be in [1, 1e7] s, got {}",
                cfg.tcp_stall_s
            )));
        }
        if !(-1..=100_000).contains(&cfg.cpu_latency_us) {
            return Err(std::io::Error::other(format!(
                "the relay's CPU latency request must be -1 (none) or in [0, 100000] µs, got {}",
                cfg.cpu_latency_us
            )));
        }
        let cpu_latency = if cfg.cpu_latency_us >= 0 {
            match crate::rt::request_cpu_latency(cfg.cpu_latency_us as u32) {
                Ok(r) => Some(r),
                Err(e) => {
                    tracing::warn!(
                        "netem: cannot hold a CPU latency request of {} µs on /dev/cpu_dma_latency ({e}); deliveries may be tens of µs late from idle CPUs (run as root, or pass --cpu-latency-us -1)",
                        cfg.cpu_latency_us
                    );
                    None
                }
            }
        } else {
            None
        };
        let ctx = Arc::new(Ctx {
            stop: Arc::new(AtomicBool::new(false)),
            threads: Default::default(),
            directions: Default::default(),
            retired: Default::default(),
            errors: Default::default(),
            metrics: RelayMetrics::new(),
            epoch: Instant::now(),
            udp_idle: Duration::from_secs_f64(cfg.udp_idle_s),
            tcp_stall: Duration::from_secs_f64(cfg.tcp_stall_s),
            proto,
            seed: cfg.seed,
            fifo_priority: cfg.fifo_priority,
            fifo_warned: Arc::new(AtomicBool::new(false)),
            spin: Duration::from_micros(cfg.spin_us as u64),
            deliver_corrupt: cfg.deliver_corrupt,
        });
        // Every address bound before any thread starts: one that fails (a port
        // in use) leaves nothing running behind the error.
        let mut udp = Vec::new();
        for (listen, forward) in &cfg.udp {
            let sock = UdpSocket::bind(listen)
                .map_err(|e| named(e, &format!("cannot bind UDP {listen}")))?;
            big_buffers(&sock);
            sock.set_read_timeout(Some(Duration::from_millis(100)))?;
            udp.push((sock, *listen, *forward));
        }
        let mut tcp = Vec::new();
        for (listen, forward) in &cfg.tcp {
            let lst = TcpListener::bind(listen)
                .map_err(|e| named(e, &format!("cannot bind TCP {listen}")))?;
            lst.set_nonblocking(true)?;
            tcp.push((lst, listen, forward));
        }
        for (n, (sock, l, f)) in udp.into_iter().enumerate() {
            let c = ctx.clone();
            let base = n as u64 + 1;
            ctx.spawn(format!("netem-udp-{l}"), move || {
                udp_listener(c, sock, l, f, base)
            });
        }
        for (lst, listen, forward) in tcp {
            let c = ctx.clone();
            let f = *forward;
            let delay = Duration::from_secs_f64(cfg.link.delay.mean_ms.max(0.0) * 1e-3);
            ctx.spawn_normal(format!("netem-tcp-{listen}"), move || {
                tcp_listener(c, lst, f, delay)
            });
        }
        Ok(Relay {
            stop: ctx.stop.clone(),
            threads: ctx.threads.clone(),
            directions: ctx.directions.clone(),
            retired: ctx.retired.clone(),
            errors: ctx.errors.clone(),
            metrics: ctx.metrics.clone(),
            _cpu_latency: cpu_latency,
        })
    }

    /// Updates the datagram gauges from the emulators' counters.
    pub fn refresh_metrics(&self) {
        if let Ok(dirs) = self.directions.lock() {
            for d in dirs.iter() {
                if let Ok(e) = d.emu.lock() {
                    self.metrics
                        .set_datagrams(&d.name, e.stats(), d.undelivered(), 0);
                }
            }
        }
        if let Ok(r) = self.retired.lock() {
            for t in r.iter() {
                self.metrics
                    .set_datagrams(&t.name, &t.stats, t.undelivered, t.after_expiry);
            }
        }
    }

    /// Stops every thread and returns each direction's statistics and the
    /// delivery-time errors.
    pub fn stop(self) -> (Vec<DirectionReport>, DeliveryErrors) {
        self.refresh_metrics();
        self.stop.store(true, Ordering::Relaxed);
        if let Ok(dirs) = self.directions.lock() {
            for d in dirs.iter() {
                d.wake.notify_all();
            }
        }
        loop {
            let h = self.threads.lock().ok().and_then(|mut t| t.pop());
            match h {
                Some(h) => {
                    let _ = h.join();
                }
                None => break,
            }
        }
        let mut reports: Vec<DirectionReport> = self
            .directions
            .lock()
            .map(|dirs| {
                dirs.iter()
                    .filter_map(|d| {
                        d.emu.lock().ok().map(|e| DirectionReport {
                            name: d.name.clone(),
                            stats: e.stats().clone(),
                            undelivered: d.undelivered(),
                            after_expiry: 0,
                        })
                    })
                    .collect()
            })
            .unwrap_or_default();
        if let Ok(r) = self.retired.lock() {
            reports.extend(r.iter().map(|t| DirectionReport {
                name: t.name.clone(),
                stats: t.stats.clone(),
                undelivered: t.undelivered,
                after_expiry: t.after_expiry,
            }));
        }
        let errors = match self.errors.lock() {
            Ok(e) if e.ns.count() > 0 => {
                let us = |d: Option<Duration>| d.map_or(f64::NAN, |d| d.as_secs_f64() * 1e6);
                DeliveryErrors {
                    quantiles_us: [
                        us(e.ns.quantile(0.5)),
                        us(e.ns.quantile(0.99)),
                        us(e.ns.quantile(0.999)),
                        us(e.ns.max()),
                    ],
                    worst_due_s: e.worst_due.as_secs_f64(),
                }
            }
            _ => DeliveryErrors {
                quantiles_us: [f64::NAN; 4],
                worst_due_s: f64::NAN,
            },
        };
        (reports, errors)
    }
}

/// How late the relay delivered, over the whole run.
#[derive(Debug, Clone, Copy)]
pub struct DeliveryErrors {
    /// p50, p99, p99.9 (within 0.8 %) and max (exact) of the delivery-time
    /// error (µs): when a datagram went out (its batch's send returned) minus
    /// when it was due.
    pub quantiles_us: [f64; 4],
    /// When the latest datagram was due, in seconds since the relay started
    /// (NaN when nothing was delivered).
    pub worst_due_s: f64,
}

/// Socket buffers of 4 MiB each way (forced past `net.core.*mem_max` when the
/// process may): bursts of 100 k datagrams/s must not overflow while a relay
/// thread waits for a core.
fn big_buffers(s: &UdpSocket) {
    use std::os::fd::AsRawFd;
    let bytes: libc::c_int = 4 << 20;
    for (force, plain) in [
        (libc::SO_RCVBUFFORCE, libc::SO_RCVBUF),
        (libc::SO_SNDBUFFORCE, libc::SO_SNDBUF),
    ] {
        for opt in [force, plain] {
            // SAFETY: setsockopt on an open socket with a pointer to a c_int.
            let r = unsafe {
                libc::setsockopt(
                    s.as_raw_fd(),
                    libc::SOL_SOCKET,
                    opt,
                    &bytes as *const libc::c_int as *const libc::c_void,
                    std::mem::size_of::<libc::c_int>() as libc::socklen_t,
                )
            };
            if r == 0 {
                break;
            }
        }
    }
}

fn named(e: std::io::Error, what: &str) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{what}: {e}"))
}

fn new_direction(ctx: &Ctx, name: String, seed: u64) -> Arc<Direction> {
    // Made from the one built at start: its trace is not read again.
    let emu = ctx.proto.with_seed(seed);
    let d = Arc::new(Direction {
        name,
        emu: Mutex::new(emu),
        wake: Condvar::new(),
        sleeping_until_ns: AtomicU64::new(0),
        send_failed: AtomicU64::new(0),
        checksum_dropped: AtomicU64::new(0),
        last_ns: AtomicU64::new(ctx.epoch.elapsed().as_nanos() as u64),
        closed: AtomicBool::new(false),
    });
    if let Ok(mut dirs) = ctx.directions.lock() {
        dirs.push(d.clone());
    }
    d
}

/// Hands `datagrams`, just received, to the direction's emulator under one lock,
/// and wakes its delivery thread if one of them is due before it would wake.
/// Returns how many it dropped because the direction's client had expired.
fn offer_all<'a>(ctx: &Ctx, d: &Direction, datagrams: impl Iterator<Item = &'a [u8]>) -> u64 {
    let wake = match d.emu.lock() {
        Ok(mut e) => {
            if d.closed.load(Ordering::Relaxed) {
                return datagrams.count() as u64;
            }
            let now = ctx.epoch.elapsed();
            let mut any = false;
            for b in datagrams {
                e.send(now, b);
                any = true;
            }
            if any {
                // Only datagrams keep a client alive (a receive timeout offers none).
                d.last_ns.store(now.as_nanos() as u64, Ordering::Relaxed);
            }
            let sleeping = d.sleeping_until_ns.load(Ordering::Relaxed);
            any && sleeping != 0
                && e.next_event(now)
                    .is_some_and(|t| (t.as_nanos() as u64) < sleeping)
        }
        Err(_) => true,
    };
    if wake {
        d.wake.notify_one();
    }
    0
}

/// Delivers what is due on `d` through `send` until the relay stops.
fn deliver(
    ctx: Arc<Ctx>,
    d: Arc<Direction>,
    mut send: impl FnMut(&mut MultiSend, &[u8], &[(usize, usize)]) -> usize,
) {
    let mut tx = MultiSend::default();
    let mut buf = vec![0u8; 65_536];
    // What is due is taken out under the lock and sent after it is released, so
    // the receiving thread never waits for a send syscall.
    let mut batch: Vec<u8> = Vec::with_capacity(1 << 20);
    let mut due_at: Vec<(usize, Duration)> = Vec::with_capacity(256);
    let mut late_ns: Vec<u64> = Vec::with_capacity(256);
    let mut slices: Vec<(usize, usize)> = Vec::with_capacity(256);
    let mut spun_until = Duration::ZERO;
    let Ok(mut g) = d.emu.lock() else { return };
    while !ctx.stop.load(Ordering::Relaxed) && !d.closed.load(Ordering::Relaxed) {
        let now = ctx.epoch.elapsed();
        let due = g.next_event(now);
        match due {
            Some(t) if t <= now => {
                batch.clear();
                due_at.clear();
                while due_at.len() < 256 && batch.len() < (1 << 20) - 65_536 {
                    let Some(sched) = g.next_due().filter(|&d| d <= now) else {
                        break;
                    };
                    let Some(got) = g.poll_delivery(now, &mut buf) else {
                        break;
                    };
                    if got.corrupted && !ctx.deliver_corrupt {
                        d.checksum_dropped.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let n = got.len;
                    batch.extend_from_slice(&buf[..n]);
                    due_at.push((n, sched));
                }
                if !due_at.is_empty() {
                    // Under the lock: a client is not forgotten with a send under way.
                    d.last_ns.store(now.as_nanos() as u64, Ordering::Relaxed);
                }
                drop(g);
                // Each datagram's lateness: when it has gone out minus when it was due.
                late_ns.clear();
                let mut off = 0;
                slices.clear();
                for &(n, _) in &due_at {
                    slices.push((off, n));
                    off += n;
                }
                let sent = send(&mut tx, &batch, &slices);
                let failed = slices.len().saturating_sub(sent) as u64;
                if failed > 0 {
                    d.send_failed.fetch_add(failed, Ordering::Relaxed);
                }
                // Counted once the batch is out (pessimistic for its first datagrams).
                let out = ctx.epoch.elapsed();
                for &(_, sched) in &due_at {
                    let late = out.saturating_sub(sched);
                    ctx.metrics.delivery_error.observe(late.as_secs_f64());
                    late_ns.push(late.as_nanos() as u64);
                }
                if let Ok(mut e) = ctx.errors.lock() {
                    for &late in &late_ns {
                        e.ns.record(late);
                    }
                    // The batch's first datagram was due first, so it is the latest.
                    if let (Some(&late), Some(&(_, sched))) = (late_ns.first(), due_at.first())
                        && late > e.worst_ns
                    {
                        e.worst_ns = late;
                        e.worst_due = sched;
                    }
                }
                g = match d.emu.lock() {
                    Ok(g) => g,
                    Err(_) => return,
                };
            }
            Some(t) => {
                let left = t - now;
                // The last stretch before a due time is spun, with the lock
                // released: a wake-up from an idle virtual CPU takes tens of µs.
                // At most a tenth of the time, so that under a high load (when
                // the thread hardly sleeps anyway) a real-time relay thread never
                // spins a core away from everything else.
                let may_spin = ctx.spin > Duration::ZERO && now >= spun_until + ctx.spin * 10;
                if may_spin && left <= ctx.spin {
                    drop(g);
                    while ctx.epoch.elapsed() < t && !ctx.stop.load(Ordering::Relaxed) {
                        std::hint::spin_loop();
                    }
                    spun_until = ctx.epoch.elapsed();
                    g = match d.emu.lock() {
                        Ok(g) => g,
                        Err(_) => return,
                    };
                    continue;
                }
                let wait = if may_spin { left - ctx.spin } else { left };
                let wait = wait.min(Duration::from_millis(100));
                d.sleeping_until_ns
                    .store((now + wait).as_nanos() as u64, Ordering::Relaxed);
                match d.wake.wait_timeout(g, wait) {
                    Ok((ng, _)) => g = ng,
                    Err(_) => return,
                }
                d.sleeping_until_ns.store(0, Ordering::Relaxed);
            }
            None => {
                d.sleeping_until_ns.store(u64::MAX, Ordering::Relaxed);
                match d.wake.wait_timeout(g, Duration::from_millis(100)) {
                    Ok((ng, _)) => g = ng,
                    Err(_) => return,
                }
                d.sleeping_until_ns.store(0, Ordering::Relaxed);
            }
        }
    }
}

/// Batched UDP send: one `sendmmsg` per batch where possible, falling back to
/// one `send` each. Its header arrays are kept between batches (no allocation
/// per batch once they have grown).
#[derive(Default)]
pub struct MultiSend {
    iov: Vec<libc::iovec>,
    msgs: Vec<libc::mmsghdr>,
}

// SAFETY: the raw pointers in `iov` and `msgs` are only written and read inside
// `send`, which rebuilds them on every call; between calls they are dead values.
unsafe impl Send for MultiSend {}

impl MultiSend {
    /// Sends the `parts` (offset, length) of `batch` on `sock`, to `to` or to its
    /// connected peer; returns how many the kernel took.
    pub fn send(
        &mut self,
        sock: &UdpSocket,
        to: Option<&SocketAddr>,
        batch: &[u8],
        parts: &[(usize, usize)],
    ) -> usize {
        use std::os::fd::AsRawFd;
        if parts.is_empty() {
            return 0;
        }
        let (mut addr, addr_len) = match to {
            Some(a) => sockaddr(a),
            // SAFETY: an all-zero sockaddr_storage is valid (and unused: no name).
            None => (unsafe { std::mem::zeroed() }, 0),
        };
        self.iov.clear();
        self.iov.extend(parts.iter().map(|&(o, n)| libc::iovec {
            iov_base: batch[o..o + n].as_ptr() as *mut libc::c_void,
            iov_len: n,
        }));
        self.msgs.clear();
        for v in self.iov.iter_mut() {
            // SAFETY: an all-zero msghdr is valid; the fields set below point into
            // `iov` and `addr`, which outlive the sendmmsg call.
            let mut h: libc::msghdr = unsafe { std::mem::zeroed() };
            h.msg_iov = v as *mut libc::iovec;
            h.msg_iovlen = 1;
            if addr_len > 0 {
                h.msg_name = &mut addr as *mut libc::sockaddr_storage as *mut libc::c_void;
                h.msg_namelen = addr_len;
            }
            self.msgs.push(libc::mmsghdr {
                msg_hdr: h,
                msg_len: 0,
            });
        }
        let mut done = 0usize;
        while done < self.msgs.len() {
            // SAFETY: `msgs[done..]` are valid mmsghdrs whose buffers live until return.
            let r = unsafe {
                libc::sendmmsg(
                    sock.as_raw_fd(),
                    self.msgs[done..].as_mut_ptr(),
                    (self.msgs.len() - done) as libc::c_uint,
                    0,
                )
            };
            if r <= 0 {
                // One at a time for the rest (an error drops that datagram only).
                let mut ok = done;
                for &(o, n) in &parts[done..] {
                    let b = &batch[o..o + n];
                    let r = match to {
                        Some(a) => sock.send_to(b, a),
                        None => sock.send(b),
                    };
                    ok += usize::from(r.is_ok());
                }
                return ok;
            }
            done += r as usize;
        }
        done
    }
}

/// A `SocketAddr` as a C socket address.
fn sockaddr(a: &SocketAddr) -> (libc::sockaddr_storage, libc::socklen_t) {
    // SAFETY: all-zero is a valid sockaddr_storage; it is large enough and
    // suitably aligned for sockaddr_in and sockaddr_in6.
    let mut ss: libc::sockaddr_storage = unsafe { std::mem::zeroed() };
    match a {
        SocketAddr::V4(v4) => {
            let sin = libc::sockaddr_in {
                sin_family: libc::AF_INET as libc::sa_family_t,
                sin_port: v4.port().to_be(),
                sin_addr: libc::in_addr {
                    s_addr: u32::from_ne_bytes(v4.ip().octets()),
                },
                sin_zero: [0; 8],
            };
            // SAFETY: see above.
            unsafe { std::ptr::write(&mut ss as *mut _ as *mut libc::sockaddr_in, sin) };
            (
                ss,
                std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t,
            )
        }
        SocketAddr::V6(v6) => {
            let sin6 = libc::sockaddr_in6 {
                sin6_family: libc::AF_INET6 as libc::sa_family_t,
                sin6_port: v6.port().to_be(),
                sin6_flowinfo: v6.flowinfo(),
                sin6_addr: libc::in6_addr {
                    s6_addr: v6.ip().octets(),
                },
                sin6_scope_id: v6.scope_id(),
            };
            // SAFETY: see above.
            unsafe { std::ptr::write(&mut ss as *mut _ as *mut libc::sockaddr_in6, sin6) };
            (
                ss,
                std::mem::size_of::<libc::sockaddr_in6>() as libc::socklen_t,
            )
        }
    }
}

fn udp_listener(
    ctx: Arc<Ctx>,
    down: UdpSocket,
    listen: SocketAddr,
    forward: SocketAddr,
    base: u64,
) {
    let down = Arc::new(down);
    let mut clients: HashMap<SocketAddr, Client> = HashMap::new();
    let mut rx = MultiRecv::new();
    let mut count = 0u64;
    let mut refused = 0u64;
    let mut upstream_failed_said = false;
    let listen_label = listen.to_string();
    let mut scanned = Instant::now();
    while !ctx.stop.load(Ordering::Relaxed) {
        // After the batch, so its datagrams count as its clients' activity.
        if scanned.elapsed() >= Duration::from_secs(1).min(ctx.udp_idle / 2) {
            scanned = Instant::now();
            expire_idle(&ctx, listen, &mut clients);
        }
        let n = rx.recv(&down); // 0: timeout, check stop
        let mut i = 0;
        while i < n {
            let Some(from) = rx.from(i) else {
                i += 1;
                continue;
            };
            if !clients.contains_key(&from) && clients.len() >= MAX_UDP_CLIENTS {
                // Each client costs an upstream socket and three threads: a
                // scan or spoofed sources must not grow them without bound.
                refused += 1;
                ctx.metrics
                    .refused
                    .with_label_values(&[&listen_label, "udp_clients_full"])
                    .inc();
                if refused == 1 {
                    tracing::warn!(
                        "netem: {listen} already relays {MAX_UDP_CLIENTS} UDP clients; datagrams from new sources ({from} first) are dropped"
                    );
                }
                i += 1;
                continue;
            }
            #[allow(clippy::map_entry)] // the new entry needs threads started first
            if !clients.contains_key(&from) {
                let bind: SocketAddr = if forward.is_ipv4() {
                    "0.0.0.0:0".parse().unwrap()
                } else {
                    "[::]:0".parse().unwrap()
                };
                let up = match UdpSocket::bind(bind).and_then(|s| s.connect(forward).map(|()| s)) {
                    Ok(up) => up,
                    Err(e) => {
                        // Counted per datagram, logged once a listener.
                        if !std::mem::replace(&mut upstream_failed_said, true) {
                            tracing::error!(
                                "netem: cannot open an upstream socket to {forward} ({e}); datagrams from new clients are dropped (teleop_netem_refused_total counts them)"
                            );
                        }
                        ctx.metrics
                            .refused
                            .with_label_values(&[&listen_label, "udp_upstream_failed"])
                            .inc();
                        i += 1;
                        continue;
                    }
                };
                let _ = up.set_read_timeout(Some(Duration::from_millis(100)));
                big_buffers(&up);
                let up = Arc::new(up);
                count += 1;
                let seed = ctx.seed ^ (base << 32) ^ (count << 1);
                let fwd = new_direction(&ctx, format!("udp {listen} {from} ->"), seed);
                let back = new_direction(
                    &ctx,
                    format!("udp {listen} {from} <-"),
                    seed ^ 0x9E37_79B9_7F4A_7C15,
                );
                tracing::info!("netem: new UDP client {from} on {listen}, upstream {forward}");
                // client → forward delivery
                let fwd_started = {
                    let (c, d, u) = (ctx.clone(), fwd.clone(), up.clone());
                    ctx.spawn(format!("netem-fwd-{from}"), move || {
                        deliver(c, d, move |tx, batch, parts| {
                            tx.send(&u, None, batch, parts)
                        })
                    })
                };
                // forward → client: receive upstream, deliver downstream
                let up_started = {
                    let (c, d, u) = (ctx.clone(), back.clone(), up.clone());
                    ctx.spawn(format!("netem-up-{from}"), move || {
                        let mut rx = MultiRecv::new();
                        let mut after_expiry = 0;
                        while !c.stop.load(Ordering::Relaxed) && !d.closed.load(Ordering::Relaxed) {
                            let n = rx.recv(&u);
                            if n > 0 {
                                after_expiry += offer_all(&c, &d, (0..n).map(|i| rx.bytes(i)));
                            }
                        }
                        if after_expiry > 0 {
                            let name = format!("udp {listen} expired <-");
                            retire(
                                &c.retired,
                                name,
                                &LinkStats::new(),
                                Undelivered::default(),
                                after_expiry,
                            );
                        }
                    })
                };
                let back_started = {
                    let (c, d, s) = (ctx.clone(), back.clone(), down.clone());
                    ctx.spawn(format!("netem-back-{from}"), move || {
                        deliver(c, d, move |tx, batch, parts| {
                            tx.send(&s, Some(&from), batch, parts)
                        })
                    })
                };
                let client = Client { fwd, back };
                if !(fwd_started && up_started && back_started) {
                    // Without all three, datagrams would wait in flight for good
                    // and the client could never expire: refused (logged).
                    close(&ctx, &client);
                    ctx.metrics
                        .refused
                        .with_label_values(&[&listen_label, "udp_threads_failed"])
                        .inc();
                    i += 1;
                    continue;
                }
                clients.insert(from, client);
            }
            // This client's run of datagrams in the batch, offered under one lock.
            let mut j = i + 1;
            while j < n && rx.from(j) == Some(from) {
                j += 1;
            }
            if let Some(c) = clients.get(&from) {
                // Never closed: an expired client leaves the map first.
                offer_all(&ctx, &c.fwd, (i..j).map(|k| rx.bytes(k)));
            }
            i = j;
        }
    }
}

/// A UDP client's two directions (its threads hold its upstream socket).
struct Client {
    /// Client → forward.
    fwd: Arc<Direction>,
    /// Forward → client.
    back: Arc<Direction>,
}

/// Forgets the clients of `listen` that have been idle both ways for the
/// relay's `udp_idle` with nothing in flight: their directions close (their
/// threads end within 100 ms, and with them the upstream socket), their
/// counters join the listener's `expired` totals and their gauges go.
fn expire_idle(ctx: &Ctx, listen: SocketAddr, clients: &mut HashMap<SocketAddr, Client>) {
    let idle = ctx.udp_idle.as_nanos() as u64;
    let idle_since = |c: &Client| {
        let last = c
            .fwd
            .last_ns
            .load(Ordering::Relaxed)
            .max(c.back.last_ns.load(Ordering::Relaxed));
        (ctx.epoch.elapsed().as_nanos() as u64).saturating_sub(last) >= idle
    };
    clients.retain(|from, c| {
        if !idle_since(c) {
            return true;
        }
        let mut finals = Vec::with_capacity(2);
        {
            let (Ok(a), Ok(b)) = (c.fwd.emu.lock(), c.back.emu.lock()) else {
                return true;
            };
            // Again under the locks: a datagram offered, or taken out to be
            // sent, since the first look keeps it.
            if !idle_since(c) || a.in_flight() > 0 || b.in_flight() > 0 {
                return true;
            }
            // Under the locks: offer_all takes nothing more from here on.
            for (d, e) in [(&c.fwd, &a), (&c.back, &b)] {
                d.closed.store(true, Ordering::Relaxed);
                finals.push((e.stats().clone(), d.undelivered()));
            }
        }
        c.fwd.wake.notify_all();
        c.back.wake.notify_all();
        if let Ok(mut dirs) = ctx.directions.lock() {
            dirs.retain(|d| !Arc::ptr_eq(d, &c.fwd) && !Arc::ptr_eq(d, &c.back));
            // Under the directions' lock, so a refresh cannot set them again,
            // nor see the client in neither place.
            ctx.metrics.forget_datagrams(&c.fwd.name);
            ctx.metrics.forget_datagrams(&c.back.name);
            for (arrow, (stats, undelivered)) in ["->", "<-"].into_iter().zip(finals) {
                let name = format!("udp {listen} expired {arrow}");
                retire(&ctx.retired, name, &stats, undelivered, 0);
            }
        }
        tracing::info!(
            "netem: UDP client {from} on {listen} idle for {:.0} s, forgotten",
            ctx.udp_idle.as_secs_f64()
        );
        false
    });
}

/// Closes a client that was never taken (one of its threads did not start):
/// the threads that did start end, and its directions go.
fn close(ctx: &Ctx, c: &Client) {
    for d in [&c.fwd, &c.back] {
        if let Ok(_g) = d.emu.lock() {
            d.closed.store(true, Ordering::Relaxed);
        }
        d.wake.notify_all();
    }
    if let Ok(mut dirs) = ctx.directions.lock() {
        dirs.retain(|d| !Arc::ptr_eq(d, &c.fwd) && !Arc::ptr_eq(d, &c.back));
        ctx.metrics.forget_datagrams(&c.fwd.name);
        ctx.metrics.forget_datagrams(&c.back.name);
    }
}

/// UDP clients (source addresses) one listen address relays at most; datagrams
/// from further sources are dropped (one warning).
pub const MAX_UDP_CLIENTS: usize = 64;

/// Datagrams one `recvmmsg` call takes at most.
pub const RECV_BATCH: usize = 32;
/// Bytes of each receive buffer: the largest UDP payload.
pub const RECV_BYTES: usize = 65_536;

/// Batched UDP receive: one `recvmmsg` system call takes every datagram waiting
/// (up to [`RECV_BATCH`]), blocking, with the socket's read timeout, for the
/// first one only. At 100 k datagrams/s the system calls, not the emulator, are
/// what a relay thread spends its time on.
pub struct MultiRecv {
    bufs: Vec<u8>,
    lens: [usize; RECV_BATCH],
    addrs: Box<[libc::sockaddr_storage; RECV_BATCH]>,
    n: usize,
}

impl Default for MultiRecv {
    fn default() -> Self {
        Self::new()
    }
}

impl MultiRecv {
    /// Buffers for one batch, allocated once.
    pub fn new() -> Self {
        MultiRecv {
            bufs: vec![0; RECV_BATCH * RECV_BYTES],
            lens: [0; RECV_BATCH],
            // SAFETY: all-zero sockaddr_storage values are valid.
            addrs: Box::new(unsafe { std::mem::zeroed() }),
            n: 0,
        }
    }

    /// Receives a batch; the number of datagrams (0 on a timeout or an error).
    pub fn recv(&mut self, sock: &UdpSocket) -> usize {
        use std::os::fd::AsRawFd;
        let base = self.bufs.as_mut_ptr();
        let mut iov: [libc::iovec; RECV_BATCH] = std::array::from_fn(|i| libc::iovec {
            // SAFETY: `i * RECV_BYTES` is inside `bufs` (RECV_BATCH buffers).
            iov_base: unsafe { base.add(i * RECV_BYTES) } as *mut libc::c_void,
            iov_len: RECV_BYTES,
        });
        let addrs = self.addrs.as_mut_ptr();
        let mut msgs: [libc::mmsghdr; RECV_BATCH] = std::array::from_fn(|i| {
            // SAFETY: an all-zero msghdr is valid; the fields set below point into
            // `iov` and `addrs`, which outlive the recvmmsg call.
            let mut h: libc::msghdr = unsafe { std::mem::zeroed() };
            h.msg_iov = &mut iov[i] as *mut libc::iovec;
            h.msg_iovlen = 1;
            // SAFETY: `i` < RECV_BATCH, inside `addrs`.
            h.msg_name = unsafe { addrs.add(i) } as *mut libc::c_void;
            h.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
            libc::mmsghdr {
                msg_hdr: h,
                msg_len: 0,
            }
        });
        // SAFETY: `msgs` holds RECV_BATCH valid headers whose buffers and names
        // live until the call returns; no timeout pointer (the socket's applies).
        let r = unsafe {
            libc::recvmmsg(
                sock.as_raw_fd(),
                msgs.as_mut_ptr(),
                RECV_BATCH as libc::c_uint,
                libc::MSG_WAITFORONE,
                std::ptr::null_mut(),
            )
        };
        self.n = if r > 0 { r as usize } else { 0 };
        for (len, m) in self.lens.iter_mut().zip(&msgs).take(self.n) {
            *len = (m.msg_len as usize).min(RECV_BYTES);
        }
        self.n
    }

    /// The `i`-th datagram of the last batch (empty past its end).
    pub fn bytes(&self, i: usize) -> &[u8] {
        if i >= self.n {
            return &[];
        }
        &self.bufs[i * RECV_BYTES..i * RECV_BYTES + self.lens[i]]
    }

    /// Who sent the `i`-th datagram of the last batch.
    pub fn from(&self, i: usize) -> Option<SocketAddr> {
        if i >= self.n {
            return None;
        }
        socket_addr(&self.addrs[i])
    }
}

/// A C socket address as a `SocketAddr` (IPv4 and IPv6 only).
fn socket_addr(ss: &libc::sockaddr_storage) -> Option<SocketAddr> {
    match ss.ss_family as libc::c_int {
        libc::AF_INET => {
            // SAFETY: the family says the storage holds a sockaddr_in.
            let a = unsafe { &*(ss as *const _ as *const libc::sockaddr_in) };
            let ip = std::net::Ipv4Addr::from(a.sin_addr.s_addr.to_ne_bytes());
            Some(SocketAddr::from((ip, u16::from_be(a.sin_port))))
        }
        libc::AF_INET6 => {
            // SAFETY: the family says the storage holds a sockaddr_in6.
            let a = unsafe { &*(ss as *const _ as *const libc::sockaddr_in6) };
            Some(SocketAddr::V6(std::net::SocketAddrV6::new(
                std::net::Ipv6Addr::from(a.sin6_addr.s6_addr),
                u16::from_be(a.sin6_port),
                a.sin6_flowinfo,
                a.sin6_scope_id,
            )))
        }
        _ => None,
    }
}

/// TCP connections one listener relays at once; further ones are closed (one
/// warning), as UDP sources beyond [`MAX_UDP_CLIENTS`] are dropped: each holds
/// four threads.
pub const MAX_TCP_CONNECTIONS: usize = 64;

/// Bytes a TCP direction holds for their due time before its reader stops
/// reading (so the sender's own TCP window fills, as behind a slow link):
/// 16 MiB, 0.67 s of 200 Mbit/s.
const TCP_QUEUE_BYTES: usize = 16 << 20;

/// What a queued TCP chunk counts against [`TCP_QUEUE_BYTES`] at least (its
/// allocation and queue entry beside its bytes).
const TCP_CHUNK_COST: usize = 512;

fn tcp_listener(ctx: Arc<Ctx>, lst: TcpListener, forward: SocketAddr, delay: Duration) {
    // The byte gauges are the listener's, summed over its connections (one
    // per peer address would grow with every reconnection).
    let here = lst
        .local_addr()
        .map_or(forward.to_string(), |a| a.to_string());
    let mut k = 0u64;
    let live = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut warned = false;
    while !ctx.stop.load(Ordering::Relaxed) {
        match lst.accept() {
            Ok((a, from)) => {
                if live.load(Ordering::Relaxed) >= MAX_TCP_CONNECTIONS {
                    ctx.metrics
                        .refused
                        .with_label_values(&[&here, "tcp_connections_full"])
                        .inc();
                    if !std::mem::replace(&mut warned, true) {
                        tracing::warn!(
                            "netem: TCP {forward} already relays {MAX_TCP_CONNECTIONS} connections; closing new ones ({from} first)"
                        );
                    }
                    continue;
                }
                k += 1;
                // The slot is taken now, so the limit counts connections
                // still connecting; it is given back when both directions end
                // or the upstream connection fails.
                live.fetch_add(1, Ordering::Relaxed);
                let release = {
                    let live = live.clone();
                    Defer(Some(move || {
                        live.fetch_sub(1, Ordering::Relaxed);
                    }))
                };
                // The upstream connection is made on its own thread: one that
                // takes its whole timeout must not hold up the connections
                // accepted after it.
                let (c, here) = (ctx.clone(), here.clone());
                ctx.spawn_normal(format!("netem-tcp-c{k}"), move || {
                    let Ok(b) = TcpStream::connect_timeout(&forward, TCP_CONNECT_TIMEOUT) else {
                        tracing::warn!("netem: TCP {forward} refused; closing {from}");
                        c.metrics
                            .refused
                            .with_label_values(&[&here, "tcp_upstream_failed"])
                            .inc();
                        return;
                    };
                    connect_pair(&c, &here, a, b, delay, k, release);
                });
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// How long the relay waits for its upstream TCP connection before it closes
/// the client's.
const TCP_CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

/// Splices an accepted connection `a` to its upstream `b`, both ways; `release`
/// runs when the last direction ends (or none could start).
fn connect_pair(
    ctx: &Arc<Ctx>,
    here: &str,
    a: TcpStream,
    b: TcpStream,
    delay: Duration,
    k: u64,
    release: Defer<impl FnOnce() + Send + Sync + 'static>,
) {
    let _ = a.set_nodelay(true);
    let _ = b.set_nodelay(true);
    let _ = a.set_nonblocking(false);
    // Both directions hold the connection: the guard, shared, gives the slot
    // back when the last of them lets go of it.
    let release = Arc::new(release);
    for (dir, r, w) in [
        ("->", a.try_clone(), b.try_clone()),
        ("<-", b.try_clone(), a.try_clone()),
    ] {
        let held = release.clone();
        let end = move || drop(held);
        if let (Ok(r), Ok(w)) = (r, w) {
            splice(ctx, format!("tcp {here} {dir}"), r, w, delay, k, end);
        }
    }
}

/// Chunks waiting for their due time with their total size, and the writer's
/// wake-up.
type DelayQueue = (Mutex<(VecDeque<(Instant, Vec<u8>)>, usize)>, Condvar);

/// Runs its closure when dropped: when the thread holding it ends, or when a
/// thread that could not start drops its closure unrun.
struct Defer<F: FnOnce()>(Option<F>);

impl<F: FnOnce()> Drop for Defer<F> {
    fn drop(&mut self) {
        if let Some(f) = self.0.take() {
            f();
        }
    }
}

/// One TCP direction: a reader stamps chunks, a writer sends each `delay` later;
/// `end` runs once both threads are done (or could not start).
fn splice(
    ctx: &Arc<Ctx>,
    name: String,
    mut r: TcpStream,
    mut w: TcpStream,
    delay: Duration,
    k: u64,
    end: impl FnOnce() + Send + 'static,
) {
    let q: Arc<DelayQueue> = Default::default();
    let done = Arc::new(AtomicBool::new(false));
    let written = Arc::new(AtomicBool::new(false));
    let _ = r.set_read_timeout(Some(Duration::from_millis(100)));
    // A receiver that stops reading must not hold the writer past the relay's stop.
    let _ = w.set_write_timeout(Some(Duration::from_millis(100)));
    let threads = Arc::new(std::sync::atomic::AtomicUsize::new(2));
    let end = Arc::new(Mutex::new(Some(end)));
    let finish = move |threads: &std::sync::atomic::AtomicUsize| {
        if threads.fetch_sub(1, Ordering::AcqRel) == 1
            && let Some(f) = end.lock().ok().and_then(|mut e| e.take())
        {
            f();
        }
    };
    {
        let (c, q, done, written) = (ctx.clone(), q.clone(), done.clone(), written.clone());
        // The reader's end: the writer sends what is queued, then stops.
        let guard = {
            let (q, threads, finish) = (q.clone(), threads.clone(), finish.clone());
            Defer(Some(move || {
                done.store(true, Ordering::Relaxed);
                q.1.notify_one();
                finish(&threads);
            }))
        };
        ctx.spawn_normal(format!("netem-tcp-r{k}"), move || {
            let _guard = guard;
            let mut buf = vec![0u8; 65_536];
            'read: while !c.stop.load(Ordering::Relaxed) && !written.load(Ordering::Relaxed) {
                match r.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => {
                        // Full: wait for the writer (bounded memory; the
                        // sender's window fills behind us).
                        loop {
                            let Ok(mut g) = q.0.lock() else { break 'read };
                            // Charged at least TCP_CHUNK_COST: many tiny
                            // reads must not make 16 MiB of payload a
                            // gigabyte of queue entries.
                            let cost = n.max(TCP_CHUNK_COST);
                            if g.1 + cost <= TCP_QUEUE_BYTES || g.0.is_empty() {
                                g.0.push_back((Instant::now() + delay, buf[..n].to_vec()));
                                g.1 += cost;
                                break;
                            }
                            drop(g);
                            if c.stop.load(Ordering::Relaxed) || written.load(Ordering::Relaxed) {
                                break 'read;
                            }
                            std::thread::sleep(Duration::from_millis(1));
                        }
                        q.1.notify_one();
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) => {}
                    Err(_) => break,
                }
            }
        });
    }
    let (c, metrics) = (ctx.clone(), ctx.metrics.clone());
    // The writer's end: the reader stops too, nothing would send what it reads.
    let guard = Defer(Some(move || {
        written.store(true, Ordering::Relaxed);
        finish(&threads);
    }));
    ctx.spawn_normal(format!("netem-tcp-w{k}"), move || {
        let _guard = guard;
        let gauge = metrics.tcp_bytes.with_label_values(&[name.as_str()]);
        let Ok(mut g) = q.0.lock() else {
            return;
        };
        'write: loop {
            if c.stop.load(Ordering::Relaxed) {
                break;
            }
            let now = Instant::now();
            match g.0.front() {
                Some((due, _)) if *due <= now => {
                    let Some((_, bytes)) = g.0.pop_front() else {
                        break;
                    };
                    g.1 -= bytes.len().max(TCP_CHUNK_COST);
                    drop(g);
                    let mut off = 0;
                    let mut progress = Instant::now();
                    while off < bytes.len() {
                        match w.write(&bytes[off..]) {
                            Ok(0) => break 'write,
                            Ok(n) => {
                                off += n;
                                progress = Instant::now();
                                // What went out, also of a write cut short later.
                                gauge.add(n as i64);
                            }
                            Err(e)
                                if matches!(
                                    e.kind(),
                                    std::io::ErrorKind::WouldBlock
                                        | std::io::ErrorKind::TimedOut
                                        | std::io::ErrorKind::Interrupted
                                ) =>
                            {
                                if c.stop.load(Ordering::Relaxed) {
                                    break 'write;
                                }
                                if progress.elapsed() >= c.tcp_stall {
                                    // A receiver that takes nothing: the
                                    // shutdown below ends both directions.
                                    c.metrics.tcp_stalled.inc();
                                    tracing::warn!(
                                        "netem: {name}: the receiver took nothing for {:.0} s; closing the connection both ways",
                                        c.tcp_stall.as_secs_f64()
                                    );
                                    break 'write;
                                }
                            }
                            Err(_) => break 'write,
                        }
                    }
                    g = match q.0.lock() {
                        Ok(g) => g,
                        Err(_) => break,
                    };
                }
                Some((due, _)) => {
                    let wait = *due - now;
                    g = match q.1.wait_timeout(g, wait) {
                        Ok((g, _)) => g,
                        Err(_) => break,
                    };
                }
                None if done.load(Ordering::Relaxed) => break,
                None => {
                    g = match q.1.wait_timeout(g, Duration::from_millis(100)) {
                        Ok((g, _)) => g,
                        Err(_) => break,
                    };
                }
            }
        }
        let _ = w.shutdown(std::net::Shutdown::Both);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn udp_relay_delays_each_way_and_counts_what_it_drops() {
        relay_delays_each_way(0, 0);
    }

    #[test]
    fn a_real_time_spinning_relay_delays_each_way_and_counts_what_it_drops() {
        // SCHED_FIFO where the process may (else one warning and the normal
        // scheduler): the same delays, losses and counts.
        relay_delays_each_way(
            RelayConfig::DEFAULT_FIFO_PRIORITY,
            RelayConfig::DEFAULT_SPIN_US,
        );
    }

    /// A loopback UDP echo server (it lives as long as the test process).
    fn echo_server() -> SocketAddr {
        let echo = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = echo.local_addr().unwrap();
        std::thread::spawn(move || {
            let mut b = vec![0u8; 65_536];
            while let Ok((n, from)) = echo.recv_from(&mut b) {
                let _ = echo.send_to(&b[..n], from);
            }
        });
        addr
    }

    /// A loopback UDP address nothing listens on (for the relay to take).
    fn free_udp_addr() -> SocketAddr {
        UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
    }

    /// A relay on an ideal link from a free address to an echo server, with
    /// UDP clients forgotten after `udp_idle_s`.
    fn echo_relay(udp_idle_s: f64) -> (Relay, SocketAddr) {
        let listen = free_udp_addr();
        let udp = vec![(listen, echo_server())];
        let relay = plain_relay(udp, vec![], LinkConfig::default(), udp_idle_s);
        (relay, listen)
    }

    /// A relay on the normal scheduler, without spin or CPU latency request.
    fn plain_relay(
        udp: Vec<(SocketAddr, SocketAddr)>,
        tcp: Vec<(SocketAddr, SocketAddr)>,
        link: LinkConfig,
        udp_idle_s: f64,
    ) -> Relay {
        Relay::start(plain_config(udp, tcp, link, udp_idle_s)).unwrap()
    }

    /// [`plain_relay`]'s configuration.
    fn plain_config(
        udp: Vec<(SocketAddr, SocketAddr)>,
        tcp: Vec<(SocketAddr, SocketAddr)>,
        link: LinkConfig,
        udp_idle_s: f64,
    ) -> RelayConfig {
        RelayConfig {
            udp,
            tcp,
            link,
            seed: 1,
            fifo_priority: 0,
            spin_us: 0,
            cpu_latency_us: -1,
            udp_idle_s,
            tcp_stall_s: RelayConfig::DEFAULT_TCP_STALL_S,
            deliver_corrupt: false,
        }
    }

    /// Whether the one-byte datagram `b` sent from `s` through the relay at
    /// `listen` comes back within `wait_ms`.
    fn echoes(s: &UdpSocket, listen: SocketAddr, b: u8, wait_ms: u64) -> bool {
        s.set_read_timeout(Some(Duration::from_millis(wait_ms)))
            .unwrap();
        s.send_to(&[b], listen).unwrap();
        let mut r = [0u8; 4];
        matches!(s.recv_from(&mut r), Ok((1, _)) if r[0] == b)
    }

    fn relay_delays_each_way(fifo_priority: i32, spin_us: u32) {
        let echo_addr = echo_server();
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let listen = free_udp_addr();
        let mut link = LinkConfig::default();
        link.delay.mean_ms = 20.0;
        link.loss = teleop_net::emulator::LossConfig::Bernoulli {
            p: 0.2,
            correlation: 0.0,
        };
        let relay = Relay::start(RelayConfig {
            udp: vec![(listen, echo_addr)],
            tcp: vec![],
            link,
            seed: 3,
            fifo_priority,
            spin_us,
            cpu_latency_us: -1,
            udp_idle_s: RelayConfig::DEFAULT_UDP_IDLE_S,
            tcp_stall_s: RelayConfig::DEFAULT_TCP_STALL_S,
            deliver_corrupt: false,
        })
        .unwrap();
        probe
            .set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let mut rtts = Vec::new();
        for i in 0..100u32 {
            let t = Instant::now();
            probe.send_to(&i.to_le_bytes(), listen).unwrap();
            let mut b = [0u8; 16];
            if let Ok((4, _)) = probe.recv_from(&mut b)
                && u32::from_le_bytes([b[0], b[1], b[2], b[3]]) == i
            {
                rtts.push(t.elapsed());
            }
        }
        let (reports, err) = relay.stop();
        // Two 20 ms legs: no echo comes back sooner than 40 ms.
        assert!(
            rtts.iter().all(|r| *r >= Duration::from_millis(40)),
            "{rtts:?}"
        );
        // 20 % each way: about 64 % come back.
        assert!((45..=80).contains(&rtts.len()), "{} came back", rtts.len());
        let sent: u64 = reports.iter().map(|r| r.stats.sent).sum();
        let lost: u64 = reports.iter().map(|r| r.stats.lost.total()).sum();
        assert!(sent >= 100 && lost > 0, "sent {sent} lost {lost}");
        let q = err.quantiles_us;
        assert!(
            q[1].is_finite() && q[1] < 5_000.0,
            "p99 delivery error {} µs",
            q[1]
        );
        // The worst datagram was due inside the run.
        assert!(
            (0.0..30.0).contains(&err.worst_due_s) && q[3] >= q[1],
            "{err:?}"
        );
    }

    #[test]
    fn new_udp_sources_beyond_the_limit_are_dropped_not_given_threads() {
        let (relay, listen) = echo_relay(RelayConfig::DEFAULT_UDP_IDLE_S);
        // One at a time, so the first MAX_UDP_CLIENTS sources are the ones kept;
        // every socket stays open, so no later one gets an earlier one's port.
        let mut echoed = Vec::new();
        let mut sockets = Vec::new();
        for i in 0..MAX_UDP_CLIENTS + 3 {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            echoed.push(echoes(&s, listen, i as u8, 500));
            sockets.push(s);
        }
        let refused = relay
            .metrics
            .refused
            .with_label_values(&[&listen.to_string(), "udp_clients_full"])
            .get();
        let (reports, _) = relay.stop();
        assert!(echoed[..MAX_UDP_CLIENTS].iter().all(|&e| e), "{echoed:?}");
        assert!(echoed[MAX_UDP_CLIENTS..].iter().all(|&e| !e), "{echoed:?}");
        assert_eq!(reports.len(), 2 * MAX_UDP_CLIENTS);
        // Each dropped datagram counted.
        assert_eq!(refused, 3);
    }

    /// A client idle both ways for the relay's `udp_idle` is forgotten: its
    /// datagrams join the listener's expired totals, and the relay takes a full
    /// set of new clients after it (without expiry, restarted sites' new ports
    /// filled `MAX_UDP_CLIENTS` for good); one that comes back is a new client.
    #[test]
    fn idle_udp_clients_are_forgotten_so_new_ones_are_taken() {
        let (relay, listen) = echo_relay(1.0);
        let first: Vec<UdpSocket> = (0..MAX_UDP_CLIENTS)
            .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
            .collect();
        let echoed: Vec<bool> = first
            .iter()
            .enumerate()
            .map(|(i, s)| echoes(s, listen, i as u8, 2000))
            .collect();
        assert!(echoed.iter().all(|&e| e), "{echoed:?}");
        let live = || {
            relay
                .threads
                .lock()
                .unwrap()
                .iter()
                .filter(|h| !h.is_finished())
                .count()
        };
        // The listener, and three threads per client.
        assert_eq!(live(), 1 + 3 * MAX_UDP_CLIENTS);
        // Idle past 1 s (scanned every 0.5 s): all of them go, threads and all
        // (each ends within 100 ms of its client's expiry).
        std::thread::sleep(Duration::from_millis(2500));
        assert_eq!(live(), 1, "threads of expired clients still running");
        // The first socket again, and new sockets (the first ones stay open, so
        // none reuses a port): a full set again.
        let mut second = vec![first[0].try_clone().unwrap()];
        second.extend((1..MAX_UDP_CLIENTS).map(|_| UdpSocket::bind("127.0.0.1:0").unwrap()));
        let echoed: Vec<bool> = second
            .iter()
            .enumerate()
            .map(|(i, s)| echoes(s, listen, 100 + i as u8, 2000))
            .collect();
        assert!(echoed.iter().all(|&e| e), "{echoed:?}");
        let (reports, _) = relay.stop();
        let n = MAX_UDP_CLIENTS as u64;
        for arrow in ["->", "<-"] {
            let name = format!("udp {listen} expired {arrow}");
            let expired = reports.iter().find(|r| r.name == name).unwrap_or_else(|| {
                panic!(
                    "no {name} in {:?}",
                    reports.iter().map(|r| &r.name).collect::<Vec<_>>()
                )
            });
            // The first set at least (some of the second may have expired too).
            assert!(expired.stats.sent >= n, "{name}: {}", expired.stats.sent);
            assert_eq!(expired.stats.sent, expired.stats.delivered, "{name}");
            // Every datagram each way is counted once, live or expired.
            let each: Vec<_> = reports.iter().filter(|r| r.name.ends_with(arrow)).collect();
            assert_eq!(
                each.iter().map(|r| r.stats.sent).sum::<u64>(),
                2 * n,
                "{arrow}"
            );
            assert_eq!(
                each.iter().filter(|r| r.name.contains("expired")).count(),
                1
            );
        }
    }

    /// A TCP direction whose receiver stops reading holds at most
    /// `TCP_QUEUE_BYTES` besides the sockets' buffers (its reader stops, so the
    /// sender's window fills), and then delivers every byte in order.
    #[test]
    fn a_tcp_direction_holds_a_bounded_amount_and_loses_no_byte() {
        use std::io::{Read, Write};
        let server = TcpListener::bind("127.0.0.1:0").unwrap();
        let listen = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let mut link = LinkConfig::default();
        link.delay.mean_ms = 20.0;
        let tcp = vec![(listen, server.local_addr().unwrap())];
        let relay = plain_relay(vec![], tcp, link, RelayConfig::DEFAULT_UDP_IDLE_S);
        let mut c = TcpStream::connect(listen).unwrap();
        let (mut srv, _) = server.accept().unwrap();
        // Small buffers at both ends, so what is held is mostly the relay's.
        for (s, opt) in [(&c, libc::SO_SNDBUF), (&srv, libc::SO_RCVBUF)] {
            use std::os::fd::AsRawFd;
            let v: libc::c_int = 64 << 10;
            // SAFETY: setsockopt on an open socket with a pointer to a c_int.
            unsafe {
                libc::setsockopt(
                    s.as_raw_fd(),
                    libc::SOL_SOCKET,
                    opt,
                    &v as *const libc::c_int as *const libc::c_void,
                    std::mem::size_of::<libc::c_int>() as libc::socklen_t,
                );
            }
        }
        const TOTAL: usize = 256 << 20;
        let sent = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let writer = {
            let sent = sent.clone();
            std::thread::spawn(move || {
                let chunk: Vec<u8> = (0..65_536).map(|i| (i * 7 % 251) as u8).collect();
                for _ in 0..TOTAL / chunk.len() {
                    c.write_all(&chunk).unwrap();
                    sent.fetch_add(chunk.len(), Ordering::Relaxed);
                }
            })
        };
        std::thread::sleep(Duration::from_millis(1500));
        let held = sent.load(Ordering::Relaxed);
        // The relay's 16 MiB, its socket buffers (autotuned, up to 32 MiB in),
        // and the ends' 64 KiB: well under the 256 MiB an unbounded one takes.
        assert!(
            held > TCP_QUEUE_BYTES && held < 96 << 20,
            "{} MiB accepted while nothing was read",
            held >> 20
        );
        let mut got = 0usize;
        let mut buf = vec![0u8; 1 << 20];
        while got < TOTAL {
            let n = srv.read(&mut buf).unwrap();
            assert!(n > 0, "closed after {got} bytes");
            for (i, &b) in buf[..n].iter().enumerate() {
                let at = (got + i) % 65_536;
                assert_eq!(b, (at * 7 % 251) as u8, "byte {}", got + i);
            }
            got += n;
        }
        writer.join().unwrap();
        relay.stop();
    }

    #[test]
    fn tcp_connections_beyond_the_limit_are_closed_not_given_threads() {
        use std::io::Read;
        let server = TcpListener::bind("127.0.0.1:0").unwrap();
        let listen = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let tcp = vec![(listen, server.local_addr().unwrap())];
        let relay = plain_relay(
            vec![],
            tcp,
            LinkConfig::default(),
            RelayConfig::DEFAULT_UDP_IDLE_S,
        );
        // The server side stays in the listener's backlog: enough for the relay.
        let mut open = Vec::new();
        let mut closed = Vec::new();
        for i in 0..MAX_TCP_CONNECTIONS + 2 {
            let mut c = TcpStream::connect(listen).unwrap();
            // Long enough for the relay to close one beyond the limit; a
            // relayed one only times out (short, or the test takes 20 s).
            let wait = if i < MAX_TCP_CONNECTIONS { 20 } else { 2000 };
            c.set_read_timeout(Some(Duration::from_millis(wait)))
                .unwrap();
            let mut b = [0u8; 1];
            // Closed by the relay: end of stream; relayed: nothing to read yet.
            closed.push(matches!(c.read(&mut b), Ok(0)));
            open.push(c);
        }
        assert!(
            closed[..MAX_TCP_CONNECTIONS].iter().all(|&c| !c),
            "{closed:?}"
        );
        assert!(
            closed[MAX_TCP_CONNECTIONS..].iter().all(|&c| c),
            "{closed:?}"
        );
        assert_eq!(
            relay
                .metrics
                .refused
                .with_label_values(&[&listen.to_string(), "tcp_connections_full"])
                .get(),
            2
        );
        drop(open);
        relay.stop();
    }

    /// A relay that cannot bind one of its addresses starts nothing: the
    /// addresses it bound before are free again at once.
    #[test]
    fn a_relay_that_cannot_bind_leaves_nothing_bound_or_running() {
        let taken = TcpListener::bind("127.0.0.1:0").unwrap();
        let listen = free_udp_addr();
        let e = Relay::start(plain_config(
            vec![(listen, echo_server())],
            vec![(taken.local_addr().unwrap(), taken.local_addr().unwrap())],
            LinkConfig::default(),
            RelayConfig::DEFAULT_UDP_IDLE_S,
        ))
        .err()
        .expect("a port in use");
        assert!(e.to_string().contains("cannot bind TCP"), "{e}");
        UdpSocket::bind(listen).expect("the UDP address is still held");
    }

    /// A trace file is read once, at start: a client that comes after the file
    /// changed or went gets the trace the relay started with (here: every
    /// datagram lost), and no thread panics.
    #[test]
    fn a_link_trace_is_read_once_and_a_later_client_does_not_read_it_again() {
        let dir = std::env::temp_dir().join(format!("teleop-relay-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("all-lost.csv");
        std::fs::write(&path, "delay_ms,lost\n1,1\n").unwrap();
        let link = LinkConfig {
            trace: Some(teleop_net::emulator::TraceConfig {
                path: Some(path.clone()),
                csv: None,
                end: teleop_net::emulator::TraceEnd::Loop,
            }),
            ..LinkConfig::default()
        };
        let listen = free_udp_addr();
        let relay = plain_relay(
            vec![(listen, echo_server())],
            vec![],
            link,
            RelayConfig::DEFAULT_UDP_IDLE_S,
        );
        std::fs::remove_dir_all(&dir).unwrap();
        // Two clients after the file went: both lost, by the trace.
        for b in [1u8, 2] {
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            assert!(!echoes(&s, listen, b, 200), "datagram {b} came back");
        }
        let (reports, _) = relay.stop();
        let lost: u64 = reports
            .iter()
            .filter(|r| r.name.ends_with("->"))
            .map(|r| r.stats.lost.trace)
            .sum();
        assert_eq!(
            lost,
            2,
            "{:?}",
            reports.iter().map(|r| &r.name).collect::<Vec<_>>()
        );
    }

    /// A receiver that stops reading (a stopped process: its window shuts)
    /// does not hold its connection for good: after the stall time the relay
    /// closes it both ways and counts it.
    #[test]
    fn a_tcp_receiver_that_takes_nothing_is_closed_after_the_stall_time() {
        use std::io::{Read, Write};
        let server = TcpListener::bind("127.0.0.1:0").unwrap();
        let listen = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let tcp = vec![(listen, server.local_addr().unwrap())];
        let relay = Relay::start(RelayConfig {
            tcp_stall_s: 1.0,
            ..plain_config(
                vec![],
                tcp,
                LinkConfig::default(),
                RelayConfig::DEFAULT_UDP_IDLE_S,
            )
        })
        .unwrap();
        let mut c = TcpStream::connect(listen).unwrap();
        // The server accepts and never reads.
        let (_stuck, _) = server.accept().unwrap();
        c.set_write_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let chunk = vec![7u8; 1 << 20];
        let mut sent = 0usize;
        // Until the path's buffers and the relay's queue are full.
        while sent < 256 << 20 {
            match c.write(&chunk) {
                Ok(n) if n > 0 => sent += n,
                _ => break,
            }
        }
        assert!(
            sent < 256 << 20,
            "{sent} bytes went into a receiver that reads nothing"
        );
        let t0 = Instant::now();
        c.set_read_timeout(Some(Duration::from_secs(8))).unwrap();
        let mut b = [0u8; 16];
        let closed = match c.read(&mut b) {
            Ok(0) => true,
            Ok(_) => false,
            Err(e) => !matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ),
        };
        assert!(closed, "still open after {:?}", t0.elapsed());
        assert_eq!(relay.metrics.tcp_stalled.get(), 1);
        relay.stop();
    }

    /// A datagram the link corrupts is dropped by default, as the receiving
    /// host's UDP checksum would drop it, and counted; with `deliver_corrupt`
    /// it arrives with one bit flipped.
    #[test]
    fn corrupted_datagrams_are_dropped_as_a_checksum_would_unless_asked_for() {
        for deliver_corrupt in [false, true] {
            let mut link = LinkConfig::default();
            link.corrupt.probability = 1.0;
            let listen = free_udp_addr();
            let udp = vec![(listen, echo_server())];
            let relay = Relay::start(RelayConfig {
                deliver_corrupt,
                ..plain_config(udp, vec![], link, RelayConfig::DEFAULT_UDP_IDLE_S)
            })
            .unwrap();
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            s.set_read_timeout(Some(Duration::from_millis(300)))
                .unwrap();
            let sent = [0u8; 16];
            let mut got = Vec::new();
            for _ in 0..5 {
                s.send_to(&sent, listen).unwrap();
                let mut b = [0u8; 64];
                if let Ok((n, _)) = s.recv_from(&mut b) {
                    got.push(b[..n].to_vec());
                }
            }
            let (reports, _) = relay.stop();
            let out = reports.iter().find(|r| r.name.ends_with("->")).unwrap();
            assert_eq!(out.stats.sent, 5);
            if deliver_corrupt {
                // Corrupted on the way out and again on the way back: two bits
                // (none when the same bit flipped twice, one time in 128).
                assert_eq!(got.len(), 5, "{got:?}");
                for g in &got {
                    let flipped: u32 = g.iter().zip(&sent).map(|(a, b)| (a ^ b).count_ones()).sum();
                    assert!(flipped == 2 || flipped == 0, "{g:?}");
                }
                assert!(got.iter().any(|g| g[..] != sent[..]), "{got:?}");
                assert_eq!(out.undelivered.checksum_dropped, 0);
            } else {
                assert!(got.is_empty(), "{got:?}");
                assert_eq!(out.undelivered.checksum_dropped, 5, "{:?}", out.undelivered);
                assert_eq!(out.stats.corrupted, 5);
            }
        }
    }

    /// Every named profile makes a relay that carries datagrams both ways; on
    /// those with a bottleneck, a datagram larger than its whole queue is lost
    /// as oversize (`wifi` and `mobile-bad` refused to start: their queues are
    /// smaller than the 65 507 bytes the relay otherwise carries).
    #[test]
    fn every_profile_makes_a_relay_that_carries_datagrams() {
        use teleop_net::emulator::profile::PROFILE_NAMES;
        for name in PROFILE_NAMES {
            let link = LinkConfig::profile(name).unwrap();
            let listen = free_udp_addr();
            let udp = vec![(listen, echo_server())];
            let cfg = plain_config(udp, vec![], link.clone(), RelayConfig::DEFAULT_UDP_IDLE_S);
            let relay = Relay::start(cfg).unwrap_or_else(|e| panic!("profile {name}: {e}"));
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            // Lossy profiles may lose a few: ten tries.
            assert!(
                (0..10).any(|i| echoes(&s, listen, i, 1500)),
                "profile {name}: nothing came back"
            );
            // A queue smaller than the largest UDP datagram: one byte more.
            let oversize = link
                .rate
                .as_ref()
                .map(|r| r.queue_bytes as usize + 1)
                .filter(|&n| n <= MAX_DATAGRAM_LIMIT);
            if let Some(n) = oversize {
                s.send_to(&vec![7u8; n], listen).unwrap();
                std::thread::sleep(Duration::from_millis(50));
            }
            let (reports, _) = relay.stop();
            let out = reports
                .iter()
                .find(|r| r.name.ends_with("->"))
                .unwrap_or_else(|| panic!("profile {name}: no -> report"));
            assert!(out.stats.delivered >= 1, "profile {name}: {:?}", out.stats);
            assert_eq!(
                out.stats.lost.oversize,
                u64::from(oversize.is_some()),
                "profile {name}: {:?}",
                out.stats
            );
        }
    }

    /// A listening socket on loopback that never accepts, its accept queue full:
    /// the kernel drops further SYNs, so a connection to it hangs until the
    /// connecting side's timeout. Returns the socket and what fills its queue.
    fn stalled_upstream() -> (std::os::fd::OwnedFd, SocketAddr, Vec<TcpStream>) {
        use std::os::fd::{AsRawFd, FromRawFd};
        // SAFETY: plain socket calls on a descriptor this function owns; the
        // address is a valid sockaddr_in for the calls' length.
        let (fd, addr) = unsafe {
            let fd = libc::socket(libc::AF_INET, libc::SOCK_STREAM, 0);
            assert!(fd >= 0);
            let fd = std::os::fd::OwnedFd::from_raw_fd(fd);
            let mut sa: libc::sockaddr_in = std::mem::zeroed();
            sa.sin_family = libc::AF_INET as libc::sa_family_t;
            sa.sin_addr.s_addr = u32::from_ne_bytes([127, 0, 0, 1]);
            let len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
            assert_eq!(
                libc::bind(
                    fd.as_raw_fd(),
                    &sa as *const _ as *const libc::sockaddr,
                    len
                ),
                0
            );
            assert_eq!(libc::listen(fd.as_raw_fd(), 0), 0);
            let mut got: libc::sockaddr_in = std::mem::zeroed();
            let mut l = len;
            libc::getsockname(
                fd.as_raw_fd(),
                &mut got as *mut _ as *mut libc::sockaddr,
                &mut l,
            );
            let port = u16::from_be(got.sin_port);
            (fd, SocketAddr::from(([127, 0, 0, 1], port)))
        };
        // A backlog of 0 holds one connection; the ones after it hang.
        let mut fill = Vec::new();
        while let Ok(c) = TcpStream::connect_timeout(&addr, Duration::from_millis(300)) {
            fill.push(c);
            assert!(fill.len() < 16, "the upstream's queue does not fill");
        }
        (fd, addr, fill)
    }

    /// A connection whose upstream takes the whole connect timeout holds up
    /// only itself: the ones accepted after it are connected (here: given up)
    /// at the same time, not one timeout after another.
    #[test]
    fn a_slow_upstream_connection_does_not_hold_up_the_next() {
        use std::io::Read;
        let (_up, upstream, _fill) = stalled_upstream();
        let listen = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let relay = plain_relay(
            vec![],
            vec![(listen, upstream)],
            LinkConfig::default(),
            RelayConfig::DEFAULT_UDP_IDLE_S,
        );
        const N: usize = 6;
        let t0 = Instant::now();
        let clients: Vec<TcpStream> = (0..N)
            .map(|_| TcpStream::connect(listen).unwrap())
            .collect();
        // One after another, the last would be closed N timeouts (12 s) in.
        let bound = TCP_CONNECT_TIMEOUT * 3;
        for (i, mut c) in clients.into_iter().enumerate() {
            let left = bound
                .saturating_sub(t0.elapsed())
                .max(Duration::from_millis(1));
            c.set_read_timeout(Some(left)).unwrap();
            let mut b = [0u8; 1];
            let r = c.read(&mut b);
            assert!(
                matches!(r, Ok(0))
                    || matches!(&r, Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset),
                "connection {i} not closed {:?} after its upstream timed out: {r:?}",
                t0.elapsed()
            );
        }
        relay.stop();
    }

    #[test]
    fn bad_priorities_spins_and_idle_times_are_refused_by_name() {
        let cfg = |fifo_priority, spin_us| RelayConfig {
            udp: vec![],
            tcp: vec![],
            link: LinkConfig::default(),
            seed: 1,
            fifo_priority,
            spin_us,
            cpu_latency_us: -1,
            udp_idle_s: RelayConfig::DEFAULT_UDP_IDLE_S,
            tcp_stall_s: RelayConfig::DEFAULT_TCP_STALL_S,
            deliver_corrupt: false,
        };
        let e = Relay::start(cfg(100, 0))
            .err()
            .expect("priority 100 refused");
        assert!(e.to_string().contains("SCHED_FIFO priority"), "{e}");
        let e = Relay::start(cfg(0, 501)).err().expect("spin 501 refused");
        assert!(e.to_string().contains("spin"), "{e}");
        assert!(Relay::start(cfg(0, 500)).is_ok());
        for idle in [0.5, f64::NAN, 1e8] {
            let e = Relay::start(RelayConfig {
                udp_idle_s: idle,
                ..cfg(0, 0)
            })
            .err()
            .expect("idle time refused");
            assert!(
                e.to_string()
                    .contains("UDP client idle time must be in [1, 1e7] s"),
                "{e}"
            );
        }
    }

    #[test]
    fn one_batched_receive_takes_every_waiting_datagram_with_its_sender() {
        let sink = UdpSocket::bind("127.0.0.1:0").unwrap();
        sink.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        let to = sink.local_addr().unwrap();
        // 40 datagrams waiting: one call takes a full batch, the next the rest.
        for i in 0..40u8 {
            let from = if i % 2 == 0 { &a } else { &b };
            from.send_to(&vec![i; 1 + i as usize], to).unwrap();
        }
        let mut big = vec![9u8; 60_000];
        big[0] = 200;
        a.send_to(&big, to).unwrap();
        let mut rx = MultiRecv::new();
        let mut got = Vec::new();
        while got.len() < 41 {
            let n = rx.recv(&sink);
            assert!(n > 0 && n <= RECV_BATCH, "batch of {n}");
            for i in 0..n {
                got.push((rx.bytes(i).to_vec(), rx.from(i).unwrap()));
            }
        }
        for (i, (bytes, from)) in got.iter().take(40).enumerate() {
            let want = if i % 2 == 0 { &a } else { &b };
            assert_eq!(bytes, &vec![i as u8; 1 + i], "datagram {i}");
            assert_eq!(*from, want.local_addr().unwrap(), "sender of {i}");
        }
        assert_eq!(got[40].0, big, "a 60 kB datagram whole");
        assert!(rx.from(RECV_BATCH).is_none());
        assert!(
            rx.bytes(RECV_BATCH).is_empty(),
            "past the batch: empty, no panic"
        );
        // Nothing waiting: the socket's timeout, and 0.
        assert_eq!(rx.recv(&sink), 0);
        assert!(rx.bytes(0).is_empty(), "an empty batch holds no datagram");
        // A batch sent back the same way arrives whole and in order.
        let mut tx = MultiSend::default();
        let batch: Vec<u8> = (0..30u8).collect();
        let parts = [(0, 10), (10, 10), (20, 10)];
        assert_eq!(tx.send(&a, Some(&to), &batch, &parts), 3);
        let n = rx.recv(&sink);
        assert_eq!(n, 3);
        for (i, &(o, l)) in parts.iter().enumerate() {
            assert_eq!(rx.bytes(i), &batch[o..o + l]);
        }
    }
}
