//! Zenoh for the sites: the `[zenoh]` section, the session, and the keys.
//!
//! # Keys (cell `<cell>`)
//!
//! | key | who publishes | what |
//! |-----|---------------|------|
//! | `teleop/<cell>/m2s` | master | each tick's datagram, byte for byte the wire format (teleop-net `wire`) |
//! | `teleop/<cell>/s2m` | slave  | the same, back |
//! | `teleop/<cell>/ctrl` | both  | wire-format Hello and EStop packets |
//! | `teleop/<cell>/state` | slave | robot and link state, JSON, ~100 Hz |
//! | `teleop/<cell>/state/master` | master | operator-side state, JSON, ~100 Hz |
//! | `teleop/<cell>/alive/master`, `…/alive/slave` | liveliness tokens | present while the site's session is up |
//!
//! # QoS
//!
//! Data keys: best-effort, `express` (no batching delay), congestion control
//! `drop`, priority `real-time` — and nothing else of ours uses that priority, so
//! no blocking message can stall them. Control: reliable, congestion control
//! `block`, priority `interactive-high` (an e-stop must not be dropped). State:
//! best-effort, `drop`, priority `data`.
//!
//! # Links
//!
//! A site may hold several links to its peer (Zenoh's multilink): the default
//! configuration listens on TCP and UDP, and an endpoint's metadata
//! (`udp/host:port?prio=1-1;rel=0`) tells Zenoh which priorities and which
//! reliability it carries, so the real-time best-effort data ride UDP while
//! Zenoh's own session and declaration traffic ride TCP (docs/links.md).
//!
//! Connecting: `zenoh.connect` endpoints are tried in order and the session opens
//! only when each has connected within `connect_timeout_ms` — so a peer that is
//! not there fails fast with an error. An endpoint carrying Zenoh's
//! `#exit_on_failure=false` (the UDP link over a lossy path) is connected in the
//! background instead, retried until its handshake gets through.
//!
//! A link that closes while its transport stays up (the UDP link whose lease
//! ran out in a two-second outage of the UDP path, or that Zenoh closed on a
//! datagram it could not decode, while the TCP link carried on) is dialled
//! again by Zenoh only when the link's address, as Zenoh prints it, is the
//! configured endpoint letter for letter. So the session does not hand Zenoh
//! the endpoints as written ([`ConnectPlan`]): a background endpoint goes
//! without its retry keys (its `#…` part; its retry periods become the
//! session's `connect/retry`, and every endpoint is in the background unless
//! it says otherwise), with its metadata sorted as Zenoh sorts it and a `udp/`
//! host name resolved once, at start; the others go first, each marked
//! `#exit_on_failure=true`, so Zenoh still waits for them, in order, before the
//! session opens — the TCP link is up before the UDP handshake begins, and the
//! transport never starts on the lossy link.

use crate::ShellError;
use serde::Deserialize;
use std::time::Duration;

/// `[zenoh]`: how a site's Zenoh session opens. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZenohSection {
    /// `peer` or `client` [`peer`].
    pub mode: String,
    /// Endpoints to listen on (`tcp/127.0.0.1:7447`, `udp/…`) [none].
    pub listen: Vec<String>,
    /// Endpoints to connect to [none].
    pub connect: Vec<String>,
    /// Multicast scouting [false: explicit endpoints only].
    pub scouting: bool,
    /// Zenoh's low-latency transport (disables its QoS priorities) [false].
    pub lowlatency: bool,
    /// Link lease (ms): a silent peer's session and liveliness end after this
    /// [1000].
    pub lease_ms: u64,
    /// How long to try the `connect` endpoints before failing (ms) [5000].
    pub connect_timeout_ms: u64,
    /// Links per transport (multilink) [4].
    pub max_links: u32,
    /// Timeout of one link's handshake (ms): a handshake over a lossy UDP path that
    /// lost a message is retried after this [2000].
    pub open_timeout_ms: u64,
    /// Which link may carry the real-time data: `best-effort` (only a link tagged
    /// `rel=0`, UDP: until one is up the data are held back, never sent on the
    /// reliable TCP link where one lost segment would stall every later sample),
    /// `any`, or `auto`: `best-effort` when any endpoint is UDP or a QUIC one
    /// tagged `rel=0` (QUIC datagrams) [`auto`].
    pub data_link: DataLink,
    /// A Zenoh JSON5 configuration file loaded first; the keys above override it.
    pub config_file: Option<String>,
    /// Zenoh JSON5 configuration inline, used instead of `config_file`.
    pub json5: Option<String>,
    /// `[zenoh.tls]`: mutual TLS for `quic/` endpoints [none]. (`tls/` endpoints
    /// are refused: see [`crate::security`].)
    pub tls: Option<crate::security::TlsSection>,
    /// How long a best-effort (`drop`) publication waits for room in a full
    /// transmission queue before it is dropped (µs) [50]. Zenoh's own default,
    /// 1000, turned a router's overload into seconds of queueing and blocked
    /// its receive threads (BENCHMARKS.md, "One router, many cells"); a datagram
    /// older than a tick is worth nothing. Reliable (`block`) traffic is not
    /// affected.
    pub drop_wait_us: u64,
    /// Plain `tcp/` and `udp/` endpoints off the loopback interface are refused
    /// unless this is set (and then warned about at start) [false].
    pub allow_plain: bool,
    /// `[zenoh.access]`: the cell's access control, enforced by this session
    /// (peer to peer; through a router the router enforces it) [none].
    pub access: Option<crate::security::AccessSection>,
}

impl Default for ZenohSection {
    fn default() -> Self {
        ZenohSection {
            mode: "peer".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            scouting: false,
            lowlatency: false,
            lease_ms: 1000,
            connect_timeout_ms: 5000,
            max_links: 4,
            open_timeout_ms: 2000,
            data_link: DataLink::Auto,
            config_file: None,
            json5: None,
            tls: None,
            drop_wait_us: 50,
            allow_plain: false,
            access: None,
        }
    }
}

/// `zenoh.data_link`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataLink {
    /// `best-effort` when any endpoint is UDP, else `any`.
    Auto,
    /// Only a best-effort link carries the data.
    BestEffort,
    /// Whatever link Zenoh picks.
    Any,
}

impl ZenohSection {
    /// The data wait for a best-effort link.
    pub fn requires_best_effort_link(&self) -> bool {
        match self.data_link {
            DataLink::BestEffort => true,
            DataLink::Any => false,
            DataLink::Auto => {
                self.listen.iter().chain(&self.connect).any(|e| {
                    e.starts_with("udp/") || (e.starts_with("quic/") && e.contains("rel=0"))
                })
            }
        }
    }
}

/// For the IP transports (`tcp/`, `udp/`, `quic/`, `tls/`): the address is
/// `HOST:PORT` with a port in 0..=65535 (Zenoh would only time out connecting
/// to one it cannot parse). Other transports are left to Zenoh.
fn check_host_port(endpoint: &str) -> Result<(), String> {
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return Ok(());
    };
    if !matches!(proto, "tcp" | "udp" | "quic" | "tls") {
        return Ok(());
    }
    let addr = rest.split(['?', '#']).next().unwrap_or("");
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Err(format!(
            "{addr:?} has no port: expected HOST:PORT (like 127.0.0.1:7447)"
        ));
    };
    let host_ok = match host.strip_prefix('[') {
        // What Zenoh's address lookup takes: an IPv6 address, with a link-local
        // one's interface by number (`[fe80::1%2]`; a name is not resolved).
        Some(h) => h
            .strip_suffix(']')
            .is_some_and(|h| format!("[{h}]:0").parse::<std::net::SocketAddrV6>().is_ok()),
        None => !host.is_empty() && !host.contains(':'),
    };
    if !host_ok {
        return Err(format!(
            "{host:?} is not a host name or address (an IPv6 address goes in brackets, [::1]:7447; a link-local one's interface by number, [fe80::1%2]:7447, as `ip link` lists it)"
        ));
    }
    if port.parse::<u16>().is_err() {
        return Err(format!("port {port:?} is not a number in 0..=65535"));
    }
    Ok(())
}

/// The `connect` endpoints as a peer's Zenoh session gets them.
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectPlan {
    /// `connect/endpoints`: without the retry keys, metadata sorted, a `udp/`
    /// host resolved.
    pub endpoints: Vec<String>,
    /// Some endpoint asked to be connected in the background
    /// (`#exit_on_failure=false`): then the session's `connect/exit_on_failure`
    /// is false and the others carry `exit_on_failure=true` themselves.
    pub background: bool,
    /// `connect/retry`: the smallest `retry_period_init_ms`,
    /// `retry_period_max_ms` and `retry_period_increase_factor` the endpoints
    /// give (Zenoh's defaults where none does).
    pub retry: (Option<i64>, Option<i64>, Option<f64>),
}

/// `k=v;k2=v2` as Zenoh keeps it: sorted by key.
fn sorted_params(p: &str) -> String {
    let mut kv: Vec<&str> = p.split(';').filter(|s| !s.is_empty()).collect();
    kv.sort_by_key(|s| s.split_once('=').map_or(*s, |(k, _)| k));
    kv.join(";")
}

/// The first address `host:port` resolves to, as Zenoh prints a link's address.
fn resolve_first(addr: &str) -> Result<String, String> {
    use std::net::ToSocketAddrs;
    match addr.to_socket_addrs() {
        Ok(mut a) => match a.next() {
            Some(a) => Ok(a.to_string()),
            None => Err(format!("{addr:?} resolves to no address")),
        },
        Err(e) => Err(format!("cannot resolve {addr:?}: {e}")),
    }
}

impl ZenohSection {
    /// How the `connect` endpoints reach Zenoh (peer mode; a client keeps
    /// them as written: Zenoh dials a client's one link again itself).
    pub fn connect_plan(&self) -> Result<ConnectPlan, String> {
        let mut plan = ConnectPlan {
            endpoints: Vec::new(),
            background: false,
            retry: (None, None, None),
        };
        if self.mode == "client" {
            plan.endpoints = self.connect.clone();
            return Ok(plan);
        }
        // Foreground endpoints first (Zenoh connects them in order, waiting
        // for each), then the background ones.
        let mut fg = Vec::new();
        let mut bg = Vec::new();
        for e in &self.connect {
            let ep: zenoh::config::EndPoint = e
                .parse()
                .map_err(|err| format!("zenoh.connect: {e:?} is not a Zenoh endpoint: {err}"))?;
            let (proto, addr) = (ep.protocol().as_str(), ep.address().as_str());
            // Zenoh's retry keys become the session's; other keys stay.
            let mut rest = Vec::new();
            let mut background = false;
            for kv in ep.config().as_str().split(';').filter(|s| !s.is_empty()) {
                let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
                match k {
                    "exit_on_failure" => background |= v.trim() == "false",
                    "retry_period_init_ms" | "retry_period_max_ms" => {
                        let n: i64 = v.trim().parse().map_err(|_| {
                            format!("zenoh.connect: {e:?}: {k} = {v:?} is not a whole number of ms")
                        })?;
                        let slot = if k == "retry_period_init_ms" {
                            &mut plan.retry.0
                        } else {
                            &mut plan.retry.1
                        };
                        *slot = Some(slot.map_or(n, |m: i64| m.min(n)));
                    }
                    "retry_period_increase_factor" => {
                        let f: f64 = v.trim().parse().map_err(|_| {
                            format!("zenoh.connect: {e:?}: {k} = {v:?} is not a number")
                        })?;
                        plan.retry.2 = Some(plan.retry.2.map_or(f, |m: f64| m.min(f)));
                    }
                    _ => rest.push(kv),
                }
            }
            plan.background |= background;
            // A plain UDP link's address is what Zenoh compares: resolved.
            let addr = if proto == "udp" && background {
                resolve_first(addr).map_err(|why| format!("zenoh.connect: {e:?}: {why}"))?
            } else {
                addr.to_string()
            };
            let mut out = format!("{proto}/{addr}");
            let meta = sorted_params(ep.metadata().as_str());
            if !meta.is_empty() {
                out.push('?');
                out.push_str(&meta);
            }
            if background {
                // As Zenoh will print its link: nothing after `#` (other keys
                // there would stop it being dialled again).
                if !rest.is_empty() {
                    return Err(format!(
                        "zenoh.connect: {e:?}: an endpoint connected in the background (exit_on_failure=false) may carry only Zenoh's retry keys after '#' (retry_period_init_ms, retry_period_max_ms, retry_period_increase_factor), got {:?}",
                        rest.join(";")
                    ));
                }
                bg.push(out);
            } else {
                rest.push("exit_on_failure=true");
                out.push('#');
                out.push_str(&rest.join(";"));
                fg.push(out);
            }
        }
        if plan.background {
            plan.endpoints = fg.into_iter().chain(bg).collect();
        } else {
            // Nothing in the background: the endpoints go as written.
            plan.endpoints = self.connect.clone();
            plan.retry = (None, None, None);
        }
        Ok(plan)
    }
}

impl ZenohSection {
    /// Checks values; `Err((key, message))` names the key under `[zenoh]`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !matches!(self.mode.as_str(), "peer" | "client") {
            return Err((
                "zenoh.mode".into(),
                format!(
                    "zenoh.mode must be \"peer\" or \"client\", got {:?}",
                    self.mode
                ),
            ));
        }
        for (key, list) in [
            ("zenoh.listen", &self.listen),
            ("zenoh.connect", &self.connect),
        ] {
            for e in list {
                if e.parse::<zenoh::config::EndPoint>().is_err() {
                    return Err((
                        key.into(),
                        format!(
                            "{key}: {e:?} is not a Zenoh endpoint (like \"tcp/127.0.0.1:7447\")"
                        ),
                    ));
                }
                if let Err(why) = check_host_port(e) {
                    return Err((key.into(), format!("{key}: {e:?}: {why}")));
                }
            }
        }
        // How the endpoints would reach Zenoh: a bad key after `#`, or a
        // background UDP host that does not resolve, is a config error here.
        if let Err(m) = self.connect_plan() {
            return Err(("zenoh.connect".into(), m));
        }
        let secure = |e: &String| e.starts_with("tls/") || e.starts_with("quic/");
        for (key, list) in [
            ("zenoh.listen", &self.listen),
            ("zenoh.connect", &self.connect),
        ] {
            for e in list {
                if crate::security::is_plain(e)
                    && !crate::security::is_loopback(e)
                    && !self.allow_plain
                {
                    return Err((
                        key.into(),
                        format!(
                            "{key}: {e:?} is a plain (unencrypted, unauthenticated) transport off the loopback interface: use tls/ or quic/ with [zenoh.tls], or set zenoh.allow_plain = true on a network you trust"
                        ),
                    ));
                }
                if e.starts_with("tls/") {
                    return Err((
                        key.into(),
                        format!(
                            "{key}: {e:?}: Zenoh 1.10's tls/ link reads and writes one rustls stream from two tasks without synchronization (eclipse-zenoh/zenoh#2557), which corrupted memory and aborted a router within seconds of 1 kHz traffic here: use quic/ (the same mutual TLS, TLS 1.3 inside QUIC)"
                        ),
                    ));
                }
                if secure(e) && self.tls.is_none() {
                    return Err((
                        key.into(),
                        format!(
                            "{key}: {e:?} needs [zenoh.tls] (ca, cert, key: teleop certs makes them)"
                        ),
                    ));
                }
            }
        }
        if let Some(t) = &self.tls {
            t.check()?;
        }
        if self.access.is_some() && self.tls.is_none() {
            return Err((
                "zenoh.access".into(),
                "zenoh.access matches certificate names: it needs [zenoh.tls] and tls/ or quic/ endpoints".into(),
            ));
        }
        if let Some(a) = &self.access
            && self.mode == "client"
            && a.routers.is_empty()
        {
            return Err((
                "zenoh.access".into(),
                "a client's only peer is its router: name the router's certificate in zenoh.access.routers, or leave [zenoh.access] out (the router's [[router.cell]] enforces the cell's rules)".into(),
            ));
        }
        if self.mode == "client" && self.connect.is_empty() {
            return Err((
                "zenoh.connect".into(),
                "zenoh.mode = \"client\" needs at least one zenoh.connect endpoint".into(),
            ));
        }
        if !(100..=60_000).contains(&self.lease_ms) {
            return Err((
                "zenoh.lease_ms".into(),
                format!(
                    "zenoh.lease_ms must be in [100, 60000], got {}",
                    self.lease_ms
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.drop_wait_us) {
            return Err((
                "zenoh.drop_wait_us".into(),
                format!(
                    "zenoh.drop_wait_us must be in [1, 1000000] µs, got {}",
                    self.drop_wait_us
                ),
            ));
        }
        if !(1..=16).contains(&self.max_links) {
            return Err((
                "zenoh.max_links".into(),
                format!("zenoh.max_links must be in [1, 16], got {}", self.max_links),
            ));
        }
        Ok(())
    }

    /// The Zenoh configuration this section describes.
    pub fn to_config(&self) -> Result<zenoh::Config, ShellError> {
        let z = |what: &str, e: zenoh::Error| ShellError::Zenoh(format!("{what}: {e}"));
        let mut c = match &self.config_file {
            Some(f) => {
                zenoh::Config::from_file(f).map_err(|e| z(&format!("config file {f}"), e))?
            }
            None => zenoh::Config::default(),
        };
        if let Some(j) = &self.json5 {
            let extra = zenoh::Config::from_json5(j).map_err(|e| z("zenoh.json5", e))?;
            c = extra;
        }
        fn json<T: serde::Serialize>(v: &T) -> String {
            serde_json::to_string(v).unwrap_or_else(|_| "null".into())
        }
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| z(&format!("setting {key} = {value}"), e))
        };
        set(&mut c, "mode", json(&self.mode))?;
        set(&mut c, "listen/endpoints", json(&self.listen))?;
        let plan = self.connect_plan().map_err(ShellError::Zenoh)?;
        set(&mut c, "connect/endpoints", json(&plan.endpoints))?;
        set(
            &mut c,
            "scouting/multicast/enabled",
            self.scouting.to_string(),
        )?;
        set(&mut c, "scouting/gossip/enabled", self.scouting.to_string())?;
        // Without scouting there is nothing to wait for once the `connect`
        // endpoints are up: do not wait the scouting delay (and warn) at open.
        set(
            &mut c,
            "open/return_conditions/connect_scouted",
            self.scouting.to_string(),
        )?;
        set(&mut c, "transport/link/tx/lease", self.lease_ms.to_string())?;
        set(
            &mut c,
            "transport/unicast/max_links",
            self.max_links.to_string(),
        )?;
        set(
            &mut c,
            "transport/unicast/open_timeout",
            self.open_timeout_ms.to_string(),
        )?;
        set(
            &mut c,
            "transport/unicast/accept_timeout",
            self.open_timeout_ms.to_string(),
        )?;
        set(
            &mut c,
            "transport/unicast/lowlatency",
            self.lowlatency.to_string(),
        )?;
        set(
            &mut c,
            "transport/unicast/qos/enabled",
            (!self.lowlatency).to_string(),
        )?;
        if !self.connect.is_empty() {
            set(
                &mut c,
                "connect/timeout_ms",
                self.connect_timeout_ms.to_string(),
            )?;
            // In the background (retried until it connects) when an endpoint
            // asks so; the others then carry `exit_on_failure=true` themselves.
            set(
                &mut c,
                "connect/exit_on_failure",
                (!plan.background).to_string(),
            )?;
            let (init, max, factor) = plan.retry;
            if init.is_some() || max.is_some() || factor.is_some() {
                let mut retry = serde_json::Map::new();
                if let Some(v) = init {
                    retry.insert("period_init_ms".into(), v.into());
                }
                if let Some(v) = max {
                    retry.insert("period_max_ms".into(), v.into());
                }
                if let Some(v) = factor {
                    retry.insert("period_increase_factor".into(), v.into());
                }
                set(&mut c, "connect/retry", json(&retry))?;
            }
        }
        set(
            &mut c,
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
            self.drop_wait_us.to_string(),
        )?;
        if let Some(t) = &self.tls {
            set(&mut c, "transport/link/tls", t.zenoh_json().to_string())?;
        }
        Ok(c)
    }

    /// The configuration of a site of `cell`: [`to_config`](Self::to_config) and,
    /// with `[zenoh.access]`, the cell's access control.
    pub fn to_site_config(&self, cell: &str) -> Result<zenoh::Config, ShellError> {
        let mut c = self.to_config()?;
        if let Some(a) = &self.access {
            let acl = crate::security::acl_json(&[a.for_cell(cell)], &a.routers);
            c.insert_json5("access_control", &acl.to_string())
                .map_err(|e| ShellError::Zenoh(format!("setting access_control: {e}")))?;
        }
        Ok(c)
    }

    /// Warns, once at start, of each plain endpoint off the loopback interface
    /// (`allow_plain`) and of a certificate near its expiry or a key file others
    /// can read.
    pub fn warn_at_start(&self) {
        for e in self.listen.iter().chain(&self.connect) {
            if crate::security::is_plain(e) && !crate::security::is_loopback(e) {
                tracing::warn!(endpoint = %e, "plain transport off the loopback interface (zenoh.allow_plain): no encryption, no authentication");
            }
        }
        if let Some(t) = &self.tls
            && let Ok(c) = t.check()
        {
            let left = c.cert.seconds_left(crate::security::now_unix());
            if left < crate::security::EXPIRY_WARNING_S {
                tracing::warn!(cert = %t.cert.display(), cn = %c.cert.common_name, "the certificate expires in {}", crate::security::human_duration(left));
            }
            if c.key_readable_by_others {
                tracing::warn!(key = %t.key.display(), "the private key can be read by others than its owner (chmod 600)");
            }
        }
    }

    /// Opens the session; a peer that cannot be reached within the connect timeout
    /// is an error naming the endpoints.
    pub async fn open(&self) -> Result<zenoh::Session, ShellError> {
        self.open_with(self.to_config()?).await
    }

    /// Opens a site's session of `cell` (with its access control).
    pub async fn open_site(&self, cell: &str) -> Result<zenoh::Session, ShellError> {
        self.open_with(self.to_site_config(cell)?).await
    }

    /// Opens a session with `config` (made from this section).
    pub async fn open_with(&self, config: zenoh::Config) -> Result<zenoh::Session, ShellError> {
        let hint = if self.tls.is_some() {
            " (with TLS: is the peer there, does it trust our CA, do we trust its, and does its certificate name the address dialled? The peer's log says why it refused)"
        } else {
            ""
        };
        let timeout = Duration::from_millis(self.connect_timeout_ms + 2000);
        match tokio::time::timeout(timeout, zenoh::open(config)).await {
            Ok(Ok(s)) => Ok(s),
            Ok(Err(e)) => Err(ShellError::Unreachable(format!(
                "cannot open the Zenoh session (listen {:?}, connect {:?}): {e}{hint}",
                self.listen, self.connect
            ))),
            Err(_) => Err(ShellError::Unreachable(format!(
                "Zenoh session did not open within {} ms (connect {:?}){hint}",
                timeout.as_millis(),
                self.connect
            ))),
        }
    }
}

/// The keys of one cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellKeys {
    /// Master → slave datagrams.
    pub m2s: String,
    /// Slave → master datagrams.
    pub s2m: String,
    /// Hello and e-stop.
    pub ctrl: String,
    /// Slave state JSON.
    pub state: String,
    /// Master state JSON.
    pub state_master: String,
    /// Liveliness token prefix: `…/alive/master`, `…/alive/slave`.
    pub alive: String,
}

impl CellKeys {
    /// The keys of cell `cell` (a Zenoh key chunk: no `/`, `*`, `$`, `?`, `#`).
    pub fn new(cell: &str) -> Self {
        let p = format!("teleop/{cell}");
        CellKeys {
            m2s: format!("{p}/m2s"),
            s2m: format!("{p}/s2m"),
            ctrl: format!("{p}/ctrl"),
            state: format!("{p}/state"),
            state_master: format!("{p}/state/master"),
            alive: format!("{p}/alive"),
        }
    }
}

/// Checks a cell name: 1..=64 characters of `[A-Za-z0-9_-]`.
pub fn valid_cell(cell: &str) -> bool {
    !cell.is_empty()
        && cell.len() <= 64
        && cell
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ip_endpoint_needs_a_host_and_a_port_zenoh_can_use() {
        for ok in [
            "tcp/127.0.0.1:7447",
            "udp/127.0.0.1:7448?prio=1-1;rel=0#exit_on_failure=false",
            "quic/robot.example:7447",
            "tcp/[::1]:0",
            "udp/[fe80::1%2]:7447",
        ] {
            assert_eq!(check_host_port(ok), Ok(()), "{ok}");
        }
        for (bad, says) in [
            ("tcp/127.0.0.1:99999", "port \"99999\""),
            ("tcp/127.0.0.1", "has no port"),
            ("tcp/nonsense", "has no port"),
            ("udp/:7447", "not a host"),
            ("tcp/::1:7447", "brackets"),
            ("tcp/[fe80::1%eth0]:7447", "interface by number"),
        ] {
            let m = check_host_port(bad).unwrap_err();
            assert!(m.contains(says), "{bad}: {m}");
        }
        let e = ZenohSection {
            connect: vec!["tcp/127.0.0.1:99999".into()],
            ..Default::default()
        };
        let (k, m) = e.validate().unwrap_err();
        assert_eq!(k, "zenoh.connect");
        assert!(m.contains("99999") && m.contains("0..=65535"), "{m}");
    }

    #[test]
    fn zenoh_section_refuses_bad_mode_endpoint_and_lease_by_key() {
        let bad_mode = ZenohSection {
            mode: "router".into(),
            ..Default::default()
        };
        assert_eq!(bad_mode.validate().unwrap_err().0, "zenoh.mode");
        let bad_ep = ZenohSection {
            connect: vec!["nonsense".into()],
            ..Default::default()
        };
        let (k, m) = bad_ep.validate().unwrap_err();
        assert_eq!(k, "zenoh.connect");
        assert!(m.contains("nonsense"), "{m}");
        let bad_lease = ZenohSection {
            lease_ms: 5,
            ..Default::default()
        };
        assert_eq!(bad_lease.validate().unwrap_err().0, "zenoh.lease_ms");
        assert!(ZenohSection::default().validate().is_ok());
        assert!(ZenohSection::default().to_config().is_ok());
    }

    #[test]
    fn connect_endpoints_reach_zenoh_as_it_prints_their_links() {
        let z = ZenohSection {
            connect: vec![
                "tcp/127.0.0.1:7447".into(),
                "udp/localhost:7448?rel=0;prio=1-1#retry_period_max_ms=1000;exit_on_failure=false;retry_period_init_ms=200".into(),
            ],
            ..Default::default()
        };
        let plan = z.connect_plan().unwrap();
        // The background one as Zenoh prints its link: the host resolved (to
        // what it resolves to first), the metadata sorted, the retry keys the
        // session's; the other marked to be waited for, and first.
        let local = resolve_first("localhost:7448").unwrap();
        assert_eq!(
            plan.endpoints,
            vec![
                "tcp/127.0.0.1:7447#exit_on_failure=true".to_string(),
                format!("udp/{local}?prio=1-1;rel=0")
            ]
        );
        assert!(plan.background);
        assert_eq!(plan.retry, (Some(200), Some(1000), None));
        // The order given does not matter: what Zenoh waits for goes first.
        let reversed = ZenohSection {
            connect: z.connect.iter().rev().cloned().collect(),
            ..Default::default()
        };
        assert_eq!(reversed.connect_plan().unwrap().endpoints, plan.endpoints);
        // Without a background endpoint they go as written.
        let fg = ZenohSection {
            connect: vec!["tcp/127.0.0.1:7447".into(), "udp/127.0.0.1:7448#x=1".into()],
            ..Default::default()
        };
        let plan = fg.connect_plan().unwrap();
        assert!(!plan.background);
        assert_eq!(plan.endpoints, fg.connect);
        // A client's endpoints go as written.
        let client = ZenohSection {
            mode: "client".into(),
            connect: vec!["udp/localhost:7448#exit_on_failure=false".into()],
            ..Default::default()
        };
        assert_eq!(client.connect_plan().unwrap().endpoints, client.connect);
        // A UDP host that does not resolve, or a retry period that is not a
        // number, is an error naming the endpoint.
        for (e, says) in [
            (
                "udp/no-such-host.invalid:7448#exit_on_failure=false",
                "no-such-host.invalid",
            ),
            (
                "udp/127.0.0.1:7448#exit_on_failure=false;x=1",
                "only Zenoh's retry keys",
            ),
            (
                "udp/127.0.0.1:7448#retry_period_init_ms=soon",
                "whole number",
            ),
        ] {
            let z = ZenohSection {
                connect: vec![e.into()],
                ..Default::default()
            };
            let m = z.connect_plan().unwrap_err();
            assert!(m.contains(says) && m.contains("zenoh.connect"), "{e}: {m}");
            // Found when the configuration is checked, before anything starts.
            let (k, m) = z.validate().unwrap_err();
            assert_eq!(k, "zenoh.connect");
            assert!(m.contains(says), "{e}: {m}");
        }
    }

    /// A UDP link that closes while the session's TCP link stays up (its lease
    /// ran out in an outage of the UDP path) is dialled again, and the session
    /// opens on TCP first. As the demo writes its endpoint, Zenoh never dialled
    /// it again: it compares the link's address with the configured endpoint
    /// letter for letter, and the retry keys after `#` made them differ.
    #[test]
    fn a_lost_udp_link_is_dialled_again_while_tcp_carries_the_session() {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let port = |udp: bool| {
                if udp {
                    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
                } else {
                    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
                }
            };
            let (tcp, udp) = (port(false), port(true));
            let listener = ZenohSection {
                listen: vec![format!("tcp/127.0.0.1:{tcp}"), format!("udp/127.0.0.1:{udp}")],
                lease_ms: 500,
                ..Default::default()
            };
            // The UDP link goes through the relay, whose path is out from 3 to
            // 5 s after it starts (the TCP link goes straight).
            let gate = port(true);
            let link = teleop_net::emulator::LinkConfig {
                blackouts: vec![teleop_net::emulator::Blackout {
                    start_s: 3.0,
                    end_s: 5.0,
                }],
                ..Default::default()
            };
            let relay = crate::relay::Relay::start(crate::relay::RelayConfig {
                udp: vec![(([127, 0, 0, 1], gate).into(), ([127, 0, 0, 1], udp).into())],
                tcp: vec![],
                link,
                seed: 1,
                fifo_priority: 0,
                spin_us: 0,
                cpu_latency_us: -1,
                udp_idle_s: crate::relay::RelayConfig::DEFAULT_UDP_IDLE_S,
                tcp_stall_s: crate::relay::RelayConfig::DEFAULT_TCP_STALL_S,
                deliver_corrupt: false,
            })
            .unwrap();
            let dialler = ZenohSection {
                connect: vec![
                    format!("tcp/127.0.0.1:{tcp}"),
                    format!("udp/127.0.0.1:{gate}?prio=1-1;rel=0#exit_on_failure=false;retry_period_init_ms=200;retry_period_max_ms=1000"),
                ],
                lease_ms: 500,
                ..Default::default()
            };
            let a = listener.open().await.unwrap();
            let b = dialler.open().await.unwrap();
            // Zenoh waited for the TCP link before it opened the session.
            let tcp_up = b
                .info()
                .links()
                .await
                .any(|l| l.dst().protocol().as_str() == "tcp");
            assert!(tcp_up, "the session opened before its TCP link");
            let udp_links = |s: &zenoh::Session| {
                let s = s.clone();
                async move {
                    s.info()
                        .links()
                        .await
                        .filter(|l| l.dst().protocol().as_str() == "udp")
                        .count()
                }
            };
            let wait = |want: usize| {
                let b = b.clone();
                async move {
                    let t0 = std::time::Instant::now();
                    while t0.elapsed() < Duration::from_secs(10) {
                        if udp_links(&b).await == want {
                            return true;
                        }
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    false
                }
            };
            assert!(wait(1).await, "the UDP link never came up");
            assert!(wait(0).await, "the UDP link outlived its lease in the outage");
            assert_eq!(b.info().peers_zid().await.count(), 1, "the TCP link carries the session");
            assert!(wait(1).await, "the UDP link was not dialled again after the outage");
            let _ = b.close().await;
            let _ = a.close().await;
            relay.stop();
        });
    }

    #[test]
    fn cell_names_are_single_key_chunks() {
        assert!(valid_cell("cell-1_a"));
        for bad in ["", "a/b", "a*", "x$y", &"c".repeat(65)] {
            assert!(!valid_cell(bad), "{bad}");
        }
        assert_eq!(CellKeys::new("c1").m2s, "teleop/c1/m2s");
    }
}
