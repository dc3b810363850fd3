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
        set(&mut c, "connect/endpoints", json(&self.connect))?;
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
            set(&mut c, "connect/exit_on_failure", "true".into())?;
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
    fn cell_names_are_single_key_chunks() {
        assert!(valid_cell("cell-1_a"));
        for bad in ["", "a/b", "a*", "x$y", &"c".repeat(65)] {
            assert!(!valid_cell(bad), "{bad}");
        }
        assert_eq!(CellKeys::new("c1").m2s, "teleop/c1/m2s");
    }
}
