//! The monitoring in `deploy/`, against real components: Debian's Prometheus
//! (`promtool` checks the configuration and rules and runs every alert's unit
//! test), and a live Prometheus server with `deploy/prometheus/prometheus.yml`
//! scraping two real sites: both are scraped with plausible values, every query
//! of the Grafana dashboard parses on the live server and names only metrics the
//! sites export, and an e-stop at a site fires its alert.
//!
//! Needs `promtool` and `prometheus` (`scripts/install-deps`, run by `.ci/run`):
//! skipped without them, a failure with `CI=true`.

mod common;
use common::*;
use serde_json::Value;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn deploy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy")
}

fn have_prometheus(test: &str) -> bool {
    let ok = ["promtool", "prometheus"].iter().all(|b| {
        Command::new(b)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if !ok {
        let msg = "promtool and prometheus are not installed (scripts/install-deps installs Debian's prometheus)";
        if std::env::var("CI").as_deref() == Ok("true") {
            panic!("{msg} (CI=true: not skipped)");
        }
        eprintln!("{test} skipped: {msg}");
    }
    ok
}

fn promtool(args: &[&str], dir: &Path) -> String {
    let out = Command::new("promtool")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run promtool");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "promtool {args:?} failed:\n{text}");
    text
}

#[test]
fn promtool_accepts_the_configuration_and_rules_and_every_alert_fires_in_its_test() {
    if !have_prometheus("monitoring") {
        return;
    }
    let dir = deploy().join("prometheus");
    let out = promtool(&["check", "config", "prometheus.yml"], &dir);
    assert!(out.contains("SUCCESS"), "{out}");
    let out = promtool(&["check", "rules", "alerts.yml"], &dir);
    assert!(out.contains("SUCCESS"), "{out}");
    let out = promtool(&["test", "rules", "alerts_test.yml"], &dir);
    assert!(out.contains("SUCCESS"), "{out}");
    // Every alert of alerts.yml has a test that expects it to fire.
    let rules = std::fs::read_to_string(dir.join("alerts.yml")).unwrap();
    let tests = std::fs::read_to_string(dir.join("alerts_test.yml")).unwrap();
    let alerts: Vec<&str> = rules
        .lines()
        .filter_map(|l| l.trim().strip_prefix("- alert: "))
        .collect();
    assert!(alerts.len() >= 6, "{alerts:?}");
    for a in alerts {
        let fires = tests.split("alertname: ").skip(1).any(|rest| {
            rest.starts_with(a) && rest[a.len()..].trim_start().starts_with("exp_alerts:\n")
        });
        assert!(fires, "no test in alerts_test.yml expects {a} to fire");
    }
}

/// `GET path` of `127.0.0.1:port`, the body.
fn http_get(port: u16, path: &str) -> Option<String> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n").ok()?;
    let mut buf = String::new();
    s.read_to_string(&mut buf).ok()?;
    buf.split_once("\r\n\r\n").map(|(_, b)| b.to_string())
}

fn encode(q: &str) -> String {
    q.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// The API's answer to an instant query, `None` while the server is not up.
fn try_query(port: u16, q: &str) -> Option<Value> {
    let body = http_get(port, &format!("/api/v1/query?query={}", encode(q)))?;
    serde_json::from_str(&body).ok()
}

fn query(port: u16, q: &str) -> Value {
    try_query(port, q).unwrap_or_else(|| panic!("no answer from Prometheus to {q}"))
}

/// (site, value) of an instant vector.
fn by_site(v: &Value) -> Vec<(String, f64)> {
    v["data"]["result"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|r| {
                    (
                        r["metric"]["site"].as_str().unwrap_or("").to_string(),
                        r["value"][1]
                            .as_str()
                            .unwrap_or("nan")
                            .parse()
                            .unwrap_or(f64::NAN),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

fn wait<T>(secs: u64, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(secs) {
        if let Some(x) = f() {
            return Some(x);
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    None
}

#[test]
fn a_live_prometheus_scrapes_both_sites_the_dashboard_queries_run_and_an_estop_fires() {
    if !have_prometheus("monitoring") {
        return;
    }
    let _serial = serial();
    let p = pair("prom", "wave", "press-and-glide", "");
    let cell = format!("prom{}", std::process::id());
    // Recording on, as in the demo (the recording's metrics are on the dashboard).
    let (mf, sf) = (p.dir.join("master.mcap"), p.dir.join("slave.mcap"));
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &[
            "slave",
            "--config",
            p.slave_cfg.to_str().unwrap(),
            "--record",
            sf.to_str().unwrap(),
        ],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &[
            "master",
            "--config",
            p.master_cfg.to_str().unwrap(),
            "--record",
            mf.to_str().unwrap(),
        ],
    );
    // Prometheus with the shipped configuration and rules; only the targets are
    // the test's.
    let pdir = p.dir.join("prometheus");
    std::fs::create_dir_all(pdir.join("targets")).unwrap();
    for f in ["prometheus.yml", "alerts.yml"] {
        std::fs::copy(deploy().join("prometheus").join(f), pdir.join(f)).unwrap();
    }
    std::fs::write(
        pdir.join("targets/sites.json"),
        format!(
            "[{{\"targets\": [\"127.0.0.1:{}\", \"127.0.0.1:{}\"]}}]",
            p.master_metrics, p.slave_metrics
        ),
    )
    .unwrap();
    std::fs::write(pdir.join("targets/relays.json"), "[]").unwrap();
    std::fs::write(pdir.join("targets/routers.json"), "[]").unwrap();
    let port = free_tcp();
    let mut cmd = Command::new("prometheus");
    cmd.current_dir(&pdir);
    let prom = Proc::spawn_with(
        cmd,
        &p.dir,
        "prometheus",
        &[
            "--config.file=prometheus.yml",
            &format!("--storage.tsdb.path={}", pdir.join("data").display()),
            &format!("--web.listen-address=127.0.0.1:{port}"),
        ],
    );
    let ctx = || {
        format!(
            "prometheus log:\n{}\nslave log:\n{}",
            prom.log_text(),
            slave.log_text()
        )
    };
    // Both sites scraped, engaged, sending; plausible figures.
    let engaged = wait(60, || {
        let v = by_site(&try_query(
            port,
            &format!("teleop_link_state{{cell=\"{cell}\"}}"),
        )?);
        (v.len() == 2 && v.iter().all(|(_, x)| *x == 1.0)).then_some(v)
    });
    assert!(
        engaged.is_some(),
        "both sites never showed engaged in Prometheus\n{}",
        ctx()
    );
    let up = by_site(&query(port, "up{job=\"teleop-sites\"}"));
    assert_eq!(up.len(), 2, "{up:?}");
    let sent = by_site(&query(
        port,
        &format!("teleop_packets_sent_total{{cell=\"{cell}\"}}"),
    ));
    assert!(
        sent.len() == 2 && sent.iter().all(|(_, x)| *x > 100.0),
        "{sent:?}"
    );
    let rtt = by_site(&query(
        port,
        &format!("teleop_rtt_seconds{{cell=\"{cell}\"}}"),
    ));
    assert!(
        rtt.iter().all(|(_, x)| *x > 0.0 && *x < 0.05),
        "loopback RTT not plausible: {rtt:?}"
    );
    let period = by_site(&query(
        port,
        &format!(
            "histogram_quantile(0.5, sum by (le, site) (rate(teleop_loop_period_seconds_bucket{{cell=\"{cell}\"}}[30s])))"
        ),
    ));
    let period_ok = wait(20, || {
        let v = by_site(&query(
            port,
            &format!(
                "histogram_quantile(0.5, sum by (le, site) (rate(teleop_loop_period_seconds_bucket{{cell=\"{cell}\"}}[30s])))"
            ),
        ));
        (v.len() == 2 && v.iter().all(|(_, x)| (0.0009..=0.0011).contains(x))).then_some(v)
    });
    assert!(
        period_ok.is_some(),
        "loop period p50 not about 1 ms: {period:?}"
    );
    let s = query(
        port,
        &format!("teleop:channel_energy_joules{{cell=\"{cell}\"}}"),
    );
    assert_eq!(
        s["data"]["result"].as_array().map(|a| a.len()),
        Some(1),
        "the recording rule: {s}"
    );

    // The dashboard: every query parses on the live server, and every metric it
    // names is one the sites export (or the recording rule).
    let dash: Value = serde_json::from_str(
        &std::fs::read_to_string(deploy().join("grafana/teleop-cell.json")).unwrap(),
    )
    .unwrap();
    let mut exported: Vec<String> = scrape(p.slave_metrics)
        .unwrap()
        .into_iter()
        .chain(scrape(p.master_metrics).unwrap())
        .map(|(k, _)| k.split('{').next().unwrap().to_string())
        .collect();
    exported.push("teleop:channel_energy_joules".into());
    let mut n = 0;
    for panel in dash["panels"].as_array().unwrap() {
        for t in panel["targets"].as_array().unwrap() {
            let expr = t["expr"].as_str().unwrap().replace("$cell", &cell);
            let r = query(port, &expr);
            assert_eq!(
                r["status"], "success",
                "panel {:?}: {expr}: {r}",
                panel["title"]
            );
            for name in expr
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
                .filter(|w| w.starts_with("teleop"))
            {
                assert!(
                    exported.iter().any(|e| e == name),
                    "panel {:?} names {name}, which the sites do not export",
                    panel["title"]
                );
            }
            n += 1;
        }
    }
    assert!(n >= 14, "only {n} queries in the dashboard");
    let cells = query(port, "group by (cell) (teleop_link_state)");
    assert!(cells.to_string().contains(&cell), "{cells}");

    // An e-stop at the slave latches at both sites: the alert fires for each.
    slave.signal(libc::SIGUSR1);
    let fired = wait(30, || {
        let body = http_get(port, "/api/v1/alerts")?;
        let v: Value = serde_json::from_str(&body).ok()?;
        let sites: Vec<String> = v["data"]["alerts"]
            .as_array()?
            .iter()
            .filter(|a| {
                a["labels"]["alertname"] == "TeleopEstopLatched"
                    && a["labels"]["cell"] == cell.as_str()
                    && a["state"] == "firing"
            })
            .map(|a| a["labels"]["site"].as_str().unwrap_or("").to_string())
            .collect();
        (sites.len() == 2).then_some(sites)
    });
    assert!(
        fired.is_some(),
        "TeleopEstopLatched did not fire for both sites\n{}",
        ctx()
    );
    drop(master);
}
