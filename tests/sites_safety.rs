//! What must be shown, 4–7: a killed master (the slave holds within 50 ms; a
//! restarted master is followed only after its start-up), the e-stop from either
//! site, hostile packets on the data and control keys, bad configurations; and
//! an outage of the whole path, after which the sites engage again; and the
//! robot site's contact-force guard.

mod common;
use common::*;
use std::time::{Duration, Instant};
use teleop_shell::series;

fn following(port: u16) -> impl Fn(&[(String, f64)]) -> bool {
    let _ = port;
    |m: &[(String, f64)]| metric(m, "teleop_mode", "") == 1.0
}

#[test]
fn killed_master_the_slave_holds_within_50_ms_and_resumes_only_after_start_up() {
    let _serial = serial();
    let p = pair("kill", "wave", "free-sinusoid", "");
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    let mut master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(
        wait_metrics(
            p.slave_metrics,
            Duration::from_secs(30),
            following(p.slave_metrics)
        ),
        "the slave never followed\n{}\n{}",
        slave.log_text(),
        master.log_text()
    );
    std::thread::sleep(Duration::from_millis(1500));
    let t_kill = monotonic_ns();
    master.signal(libc::SIGKILL);
    let _ = master.child.wait();
    // The slave holds (not following) within 50 ms of the kill, and stays holding.
    std::thread::sleep(Duration::from_millis(1500));
    let master2 = Proc::spawn(
        &p.dir,
        "master2",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(30), |m| {
            metric(m, "teleop_mode", "") == 1.0 && metric(m, "teleop_link_state", "") == 1.0
        }),
        "the slave never followed the restarted master\n{}",
        slave.log_text()
    );
    std::thread::sleep(Duration::from_millis(500));
    let slave_log = slave.stop();
    let _ = master2.stop();
    let rows = series::read(&p.dir.join("slave.csv")).unwrap();
    let after: Vec<_> = rows.iter().filter(|r| r.t_ns > t_kill).collect();
    let first_hold = after
        .iter()
        .find(|r| !r.following)
        .expect("the slave never stopped following");
    let latency_ms = (first_hold.t_ns - t_kill) as f64 * 1e-6;
    assert!(
        latency_ms <= 50.0,
        "the slave held {latency_ms:.1} ms after the kill\n{slave_log}"
    );
    // It resumed only after the new master's start-up: between the kill and the
    // resume there is a stretch of not following of at least the operator's
    // button press (the restarted master starts with the button held 1.5 s).
    let resume = after
        .iter()
        .skip_while(|r| r.following)
        .find(|r| r.following)
        .expect("no resume");
    let gap_s = (resume.t_ns - first_hold.t_ns) as f64 * 1e-9;
    assert!(
        gap_s > 1.5,
        "resumed {gap_s:.2} s after holding: without a start-up?"
    );
    assert!(slave_log.contains("master's hello accepted"), "{slave_log}");
}

/// A robot site that listens on UDP needs a best-effort link for its data
/// (`zenoh.data_link = "auto"`). Alone, with no peer, it says nothing about UDP
/// (there is no link to miss); an operator site that dials TCP only gives it a
/// reliable link and no UDP one: its data are held back and counted, never sent
/// on TCP, it says so once (after two handshake timeouts, at least 1 s), and it
/// does not follow.
#[test]
fn a_peer_on_the_reliable_link_alone_gets_no_data_and_the_site_says_why() {
    let _serial = serial();
    // A 0.5 s handshake timeout: the warning comes after 1 s.
    let p = pair("tcponly", "wave", "free-sinusoid", "open_timeout_ms = 500");
    let cfg = std::fs::read_to_string(&p.master_cfg).unwrap();
    let tcp_only = format!("connect = [\"tcp/127.0.0.1:{}\"]", p.slave_tcp);
    let cfg: String = cfg
        .lines()
        .map(|l| {
            if l.starts_with("connect = ") {
                tcp_only.clone()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(cfg.contains(&tcp_only), "{cfg}");
    std::fs::write(&p.master_cfg, cfg).unwrap();
    const WARNING: &str = "the data are held back rather than sent on the reliable link";
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(20), |_| true),
        "the slave never served its metrics\n{}",
        slave.log_text()
    );
    // Alone for 2.5 s: more than the 1 s after which a missing UDP link is said.
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        !slave.log_text().contains(WARNING),
        "a missing UDP link was reported with no peer at all:\n{}",
        slave.log_text()
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) && !slave.log_text().contains(WARNING) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        slave.log_text().contains(WARNING),
        "the slave never said its data had no UDP link:\n{}\n{}",
        slave.log_text(),
        master.log_text()
    );
    std::thread::sleep(Duration::from_millis(1000));
    let m = scrape(p.slave_metrics).unwrap();
    assert_eq!(metric(&m, "teleop_data_link_up", ""), 0.0);
    assert!(
        metric(&m, "teleop_data_held_back_total", "") > 100.0,
        "the slave's data were not held back: {}",
        metric(&m, "teleop_data_held_back_total", "")
    );
    assert_ne!(
        metric(&m, "teleop_mode", ""),
        1.0,
        "the slave follows over TCP"
    );
    let slave_log = slave.stop();
    let _ = master.stop();
    assert_eq!(
        slave_log.matches(WARNING).count(),
        1,
        "said more than once within 10 s:\n{slave_log}"
    );
}

/// The whole path between the sites goes (the relay killed: both its TCP and
/// its UDP path) and comes back 2 s later. Zenoh closes the transport, and would
/// dial both links again at once; a transport that opened on the lossy UDP link
/// lost its declarations there (the peer's liveliness token, its subscriptions)
/// and the sites never engaged again (5 of 8 such outages, `internet` profile and
/// `lossy-ci`). The operator site reopens its session, the reliable link first.
#[test]
fn after_an_outage_of_the_whole_path_the_sites_engage_and_follow_again() {
    let _serial = serial();
    let p = pair("outage", "wave", "free-sinusoid", "");
    let (rt, ru) = (free_tcp(), free_udp());
    let relay_metrics = free_tcp();
    let (lt, lu) = (format!("tcp/127.0.0.1:{rt}"), format!("udp/127.0.0.1:{ru}"));
    let (ft, fu) = (
        format!("tcp/127.0.0.1:{}", p.slave_tcp),
        format!("udp/127.0.0.1:{}", p.slave_udp),
    );
    let rm = format!("127.0.0.1:{relay_metrics}");
    let relay_args = [
        "netem",
        "--listen",
        &lt,
        "--forward",
        &ft,
        "--listen",
        &lu,
        "--forward",
        &fu,
        "--profile",
        "internet",
        "--metrics",
        &rm,
    ];
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    let mut relay = Proc::spawn(&p.dir, "relay", &relay_args);
    assert!(
        wait_metrics(relay_metrics, Duration::from_secs(10), |_| true),
        "the relay never served its metrics\n{}",
        relay.log_text()
    );
    let udp = format!(
        "udp/127.0.0.1:{ru}?prio=1-1;rel=0#exit_on_failure=false;retry_period_init_ms=200;retry_period_max_ms=1000"
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &[
            "master",
            "--config",
            p.master_cfg.to_str().unwrap(),
            "--connect",
            &lt,
            "--connect",
            &udp,
        ],
    );
    let follows = |m: &[(String, f64)]| {
        metric(m, "teleop_mode", "") == 1.0 && metric(m, "teleop_link_state", "") == 1.0
    };
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(30), follows),
        "the slave never followed through the relay\n{}\n{}",
        slave.log_text(),
        master.log_text()
    );
    std::thread::sleep(Duration::from_secs(1));
    relay.signal(libc::SIGKILL);
    let _ = relay.child.wait();
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(1), |m| metric(
            m,
            "teleop_mode",
            ""
        ) != 1.0),
        "the slave still followed with the path gone\n{}",
        slave.log_text()
    );
    let relay2 = Proc::spawn(&p.dir, "relay2", &relay_args);
    let back = wait_metrics(p.slave_metrics, Duration::from_secs(20), follows);
    let reopened = scrape(p.master_metrics)
        .map(|m| metric(&m, "teleop_session_reopened_total", ""))
        .unwrap_or(-1.0);
    let (master_log, slave_log) = (master.stop(), slave.stop());
    let _ = relay2.stop();
    assert!(
        back,
        "the sites never followed again after the path came back\n--- master\n{master_log}\n--- slave\n{slave_log}"
    );
    assert!(
        reopened >= 1.0,
        "the master did not reopen its session ({reopened})\n{master_log}"
    );
    assert!(
        master_log.contains("Zenoh session open again"),
        "{master_log}"
    );
}

#[test]
fn estop_at_either_site_stops_both_and_clearing_needs_each_site() {
    let _serial = serial();
    let p = pair("estop", "wave", "idle", "");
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
    assert!(wait_metrics(
        p.slave_metrics,
        Duration::from_secs(30),
        |m| metric(m, "teleop_mode", "") == 1.0
    ));
    let latched = |m: &[(String, f64)]| metric(m, "teleop_estop_latched", "") == 1.0;
    // Pressed at the master: both stop.
    master.signal(libc::SIGUSR1);
    assert!(wait_metrics(
        p.master_metrics,
        Duration::from_secs(3),
        latched
    ));
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(3), latched),
        "the slave did not stop"
    );
    // Clearing at the master alone leaves the slave stopped.
    master.signal(libc::SIGUSR2);
    assert!(wait_metrics(
        p.master_metrics,
        Duration::from_secs(3),
        |m| metric(m, "teleop_estop_latched", "") == 0.0
    ));
    std::thread::sleep(Duration::from_millis(1000));
    let m = scrape(p.slave_metrics).unwrap();
    assert_eq!(
        metric(&m, "teleop_estop_latched", ""),
        1.0,
        "the slave cleared without local action"
    );
    // Cleared at the slave too: both follow again (after the operator's start-up).
    slave.signal(libc::SIGUSR2);
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(15), |m| metric(
            m,
            "teleop_estop_latched",
            ""
        ) == 0.0
            && metric(m, "teleop_mode", "") == 1.0),
        "{}",
        slave.log_text()
    );
    // Pressed at the slave: both stop.
    slave.signal(libc::SIGUSR1);
    assert!(wait_metrics(
        p.slave_metrics,
        Duration::from_secs(3),
        latched
    ));
    assert!(
        wait_metrics(p.master_metrics, Duration::from_secs(3), latched),
        "the master did not stop"
    );
    let _ = (slave.stop(), master.stop());
}

#[test]
fn garbage_replayed_foreign_and_mismatched_packets_are_counted_and_never_move_the_robot() {
    let _serial = serial();
    use teleop_net::wire;
    let p = pair("hostile", "wave", "idle", "");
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
    assert!(wait_metrics(
        p.slave_metrics,
        Duration::from_secs(30),
        |m| metric(m, "teleop_mode", "") == 1.0
    ));
    let cell = std::fs::read_to_string(&p.slave_cfg).unwrap();
    let cell = cell
        .lines()
        .find(|l| l.starts_with("cell"))
        .unwrap()
        .split('"')
        .nth(1)
        .unwrap()
        .to_string();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let before = scrape(p.slave_metrics).unwrap();
    let pose_before = std::fs::metadata(p.dir.join("slave.csv")).is_ok();
    assert!(pose_before);
    rt.block_on(async {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"peer\"").unwrap();
        c.insert_json5(
            "connect/endpoints",
            &format!("[\"tcp/127.0.0.1:{}\"]", p.slave_tcp),
        )
        .unwrap();
        c.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        let z = zenoh::open(c).await.unwrap();
        // The slave's state names its session; a packet of that session with an
        // old index is what a replay looks like to it.
        let sub = z
            .declare_subscriber(format!("teleop/{cell}/state"))
            .await
            .unwrap();
        let state: serde_json::Value = loop {
            let s = sub.recv_async().await.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            if v["link"] == "engaged" {
                break v;
            }
        };
        let session = u64::from_str_radix(state["session"].as_str().unwrap(), 16).unwrap();
        let pkt = wire::Packet {
            header: wire::Header {
                flags: wire::Flags::default(),
                dof: 6,
                session,
                index: 5,
                sent_us: 1,
                echo: None,
            },
            payload: wire::Payload::Wave([0.5; 6]),
        };
        let mut rb = [0u8; wire::MAX_PACKET_LEN];
        let n = wire::encode(&pkt, &mut rb).unwrap();
        let real = rb[..n].to_vec();
        let data = format!("teleop/{cell}/m2s");
        tokio::time::sleep(Duration::from_millis(200)).await;
        for i in 0..50u32 {
            // garbage
            z.put(&data, vec![0xAB; 7 + i as usize]).await.unwrap();
            // a corrupted copy (CRC)
            let mut bad = real.clone();
            bad[50] ^= 0x10;
            z.put(&data, bad).await.unwrap();
            // a replay (stale or duplicate)
            z.put(&data, real.clone()).await.unwrap();
            // another session's packet, well formed
            let mut foreign = pkt;
            foreign.header.session ^= 0xDEAD_BEEF;
            foreign.header.index += 1_000_000;
            let mut buf = [0u8; wire::MAX_PACKET_LEN];
            let n = wire::encode(&foreign, &mut buf).unwrap();
            z.put(&data, buf[..n].to_vec()).await.unwrap();
        }
        // A Hello of another scheme on ctrl.
        let hello = wire::Packet {
            header: wire::Header {
                dof: 6,
                session: 77,
                index: 1,
                ..pkt.header
            },
            payload: wire::Payload::Hello(wire::Hello {
                scheme: 1,
                protocol: wire::PROTOCOL_VERSION,
                params_hash: 5,
            }),
        };
        let mut buf = [0u8; wire::MAX_PACKET_LEN];
        let mut h = hello;
        h.header.echo = None;
        h.header.flags = wire::Flags::default();
        let n = wire::encode(&h, &mut buf).unwrap();
        z.put(format!("teleop/{cell}/ctrl"), buf[..n].to_vec())
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(800)).await;
        z.close().await.unwrap();
    });
    let after = scrape(p.slave_metrics).unwrap();
    let d = |cause: &str| {
        metric(
            &after,
            "teleop_packets_refused_total",
            &format!("cause=\"{cause}\""),
        ) - metric(
            &before,
            "teleop_packets_refused_total",
            &format!("cause=\"{cause}\""),
        )
    };
    assert!(d("malformed") >= 50.0, "malformed {}", d("malformed"));
    assert!(d("crc") + d("malformed") >= 100.0, "crc {}", d("crc"));
    assert!(
        d("wrong_session") >= 50.0,
        "wrong session {}",
        d("wrong_session")
    );
    assert!(
        d("stale") + d("duplicate") >= 50.0,
        "replays {} {}",
        d("stale"),
        d("duplicate")
    );
    assert!(metric(&after, "teleop_hello_refused_total", "mismatch") >= 1.0);
    assert!(
        slave.log_text().contains("refusing the master's hello"),
        "{}",
        slave.log_text()
    );
    let _ = (slave.stop(), master.stop());
    // No motion: the master held still (idle), and so did the arm through all of it.
    let rows = series::read(&p.dir.join("slave.csv")).unwrap();
    let following: Vec<_> = rows.iter().filter(|r| r.following).collect();
    let (lo, hi) = following.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
        (lo.min(r.pose[2]), hi.max(r.pose[2]))
    });
    assert!(following.len() > 1000);
    assert!(hi - lo < 0.2, "the arm moved {} cm in z", hi - lo);
}

fn run_bad(args: &[&str]) -> (i32, String, Duration) {
    let t0 = Instant::now();
    let out = std::process::Command::new(TELEOP)
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).to_string(),
        t0.elapsed(),
    )
}

#[test]
fn bad_configs_fail_fast_with_an_error_naming_file_line_and_key() {
    let _serial = serial();
    let dir = tempdir("badcfg");
    // Each file is refused with its own place: an unknown key, an
    // out-of-range rate, and a supervisor's and a scheme's value out of range
    // at their own key and line (not the section's header).
    for (name, site, text, says) in [
        (
            "unknown.toml",
            "slave",
            "[site]\ncell = \"x\"\ngian = 3\n\n[scheme]\nkind = \"wave\"\n",
            "unknown.toml:3:1: key `site.gian`: unknown field `gian`",
        ),
        (
            "rate.toml",
            "master",
            "[loop]\nrate_hz = 50000\n\n[scheme]\nkind = \"wave\"\n",
            "rate.toml:2: key `loop.rate_hz`",
        ),
        (
            "sup.toml",
            "slave",
            "[scheme]\nkind = \"wave\"\n\n[supervisor]\nforce_scale = 0.25\ncontact_force_max_n = -4.0\n",
            "sup.toml:6: key `supervisor.contact_force_max_n`: invalid value: supervisor.contact_force_max_n = -4 is invalid (positive)",
        ),
        (
            "gain.toml",
            "master",
            "[scheme]\nkind = \"peb\"\nki = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]\n",
            "gain.toml:3: key `scheme.ki`: invalid value: peb.ki[2] = -1 is invalid",
        ),
    ] {
        let file = dir.join(name);
        std::fs::write(&file, text).unwrap();
        let (code, err, _) = run_bad(&[site, "--config", file.to_str().unwrap()]);
        assert_ne!(code, 0, "{name}");
        assert!(err.contains(says), "{name}: {err}");
    }

    // A value a flag set is the flag's, not the line of the file setting the key.
    let dur = dir.join("dur.toml");
    std::fs::write(
        &dur,
        "[site]\nduration_s = 5.0\n\n[scheme]\nkind = \"wave\"\n",
    )
    .unwrap();
    let (code, err, _) = run_bad(&[
        "slave",
        "--config",
        dur.to_str().unwrap(),
        "--duration",
        "1e30",
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("`--duration` sets `site.duration_s = 1e30` (over ")
            && err.contains("dur.toml"),
        "{err}"
    );
    // The relay's flags likewise, before it binds anything.
    let relay = |flag: &str, v: &str| {
        run_bad(&[
            "netem",
            "--listen",
            "udp/127.0.0.1:0",
            "--forward",
            "udp/127.0.0.1:9",
            flag,
            v,
        ])
    };
    for (flag, v, says) in [
        ("--duration", "1e30", "--duration must be in (0, 1e7] s"),
        (
            "--udp-idle-s",
            "0.5",
            "--udp-idle-s must be in [1, 1e7] s, got 0.5",
        ),
        (
            "--udp-idle-s",
            "NaN",
            "--udp-idle-s must be in [1, 1e7] s, got NaN",
        ),
    ] {
        let (code, err, _) = relay(flag, v);
        assert_ne!(code, 0, "{flag} {v}");
        assert!(err.contains(says), "{flag} {v}: {err}");
    }

    let unreachable = dir.join("unreachable.toml");
    let port = free_tcp();
    std::fs::write(
        &unreachable,
        format!("[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\nconnect_timeout_ms = 1500\n\n[scheme]\nkind = \"wave\"\n"),
    )
    .unwrap();
    let (code, err, took) = run_bad(&["master", "--config", unreachable.to_str().unwrap()]);
    assert_ne!(code, 0, "{err}");
    assert!(err.contains(&port.to_string()), "{err}");
    assert!(took < Duration::from_secs(10), "took {took:?}");

    let (code, err, _) = run_bad(&["demo", "--scheme", "kfb", "--channel", "csm"]);
    assert_ne!(code, 0);
    assert!(err.contains("--channel csm"), "{err}");
}

/// The robot site enforces `[supervisor] contact_force_max_n` whatever the
/// operator commands: the demo's press on the stiff surface (about 6 N under
/// waves) against a 3 N limit trips the guard, counted in
/// `teleop_safety_events_total{event="force_limit"}`; the arm yields, then
/// holds and does not follow again while the operator keeps following without
/// a new start-up; the robot's site says so, and the operator's site, 2 s
/// later, that the robot does not follow; the scripted operator answers that
/// warning with a start-up (button pressed and released), and only then does
/// the robot follow again.
#[test]
fn the_robot_site_yields_at_its_contact_force_limit_and_follows_again_after_the_start_up() {
    let _serial = serial();
    let p = pair(
        "forceguard",
        "wave",
        "press-and-glide",
        "\n[environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]\nstiffness_n_per_m = 30000.0\n",
    );
    let cfg = std::fs::read_to_string(&p.slave_cfg).unwrap();
    let guarded = cfg.replace(
        "[supervisor]\nforce_scale = 0.25\n",
        "[supervisor]\nforce_scale = 0.25\ncontact_force_max_n = 3.0\n",
    );
    assert_ne!(cfg, guarded);
    std::fs::write(&p.slave_cfg, guarded).unwrap();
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
    let tripped = |m: &[(String, f64)]| {
        metric(m, "teleop_safety_events_total", "event=\"force_limit\"") > 0.0
    };
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(40), tripped),
        "the guard never tripped\n{}\n{}",
        slave.log_text(),
        master.log_text()
    );
    // 1.5 s after the trip (the scripted operator answers at 2.5 s) the robot
    // still waits and the operator's site still follows.
    std::thread::sleep(Duration::from_millis(1500));
    let m = scrape(p.master_metrics).expect("master metrics");
    assert_eq!(
        metric(&m, "teleop_mode", ""),
        1.0,
        "the operator's site still follows"
    );
    let s = scrape(p.slave_metrics).expect("slave metrics");
    assert_eq!(
        metric(&s, "teleop_mode", ""),
        0.0,
        "the robot waits for a start-up"
    );
    // The scripted operator answers the site's warning with a start-up, and the
    // robot follows again.
    let following = |m: &[(String, f64)]| metric(m, "teleop_mode", "") == 1.0;
    assert!(
        wait_metrics(p.slave_metrics, Duration::from_secs(10), following),
        "the robot never followed again\n{}\n{}",
        slave.log_text(),
        master.log_text()
    );
    let slave_log = slave.stop();
    let master_log = master.stop();
    // The operator's site, which still followed, said the robot did not.
    assert!(
        master_log.contains("the robot has not followed for 2 s while this site follows"),
        "{master_log}"
    );
    let rows = series::read(&p.dir.join("slave.csv")).unwrap();
    let mrows = series::read(&p.dir.join("master.csv")).unwrap();
    let first_yield = rows
        .iter()
        .position(|r| r.force_limited)
        .expect("no tick force-limited in the series");
    let end_yield = first_yield
        + rows[first_yield..]
            .iter()
            .position(|r| !r.force_limited)
            .expect("the trip never ended");
    let resumed = end_yield
        + rows[end_yield..]
            .iter()
            .position(|r| r.following)
            .expect("the series never follows again");
    let (t_end, t_resumed) = (rows[end_yield].t_ns, rows[resumed].t_ns);
    // Between the trip's end and the resumption the robot held, pressing at
    // most half the limit once the arm settled, and did not follow...
    assert!(
        resumed - end_yield > 1000,
        "{} ticks held",
        resumed - end_yield
    );
    assert!(
        rows[end_yield..resumed].iter().all(|r| !r.force_limited),
        "tripped again while holding"
    );
    let pressed = rows[end_yield..resumed]
        .iter()
        .map(|r| (r.f_env[0].powi(2) + r.f_env[1].powi(2) + r.f_env[2].powi(2)).sqrt())
        .fold(0.0_f64, f64::max);
    assert!(
        pressed < 3.0,
        "{pressed} N pressed after the trip: over the limit"
    );
    // ...until the operator pressed and released the button: the operator's
    // site clutched (did not follow) between the trip and the resumption.
    let clutch: Vec<_> = mrows
        .iter()
        .filter(|r| r.t_ns > t_end && r.t_ns < t_resumed && r.link_up && !r.following)
        .collect();
    assert!(
        clutch.len() > 100,
        "the robot followed again without the operator's start-up ({} clutched ticks before it)",
        clutch.len()
    );
    // The site warns 2 s after the robot's first "not following" (the trip),
    // and the scripted operator answers 0.5 s later.
    let pressed_at = clutch[0].t_ns;
    let t_trip = rows[first_yield].t_ns;
    assert!(
        pressed_at > t_trip + 2_000_000_000,
        "the operator pressed {} ms after the trip, before the warning",
        (pressed_at - t_trip) / 1_000_000
    );
    assert!(
        slave_log
            .matches("contact force over supervisor.contact_force_max_n")
            .count()
            >= 1,
        "{slave_log}"
    );
    // The end of each yield is logged with the peak force, which is at least
    // the force that tripped the guard and over the limit.
    let field = |line: &str, key: &str| -> f64 {
        let at = line
            .find(key)
            .unwrap_or_else(|| panic!("no {key} in {line}"))
            + key.len();
        line[at..]
            .trim_start_matches(['=', '"'])
            .split(|c: char| c != '.' && !c.is_ascii_digit())
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{key} unreadable in {line}"))
    };
    let tripped = slave_log
        .lines()
        .find(|l| l.contains("contact force over supervisor.contact_force_max_n"))
        .map(|l| field(l, "force_n"))
        .unwrap();
    let ended = slave_log
        .lines()
        .find(|l| l.contains("contact-force guard: the yield ended"))
        .unwrap_or_else(|| panic!("the yield's end is not logged\n{slave_log}"));
    let peak = field(ended, "peak_force_n");
    assert!(
        peak > 3.0 && peak >= tripped,
        "peak {peak} N, tripped at {tripped} N: {ended}"
    );
    assert!(field(ended, "yielded_ms") > 0.0, "{ended}");
}
