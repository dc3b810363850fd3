//! Mutual TLS and access control, with certificates from `teleop certs`, real
//! `teleop` processes and real Zenoh sessions on loopback (QUIC: Zenoh's
//! `tls/` link is refused, see `teleop_shell::security`).
//!
//! - Peer to peer: the paired sites follow; an observer reads the state keys and
//!   nothing else, and what it publishes never reaches the robot's controller; a
//!   node with a valid certificate of another identity connects, is counted and
//!   named, and is denied (the slave's own log shows Zenoh's denials); a node
//!   without a certificate, one with another CA's and one with an expired
//!   certificate cannot connect; a site given another CA's certificates fails
//!   fast with a clear error; bad security configurations are refused by key.
//! - Through a router with `[[router.cell]]`: the paired sites follow; an
//!   intruding operator site (a valid certificate, the wrong identity) connects
//!   but never moves the robot, the router's log shows the denials, the intruder
//!   counts that it never engaged; an observer reads the state only.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use teleop_shell::net::ZenohSection;
use teleop_shell::security::TlsSection;

const ACL_TRACE: &str = "info,zenoh=warn,zenoh::net::routing::interceptor::access_control=trace";

fn tls(dir: &Path, name: &str) -> TlsSection {
    TlsSection {
        ca: dir.join("ca.pem"),
        cert: dir.join(format!("{name}.pem")),
        key: dir.join(format!("{name}.key")),
        verify_name: true,
    }
}

fn tls_toml(t: &TlsSection) -> String {
    format!(
        "[zenoh.tls]\nca = {:?}\ncert = {:?}\nkey = {:?}\n",
        t.ca.display().to_string(),
        t.cert.display().to_string(),
        t.key.display().to_string()
    )
}

/// A site's config: `[zenoh]` lines, then `[zenoh.tls]` and optional access.
fn site_cfg(
    dir: &Path,
    file: &str,
    role: &str,
    cell: &str,
    metrics: u16,
    zenoh: &str,
    tls: &TlsSection,
) -> PathBuf {
    let dev = if role == "master" {
        "[operator]\npreset = \"press-and-glide\"\n"
    } else {
        ""
    };
    let text = format!(
        "[site]\ncell = {cell:?}\nmetrics = \"127.0.0.1:{metrics}\"\n\n[loop]\nrate_hz = 1000\n\n[scheme]\nkind = \"wave\"\n\n[supervisor]\nforce_scale = 0.25\n\n{dev}\n[zenoh]\n{zenoh}\n\n{}\n",
        tls_toml(tls)
    );
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

fn following(port: u16, secs: u64) -> bool {
    wait_metrics(port, Duration::from_secs(secs), |m| {
        metric(m, "teleop_mode", "") == 1.0
            && metric(m, "teleop_packets_accepted_total", "") > 500.0
    })
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// A raw Zenoh client session with `tls` to `endpoint`.
async fn client(endpoint: &str, tls: Option<TlsSection>) -> Result<zenoh::Session, String> {
    let z = ZenohSection {
        mode: "client".into(),
        connect: vec![endpoint.to_string()],
        connect_timeout_ms: 3000,
        tls,
        ..Default::default()
    };
    z.open().await.map_err(|e| e.to_string())
}

/// Counts what `session` receives on each key of `keys` for `secs`.
async fn listen_counts(session: &zenoh::Session, keys: &[String], secs: f64) -> Vec<u64> {
    let mut subs = Vec::new();
    let mut counts = Vec::new();
    for k in keys {
        let n = Arc::new(AtomicU64::new(0));
        let c = n.clone();
        subs.push(
            session
                .declare_subscriber(k.clone())
                .callback(move |_| {
                    c.fetch_add(1, Ordering::Relaxed);
                })
                .await
                .unwrap(),
        );
        counts.push(n);
    }
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    drop(subs);
    counts.iter().map(|c| c.load(Ordering::Relaxed)).collect()
}

/// An observer's session receives the slave's state (and the master's, with
/// `both`) and nothing on the command, feedback and control keys.
async fn observer_reads_the_state_only(
    obs: &zenoh::Session,
    keys: &teleop_shell::net::CellKeys,
    both: bool,
) {
    let got = listen_counts(
        obs,
        &[
            keys.state.clone(),
            keys.state_master.clone(),
            keys.m2s.clone(),
            keys.s2m.clone(),
            keys.ctrl.clone(),
        ],
        2.0,
    )
    .await;
    assert!(
        got[0] > 20 && (!both || got[1] > 20),
        "the observer reads no state: {got:?}"
    );
    assert_eq!(
        &got[2..],
        &[0, 0, 0],
        "the observer read more than the state: {got:?}"
    );
}

/// The distinct keys `session` receives on `key_expr` for `secs`.
async fn keys_seen(
    session: &zenoh::Session,
    key_expr: &str,
    secs: f64,
) -> std::collections::BTreeSet<String> {
    let seen = Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
    let s2 = seen.clone();
    let sub = session
        .declare_subscriber(key_expr.to_string())
        .callback(move |s| {
            s2.lock().unwrap().insert(s.key_expr().as_str().to_string());
        })
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    drop(sub);
    seen.lock().unwrap().clone()
}

/// The Zenoh id a teleop warning gives for the certificate named `cn`.
fn zid_of(log: &str, cn: &str) -> Option<String> {
    let line = log.lines().find(|l| l.contains(&format!("cn=\"{cn}\"")))?;
    let z = line.split("zid=").nth(1)?;
    Some(
        z.split(|c: char| !c.is_ascii_hexdigit())
            .next()?
            .to_string(),
    )
}

/// Whether Zenoh's access control logged a denial of something `zid` sent.
fn denied(log: &str, zid: &str) -> bool {
    log.lines()
        .any(|l| l.contains(zid) && l.contains("is unauthorized to") && l.contains("(ingress)"))
}

/// Publishes `n` junk datagrams on `key` at 1 kHz.
async fn spam(session: &zenoh::Session, key: &str, n: usize) {
    let p = session.declare_publisher(key.to_string()).await.unwrap();
    for i in 0..n {
        let _ = p.put(vec![0xA5u8 ^ (i as u8); 104]).await;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
}

#[test]
fn peer_to_peer_only_the_paired_identities_act_and_strangers_cannot_connect() {
    let _serial = serial();
    let dir = tempdir("security-p2p");
    let cell = format!("sec{}", std::process::id());
    let pki = dir.join("pki");
    teleop_certs(
        &pki,
        &["--cell", &cell, "--observer", "ops", "--name", "intruder"],
    );
    teleop_certs(
        &pki,
        &["--name", "old", "--days", "1", "--backdate-days", "3"],
    );
    let other = dir.join("other-ca");
    teleop_certs(&other, &["--cell", &cell]);
    // The expired certificate is issued by the same CA.
    let show = Command::new(TELEOP)
        .args(["certs", "--show", pki.join("old.pem").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!show.status.success() && String::from_utf8_lossy(&show.stdout).contains("EXPIRED"));

    let (rel, be, sm, mm) = (free_udp(), free_udp(), free_tcp(), free_tcp());
    let access = "\n[zenoh.access]\nobservers = [\"ops\"]\n";
    let slave_cfg = site_cfg(
        &dir,
        "slave.toml",
        "slave",
        &cell,
        sm,
        &format!(
            "listen = [\"quic/127.0.0.1:{rel}\", \"quic/127.0.0.1:{be}?prio=1-1;rel=0\"]\n{access}"
        ),
        &tls(&pki, &format!("{cell}-slave")),
    );
    let master_zenoh = format!(
        "connect = [\"quic/127.0.0.1:{rel}\", \"quic/127.0.0.1:{be}?prio=1-1;rel=0#exit_on_failure=false\"]"
    );
    let master_cfg = site_cfg(
        &dir,
        "master.toml",
        "master",
        &cell,
        mm,
        &format!("{master_zenoh}\n{access}"),
        &tls(&pki, &format!("{cell}-master")),
    );
    let mut cmd = Command::new(TELEOP);
    cmd.env("RUST_LOG", ACL_TRACE);
    let slave = Proc::spawn_with(
        cmd,
        &dir,
        "slave",
        &["slave", "--config", slave_cfg.to_str().unwrap()],
    );
    let master = Proc::spawn(
        &dir,
        "master",
        &["master", "--config", master_cfg.to_str().unwrap()],
    );
    assert!(
        following(sm, 30),
        "the paired sites do not follow over mutual TLS:\n{}",
        master.log_text()
    );
    // The real-time data ride QUIC datagrams (a best-effort link).
    let m = scrape(sm).unwrap();
    assert_eq!(
        metric(&m, "teleop_data_link_up", ""),
        1.0,
        "no best-effort QUIC link"
    );
    assert!(metric(&m, "teleop_peer_links", "identity=\"master\"") >= 1.0);
    assert!(metric(&m, "teleop_cert_expiry_timestamp_seconds", "") > 1.0e9);
    let refused0 = metric(&m, "teleop_packets_refused_total", "");
    let hello_refused0 = metric(&m, "teleop_hello_refused_total", "");

    let ep = format!("quic/127.0.0.1:{rel}");
    // `teleop watch` as the observer: both sites' state (the master's through the
    // slave) and their presence, over mutual TLS.
    let ops = tls(&pki, "ops");
    let out = Command::new(TELEOP)
        .args([
            "watch",
            "--cell",
            &cell,
            "--connect",
            &ep,
            "--once",
            "--plain",
        ])
        .arg("--ca")
        .arg(&ops.ca)
        .arg("--cert")
        .arg(&ops.cert)
        .arg("--key")
        .arg(&ops.key)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("| slave alive=alive") && stdout.contains("rtt="),
        "teleop watch as the observer: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let keys = teleop_shell::net::CellKeys::new(&cell);
    let r = rt();
    r.block_on(async {
        // The observer: the state, nothing else; what it publishes is dropped.
        let obs = client(&ep, Some(tls(&pki, "ops")))
            .await
            .expect("the observer connects");
        observer_reads_the_state_only(&obs, &keys, false).await;
        // Subscribed to the whole cell it gets no more than the state keys (the
        // wildcard declaration is refused whole: nothing).
        let seen = keys_seen(&obs, &format!("teleop/{cell}/**"), 1.5).await;
        assert!(
            seen.iter()
                .all(|k| k == &keys.state || k == &keys.state_master),
            "the observer read {seen:?}"
        );
        spam(&obs, &keys.m2s, 300).await;
        spam(&obs, &keys.ctrl, 50).await;
        obs.close().await.unwrap();

        // Another identity of the same CA: it connects, and is denied.
        let intruder = client(&ep, Some(tls(&pki, "intruder")))
            .await
            .expect("a valid certificate connects");
        let got = listen_counts(&intruder, &[keys.state.clone(), keys.m2s.clone()], 1.5).await;
        assert_eq!(got, [0, 0], "the intruder read something");
        spam(&intruder, &keys.m2s, 300).await;
        intruder.close().await.unwrap();

        // No certificate, another CA's, an expired one: no session at all.
        let mut no_cert = tls(&pki, "ops");
        no_cert.cert = dir.join("missing.pem");
        let bare = {
            let mut c = zenoh::Config::default();
            c.insert_json5("mode", "\"client\"").unwrap();
            c.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
                .unwrap();
            c.insert_json5("connect/timeout_ms", "3000").unwrap();
            c.insert_json5("connect/exit_on_failure", "true").unwrap();
            c.insert_json5(
                "transport/link/tls/root_ca_certificate",
                &format!("{:?}", pki.join("ca.pem").display().to_string()),
            )
            .unwrap();
            c
        };
        let t0 = Instant::now();
        let r = tokio::time::timeout(Duration::from_secs(10), zenoh::open(bare)).await;
        assert!(
            matches!(r, Ok(Err(_)) | Err(_)),
            "a node without a certificate connected"
        );
        assert!(t0.elapsed() < Duration::from_secs(10));
        for (what, t) in [
            (
                "another CA's certificate",
                tls(&other, &format!("{cell}-master")),
            ),
            ("an expired certificate", tls(&pki, "old")),
        ] {
            let mut c = ZenohSection {
                mode: "client".into(),
                connect: vec![ep.clone()],
                connect_timeout_ms: 3000,
                ..Default::default()
            }
            .to_config()
            .unwrap();
            c.insert_json5("transport/link/tls", &t.zenoh_json().to_string())
                .unwrap();
            let r = tokio::time::timeout(Duration::from_secs(10), zenoh::open(c)).await;
            assert!(
                matches!(r, Ok(Err(_)) | Err(_)),
                "a node with {what} connected"
            );
        }
    });
    // Nothing of it reached the robot's controller; the slave still follows its master.
    std::thread::sleep(Duration::from_millis(500));
    let m = scrape(sm).unwrap();
    assert_eq!(
        metric(&m, "teleop_packets_refused_total", ""),
        refused0,
        "junk reached the slave's receive endpoint"
    );
    assert_eq!(metric(&m, "teleop_hello_refused_total", ""), hello_refused0);
    assert_eq!(
        metric(&m, "teleop_mode", ""),
        1.0,
        "the slave stopped following"
    );
    // The refused handshakes, counted by reason from Zenoh's reports.
    for reason in ["no_certificate", "unknown_ca", "expired"] {
        assert!(
            metric(
                &m,
                "teleop_failed_handshakes_total",
                &format!("reason=\"{reason}\"")
            ) >= 1.0,
            "no failed handshake counted as {reason}"
        );
    }
    assert!(
        metric(&m, "teleop_unknown_identity_total", "") >= 1.0,
        "the intruder was not counted"
    );
    let log = slave.log_text();
    let zid = zid_of(&log, "intruder").unwrap_or_else(|| {
        panic!(
            "the slave did not name the intruder:\n{}",
            &log[..log.len().min(4000)]
        )
    });
    assert!(
        denied(&log, &zid),
        "Zenoh's log on the slave shows no denial for the intruder ({zid})"
    );

    // A site given another CA's certificates fails fast with a clear error.
    let bad = site_cfg(
        &dir,
        "master-other.toml",
        "master",
        &cell,
        free_tcp(),
        &format!(
            "{}\n{access}",
            master_zenoh.replace("#exit_on_failure=false", "")
        ),
        &tls(&other, &format!("{cell}-master")),
    );
    let t0 = Instant::now();
    let out = Command::new(TELEOP)
        .args([
            "master",
            "--config",
            bad.to_str().unwrap(),
            "--duration",
            "5",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a master of another CA ran:\n{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(12),
        "it took {:?} to fail",
        t0.elapsed()
    );
    assert!(
        err.contains("cannot open the Zenoh session") && err.contains("trust"),
        "{err}"
    );
    drop((master, slave));
}

#[test]
fn bad_security_configurations_are_refused_by_key() {
    let dir = tempdir("security-cfg");
    let pki = dir.join("pki");
    teleop_certs(&pki, &["--cell", "c1"]);
    teleop_certs(
        &pki,
        &["--name", "old", "--days", "1", "--backdate-days", "3"],
    );
    let good = tls(&pki, "c1-slave");
    let mut expired = good.clone();
    expired.cert = pki.join("old.pem");
    expired.key = pki.join("old.key");
    let mut not_ca = good.clone();
    not_ca.ca = pki.join("c1-master.pem");
    for (zenoh, t, access, want) in [
        ("listen = [\"tcp/10.1.2.3:7447\"]", None, "", "allow_plain"),
        ("listen = [\"tcp/0.0.0.0:7447\"]", None, "", "zenoh.listen"),
        (
            "listen = [\"tls/127.0.0.1:7447\"]",
            Some(&good),
            "",
            "eclipse-zenoh/zenoh#2557",
        ),
        (
            "listen = [\"quic/127.0.0.1:7447\"]",
            None,
            "",
            "needs [zenoh.tls]",
        ),
        (
            "listen = [\"quic/127.0.0.1:7447\"]",
            Some(&expired),
            "",
            "expired",
        ),
        (
            "listen = [\"quic/127.0.0.1:7447\"]",
            Some(&not_ca),
            "",
            "not a CA certificate",
        ),
        (
            "mode = \"client\"\nconnect = [\"quic/127.0.0.1:7447\"]",
            Some(&good),
            "[zenoh.access]\n",
            "zenoh.access.routers",
        ),
        (
            "listen = [\"tcp/127.0.0.1:7447\"]",
            None,
            "[zenoh.access]\nobservers = []\n",
            "zenoh.access",
        ),
    ] {
        let text = format!(
            "[site]\ncell = \"c1\"\n\n[scheme]\nkind = \"wave\"\n\n[zenoh]\n{zenoh}\n\n{}\n{access}",
            t.map(tls_toml).unwrap_or_default()
        );
        let f = dir.join("slave.toml");
        std::fs::write(&f, text).unwrap();
        let out = Command::new(TELEOP)
            .args(["slave", "--config", f.to_str().unwrap(), "--duration", "1"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{zenoh} {want}: accepted:\n{err}");
        assert!(
            err.contains(want) && err.contains("slave.toml"),
            "{zenoh}: wanted {want:?} and the file in:\n{err}"
        );
    }
    // Allowed explicitly, a plain endpoint off loopback runs, with a warning.
    let f = dir.join("plain.toml");
    let port = free_tcp();
    std::fs::write(
        &f,
        format!("[site]\ncell = \"c1\"\nmetrics = \"127.0.0.1:{}\"\n\n[scheme]\nkind = \"wave\"\n\n[zenoh]\nlisten = [\"tcp/0.0.0.0:{port}\"]\nallow_plain = true\n", free_tcp()),
    )
    .unwrap();
    let out = Command::new(TELEOP)
        .args([
            "slave",
            "--config",
            f.to_str().unwrap(),
            "--duration",
            "0.5",
        ])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("WARN") && err.contains("plain transport off the loopback interface"),
        "{err}"
    );
}

fn router_cfg(dir: &Path, listen: u16, metrics: u16, cell: &str, pki: &Path) -> String {
    let p = dir.join("router.toml");
    std::fs::write(
        &p,
        format!(
            "[router]\nmetrics = \"127.0.0.1:{metrics}\"\n\n[[router.cell]]\nname = {cell:?}\nobservers = [\"ops\"]\n\n[zenoh]\nlisten = [\"quic/127.0.0.1:{listen}\"]\n\n{}",
            tls_toml(&tls(pki, "cloud"))
        ),
    )
    .unwrap();
    p.display().to_string()
}

#[test]
fn through_a_router_an_intruding_operator_never_moves_the_robot() {
    let _serial = serial();
    let dir = tempdir("security-router");
    let cell = format!("secr{}", std::process::id());
    let pki = dir.join("pki");
    teleop_certs(
        &pki,
        &[
            "--cell",
            &cell,
            "--observer",
            "ops",
            "--router",
            "cloud",
            "--name",
            "intruder",
        ],
    );
    let (port, rmetrics, sm, mm, im) = (free_udp(), free_tcp(), free_tcp(), free_tcp(), free_tcp());
    let rcfg = router_cfg(&dir, port, rmetrics, &cell, &pki);
    let client_zenoh =
        format!("mode = \"client\"\nconnect = [\"quic/127.0.0.1:{port}\"]\ndata_link = \"any\"");
    let slave_cfg = site_cfg(
        &dir,
        "slave.toml",
        "slave",
        &cell,
        sm,
        &client_zenoh,
        &tls(&pki, &format!("{cell}-slave")),
    );
    let master_cfg = site_cfg(
        &dir,
        "master.toml",
        "master",
        &cell,
        mm,
        &client_zenoh,
        &tls(&pki, &format!("{cell}-master")),
    );
    let intruder_cfg = site_cfg(
        &dir,
        "intruder.toml",
        "master",
        &cell,
        im,
        &client_zenoh,
        &tls(&pki, "intruder"),
    );
    let mut cmd = Command::new(TELEOP);
    cmd.env("RUST_LOG", ACL_TRACE);
    let router = Proc::spawn_with(cmd, &dir, "router", &["router", "--config", &rcfg]);
    let slave = Proc::spawn(
        &dir,
        "slave",
        &["slave", "--config", slave_cfg.to_str().unwrap()],
    );
    // The intruder first: a valid certificate of the deployment, not the cell's master.
    let intruder = Proc::spawn(
        &dir,
        "intruder",
        &["master", "--config", intruder_cfg.to_str().unwrap()],
    );
    assert!(
        wait_metrics(im, Duration::from_secs(25), |m| metric(
            m,
            "teleop_never_engaged_total",
            ""
        ) >= 1.0),
        "the intruder did not count that it never engaged:\n{}",
        intruder.log_text()
    );
    let m = scrape(sm).unwrap();
    assert_eq!(
        metric(&m, "teleop_packets_accepted_total", ""),
        0.0,
        "the intruder's datagrams reached the robot"
    );
    assert_eq!(
        metric(&m, "teleop_mode", ""),
        0.0,
        "the robot left start-up for the intruder"
    );
    assert_eq!(
        metric(&m, "teleop_hello_refused_total", ""),
        0.0,
        "the intruder's hellos reached the robot"
    );
    let rm = scrape(rmetrics).unwrap();
    assert!(
        metric(&rm, "teleop_router_peer_links", "identity=\"unknown\"") >= 1.0,
        "the router does not count the unknown identity"
    );
    assert!(metric(&rm, "teleop_cert_expiry_timestamp_seconds", "") > 1.0e9);
    let rlog = router.log_text();
    let zid = zid_of(&rlog, "intruder").expect("the router did not warn of the unknown identity");
    assert!(
        denied(&rlog, &zid),
        "the router's log shows no denial for the intruder ({zid})"
    );

    // The paired master engages and the robot follows, the intruder still there.
    let master = Proc::spawn(
        &dir,
        "master",
        &["master", "--config", master_cfg.to_str().unwrap()],
    );
    assert!(
        following(sm, 30),
        "no following through the router with access control:\n{}",
        master.log_text()
    );
    let r = rt();
    r.block_on(async {
        let obs = client(&format!("quic/127.0.0.1:{port}"), Some(tls(&pki, "ops")))
            .await
            .expect("the observer connects");
        let keys = teleop_shell::net::CellKeys::new(&cell);
        observer_reads_the_state_only(&obs, &keys, true).await;
        obs.close().await.unwrap();
    });
    assert_eq!(
        metric(&scrape(sm).unwrap(), "teleop_hello_refused_total", ""),
        0.0
    );
    drop((intruder, master, slave, router));
}

/// Two routers of a mesh, each naming the other in `[router] routers`, over
/// mutual TLS with the cell's access control on both: the robot on one, the
/// operator on the other, routed by Zenoh itself.
#[test]
fn through_a_mesh_of_two_access_controlled_routers_the_sites_follow() {
    let _serial = serial();
    let dir = tempdir("security-mesh");
    let cell = format!("secm{}", std::process::id());
    let pki = dir.join("pki");
    teleop_certs(
        &pki,
        &[
            "--cell", &cell, "--router", "cloud-a", "--router", "cloud-b",
        ],
    );
    let (a, b, sm, mm) = (free_udp(), free_udp(), free_tcp(), free_tcp());
    let mut routers = Vec::new();
    for (name, listen, connect) in [("cloud-a", a, None), ("cloud-b", b, Some(a))] {
        let connect = connect.map_or(String::new(), |c| {
            format!("connect = [\"quic/127.0.0.1:{c}\"]\n")
        });
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(
            &p,
            format!(
                "[router]\nmetrics = \"127.0.0.1:{}\"\nrouters = [\"cloud-a\", \"cloud-b\"]\n\n[[router.cell]]\nname = {cell:?}\n\n[zenoh]\nlisten = [\"quic/127.0.0.1:{listen}\"]\n{connect}\n{}",
                free_tcp(),
                tls_toml(&tls(&pki, name))
            ),
        )
        .unwrap();
        routers.push(Proc::spawn(
            &dir,
            name,
            &["router", "--config", p.to_str().unwrap()],
        ));
    }
    let client = |port: u16| {
        format!("mode = \"client\"\nconnect = [\"quic/127.0.0.1:{port}\"]\ndata_link = \"any\"")
    };
    let slave_cfg = site_cfg(
        &dir,
        "slave.toml",
        "slave",
        &cell,
        sm,
        &client(a),
        &tls(&pki, &format!("{cell}-slave")),
    );
    let master_cfg = site_cfg(
        &dir,
        "master.toml",
        "master",
        &cell,
        mm,
        &client(b),
        &tls(&pki, &format!("{cell}-master")),
    );
    let slave = Proc::spawn(
        &dir,
        "slave",
        &["slave", "--config", slave_cfg.to_str().unwrap()],
    );
    let master = Proc::spawn(
        &dir,
        "master",
        &["master", "--config", master_cfg.to_str().unwrap()],
    );
    assert!(
        following(sm, 40),
        "no following through two access-controlled routers:\n--- router A\n{}\n--- router B\n{}\n--- slave\n{}",
        routers[0].log_text(),
        routers[1].log_text(),
        slave.log_text()
    );
    for r in &routers {
        assert!(
            !r.log_text().contains("no cell names"),
            "a router took the other for a stranger:\n{}",
            r.log_text()
        );
    }
    drop((master, slave, routers));
}
