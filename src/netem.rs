//! `teleop netem`: the lab's link emulator on real time, as a UDP (and TCP) relay
//! between two sites' Zenoh endpoints.

use anyhow::{Context, bail};
use std::net::SocketAddr;
use std::time::Duration;
use teleop_net::emulator::LinkConfig;
use teleop_shell::relay::{Relay, RelayConfig};

/// Flags of `teleop netem`.
#[derive(clap::Args, Debug, Clone)]
pub struct NetemFlags {
    /// Address to listen on, `udp/HOST:PORT` or `tcp/HOST:PORT` (repeatable; the
    /// n-th `--listen` pairs with the n-th `--forward`).
    #[arg(long, required_unless_present = "list_profiles")]
    pub listen: Vec<String>,
    /// Where to forward what arrives on the matching `--listen`.
    #[arg(long, required_unless_present = "list_profiles")]
    pub forward: Vec<String>,
    /// Print every named profile as the `[link.emulator]` keys it sets (a file
    /// for `--link` to start from) and exit.
    #[arg(long, exclusive = true)]
    pub list_profiles: bool,
    /// A named link profile (`teleop netem --list-profiles`); default `internet`.
    #[arg(long, conflicts_with = "link")]
    pub profile: Option<String>,
    /// A TOML file holding the lab's `[link.emulator]` keys (the table itself).
    #[arg(long)]
    pub link: Option<std::path::PathBuf>,
    /// One `[link.emulator]` key, as TOML: `--set delay.mean_ms=100 --set
    /// 'loss={model="bernoulli",p=0.2}'` (on top of an ideal link; not with a profile).
    #[arg(long = "set", conflicts_with_all = ["profile", "link"])]
    pub set: Vec<String>,
    /// Seed of the emulator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Prometheus endpoint address.
    #[arg(long)]
    pub metrics: Option<SocketAddr>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// SCHED_FIFO priority of the UDP receive and delivery threads (0: the
    /// normal scheduler). Below the sites' loops (10), so a relay on their host
    /// never delays a tick; without the privilege it warns once and runs on the
    /// normal scheduler.
    #[arg(long, default_value_t = RelayConfig::DEFAULT_FIFO_PRIORITY)]
    pub fifo_priority: i32,
    /// How long (µs) a delivery thread spins before a due time instead of
    /// sleeping through it, at most a tenth of the time (0: never). A wake-up of
    /// an idle virtual CPU is tens of µs late.
    #[arg(long, default_value_t = RelayConfig::DEFAULT_SPIN_US)]
    pub spin_us: u32,
    /// CPU latency request held while the relay runs (µs; -1: none), as the
    /// sites' `[loop] cpu_latency_us`: idle CPUs poll instead of halting, so
    /// the delivery threads wake on time. Needs root; without, one warning.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub cpu_latency_us: i32,
    /// A UDP client from which nothing came and to which nothing went for this
    /// long (s), with nothing in flight, is forgotten (its counters join the
    /// listener's `expired` totals); in [1, 1e7].
    #[arg(long, default_value_t = RelayConfig::DEFAULT_UDP_IDLE_S)]
    pub udp_idle_s: f64,
    /// A TCP connection whose receiver takes nothing for this long (s) while
    /// data wait for it (a stopped or hung process) is closed both ways; in
    /// [1, 1e7].
    #[arg(long, default_value_t = RelayConfig::DEFAULT_TCP_STALL_S)]
    pub tcp_stall_s: f64,
    /// Deliver the datagrams the corruption impairment flipped a bit of. By
    /// default they are dropped (and counted as `checksum_dropped`), as the
    /// receiving host's kernel drops a UDP datagram whose checksum fails, and
    /// as Linux netem's corrupted packets never reach the receiver either;
    /// delivered, they test a stack's own integrity checks (one makes Zenoh
    /// close its UDP link).
    #[arg(long)]
    pub deliver_corrupt: bool,
    /// Logs as JSON lines.
    #[arg(long)]
    pub log_json: bool,
}

fn parse_locator(s: &str) -> anyhow::Result<(bool, SocketAddr)> {
    let (proto, addr) = s
        .split_once('/')
        .with_context(|| format!("{s:?}: expected udp/HOST:PORT or tcp/HOST:PORT"))?;
    let udp = match proto {
        "udp" => true,
        "tcp" => false,
        _ => bail!("{s:?}: protocol must be udp or tcp, got {proto:?}"),
    };
    let a = addr
        .parse::<SocketAddr>()
        .with_context(|| format!("{s:?}: {addr:?} is not an IP:port address"))?;
    Ok((udp, a))
}

/// Every named profile as TOML `[link.emulator]` keys, each under a comment
/// naming it.
pub fn profile_list() -> anyhow::Result<String> {
    let mut out = String::new();
    for name in teleop_net::emulator::PROFILE_NAMES {
        let cfg = LinkConfig::profile(name)?;
        let text = toml::to_string(&cfg).with_context(|| format!("writing profile {name}"))?;
        out.push_str(&format!(
            "# --profile {name} (as a file for --link: the lines up to the next profile)\n{text}\n"
        ));
    }
    Ok(out)
}

/// The link the flags describe.
pub fn link_from_flags(f: &NetemFlags) -> anyhow::Result<LinkConfig> {
    let cfg = if let Some(path) = &f.link {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read link file {}", path.display()))?;
        toml::from_str::<LinkConfig>(&text)
            .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))?
    } else if !f.set.is_empty() {
        let doc = f.set.join("\n");
        toml::from_str::<LinkConfig>(&doc).map_err(|e| anyhow::anyhow!("--set: {}", e.message()))?
    } else {
        let name = f.profile.as_deref().unwrap_or("internet");
        LinkConfig::profile(name)?
    };
    cfg.validate()?;
    Ok(cfg)
}

/// `teleop netem`.
pub fn run(f: NetemFlags) -> anyhow::Result<()> {
    if f.list_profiles {
        out!("{}", profile_list()?);
        return Ok(());
    }
    teleop_shell::logging::init(f.log_json);
    if f.listen.len() != f.forward.len() {
        bail!(
            "{} --listen but {} --forward: each --listen needs its --forward",
            f.listen.len(),
            f.forward.len()
        );
    }
    if let Some(d) = f.duration {
        teleop_shell::config::check_duration("--duration", d).map_err(anyhow::Error::msg)?;
    }
    if !(f.udp_idle_s >= 1.0 && f.udp_idle_s <= 1e7) {
        bail!("--udp-idle-s must be in [1, 1e7] s, got {}", f.udp_idle_s);
    }
    if !(f.tcp_stall_s >= 1.0 && f.tcp_stall_s <= 1e7) {
        bail!("--tcp-stall-s must be in [1, 1e7] s, got {}", f.tcp_stall_s);
    }
    let mut udp = Vec::new();
    let mut tcp = Vec::new();
    for (l, w) in f.listen.iter().zip(&f.forward) {
        let (lu, la) = parse_locator(l)?;
        let (wu, wa) = parse_locator(w)?;
        if lu != wu {
            bail!("--listen {l} and --forward {w} use different protocols");
        }
        if lu {
            udp.push((la, wa))
        } else {
            tcp.push((la, wa))
        }
    }
    let link = link_from_flags(&f)?;
    let relay = Relay::start(RelayConfig {
        udp,
        tcp,
        link: link.clone(),
        seed: f.seed,
        fifo_priority: f.fifo_priority,
        spin_us: f.spin_us,
        cpu_latency_us: f.cpu_latency_us,
        udp_idle_s: f.udp_idle_s,
        tcp_stall_s: f.tcp_stall_s,
        deliver_corrupt: f.deliver_corrupt,
    })
    .context("cannot start the relay")?;
    tracing::info!(
        delay_ms = link.delay.mean_ms,
        jitter_ms = link.delay.jitter_ms,
        "netem relay running"
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    rt.block_on(async {
        let registry = std::sync::Arc::new(relay.metrics.registry.clone());
        if let Some(a) = f.metrics {
            let l = teleop_shell::metrics::bind(a).await?;
            tokio::spawn(teleop_shell::metrics::serve(l, registry));
        }
        use tokio::signal::unix::{SignalKind, signal};
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        let end = async {
            match f.duration {
                Some(d) => tokio::time::sleep(Duration::from_secs_f64(d)).await,
                None => std::future::pending().await,
            }
        };
        tokio::pin!(end);
        let mut tick = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                _ = &mut end => break,
                _ = int.recv() => break,
                _ = term.recv() => break,
                _ = tick.tick() => relay.refresh_metrics(),
            }
        }
        anyhow::Ok(())
    })?;
    let (reports, err) = relay.stop();
    let q = err.quantiles_us;
    for r in &reports {
        let s = &r.stats;
        outln!(
            "{}",
            serde_json::json!({
                "direction": r.name,
                "sent": s.sent,
                "delivered": s.delivered,
                "lost": s.lost.total(),
                "duplicated": s.duplicated,
                "reordered": s.reordered,
                "corrupted": s.corrupted,
                "send_failed": r.undelivered.send_failed,
                "checksum_dropped": r.undelivered.checksum_dropped,
                "after_expiry": r.after_expiry,
                "loss_rate": s.loss_rate(),
                // What the receiver missed: the link's losses and the
                // datagrams the relay dropped or could not send on.
                "missed_rate": if s.sent > 0 {
                    (s.lost.total() + r.undelivered.checksum_dropped + r.undelivered.send_failed) as f64
                        / s.sent as f64
                } else {
                    0.0
                },
            })
        );
    }
    outln!(
        "{}",
        serde_json::json!({
            "delivery_error_us": { "p50": q[0], "p99": q[1], "p999": q[2], "max": q[3] },
            "worst_due_s": err.worst_due_s,
        })
    );
    Ok(())
}
