//! Transport security for the sites, the router and observers: mutual TLS
//! (`[zenoh.tls]`, for `quic/` endpoints), the plain-transport rule, certificate
//! inspection (identity and expiry), and the access-control rules of a cell in
//! Zenoh's own `access_control` configuration.
//!
//! # QUIC, not Zenoh's `tls/` link
//!
//! Zenoh 1.10's TLS-over-TCP link shares one rustls stream between its read and
//! write tasks through an `UnsafeCell` (eclipse-zenoh/zenoh#2557, open): rustls
//! does not support that, and with the sites' 1 kHz traffic both ways a router
//! here aborted within seconds ("memory allocation of 140531195911568 bytes
//! failed" inside rustls). `tls/` endpoints are therefore refused. QUIC (quinn)
//! carries the same mutual TLS 1.3 with the same `[zenoh.tls]` files: a `quic/`
//! endpoint is a reliable link (streams), `quic/…?rel=0` a best-effort one (QUIC
//! datagrams), the secure pair of `tcp/` and `udp/`.
//!
//! # Identities
//!
//! A node's identity is the common name (CN) of its certificate, as `teleop
//! certs` issues them: `<cell>-master`, `<cell>-slave`, observers and routers by
//! the names given. Zenoh reads the CN of the peer's certificate on every TLS or
//! QUIC link and matches it against the ACL's `cert_common_names`.
//!
//! # The rules of a cell (default deny)
//!
//! | subject | may send (ingress) | may be sent (egress) |
//! |---|---|---|
//! | master | put `m2s`, `ctrl`, `state/master`; its token `alive/master`; subscriber declarations on `s2m`, `ctrl`; liveliness subscriber and query on `alive/slave`; replies on `alive/master` | put `s2m`, `ctrl`; token `alive/slave`; subscriber declarations on `m2s`, `ctrl`, `state/master`; liveliness subscriber and query on `alive/master`; replies on `alive/slave` |
//! | slave | the mirror image | the mirror image |
//! | observer | subscriber declarations on `state`, `state/master` (exactly: a wildcard such as `teleop/<cell>/**` is refused whole); liveliness subscriber and query on `alive/*` | put `state`, `state/master`; tokens and replies on `alive/*` |
//! | router (of a mesh) | everything under `teleop/**` | everything under `teleop/**` |
//!
//! The declarations and liveliness are what discovery needs: without the
//! subscriber declarations no publication is routed, without the liveliness the
//! sites never see each other, and either way engagement would fail quietly.
//! Zenoh's access control never refuses a session: a denied node stays connected
//! and its messages are dropped (logged by Zenoh at trace level, target
//! `zenoh::net::routing::interceptor::access_control`). What a site can see of
//! it, it counts: the peers connected by identity ([`PeerIdentity`]).

use serde::Deserialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `[zenoh.tls]`: mutual TLS for `quic/` endpoints. All paths are PEM
/// files; relative paths are read from the working directory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSection {
    /// The CA that signed every certificate of the deployment (`ca.pem`).
    pub ca: PathBuf,
    /// This node's certificate (`<name>.pem`).
    pub cert: PathBuf,
    /// Its private key (`<name>.key`, readable by the owner only).
    pub key: PathBuf,
    /// Check that the certificate of the node connected to names the address
    /// dialled (a SAN) [true].
    #[serde(default = "yes")]
    pub verify_name: bool,
}

fn yes() -> bool {
    true
}

/// What a certificate says about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct CertInfo {
    /// Its subject's common name: the identity the ACL sees.
    pub common_name: String,
    /// Not valid before (Unix seconds).
    pub not_before: i64,
    /// Not valid after (Unix seconds).
    pub not_after: i64,
    /// Whether it is a CA certificate.
    pub is_ca: bool,
}

impl CertInfo {
    /// Seconds left until it expires (negative: expired).
    pub fn seconds_left(&self, now_unix: i64) -> i64 {
        self.not_after - now_unix
    }
}

/// Now, in Unix seconds.
pub fn now_unix() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

/// Reads the first certificate of a PEM file.
pub fn read_cert(path: &Path) -> Result<CertInfo, String> {
    let text = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(&text)
        .map_err(|e| format!("{} is not a PEM certificate: {e}", path.display()))?;
    if pem.label != "CERTIFICATE" {
        return Err(format!(
            "{} holds a {:?}, not a CERTIFICATE",
            path.display(),
            pem.label
        ));
    }
    let cert = pem
        .parse_x509()
        .map_err(|e| format!("{}: not an X.509 certificate: {e}", path.display()))?;
    let common_name = cert
        .subject()
        .iter_common_name()
        .next()
        .and_then(|cn| cn.as_str().ok())
        .unwrap_or("")
        .to_string();
    Ok(CertInfo {
        common_name,
        not_before: cert.validity().not_before.timestamp(),
        not_after: cert.validity().not_after.timestamp(),
        is_ca: cert.is_ca(),
    })
}

/// A warning is logged when a certificate has less than this left (s).
pub const EXPIRY_WARNING_S: i64 = 30 * 86_400;

/// The certificates of a `[zenoh.tls]` section, checked.
#[derive(Debug, Clone)]
pub struct TlsCheck {
    /// The node's own certificate.
    pub cert: CertInfo,
    /// The CA's.
    pub ca: CertInfo,
    /// Whether the key file can be read by others than its owner.
    pub key_readable_by_others: bool,
}

impl TlsSection {
    /// Checks that the files exist and parse, and that neither certificate has
    /// expired or is not yet valid; `Err((key, message))` names the key under
    /// `[zenoh.tls]`.
    pub fn check(&self) -> Result<TlsCheck, (String, String)> {
        let now = now_unix();
        let ca = read_cert(&self.ca).map_err(|m| ("zenoh.tls.ca".to_string(), m))?;
        if !ca.is_ca {
            return Err((
                "zenoh.tls.ca".into(),
                format!(
                    "{} (CN {:?}) is not a CA certificate",
                    self.ca.display(),
                    ca.common_name
                ),
            ));
        }
        let cert = read_cert(&self.cert).map_err(|m| ("zenoh.tls.cert".to_string(), m))?;
        for (key, path, c) in [
            ("zenoh.tls.ca", &self.ca, &ca),
            ("zenoh.tls.cert", &self.cert, &cert),
        ] {
            if c.not_after <= now {
                return Err((
                    key.into(),
                    format!(
                        "{} (CN {:?}) expired {} ago: issue a new one (teleop certs)",
                        path.display(),
                        c.common_name,
                        human_duration(now - c.not_after)
                    ),
                ));
            }
            if c.not_before > now {
                return Err((
                    key.into(),
                    format!(
                        "{} (CN {:?}) is not valid for another {} (is this host's clock right?)",
                        path.display(),
                        c.common_name,
                        human_duration(c.not_before - now)
                    ),
                ));
            }
        }
        let key_text = std::fs::read_to_string(&self.key).map_err(|e| {
            (
                "zenoh.tls.key".to_string(),
                format!("cannot read {}: {e}", self.key.display()),
            )
        })?;
        if !key_text.contains("PRIVATE KEY-----") {
            return Err((
                "zenoh.tls.key".into(),
                format!("{} holds no PEM private key", self.key.display()),
            ));
        }
        let key_readable_by_others = key_mode_open(&self.key);
        Ok(TlsCheck {
            cert,
            ca,
            key_readable_by_others,
        })
    }

    /// The `transport/link/tls` keys of the Zenoh configuration: mutual TLS, the
    /// same certificate to listen and to connect.
    pub fn zenoh_json(&self) -> Value {
        let p = |p: &Path| p.display().to_string();
        json!({
            "root_ca_certificate": p(&self.ca),
            "listen_private_key": p(&self.key),
            "listen_certificate": p(&self.cert),
            "connect_private_key": p(&self.key),
            "connect_certificate": p(&self.cert),
            "enable_mtls": true,
            "verify_name_on_connect": self.verify_name,
            "close_link_on_expiration": true,
        })
    }
}

/// Whether a file's mode lets its group or others read it.
fn key_mode_open(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path)
        .map(|m| m.permissions().mode() & 0o077 != 0)
        .unwrap_or(false)
}

/// `3 d 4 h`, `5 h 2 min`, `40 s`.
pub fn human_duration(s: i64) -> String {
    let s = s.max(0);
    if s >= 86_400 {
        format!("{} d {} h", s / 86_400, (s % 86_400) / 3600)
    } else if s >= 3600 {
        format!("{} h {} min", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{} min {} s", s / 60, s % 60)
    } else {
        format!("{s} s")
    }
}

/// Whether a Zenoh endpoint uses an unencrypted transport (`tcp/`, `udp/`).
pub fn is_plain(endpoint: &str) -> bool {
    endpoint.starts_with("tcp/") || endpoint.starts_with("udp/")
}

/// Whether an endpoint's address is on the loopback interface (`127.0.0.0/8`,
/// `::1`, `localhost`).
pub fn is_loopback(endpoint: &str) -> bool {
    let bare = endpoint.split(['?', '#']).next().unwrap_or(endpoint);
    let Some((_, addr)) = bare.split_once('/') else {
        return false;
    };
    let host = match addr.rsplit_once(':') {
        Some((h, _)) => h,
        None => addr,
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host == "localhost" {
        return true;
    }
    host.parse::<std::net::IpAddr>()
        .map(|ip| ip.is_loopback())
        .unwrap_or(false)
}

/// `[zenoh.access]`: who may do what in this site's cell, enforced by the site's
/// own Zenoh session on everything it receives and sends (peer to peer). Through
/// a router, the router enforces it (`teleop router`'s `[[router.cell]]`): a
/// site in client mode sees only the router's identity.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccessSection {
    /// The operator site's certificate CN [`<cell>-master`].
    pub master: Option<String>,
    /// The robot site's [`<cell>-slave`].
    pub slave: Option<String>,
    /// Observers: may read the state keys and the sites' presence, nothing else
    /// [none].
    #[serde(default)]
    pub observers: Vec<String>,
    /// Routers of a mesh (all of `teleop/**`) [none].
    #[serde(default)]
    pub routers: Vec<String>,
}

/// One cell's identities.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellAccess {
    /// The cell.
    pub cell: String,
    /// The master's CN.
    pub master: String,
    /// The slave's CN.
    pub slave: String,
    /// Observers' CNs.
    pub observers: Vec<String>,
}

impl AccessSection {
    /// The identities of `cell` this section names.
    pub fn for_cell(&self, cell: &str) -> CellAccess {
        CellAccess {
            cell: cell.to_string(),
            master: self
                .master
                .clone()
                .unwrap_or_else(|| format!("{cell}-master")),
            slave: self
                .slave
                .clone()
                .unwrap_or_else(|| format!("{cell}-slave")),
            observers: self.observers.clone(),
        }
    }
}

/// The role of a CN in a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerIdentity {
    /// The paired operator site.
    Master,
    /// The paired robot site.
    Slave,
    /// An observer of the cell.
    Observer,
    /// A router.
    Router,
    /// A certificate the cell does not know (its messages are dropped).
    Unknown,
    /// No certificate (a plain link).
    None,
}

impl PeerIdentity {
    /// Label for metrics.
    pub fn as_str(self) -> &'static str {
        match self {
            PeerIdentity::Master => "master",
            PeerIdentity::Slave => "slave",
            PeerIdentity::Observer => "observer",
            PeerIdentity::Router => "router",
            PeerIdentity::Unknown => "unknown",
            PeerIdentity::None => "none",
        }
    }

    /// All labels.
    pub const ALL: [PeerIdentity; 6] = [
        PeerIdentity::Master,
        PeerIdentity::Slave,
        PeerIdentity::Observer,
        PeerIdentity::Router,
        PeerIdentity::Unknown,
        PeerIdentity::None,
    ];
}

impl CellAccess {
    /// What `cn` is in this cell.
    pub fn classify(&self, cn: Option<&str>, routers: &[String]) -> PeerIdentity {
        match cn {
            None => PeerIdentity::None,
            Some(c) if c == self.master => PeerIdentity::Master,
            Some(c) if c == self.slave => PeerIdentity::Slave,
            Some(c) if self.observers.iter().any(|o| o == c) => PeerIdentity::Observer,
            Some(c) if routers.iter().any(|r| r == c) => PeerIdentity::Router,
            Some(_) => PeerIdentity::Unknown,
        }
    }
}

fn rule(id: String, flow: &str, messages: &[&str], keys: Vec<String>) -> Value {
    json!({
        "id": id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    })
}

/// Zenoh's `access_control` section for these cells and mesh routers: default
/// deny, the rules of the table in this module's documentation.
pub fn acl_json(cells: &[CellAccess], routers: &[String]) -> Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for c in cells {
        let k = |s: &str| format!("teleop/{}/{s}", c.cell);
        for (role, me, peer, my_data, peer_data, my_state) in [
            ("master", "master", "slave", "m2s", "s2m", "state/master"),
            ("slave", "slave", "master", "s2m", "m2s", "state"),
        ] {
            let id = |what: &str| format!("{}-{role}-{what}", c.cell);
            let ids = [
                id("in-put"),
                id("in-token"),
                id("in-sub"),
                id("in-lsub"),
                id("out-put"),
                id("out-token"),
                id("out-sub"),
                id("out-lsub"),
            ];
            rules.push(rule(
                ids[0].clone(),
                "ingress",
                &["put"],
                vec![k(my_data), k("ctrl"), k(my_state)],
            ));
            rules.push(rule(
                ids[1].clone(),
                "ingress",
                &["liveliness_token", "reply"],
                vec![k(&format!("alive/{me}"))],
            ));
            rules.push(rule(
                ids[2].clone(),
                "ingress",
                &["declare_subscriber"],
                vec![k(peer_data), k("ctrl")],
            ));
            rules.push(rule(
                ids[3].clone(),
                "ingress",
                &["declare_liveliness_subscriber", "liveliness_query"],
                vec![k(&format!("alive/{peer}"))],
            ));
            rules.push(rule(
                ids[4].clone(),
                "egress",
                &["put"],
                vec![k(peer_data), k("ctrl")],
            ));
            rules.push(rule(
                ids[5].clone(),
                "egress",
                &["liveliness_token", "reply"],
                vec![k(&format!("alive/{peer}"))],
            ));
            rules.push(rule(
                ids[6].clone(),
                "egress",
                &["declare_subscriber"],
                // Its own state too: an observer's subscription must reach the
                // site through a router, or the state is never published to it.
                vec![k(my_data), k("ctrl"), k(my_state)],
            ));
            rules.push(rule(
                ids[7].clone(),
                "egress",
                &["declare_liveliness_subscriber", "liveliness_query"],
                vec![k(&format!("alive/{me}"))],
            ));
            let cn = if role == "master" {
                &c.master
            } else {
                &c.slave
            };
            let sid = format!("{}-{role}", c.cell);
            subjects.push(json!({ "id": sid, "cert_common_names": [cn] }));
            policies.push(json!({ "id": sid, "rules": ids, "subjects": [sid] }));
        }
        if !c.observers.is_empty() {
            let id = |what: &str| format!("{}-observer-{what}", c.cell);
            let ids = [id("in-sub"), id("in-lsub"), id("out-put"), id("out-token")];
            rules.push(rule(
                ids[0].clone(),
                "ingress",
                &["declare_subscriber"],
                vec![k("state"), k("state/master")],
            ));
            rules.push(rule(
                ids[1].clone(),
                "ingress",
                &["declare_liveliness_subscriber", "liveliness_query"],
                vec![k("alive/*")],
            ));
            rules.push(rule(
                ids[2].clone(),
                "egress",
                &["put"],
                vec![k("state"), k("state/master")],
            ));
            rules.push(rule(
                ids[3].clone(),
                "egress",
                &["liveliness_token", "reply"],
                vec![k("alive/*")],
            ));
            let sid = format!("{}-observers", c.cell);
            subjects.push(json!({ "id": sid, "cert_common_names": c.observers }));
            policies.push(json!({ "id": sid, "rules": ids, "subjects": [sid] }));
        }
    }
    if !routers.is_empty() {
        let all = [
            "put",
            "delete",
            "declare_subscriber",
            "query",
            "declare_queryable",
            "reply",
            "liveliness_token",
            "declare_liveliness_subscriber",
            "liveliness_query",
        ];
        rules.push(rule(
            "routers-in".into(),
            "ingress",
            &all,
            vec!["teleop/**".into()],
        ));
        rules.push(rule(
            "routers-out".into(),
            "egress",
            &all,
            vec!["teleop/**".into()],
        ));
        subjects.push(json!({ "id": "routers", "cert_common_names": routers }));
        policies.push(json!({ "id": "routers", "rules": ["routers-in", "routers-out"], "subjects": ["routers"] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_and_plain_endpoints_are_told_apart() {
        for e in [
            "tcp/127.0.0.1:7447",
            "udp/127.0.0.1:7448?prio=1-1;rel=0#exit_on_failure=false",
            "tcp/[::1]:7447",
            "tcp/localhost:7447",
            "udp/127.3.0.1:9",
        ] {
            assert!(is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/10.0.0.2:7447",
            "udp/[::]:7448",
            "tls/example.org:7447",
        ] {
            assert!(!is_loopback(e), "{e}");
        }
        assert!(is_plain("tcp/1.2.3.4:1") && is_plain("udp/1.2.3.4:1"));
        assert!(!is_plain("tls/1.2.3.4:1") && !is_plain("quic/1.2.3.4:1"));
    }

    #[test]
    fn the_acl_denies_by_default_and_names_each_role_once() {
        let a = AccessSection {
            master: None,
            slave: Some("robot-7".into()),
            observers: vec!["ops".into()],
            routers: vec![],
        }
        .for_cell("c1");
        assert_eq!(a.master, "c1-master");
        let v = acl_json(std::slice::from_ref(&a), &["r1".into()]);
        assert_eq!(v["default_permission"], "deny");
        let subjects = v["subjects"].as_array().unwrap();
        assert_eq!(subjects.len(), 4);
        assert_eq!(subjects[1]["cert_common_names"][0], "robot-7");
        // Every policy names rules and subjects that exist.
        let rule_ids: Vec<&str> = v["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        for p in v["policies"].as_array().unwrap() {
            for r in p["rules"].as_array().unwrap() {
                assert!(rule_ids.contains(&r.as_str().unwrap()), "{r}");
            }
        }
        // Zenoh itself accepts it.
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &v.to_string()).unwrap();
        // An observer may not publish anything: no ingress put rule names it.
        let obs_rules: Vec<&Value> = v["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["id"].as_str().unwrap().starts_with("c1-observer"))
            .collect();
        assert!(obs_rules.iter().all(|r| !(r["flows"][0] == "ingress"
            && r["messages"].as_array().unwrap().iter().any(|m| m == "put"))));
        assert_eq!(a.classify(Some("ops"), &[]), PeerIdentity::Observer);
        assert_eq!(a.classify(Some("c1-mastr"), &[]), PeerIdentity::Unknown);
        assert_eq!(a.classify(None, &[]), PeerIdentity::None);
    }
}
