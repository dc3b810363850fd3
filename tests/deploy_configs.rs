//! The shipped deployment (`deploy/`): the router's and the sites' TOML and the
//! stock zenohd's JSON5 are the ones users install, so they are run here as
//! shipped, with only the host-specific parts replaced (the certificate folder
//! by one `teleop certs` fills, the router's host name by loopback, the ports by
//! free ones, /var/lib/teleop by a temporary folder): the sites follow through
//! the router over mutual TLS with its access control. The zenohd configuration
//! parses as Zenoh's own and carries the same access control `teleop router`
//! makes for the cell.

mod common;
use common::*;
use std::path::Path;
use std::time::Duration;

fn deploy() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy")
}

#[test]
fn the_shipped_router_and_site_configurations_run_as_a_deployment() {
    let _serial = serial();
    let dir = tempdir("deploy");
    let pki = dir.join("certs");
    teleop_certs(
        &pki,
        &["--cell", "lab1", "--observer", "ops", "--router", "cloud"],
    );
    let (zport, rm, mm, sm) = (free_udp(), free_tcp(), free_tcp(), free_tcp());
    let mut files = Vec::new();
    for (name, metrics) in [("router", rm), ("slave", sm), ("master", mm)] {
        let text = std::fs::read_to_string(deploy().join(format!("{name}.toml"))).unwrap();
        let text = text
            .replace("/etc/teleop/certs", pki.to_str().unwrap())
            .replace("/var/lib/teleop", dir.to_str().unwrap())
            .replace("router.example.net:7447", &format!("127.0.0.1:{zport}"))
            .replace("0.0.0.0:7447", &format!("127.0.0.1:{zport}"))
            .replace("127.0.0.1:9200", &format!("127.0.0.1:{rm}"))
            .replace("0.0.0.0:9101", &format!("127.0.0.1:{metrics}"))
            .replace("0.0.0.0:9102", &format!("127.0.0.1:{metrics}"));
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        files.push(f);
    }
    let router = Proc::spawn(
        &dir,
        "router",
        &["router", "--config", files[0].to_str().unwrap()],
    );
    let slave = Proc::spawn(
        &dir,
        "slave",
        &["slave", "--config", files[1].to_str().unwrap()],
    );
    let master = Proc::spawn(
        &dir,
        "master",
        &["master", "--config", files[2].to_str().unwrap()],
    );
    let ok = wait_metrics(sm, Duration::from_secs(40), |m| {
        metric(m, "teleop_mode", "") == 1.0
            && metric(m, "teleop_packets_accepted_total", "") > 1000.0
    });
    assert!(
        ok,
        "the shipped configurations do not follow:\n--- router\n{}\n--- slave\n{}\n--- master\n{}",
        router.log_text(),
        slave.log_text(),
        master.log_text()
    );
    let rlog = router.log_text();
    assert!(rlog.contains("access control on"), "{rlog}");
    assert!(!rlog.contains("WARN"), "the shipped router warns:\n{rlog}");
    for p in [&slave, &master] {
        let log = p.log_text();
        assert!(
            !log.contains("WARN"),
            "a shipped site warns at start:\n{log}"
        );
    }
    drop((master, slave, router));
    // Both recorded to the configured folder.
    for f in ["slave.mcap", "master.mcap"] {
        assert!(dir.join(f).exists(), "no {f}");
    }
}

#[test]
fn the_zenohd_configuration_is_zenohs_own_with_the_cells_access_control() {
    let f = deploy().join("zenohd/router.json5");
    let c = zenoh::Config::from_file(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    assert_eq!(c.get_json("mode").unwrap(), "\"router\"");
    let listen: serde_json::Value =
        serde_json::from_str(&c.get_json("listen/endpoints").unwrap()).unwrap();
    assert!(listen.to_string().contains("quic/"), "{listen}");
    assert_eq!(
        c.get_json("transport/link/tls/enable_mtls").unwrap(),
        "true"
    );
    let acl: serde_json::Value =
        serde_json::from_str(&c.get_json("access_control").unwrap()).unwrap();
    let cell = teleop_shell::security::AccessSection {
        master: None,
        slave: None,
        observers: vec!["ops".into()],
        routers: vec![],
    }
    .for_cell("lab1");
    let want = teleop_shell::security::acl_json(&[cell], &[]);
    // Zenoh fills absent optional fields: compare what both say.
    for key in ["enabled", "default_permission"] {
        assert_eq!(acl[key], want[key], "{key}");
    }
    for (list, id_key) in [("rules", "id"), ("subjects", "id"), ("policies", "id")] {
        let got: Vec<&serde_json::Value> = acl[list].as_array().unwrap().iter().collect();
        let exp = want[list].as_array().unwrap();
        assert_eq!(
            got.len(),
            exp.len(),
            "{list}: {} in the file, {} made by teleop",
            got.len(),
            exp.len()
        );
        for e in exp {
            let g = got
                .iter()
                .find(|g| g[id_key] == e[id_key])
                .unwrap_or_else(|| panic!("{list}: {} missing", e[id_key]));
            for (k, v) in e.as_object().unwrap() {
                assert_eq!(&g[k], v, "{list} {}: {k}", e[id_key]);
            }
        }
    }
}
