//! `teleop router`: the sites as Zenoh clients of a router (each dials out, as
//! behind NAT), on loopback.
//!
//! - following through one router; the router's metrics count the two clients;
//!   killed mid-session, the robot holds and the link is lost; restarted on the
//!   same port, both sites reconnect by themselves and follow again only through
//!   start-up (a new session);
//! - through a mesh of two routers (the robot on one, the operator on the
//!   other), routed by Zenoh itself;
//! - a bad router configuration is a clear error.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn router_toml(dir: &Path, name: &str, listen: u16, connect: Option<u16>, metrics: u16) -> String {
    let connect = connect.map_or(String::new(), |c| {
        format!("connect = [\"tcp/127.0.0.1:{c}\"]\n")
    });
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "[router]\nmetrics = \"127.0.0.1:{metrics}\"\n\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{listen}\"]\n{connect}"
        ),
    )
    .unwrap();
    p.display().to_string()
}

/// The pair's configs made clients of `router_port` (master) and `slave_router`.
fn as_clients(p: &Pair, master_router: u16, slave_router: u16) {
    for (cfg, port) in [(&p.master_cfg, master_router), (&p.slave_cfg, slave_router)] {
        let text = std::fs::read_to_string(cfg).unwrap();
        let mut out = String::new();
        let mut in_zenoh = false;
        for line in text.lines() {
            if line.starts_with('[') {
                in_zenoh = line == "[zenoh]";
                out.push_str(line);
                out.push('\n');
                if in_zenoh {
                    out.push_str(&format!(
                        "mode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\ndata_link = \"any\"\n"
                    ));
                }
                continue;
            }
            if !in_zenoh {
                out.push_str(line);
                out.push('\n');
            }
        }
        std::fs::write(cfg, out).unwrap();
    }
}

fn following(port: u16, secs: u64) -> bool {
    wait_metrics(port, Duration::from_secs(secs), |m| {
        metric(m, "teleop_link_state", "") == 1.0
            && metric(m, "teleop_mode", "") == 1.0
            && metric(m, "teleop_packets_accepted_total", "") > 500.0
    })
}

#[test]
fn through_a_router_that_restarts_the_robot_holds_and_following_resumes_through_start_up() {
    let _serial = serial();
    let p = pair("router", "wave", "press-and-glide", "");
    let (rport, rmetrics) = (free_tcp(), free_tcp());
    let rcfg = router_toml(&p.dir, "router", rport, None, rmetrics);
    as_clients(&p, rport, rport);
    let router = Proc::spawn(&p.dir, "router", &["router", "--config", &rcfg]);
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(
        following(p.slave_metrics, 40),
        "no following through the router:\nrouter:\n{}\nslave:\n{}",
        router.log_text(),
        slave.log_text()
    );
    assert!(
        wait_metrics(rmetrics, Duration::from_secs(5), |m| {
            metric(m, "teleop_router_transports", "whatami=\"client\"") == 2.0
                && metric(m, "teleop_router_up", "") == 1.0
        }),
        "the router's metrics do not count the two sites"
    );
    let session_before = scrape(p.slave_metrics).unwrap();
    let losses0 = metric(&session_before, "teleop_link_losses_total", "");

    // The router dies: the robot holds (the link lost, start-up), nothing moves.
    router.signal(libc::SIGKILL);
    drop(router);
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(5), |m| {
            metric(m, "teleop_link_state", "") == 3.0
                && metric(m, "teleop_mode", "") == 0.0
                && metric(m, "teleop_link_losses_total", "") > losses0
        }),
        "the slave did not hold when the router went:\n{}",
        slave.log_text()
    );
    // Back on the same port: both sites reconnect by themselves.
    let router = Proc::spawn(&p.dir, "router2", &["router", "--config", &rcfg]);
    assert!(
        following(p.slave_metrics, 40),
        "no following after the router came back:\nrouter:\n{}\nslave:\n{}",
        router.log_text(),
        slave.log_text()
    );
    let log = slave.log_text();
    assert!(
        log.matches("master's hello accepted").count() >= 2,
        "following resumed without a new session's hello:\n{log}"
    );
    let restart = log.rfind("master's hello accepted").unwrap();
    assert!(
        log[restart..].contains("to=\"following\"") || log[restart..].contains("to=following"),
        "no mode change to following after the new session:\n{log}"
    );
    drop(master);
}

#[test]
fn through_a_mesh_of_two_routers_the_sites_follow() {
    let _serial = serial();
    let p = pair("mesh", "kfb", "press-and-glide", "");
    let (a, b) = (free_tcp(), free_tcp());
    let acfg = router_toml(&p.dir, "router-a", a, None, free_tcp());
    let bcfg = router_toml(&p.dir, "router-b", b, Some(a), free_tcp());
    // The robot on router A, the operator on router B.
    as_clients(&p, b, a);
    let ra = Proc::spawn(&p.dir, "router-a", &["router", "--config", &acfg]);
    let rb = Proc::spawn(&p.dir, "router-b", &["router", "--config", &bcfg]);
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(
        following(p.slave_metrics, 40),
        "no following through two routers:\nrouter A:\n{}\nrouter B:\n{}\nslave:\n{}",
        ra.log_text(),
        rb.log_text(),
        slave.log_text()
    );
    drop((master, slave, rb, ra));
}

#[test]
fn a_bad_router_configuration_is_a_clear_error() {
    let dir = tempdir("routerbad");
    for (text, want) in [
        ("[router]\nmetric = \"x\"\n", "router.metric"),
        ("[zenoh]\nlisten = []\n", "needs at least one zenoh.listen"),
        ("[zenoh]\nlisten = [\"bogus\"]\n", "not a Zenoh endpoint"),
        (
            "[router]\nmetrics = \"nowhere\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:1\"]\n",
            "router.metrics",
        ),
    ] {
        let f = dir.join("r.toml");
        std::fs::write(&f, text).unwrap();
        let out = Command::new(TELEOP)
            .args(["router", "--config", f.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{text:?} was accepted");
        assert!(err.contains(want), "{text:?}: {err}");
        assert!(
            err.contains("r.toml"),
            "the error does not name the file: {err}"
        );
    }
    // A value a flag set is named as the flag's, not as a line of the file
    // (which sets the same key).
    let f = dir.join("r.toml");
    std::fs::write(
        &f,
        "[router]\nduration_s = 5.0\n[zenoh]\nlisten = [\"tcp/127.0.0.1:1\"]\n",
    )
    .unwrap();
    let out = Command::new(TELEOP)
        .args([
            "router",
            "--config",
            f.to_str().unwrap(),
            "--duration",
            "1e30",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("`--duration` sets `router.duration_s = 1e30` (over ")
            && err.contains("r.toml"),
        "{err}"
    );
}
