//! `teleop router --config FILE`: a Zenoh router, embedded (no separate build),
//! for sites that cannot reach each other: both dial out to it, so NAT on either
//! side is fine. Routers given as `connect` endpoints form a mesh with Zenoh's own
//! routing. Metrics: the transports by kind of peer and the links by reliability.

use anyhow::Context;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use teleop_shell::net::ZenohSection;

/// Flags of `teleop router`.
#[derive(clap::Args, Debug, Clone)]
pub struct RouterFlags {
    /// The router's TOML configuration (`deploy/router.toml` is a commented one).
    #[arg(long)]
    pub config: PathBuf,
    /// `[zenoh] listen` (repeatable; replaces the config's list).
    #[arg(long)]
    pub listen: Vec<String>,
    /// `[zenoh] connect`: other routers (repeatable; replaces the config's list).
    #[arg(long)]
    pub connect: Vec<String>,
    /// `[router] metrics`.
    #[arg(long)]
    pub metrics: Option<String>,
    /// `[router] duration_s`.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Logs as JSON lines.
    #[arg(long)]
    pub log_json: bool,
}

/// `[router]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RouterSection {
    /// Prometheus endpoint address [none].
    pub metrics: Option<String>,
    /// Stop after this long (s) [until SIGINT/SIGTERM].
    pub duration_s: Option<f64>,
    /// `[[router.cell]]`: the cells this router serves, with their identities.
    /// With any, access control is on and denies by default: only these cells'
    /// sites and observers, by their certificates, may do what their role allows
    /// (teleop_shell::security). Needs `[zenoh.tls]`.
    pub cell: Vec<RouterCell>,
    /// Certificate names of the other routers of a mesh (all of `teleop/**`).
    pub routers: Vec<String>,
}

/// `[[router.cell]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterCell {
    /// The cell (keys `teleop/<name>/…`).
    pub name: String,
    /// The operator site's certificate name [`<name>-master`].
    pub master: Option<String>,
    /// The robot site's [`<name>-slave`].
    pub slave: Option<String>,
    /// Observers: the state keys and the sites' presence, nothing else [none].
    #[serde(default)]
    pub observers: Vec<String>,
}

impl RouterCell {
    fn access(&self) -> teleop_shell::security::CellAccess {
        teleop_shell::security::AccessSection {
            master: self.master.clone(),
            slave: self.slave.clone(),
            observers: self.observers.clone(),
            routers: Vec::new(),
        }
        .for_cell(&self.name)
    }
}

/// The router's configuration: `[router]` and `[zenoh]` (the sites' section;
/// `mode` is ignored: this is a router).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterConfig {
    /// `[router]`.
    #[serde(default)]
    pub router: RouterSection,
    /// `[zenoh]`.
    #[serde(default)]
    pub zenoh: ZenohSection,
    #[serde(skip)]
    file: PathBuf,
    #[serde(skip)]
    source: String,
    /// The flags that set keys over the file, as `KEY = value` lines.
    #[serde(skip)]
    overrides: String,
}

impl RouterConfig {
    /// Reads `file`; errors name the file, line and key.
    pub fn load(file: &Path) -> anyhow::Result<Self> {
        let (mut c, source): (RouterConfig, String) = teleop_shell::config::load(file)?;
        c.file = file.to_path_buf();
        c.source = source;
        Ok(c)
    }

    /// Checks every value.
    pub fn validate(&self) -> anyhow::Result<()> {
        let fail = |(key, msg): (String, String)| {
            teleop_shell::config::invalid_or_flag(
                &self.file,
                &self.source,
                &self.overrides,
                &key,
                msg,
            )
        };
        let mut z = self.zenoh.clone();
        z.mode = "peer".into();
        z.validate().map_err(fail)?;
        if self.zenoh.listen.is_empty() {
            return Err(fail((
                "zenoh.listen".into(),
                "a router needs at least one zenoh.listen endpoint".into(),
            ))
            .into());
        }
        if self.zenoh.access.is_some() {
            return Err(fail((
                "zenoh.access".into(),
                "a router's access control is its [[router.cell]] entries (and router.routers), not [zenoh.access]".into(),
            ))
            .into());
        }
        for (i, c) in self.router.cell.iter().enumerate() {
            if !teleop_shell::net::valid_cell(&c.name) {
                return Err(fail((
                    "router.cell".into(),
                    format!("router.cell[{i}].name {:?}: a cell is 1 to 64 characters of A-Z a-z 0-9 _ -", c.name),
                ))
                .into());
            }
            if self.router.cell[..i].iter().any(|o| o.name == c.name) {
                return Err(fail((
                    "router.cell".into(),
                    format!("router.cell[{i}]: cell {:?} is given twice", c.name),
                ))
                .into());
            }
        }
        if (!self.router.cell.is_empty() || !self.router.routers.is_empty())
            && self.zenoh.tls.is_none()
        {
            return Err(fail((
                "router.cell".into(),
                "access control matches certificate names: [[router.cell]] and router.routers need [zenoh.tls]".into(),
            ))
            .into());
        }
        if let Some(m) = &self.router.metrics
            && m.parse::<std::net::SocketAddr>().is_err()
        {
            return Err(fail((
                "router.metrics".into(),
                format!("router.metrics must be an address like \"127.0.0.1:9200\", got {m:?}"),
            ))
            .into());
        }
        if let Some(d) = self.router.duration_s
            && let Err(m) = teleop_shell::config::check_duration("router.duration_s", d)
        {
            return Err(fail(("router.duration_s".into(), m)).into());
        }
        Ok(())
    }
}

/// Runs `teleop router`.
pub fn run(f: RouterFlags) -> anyhow::Result<()> {
    teleop_shell::logging::init(f.log_json);
    let mut cfg = RouterConfig::load(&f.config)?;
    let mut set = |k: &str, v: String| cfg.overrides.push_str(&format!("{k} = {v}\n"));
    if !f.listen.is_empty() {
        set("zenoh.listen", format!("{:?}", f.listen));
    }
    if !f.connect.is_empty() {
        set("zenoh.connect", format!("{:?}", f.connect));
    }
    if let Some(m) = &f.metrics {
        set("router.metrics", format!("{m:?}"));
    }
    if let Some(d) = f.duration {
        set("router.duration_s", format!("{d:?}"));
    }
    if !f.listen.is_empty() {
        cfg.zenoh.listen = f.listen.clone();
    }
    if !f.connect.is_empty() {
        cfg.zenoh.connect = f.connect.clone();
    }
    if let Some(m) = &f.metrics {
        cfg.router.metrics = Some(m.clone());
    }
    if let Some(d) = f.duration {
        cfg.router.duration_s = Some(d);
    }
    cfg.validate()?;
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?
        .block_on(serve(cfg))
}

struct RouterMetrics {
    registry: prometheus::Registry,
    transports: prometheus::IntGaugeVec,
    links: prometheus::IntGaugeVec,
    up: prometheus::IntGauge,
    cert_expiry: prometheus::Gauge,
    identities: prometheus::IntGaugeVec,
    failed_handshakes: prometheus::IntGaugeVec,
}

impl RouterMetrics {
    fn new() -> Self {
        let registry = prometheus::Registry::new();
        let transports = prometheus::IntGaugeVec::new(
            prometheus::Opts::new(
                "teleop_router_transports",
                "Zenoh sessions of other nodes on this router, by what they are",
            ),
            &["whatami"],
        )
        .expect("metric");
        let links = prometheus::IntGaugeVec::new(
            prometheus::Opts::new(
                "teleop_router_links",
                "Links of those sessions, by reliability",
            ),
            &["reliability"],
        )
        .expect("metric");
        let up = prometheus::IntGauge::new("teleop_router_up", "1 while the router runs")
            .expect("metric");
        let cert_expiry = prometheus::Gauge::new(
            "teleop_cert_expiry_timestamp_seconds",
            "When the router's TLS certificate expires (Unix time; 0 without TLS)",
        )
        .expect("metric");
        let identities = prometheus::IntGaugeVec::new(
            prometheus::Opts::new(
                "teleop_router_peer_links",
                "Links on the router by the certificate's standing: known (named by a cell or as a router; any, without cells), unknown (its messages are dropped), none (no certificate)",
            ),
            &["identity"],
        )
        .expect("metric");
        let failed_handshakes = prometheus::IntGaugeVec::new(
            prometheus::Opts::new(
                "teleop_failed_handshakes_total",
                "TLS handshakes on the router's QUIC links that failed, by reason (no_certificate, unknown_ca, expired, other)",
            ),
            &["reason"],
        )
        .expect("metric");
        for m in [
            Box::new(failed_handshakes.clone()) as Box<dyn prometheus::core::Collector>,
            Box::new(transports.clone()),
            Box::new(links.clone()),
            Box::new(up.clone()),
            Box::new(cert_expiry.clone()),
            Box::new(identities.clone()),
        ] {
            registry.register(m).expect("unique metric");
        }
        RouterMetrics {
            registry,
            transports,
            links,
            up,
            cert_expiry,
            identities,
            failed_handshakes,
        }
    }
}

async fn serve(cfg: RouterConfig) -> anyhow::Result<()> {
    let listener = match &cfg.router.metrics {
        Some(a) => Some(teleop_shell::metrics::bind(a.parse()?).await?),
        None => None,
    };
    cfg.zenoh.warn_at_start();
    let mut zc = cfg.zenoh.to_config()?;
    zc.insert_json5("mode", "\"router\"")
        .map_err(|e| anyhow::anyhow!("setting the router mode: {e}"))?;
    if !cfg.router.cell.is_empty() || !cfg.router.routers.is_empty() {
        let cells: Vec<_> = cfg.router.cell.iter().map(RouterCell::access).collect();
        let acl = teleop_shell::security::acl_json(&cells, &cfg.router.routers);
        zc.insert_json5("access_control", &acl.to_string())
            .map_err(|e| anyhow::anyhow!("setting access_control: {e}"))?;
        tracing::info!(cells = ?cfg.router.cell.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), routers = ?cfg.router.routers, "access control on: default deny, the cells' identities only");
    } else if cfg.zenoh.tls.is_some() {
        tracing::warn!(
            "no [[router.cell]]: any certificate of the CA may publish and subscribe anywhere"
        );
    }
    // A router that cannot reach another router of the mesh keeps trying: the
    // mesh heals when it comes back.
    if !cfg.zenoh.connect.is_empty() {
        zc.insert_json5("connect/exit_on_failure", "false")
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let session = tokio::time::timeout(
        Duration::from_millis(cfg.zenoh.connect_timeout_ms + 2000),
        zenoh::open(zc),
    )
    .await
    .map_err(|_| anyhow::anyhow!("the router's Zenoh session did not open in time"))?
    .map_err(|e| {
        anyhow::anyhow!(
            "cannot open the router (listen {:?}): {e}",
            cfg.zenoh.listen
        )
    })?;
    tracing::info!(zid = %session.zid(), listen = ?cfg.zenoh.listen, connect = ?cfg.zenoh.connect, metrics = ?cfg.router.metrics, "router up");
    let m = RouterMetrics::new();
    m.up.set(1);
    if let Some(t) = &cfg.zenoh.tls
        && let Ok(c) = t.check()
    {
        m.cert_expiry.set(c.cert.not_after as f64);
    }
    let task = listener.map(|l| {
        tokio::spawn(teleop_shell::metrics::serve(
            l,
            Arc::new(m.registry.clone()),
        ))
    });
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;
    let deadline = cfg
        .router
        .duration_s
        .map(|d| tokio::time::Instant::now() + Duration::from_secs_f64(d));
    let end = async move {
        match deadline {
            Some(d) => tokio::time::sleep_until(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(end);
    let mut tick = tokio::time::interval(Duration::from_millis(500));
    let mut last = (0usize, 0usize);
    let known_names: Vec<String> = cfg
        .router
        .cell
        .iter()
        .flat_map(|c| {
            let a = c.access();
            [a.master, a.slave].into_iter().chain(a.observers)
        })
        .chain(cfg.router.routers.iter().cloned())
        .collect();
    let mut warned_unknown = std::collections::HashSet::<String>::new();
    loop {
        tokio::select! {
            _ = &mut end => break,
            _ = sigint.recv() => { tracing::info!("SIGINT: stopping"); break }
            _ = sigterm.recv() => { tracing::info!("SIGTERM: stopping"); break }
            _ = tick.tick() => {
                let mut by_kind = std::collections::BTreeMap::<String, i64>::new();
                for k in ["client", "peer", "router"] {
                    by_kind.insert(k.into(), 0);
                }
                let transports: Vec<_> = session.info().transports().await.collect();
                for t in &transports {
                    *by_kind.entry(t.whatami().to_string()).or_default() += 1;
                }
                for (k, v) in &by_kind {
                    m.transports.with_label_values(&[k]).set(*v);
                }
                let (mut rel, mut be) = (0, 0);
                let (mut known, mut unknown, mut none) = (0, 0, 0);
                for l in session.info().links().await {
                    match l.reliability() {
                        Some(zenoh::qos::Reliability::BestEffort) => be += 1,
                        _ => rel += 1,
                    }
                    match l.auth_identifier() {
                        None => none += 1,
                        Some(cn) if known_names.is_empty() || known_names.iter().any(|k| k == cn) => known += 1,
                        Some(cn) => {
                            unknown += 1;
                            if warned_unknown.insert(cn.to_string()) {
                                tracing::warn!(cn, zid = %l.zid(), "a node with a certificate no cell names is connected: access control drops its messages");
                            }
                        }
                    }
                }
                m.identities.with_label_values(&["known"]).set(known);
                m.identities.with_label_values(&["unknown"]).set(unknown);
                m.identities.with_label_values(&["none"]).set(none);
                for (reason, n) in teleop_shell::logging::handshake_failures() {
                    m.failed_handshakes.with_label_values(&[reason]).set(n as i64);
                }
                m.links.with_label_values(&["reliable"]).set(rel);
                m.links.with_label_values(&["best_effort"]).set(be);
                let now = (transports.len(), (rel + be) as usize);
                if now != last {
                    tracing::info!(transports = now.0, links = now.1, ?by_kind, "sessions on the router");
                    last = now;
                }
            }
        }
    }
    if let Some(t) = task {
        t.abort();
    }
    let _ = session.close().await;
    Ok(())
}
