//! Prometheus metrics of a site (and of the relay), and their HTTP endpoint.
//!
//! Names follow Prometheus conventions (`_total` counters, base units in the name,
//! `_seconds`, `_joules`, `_newtons`), every series carries `cell` and `site`
//! labels. The loop thread never touches these: the async side updates them from
//! the per-tick snapshots. The README lists every metric with its meaning.

use crate::snapshot::{Role, Snapshot};
use prometheus::{
    Encoder, Gauge, GaugeVec, Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge,
    IntGaugeVec, Opts, Registry, TextEncoder,
};
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// The metrics of one site.
pub struct SiteMetrics {
    /// The registry they live in.
    pub registry: Registry,
    loop_period: Histogram,
    loop_compute: Histogram,
    device_time: Histogram,
    deadline_misses: IntGauge,
    overruns: IntGauge,
    sent: IntGauge,
    send_queue_drops: IntGauge,
    received: IntGauge,
    accepted: IntGauge,
    refused: GaugeVec,
    lost: IntGauge,
    rtt: Gauge,
    rtt_hist: Histogram,
    buffer_fill: Gauge,
    compressions: IntGauge,
    expansions: IntGauge,
    port_energy: Gauge,
    margin: Gauge,
    tracking_error: Gauge,
    contact_force: Gauge,
    safety: GaugeVec,
    link_state: IntGauge,
    link_losses: IntGauge,
    estop: IntGauge,
    mode: IntGauge,
    since_packet: Gauge,
    /// Hellos refused (mismatch or unknown session), by reason.
    pub hello_refused: IntCounterVec,
    /// Control packets that did not decode or were not for us.
    pub ctrl_refused: IntCounter,
    /// Links of this session, by the identity their certificate names.
    pub peer_links: IntGaugeVec,
    /// Sessions opened to this site by a certificate the cell does not know.
    pub unknown_identity: IntCounter,
    /// The paired peer connected but did not engage within 10 s (times).
    pub never_engaged: IntCounter,
    /// Transports to a peer that opened on a best-effort link (a reliable one
    /// joined later).
    pub opened_best_effort: IntCounter,
    /// Times this site closed and reopened its Zenoh session because its last
    /// reliable link went.
    pub reopened: IntCounter,
    /// When this site's certificate expires (Unix seconds; 0 without TLS).
    pub cert_expiry: Gauge,
    /// TLS handshakes that failed on this site's links, by reason.
    pub failed_handshakes: IntGaugeVec,
    /// Datagrams dropped because the receive queue was full.
    pub rx_queue_drops: IntGauge,
    /// Snapshots dropped because the snapshot queue was full.
    pub snapshot_drops: IntGauge,
    /// 1 while the data may be sent (a best-effort data link exists, or none is required).
    pub data_link_up: IntGauge,
    /// Datagrams held back (not sent) while no best-effort data link existed.
    pub held_back: IntGauge,
    record_messages: GaugeVec,
    record_dropped: GaugeVec,
    record_bytes: IntGauge,
    record_files: IntGauge,
    record_errors: IntGauge,
    last_rtt: u64,
}

fn labels(cell: &str, role: Role) -> std::collections::HashMap<String, String> {
    [
        ("cell".to_string(), cell.to_string()),
        ("site".to_string(), role.as_str().to_string()),
    ]
    .into_iter()
    .collect()
}

impl SiteMetrics {
    /// Registers every metric for `cell` and `role`.
    pub fn new(cell: &str, role: Role) -> Self {
        let registry = Registry::new_custom(None, Some(labels(cell, role))).expect("labels");
        let r = &registry;
        fn reg<T: prometheus::core::Collector + Clone + 'static>(r: &Registry, m: T) -> T {
            r.register(Box::new(m.clone())).expect("unique metric");
            m
        }
        let hist = |name: &str, help: &str, buckets: Vec<f64>| {
            reg(
                r,
                Histogram::with_opts(HistogramOpts::new(name, help).buckets(buckets)).unwrap(),
            )
        };
        let ig = |name: &str, help: &str| reg(r, IntGauge::new(name, help).unwrap());
        let g = |name: &str, help: &str| reg(r, Gauge::new(name, help).unwrap());
        let period_buckets = vec![
            0.0009, 0.00095, 0.00099, 0.000995, 0.001, 0.001005, 0.00101, 0.00105, 0.0011, 0.0015,
            0.002, 0.005, 0.01,
        ];
        let compute_buckets = vec![
            1e-6, 2e-6, 3e-6, 5e-6, 1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3,
        ];
        SiteMetrics {
            loop_period: hist(
                "teleop_loop_period_seconds",
                "Time between consecutive tick starts of the real-time loop",
                period_buckets,
            ),
            loop_compute: hist(
                "teleop_loop_compute_seconds",
                "Controller compute time per tick (receive, scheme, send), device excluded",
                compute_buckets.clone(),
            ),
            device_time: hist(
                "teleop_device_seconds",
                "Device read and write time per tick (the simulation step for simulated devices)",
                compute_buckets,
            ),
            deadline_misses: ig(
                "teleop_loop_deadline_misses_total",
                "Ticks whose work ended after the next release",
            ),
            overruns: ig(
                "teleop_loop_overruns_total",
                "Releases more than one period late (schedule re-anchored)",
            ),
            sent: ig("teleop_packets_sent_total", "Data packets sent to the peer"),
            send_queue_drops: ig(
                "teleop_send_queue_drops_total",
                "Outgoing datagrams dropped because the send queue was full",
            ),
            received: ig(
                "teleop_packets_received_total",
                "Datagrams received on the peer's data key",
            ),
            accepted: ig(
                "teleop_packets_accepted_total",
                "Datagrams accepted by the receive endpoint",
            ),
            refused: reg(
                r,
                GaugeVec::new(
                    Opts::new(
                        "teleop_packets_refused_total",
                        "Datagrams refused by the receive endpoint, by cause",
                    ),
                    &["cause"],
                )
                .unwrap(),
            ),
            lost: ig(
                "teleop_packets_lost_total",
                "Peer packets that never arrived (index gaps)",
            ),
            rtt: g("teleop_rtt_seconds", "Latest site-to-site round-trip time"),
            rtt_hist: hist(
                "teleop_rtt_histogram_seconds",
                "Site-to-site round-trip times",
                vec![
                    0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.08, 0.1, 0.15, 0.2,
                    0.3, 0.5, 1.0,
                ],
            ),
            buffer_fill: g(
                "teleop_jitter_buffer_fill_ratio",
                "CSM jitter-buffer fill fraction (0..1)",
            ),
            compressions: ig(
                "teleop_csm_compressions_total",
                "CSM compressor events (1.15)",
            ),
            expansions: ig("teleop_csm_expansions_total", "CSM expander events (1.16)"),
            port_energy: g(
                "teleop_port_energy_joules",
                "Cumulative energy through this site's channel port (master: in, slave: out)",
            ),
            margin: g(
                "teleop_passivity_margin_joules",
                "Energy received minus energy released by the receiving block (wave integral); NaN where none is kept",
            ),
            tracking_error: g(
                "teleop_tracking_error_cm",
                "Norm of the scheme's translational tracking error",
            ),
            contact_force: g(
                "teleop_contact_force_newtons",
                "Norm of the force (slave: measured at the tool; master: displayed)",
            ),
            safety: reg(
                r,
                GaugeVec::new(
                    Opts::new(
                        "teleop_safety_events_total",
                        "Ticks with each safety event, by event",
                    ),
                    &["event"],
                )
                .unwrap(),
            ),
            link_state: ig(
                "teleop_link_state",
                "Link state: 0 connecting, 1 engaged, 2 degraded, 3 lost",
            ),
            link_losses: ig(
                "teleop_link_losses_total",
                "Times the link went to lost (watchdog or liveliness)",
            ),
            estop: ig("teleop_estop_latched", "1 while the e-stop is latched"),
            mode: ig(
                "teleop_mode",
                "Side mode: 0 waiting for start, 1 following, 2 clutched, 3 holding, 4 e-stopped, 5 force-limited (the robot's contact-force guard)",
            ),
            since_packet: g(
                "teleop_since_packet_seconds",
                "Age of the newest valid packet from the peer",
            ),
            hello_refused: reg(
                r,
                IntCounterVec::new(
                    Opts::new("teleop_hello_refused_total", "Hellos refused, by reason"),
                    &["reason"],
                )
                .unwrap(),
            ),
            ctrl_refused: reg(
                r,
                IntCounter::new(
                    "teleop_ctrl_refused_total",
                    "Control packets that did not decode or were for another session",
                )
                .unwrap(),
            ),
            peer_links: reg(
                r,
                IntGaugeVec::new(
                    Opts::new(
                        "teleop_peer_links",
                        "Links of this site's Zenoh session, by the identity of the certificate at the other end (master, slave, observer, router, unknown, none)",
                    ),
                    &["identity"],
                )
                .unwrap(),
            ),
            unknown_identity: reg(
                r,
                IntCounter::new(
                    "teleop_unknown_identity_total",
                    "Sessions opened to this site with a certificate the cell's access control does not name (their messages are dropped)",
                )
                .unwrap(),
            ),
            never_engaged: reg(
                r,
                IntCounter::new(
                    "teleop_never_engaged_total",
                    "Times the paired peer was connected for 10 s without engaging (access control or configuration)",
                )
                .unwrap(),
            ),
            opened_best_effort: reg(
                r,
                IntCounter::new(
                    "teleop_transports_opened_best_effort_total",
                    "Transports to a peer that opened on a best-effort (UDP) link before a reliable one joined: what was declared on them before may be lost",
                )
                .unwrap(),
            ),
            reopened: reg(
                r,
                IntCounter::new(
                    "teleop_session_reopened_total",
                    "Times this site closed its Zenoh session and opened it again, the reliable link first, because its last reliable link went (sites that dial a best-effort link beside it)",
                )
                .unwrap(),
            ),
            failed_handshakes: reg(
                r,
                IntGaugeVec::new(
                    Opts::new(
                        "teleop_failed_handshakes_total",
                        "TLS handshakes on this site's QUIC links that failed, by reason (no_certificate, unknown_ca, expired, other), as Zenoh reports them",
                    ),
                    &["reason"],
                )
                .unwrap(),
            ),
            cert_expiry: reg(
                r,
                Gauge::new(
                    "teleop_cert_expiry_timestamp_seconds",
                    "When this site's TLS certificate expires (Unix time; 0 without TLS)",
                )
                .unwrap(),
            ),
            rx_queue_drops: ig(
                "teleop_receive_queue_drops_total",
                "Received datagrams dropped because the receive queue was full",
            ),
            snapshot_drops: ig(
                "teleop_snapshot_queue_drops_total",
                "Tick snapshots dropped because the snapshot queue was full",
            ),
            data_link_up: ig(
                "teleop_data_link_up",
                "1 while a best-effort link to the peer exists for the data (or none is required)",
            ),
            held_back: ig(
                "teleop_data_held_back_total",
                "Datagrams not sent because no best-effort data link existed",
            ),
            record_messages: reg(
                r,
                GaugeVec::new(
                    Opts::new(
                        "teleop_record_messages_total",
                        "Messages written to the session recording, by topic",
                    ),
                    &["topic"],
                )
                .unwrap(),
            ),
            record_dropped: reg(
                r,
                GaugeVec::new(
                    Opts::new(
                        "teleop_record_dropped_total",
                        "Items the recording lost, by cause: snapshot (ticks, loop ring full), datagram (loop ring full), batch, batch_datagram, batch_event (ticks, datagrams, events: recorder thread behind)",
                    ),
                    &["cause"],
                )
                .unwrap(),
            ),
            record_bytes: ig(
                "teleop_record_bytes_total",
                "Message bytes written to the recording (before compression)",
            ),
            record_files: ig(
                "teleop_record_files_total",
                "Recording files started (rotation)",
            ),
            record_errors: ig(
                "teleop_record_errors_total",
                "Write errors of the recording (it stops at the first)",
            ),
            last_rtt: 0,
            registry,
        }
    }

    /// The recorder's counters; `snapshot_drops` and `datagram_drops` are the loop's.
    pub fn observe_recorder(
        &self,
        c: &crate::record::RecorderCounters,
        snapshot_drops: u64,
        datagram_drops: u64,
    ) {
        use std::sync::atomic::Ordering::Relaxed;
        for (i, topic) in crate::record::TOPICS.iter().enumerate() {
            self.record_messages
                .with_label_values(&[topic])
                .set(c.messages[i].load(Relaxed) as f64);
        }
        for (cause, v) in [
            ("snapshot", snapshot_drops),
            ("datagram", datagram_drops),
            ("batch", c.batch_ticks_dropped.load(Relaxed)),
            ("batch_datagram", c.batch_datagrams_dropped.load(Relaxed)),
            ("batch_event", c.batch_events_dropped.load(Relaxed)),
        ] {
            self.record_dropped
                .with_label_values(&[cause])
                .set(v as f64);
        }
        self.record_bytes.set(c.bytes.load(Relaxed) as i64);
        self.record_files.set(c.files.load(Relaxed) as i64);
        self.record_errors.set(c.errors.load(Relaxed) as i64);
    }

    /// Adds one tick's snapshot.
    pub fn observe(&mut self, s: &Snapshot) {
        if s.period_ns > 0 {
            self.loop_period.observe(s.period_ns as f64 * 1e-9);
        }
        self.loop_compute.observe(s.compute_ns as f64 * 1e-9);
        self.device_time.observe(s.device_ns as f64 * 1e-9);
        if s.rtt_us != 0 && s.rtt_us != self.last_rtt {
            self.rtt_hist.observe(s.rtt_us as f64 * 1e-6);
            self.last_rtt = s.rtt_us;
        }
    }

    /// Sets the gauges from the newest snapshot.
    pub fn set_latest(&self, s: &Snapshot) {
        self.deadline_misses.set(s.deadline_misses as i64);
        self.overruns.set(s.overruns as i64);
        self.sent.set(s.sent as i64);
        self.send_queue_drops.set(s.send_queue_drops as i64);
        self.received.set(s.rx.datagrams as i64);
        self.accepted.set(s.rx.accepted as i64);
        for (cause, v) in [
            ("crc", s.rx.crc_rejected),
            ("malformed", s.rx.malformed.total()),
            ("wrong_session", s.rx.wrong_session),
            ("unexpected_kind", s.rx.unexpected_kind),
            ("duplicate", s.rx.duplicates),
            ("stale", s.rx.stale),
            ("block", s.rx.refused_by_block),
        ] {
            self.refused.with_label_values(&[cause]).set(v as f64);
        }
        self.lost.set(s.lost as i64);
        self.rtt.set(s.rtt_us as f64 * 1e-6);
        self.buffer_fill.set(s.buffer_fill);
        self.compressions.set(s.compressions as i64);
        self.expansions.set(s.expansions as i64);
        self.port_energy.set(s.port_energy_j);
        self.margin.set(s.margin_j);
        let n3 = |v: &[f64; 6]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        self.tracking_error.set(n3(&s.tracking_error));
        self.contact_force.set(n3(&s.force));
        for (name, v) in crate::snapshot::safety_counts(&s.events) {
            self.safety.with_label_values(&[name]).set(v as f64);
        }
        self.link_state.set(s.link as i64);
        self.link_losses.set(s.link_losses as i64);
        self.estop.set(s.estop as i64);
        self.mode.set(mode_code(s.mode));
        self.since_packet.set(if s.since_packet_us == u64::MAX {
            f64::NAN
        } else {
            s.since_packet_us as f64 * 1e-6
        });
    }
}

/// The numeric code of a mode in `teleop_mode`.
pub fn mode_code(m: teleop_core::scheme::Mode) -> i64 {
    use teleop_core::scheme::Mode;
    match m {
        Mode::WaitingForStart => 0,
        Mode::Following => 1,
        Mode::Clutched => 2,
        Mode::Holding => 3,
        Mode::EStopped => 4,
        Mode::ForceLimited => 5,
    }
}

/// The registry in Prometheus text exposition format.
pub fn render(registry: &Registry) -> String {
    let mut buf = Vec::new();
    let _ = TextEncoder::new().encode(&registry.gather(), &mut buf);
    String::from_utf8(buf).unwrap_or_default()
}

/// Binds `addr` for the metrics endpoint (so a port in use fails at start-up,
/// with its address in the error).
pub async fn bind(addr: SocketAddr) -> Result<tokio::net::TcpListener, crate::ShellError> {
    tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| crate::ShellError::io(format!("cannot listen for metrics on {addr}"), e))
}

/// Serves `GET /metrics` (Prometheus text format) on `listener` until the task is
/// dropped. Anything else gets 404.
pub async fn serve(listener: tokio::net::TcpListener, registry: Arc<Registry>) {
    loop {
        let Ok((mut sock, _)) = listener.accept().await else {
            continue;
        };
        let registry = registry.clone();
        tokio::spawn(async move {
            let mut buf = [0u8; 2048];
            let mut n = 0;
            // Read until the end of the request head (or the buffer is full).
            while n < buf.len() {
                match sock.read(&mut buf[n..]).await {
                    Ok(0) | Err(_) => break,
                    Ok(k) => {
                        n += k;
                        if buf[..n].windows(4).any(|w| w == b"\r\n\r\n") {
                            break;
                        }
                    }
                }
            }
            let head = String::from_utf8_lossy(&buf[..n]);
            let line = head.lines().next().unwrap_or("");
            let (status, body, ctype) = if line.starts_with("GET /metrics") {
                (
                    "200 OK",
                    render(&registry),
                    "text/plain; version=0.0.4; charset=utf-8",
                )
            } else {
                ("404 Not Found", "only GET /metrics\n".into(), "text/plain")
            };
            let resp = format!(
                "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = sock.write_all(resp.as_bytes()).await;
            let _ = sock.shutdown().await;
        });
    }
}

/// GET /metrics from `addr`: the Prometheus text as (series with labels, value)
/// pairs, or `None` if nothing answers within a fraction of a second. For the
/// demo's live progress and the end-to-end tests; not a full exposition parser
/// (comments skipped, one sample per line).
pub fn scrape(addr: std::net::SocketAddr) -> Option<Vec<(String, f64)>> {
    use std::io::{Read, Write};
    let mut s =
        std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_millis(300)).ok()?;
    s.set_read_timeout(Some(std::time::Duration::from_secs(1)))
        .ok()?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: localhost\r\n\r\n")
        .ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let body = text.split_once("\r\n\r\n")?.1;
    Some(
        body.lines()
            .filter(|l| !l.starts_with('#') && !l.is_empty())
            .filter_map(|l| {
                let (k, v) = l.rsplit_once(' ')?;
                Some((k.to_string(), v.parse().ok()?))
            })
            .collect(),
    )
}
