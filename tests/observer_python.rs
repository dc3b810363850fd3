//! A third-party observer: `tests/python/observe_state.py`, written against the
//! README alone with the Python binding of Zenoh (`eclipse-zenoh`, pinned in
//! tests/python/requirements.txt), connects to a running slave as a Zenoh
//! client, decodes `teleop/<cell>/state` and validates every documented field;
//! its figures must agree with the slave's own Prometheus metrics: on a pair of
//! sites over loopback, and on `teleop demo` as a user runs it (its relay between
//! the sites).
//!
//! The interpreter is `$TELEOP_PYTHON`, which `scripts/test` sets to its venv.
//! Without it the test is skipped, or fails when `CI=true`.

mod common;
use common::*;
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const NAME: &str = "pyobs";
/// `[site] state_hz`'s default (the README's "about 100 Hz").
const STATE_HZ: f64 = 100.0;
/// `[loop] rate_hz` of `common::pair`.
const RATE_HZ: f64 = 1000.0;
/// How long the observer collects.
const SECONDS: f64 = 3.0;

/// The Rust zenoh's version, from Cargo.lock.
fn rust_zenoh_version() -> String {
    let lock = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock"))
        .expect("Cargo.lock");
    let at = lock
        .find("\nname = \"zenoh\"\nversion = \"")
        .expect("zenoh in Cargo.lock");
    let rest = &lock[at + "\nname = \"zenoh\"\nversion = \"".len()..];
    rest[..rest.find('"').unwrap()].to_string()
}

fn major_minor(v: &str) -> String {
    v.split('.').take(2).collect::<Vec<_>>().join(".")
}

fn u(v: &Value, path: &str) -> f64 {
    v.pointer(path)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("observer summary has no number at {path}: {v}"))
}

/// `earlier ≤ value ≤ later`: a counter read by the observer between two scrapes.
fn bracketed(what: &str, earlier: f64, value: f64, later: f64, ctx: &str) {
    assert!(
        (earlier..=later).contains(&value),
        "{what}: the observer saw {value}, outside the metrics read before ({earlier}) and after ({later})\n{ctx}"
    );
}

#[test]
fn a_python_zenoh_observer_decodes_the_state_and_agrees_with_the_metrics() {
    let Some(py) = python("observer_python") else {
        return;
    };
    let _serial = serial();
    let p = pair(NAME, "wave", "press-and-glide", "");
    // `pair` names the cell so; the observer connects to the slave's own TCP
    // listen endpoint (a unique loopback port): a peer accepts Zenoh clients.
    let cell = format!("{NAME}{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", p.slave_tcp);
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
    let logs = |extra: &str| {
        format!(
            "--- slave\n{}\n--- master\n{}\n{extra}",
            slave.log_text(),
            master.log_text()
        )
    };
    observe_and_check(
        &py,
        &p.dir,
        &endpoint,
        &cell,
        p.slave_metrics,
        Link::Clean,
        &logs,
    );
    let _ = master.stop();
    let _ = slave.stop();
}

/// The same observer on `teleop demo` as a user runs it (both sites, the relay
/// and its emulated internet link: 40 ms each way, jitter and loss), connected to
/// the robot site's TCP endpoint (`--base-port`).
#[test]
fn a_python_zenoh_observer_of_a_running_demo_agrees_with_its_metrics() {
    let Some(py) = python("observer_python") else {
        return;
    };
    let _serial = serial();
    let dir = tempdir("pydemo");
    let cell = format!("pydemo{}", std::process::id());
    let base = free_tcp();
    let mut cmd = Command::new(TELEOP);
    cmd.env("NO_COLOR", "1");
    let demo = Proc::spawn_with(
        cmd,
        &dir,
        "demo",
        &[
            "demo",
            "--out",
            dir.join("out").to_str().unwrap(),
            "--quiet",
            "--no-record",
            "--cell",
            &cell,
            "--base-port",
            &base.to_string(),
            "--duration",
            "20",
        ],
    );
    let logs = |extra: &str| format!("--- demo\n{}\n{extra}", demo.log_text());
    observe_and_check(
        &py,
        &dir,
        &format!("tcp/127.0.0.1:{base}"),
        &cell,
        // The demo's slave metrics: --base-port + 4.
        base + 4,
        Link::Emulated,
        &logs,
    );
    let _ = demo.stop();
}

/// What the link between the sites is.
#[derive(PartialEq)]
enum Link {
    /// Loopback: engaged throughout, one packet accepted per tick.
    Clean,
    /// Through the demo's relay: it may flip to degraded on a late packet and loses some.
    Emulated,
}

/// Runs the observer on `endpoint` for [`SECONDS`] once the slave (metrics on
/// `metrics_port`) engaged and followed, and checks what it saw against the
/// slave's metrics scraped before and after.
fn observe_and_check(
    py: &str,
    dir: &Path,
    endpoint: &str,
    cell: &str,
    metrics_port: u16,
    link: Link,
    logs: &dyn Fn(&str) -> String,
) {
    let engaged = |m: &[(String, f64)]| {
        metric(m, "teleop_link_state", "") == 1.0 && metric(m, "teleop_mode", "") == 1.0
    };
    assert!(
        wait_metrics(metrics_port, Duration::from_secs(30), engaged),
        "the slave never engaged and followed\n{}",
        logs("")
    );

    let m0 = scrape(metrics_port).expect("slave metrics");
    let t0 = monotonic_ns();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/observe_state.py");
    let seconds = SECONDS.to_string();
    let mut observer = Proc::spawn_with(
        Command::new(py),
        dir,
        "observer",
        &[
            script.to_str().unwrap(),
            endpoint,
            cell,
            "--mode",
            "client",
            "--seconds",
            &seconds,
            "--wait",
            "10",
        ],
    );
    let started = Instant::now();
    let status = loop {
        if let Some(s) = observer.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            started.elapsed() < Duration::from_secs(40),
            "the observer did not finish within 40 s\n{}",
            logs(&format!("--- observer\n{}", observer.log_text()))
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let t1 = monotonic_ns();
    let m1 = scrape(metrics_port).expect("slave metrics after the observer");
    let out = observer.log_text();
    let ctx = logs(&format!("--- observer\n{out}"));
    assert!(status.success(), "the observer failed ({status})\n{ctx}");
    let line = out
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("the observer printed no summary\n{ctx}"));
    let s: Value = serde_json::from_str(line).unwrap();
    let ctx = format!("observer: {line}\n{ctx}");
    println!("observer summary: {line}");

    // The same protocol on both sides: the Python binding's minor version is the
    // Rust zenoh's (and samples arrived at all).
    let rust = rust_zenoh_version();
    let pyv = s["zenoh"].as_str().unwrap_or_default();
    assert_eq!(
        major_minor(pyv),
        major_minor(&rust),
        "eclipse-zenoh {pyv} against Rust zenoh {rust}\n{ctx}"
    );
    assert_eq!(s["ok"], true, "{ctx}");
    assert_eq!(s["key"], format!("teleop/{cell}/state"), "{ctx}");

    // About state_hz samples, for the whole collection.
    let samples = u(&s, "/samples");
    let rate = u(&s, "/rate_hz");
    assert!(
        (0.85 * STATE_HZ * SECONDS..=1.15 * STATE_HZ * SECONDS + 2.0).contains(&samples),
        "{samples} samples in {SECONDS} s at state_hz {STATE_HZ}\n{ctx}"
    );
    assert!(
        (0.85 * STATE_HZ..=1.15 * STATE_HZ).contains(&rate),
        "samples at {rate} Hz, state_hz {STATE_HZ}\n{ctx}"
    );

    // Engaged (or, over the emulated link, degraded for a late packet) and
    // following throughout, in one session, as the metrics say.
    let engaged_samples = s["links"]["engaged"].as_f64().unwrap_or(0.0);
    let up_samples = engaged_samples + s["links"]["degraded"].as_f64().unwrap_or(0.0);
    assert!(
        up_samples == samples
            && (link == Link::Emulated || engaged_samples >= 0.9 * samples)
            && s["links"].get("lost").is_none()
            && s["links"].get("connecting").is_none(),
        "links seen: {}\n{ctx}",
        s["links"]
    );
    if link == Link::Clean {
        assert_eq!(s["last"]["link"], "engaged", "{ctx}");
    }
    assert_eq!(s["last"]["mode"], "following", "{ctx}");
    assert_eq!(s["last"]["estop"], false, "{ctx}");
    assert_eq!(
        s["sessions"].as_array().map(Vec::len),
        Some(1),
        "sessions seen: {}\n{ctx}",
        s["sessions"]
    );
    for m in [&m0, &m1] {
        let state = metric(m, "teleop_link_state", "");
        assert!(
            state == 1.0 || (link == Link::Emulated && state == 2.0),
            "link state {state}\n{ctx}"
        );
        assert_eq!(metric(m, "teleop_mode", ""), 1.0, "{ctx}");
        assert_eq!(metric(m, "teleop_estop_latched", ""), 0.0, "{ctx}");
    }
    assert!(
        s["extra_fields"].as_array().is_some_and(Vec::is_empty),
        "undocumented fields in the state document: {}\n{ctx}",
        s["extra_fields"]
    );

    // The state document and the metrics come from the same snapshots, so every
    // counter the observer saw lies between the scrape before it started and the
    // scrape after it ended.
    for (field, name) in [
        ("accepted", "teleop_packets_accepted_total"),
        ("sent", "teleop_packets_sent_total"),
        ("received", "teleop_packets_received_total"),
        ("lost", "teleop_packets_lost_total"),
        ("refused", "teleop_packets_refused_total"),
    ] {
        let (a, b) = (metric(&m0, name, ""), metric(&m1, name, ""));
        let first = u(&s, &format!("/first/packets/{field}"));
        let last = u(&s, &format!("/last/packets/{field}"));
        bracketed(&format!("packets.{field} (first)"), a, first, b, &ctx);
        bracketed(&format!("packets.{field} (last)"), first, last, b, &ctx);
    }
    bracketed(
        "deadline_misses",
        metric(&m0, "teleop_loop_deadline_misses_total", ""),
        u(&s, "/last/deadline_misses"),
        metric(&m1, "teleop_loop_deadline_misses_total", ""),
        &ctx,
    );

    // The sender's clock is this host's CLOCK_MONOTONIC: the samples were made
    // while the observer ran (the first one's snapshot may predate its
    // subscription by a drain or two), and arrived within that time.
    let (first_t, last_t) = (u(&s, "/first/t_ns"), u(&s, "/last/t_ns"));
    let (t0f, t1f) = (t0 as f64, t1 as f64);
    assert!(
        first_t >= t0f - 50e6 && last_t <= t1f && first_t < last_t,
        "sample times {first_t}..{last_t} ns outside the observer's run {t0}..{t1}\n{ctx}"
    );
    for at in ["/first/arrival_ns", "/last/arrival_ns"] {
        let a = u(&s, at);
        assert!(
            (t0f..=t1f).contains(&a),
            "{at} {a} outside {t0}..{t1}\n{ctx}"
        );
    }

    // Ticks: rate_hz on the sender's clock between the first and the last sample,
    // and, against the loop-period histogram's count (one observation per tick),
    // within what the loop could run between the observer's reads and the scrapes.
    let span_s = (last_t - first_t) * 1e-9;
    let (first_tick, last_tick) = (u(&s, "/first/tick"), u(&s, "/last/tick"));
    let ticks = last_tick - first_tick;
    let expected = RATE_HZ * span_s;
    // A tick that overran past the next release re-anchors the loop to the
    // clock, so the ticks of a stall are not run: only then may the count fall
    // short (a CI run: 2897 ticks in 3.000 s around 3 deadline misses), never
    // below half, and never above.
    let misses = u(&s, "/last/deadline_misses") - u(&s, "/first/deadline_misses");
    assert!(
        ticks <= expected * 1.02 + 2.0
            && if misses > 0.0 {
                ticks >= 0.5 * expected
            } else {
                ticks >= expected * 0.98 - 2.0
            },
        "{ticks} ticks in {span_s:.3} s at rate_hz {RATE_HZ}, {misses} deadline misses between\n{ctx}"
    );
    let count = |m: &[(String, f64)]| {
        metric(m, "teleop_loop_period_seconds_count", "")
            + metric(m, "teleop_snapshot_queue_drops_total", "")
    };
    let (c0, c1) = (count(&m0), count(&m1));
    let drift_ticks = |ns: f64| 1.1 * RATE_HZ * ns * 1e-9 + 20.0;
    assert!(
        c0 <= first_tick + 2.0 && last_tick <= c1 + 2.0,
        "ticks {first_tick}..{last_tick} against the loop's count {c0} before and {c1} after\n{ctx}"
    );
    assert!(
        c1 - last_tick <= drift_ticks(t1f - last_t),
        "the loop ran {} ticks after the last sample, in {:.3} s\n{ctx}",
        c1 - last_tick,
        (t1f - last_t) * 1e-9
    );
    // Accepted packets: one per master tick on a clean loopback link; over the
    // emulated one, those the relay delivered (it loses a few per cent).
    let accepted = u(&s, "/last/packets/accepted") - u(&s, "/first/packets/accepted");
    let low = if link == Link::Clean { 0.95 } else { 0.8 };
    assert!(
        accepted >= low * RATE_HZ * span_s - 20.0 && accepted <= 1.05 * RATE_HZ * span_s + 20.0,
        "{accepted} packets accepted in {span_s:.3} s at {RATE_HZ} Hz\n{ctx}"
    );
    let acc1 = metric(&m1, "teleop_packets_accepted_total", "");
    assert!(
        acc1 - u(&s, "/last/packets/accepted") <= drift_ticks(t1f - last_t),
        "{} packets accepted after the last sample, in {:.3} s\n{ctx}",
        acc1 - u(&s, "/last/packets/accepted"),
        (t1f - last_t) * 1e-9
    );
    // loss is lost / (lost + accepted), as the metrics give it.
    let (lost1, loss) = (
        metric(&m1, "teleop_packets_lost_total", ""),
        u(&s, "/last/loss"),
    );
    let metric_loss = if lost1 + acc1 > 0.0 {
        lost1 / (lost1 + acc1)
    } else {
        0.0
    };
    assert!(
        (loss - metric_loss).abs() <= 0.01,
        "state loss {loss}, metrics {metric_loss}\n{ctx}"
    );

    drop(observer);
}
