//! What must be shown, 3: separate hosts (plain UDP, `zenoh.allow_plain`, peer
//! to peer through a lossy relay; and over mutual TLS through a router on a
//! third host, the internet deployment).
//!
//! Peer to peer: Three network namespaces made by the
//! test, each a host with its own addresses: the operator's, the relay's and the
//! robot's, joined by two veth pairs. The operator's and the robot's hosts have no
//! route to each other, so every packet between the sites crosses `teleop netem`
//! on the relay host, with delay and loss. The test removes the namespaces and
//! every process it started, also when it fails. Needs root (`ip netns`): with
//! `CI=true` a missing privilege fails the test, elsewhere it is skipped, saying why.

mod common;
use common::*;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// The namespaces (and with them the veths moved into them), deleted on drop,
/// and any veth still in the root namespace (a set-up that failed half-way).
struct Hosts {
    names: Vec<String>,
    root_veths: Vec<String>,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
        for v in &self.root_veths {
            let _ = Command::new("ip")
                .args(["link", "del", v])
                .stderr(std::process::Stdio::null())
                .status();
        }
    }
}

/// Removes the namespaces of earlier runs of these tests that were killed before
/// they could clean up (`tl<pid>{m,r,s}`, `tq<pid>{m,r,s}` whose process is gone).
fn sweep_stale() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let Some(rest) = name.strip_prefix("tl").or_else(|| name.strip_prefix("tq")) else {
            continue;
        };
        let (digits, role) = rest.split_at(rest.len().saturating_sub(1));
        if !matches!(role, "m" | "r" | "s") || digits.is_empty() {
            continue;
        }
        let Ok(pid) = digits.parse::<u32>() else {
            continue;
        };
        if pid != std::process::id() % 1_000_000 && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = Command::new("ip").args(["netns", "del", name]).status();
        }
    }
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Runs `f` on a thread inside namespace `ns` (a network namespace is per thread).
fn in_netns<T: Send + 'static>(ns: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let path = format!("/var/run/netns/{ns}");
    std::thread::spawn(move || {
        let file = std::fs::File::open(&path).expect("open the namespace");
        // SAFETY: setns on an open namespace file, for this thread only.
        let r = unsafe { libc::setns(file.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(r, 0, "setns {path}: {}", std::io::Error::last_os_error());
        f()
    })
    .join()
    .expect("the namespace thread panicked")
}

/// `teleop ARGS` inside namespace `ns`, killed on drop.
fn spawn_in(ns: &str, dir: &Path, name: &str, args: &[&str]) -> Proc {
    // `ip netns exec` enters the namespace and execs teleop: the child is teleop.
    let mut cmd = Command::new("ip");
    cmd.args(["netns", "exec", ns, TELEOP]);
    Proc::spawn_with(cmd, dir, name, args)
}

/// Makes the three hosts, or says why it cannot.
fn make_hosts(tag: &str) -> Result<Hosts, String> {
    let (m, r, s) = (format!("{tag}m"), format!("{tag}r"), format!("{tag}s"));
    let mut hosts = Hosts {
        names: Vec::new(),
        root_veths: Vec::new(),
    };
    for n in [&m, &r, &s] {
        ip(&["netns", "add", n])?;
        hosts.names.push(n.clone());
        ip(&["-n", n, "link", "set", "lo", "up"])?;
    }
    // operator host ⟷ relay host: 10.201.0.0/24; relay host ⟷ robot host: 10.202.0.0/24.
    for (a, b, ns_a, ns_b, net) in [
        (format!("{tag}ma"), format!("{tag}mb"), &m, &r, "10.201.0"),
        (format!("{tag}sa"), format!("{tag}sb"), &s, &r, "10.202.0"),
    ] {
        ip(&["link", "add", &a, "type", "veth", "peer", "name", &b])?;
        hosts.root_veths.push(a.clone());
        ip(&["link", "set", &a, "netns", ns_a])?;
        ip(&["link", "set", &b, "netns", ns_b])?;
        hosts.root_veths.pop();
        ip(&["-n", ns_a, "addr", "add", &format!("{net}.1/24"), "dev", &a])?;
        ip(&["-n", ns_b, "addr", "add", &format!("{net}.2/24"), "dev", &b])?;
        ip(&["-n", ns_a, "link", "set", &a, "up"])?;
        ip(&["-n", ns_b, "link", "set", &b, "up"])?;
    }
    Ok(hosts)
}

fn site_config(dir: &Path, role: &str, zenoh: &str, extra: &str) -> std::path::PathBuf {
    let text = format!(
        "[site]\ncell = \"hosts\"\nmetrics = \"127.0.0.1:9100\"\nseries = {:?}\n\n[loop]\nrate_hz = 1000\n\n[scheme]\nkind = \"wave\"\n\n[supervisor]\nforce_scale = 0.25\n\n[channel]\nkind = \"csm\"\n\n[zenoh]\n{zenoh}\n\n{extra}\n",
        dir.join(format!("{role}.csv")).display().to_string()
    );
    let p = dir.join(format!("{role}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The three hosts of a test (namespace names `<prefix><pid>{m,r,s}`), or `None`
/// (skipped, saying why) where the privilege is missing and `CI` is not `true`.
fn hosts_or_skip(prefix: &str) -> Option<Hosts> {
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    // Unique per run: namespace and veth names (at most 15 characters).
    let tag = format!("{prefix}{}", std::process::id() % 1_000_000);
    sweep_stale();
    match make_hosts(&tag) {
        Ok(h) => Some(h),
        Err(why) => {
            // Only a missing privilege (or tool) is a reason to skip; any other
            // failure of the set-up is a failure of the test.
            let privilege = why.contains("Operation not permitted")
                || why.contains("Permission denied")
                || why.contains("cannot run ip");
            assert!(
                privilege && !ci,
                "the separate-hosts test cannot make its namespaces{}: {why}",
                if ci { " (CI=true)" } else { "" }
            );
            eprintln!(
                "skipped: cannot make network namespaces here ({why}); run as root, or with CI=true to make this a failure"
            );
            None
        }
    }
}

#[test]
fn the_sites_on_separate_hosts_follow_through_the_relay_host() {
    let _serial = serial();
    let Some(hosts) = hosts_or_skip("tl") else {
        return;
    };
    let (m, r, s) = (&hosts.names[0], &hosts.names[1], &hosts.names[2]);
    let dir = tempdir("hosts");

    // The operator's host has no route to the robot's: the relay is the only path.
    let direct = in_netns(m, || {
        std::net::TcpStream::connect_timeout(
            &"10.202.0.1:7447".parse().unwrap(),
            Duration::from_millis(300),
        )
        .map(|_| ())
        .map_err(|e| e.kind())
    });
    assert_eq!(
        direct,
        Err(std::io::ErrorKind::NetworkUnreachable),
        "the operator host should have no route to the robot host"
    );

    let slave_cfg = site_config(
        &dir,
        "slave",
        "listen = [\"tcp/10.202.0.1:7447\", \"udp/10.202.0.1:7448\"]\nallow_plain = true",
        "[environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]\nstiffness_n_per_m = 30000.0\n",
    );
    let master_cfg = site_config(
        &dir,
        "master",
        "connect = [\"tcp/10.201.0.2:7447\", \"udp/10.201.0.2:7448?prio=1-1;rel=0#exit_on_failure=false;retry_period_init_ms=200;retry_period_max_ms=1000\"]\nconnect_timeout_ms = 10000\nallow_plain = true",
        "[operator]\npreset = \"press-and-glide\"\ndepth_cm = 2.0\n",
    );
    let slave = spawn_in(
        s,
        &dir,
        "slave",
        &[
            "slave",
            "--config",
            slave_cfg.to_str().unwrap(),
            "--duration",
            "16",
        ],
    );
    let relay = spawn_in(
        r,
        &dir,
        "netem",
        &[
            "netem",
            "--listen",
            "udp/10.201.0.2:7448",
            "--forward",
            "udp/10.202.0.1:7448",
            "--listen",
            "tcp/10.201.0.2:7447",
            "--forward",
            "tcp/10.202.0.1:7447",
            "--set",
            "delay.mean_ms=20",
            "--set",
            "loss={model=\"bernoulli\",p=0.05}",
            "--seed",
            "3",
            "--duration",
            "18",
        ],
    );
    // The robot site is up when its metrics answer, on its own host.
    let up = in_netns(s, || wait_metrics(9100, Duration::from_secs(10), |_| true));
    assert!(up, "the robot site did not come up:\n{}", slave.log_text());
    std::thread::sleep(Duration::from_millis(300));
    let master = spawn_in(
        m,
        &dir,
        "master",
        &[
            "master",
            "--config",
            master_cfg.to_str().unwrap(),
            "--duration",
            "12",
        ],
    );
    // Engaged, seen from the robot's own host.
    let engaged = in_netns(s, || {
        wait_metrics(9100, Duration::from_secs(15), |x| {
            matches!(metric(x, "teleop_link_state", "") as i64, 1 | 2)
                && metric(x, "teleop_packets_accepted_total", "") > 500.0
        })
    });
    assert!(
        engaged,
        "the sites did not engage across the hosts:\n--- master\n{}\n--- slave\n{}\n--- relay\n{}",
        master.log_text(),
        slave.log_text(),
        relay.log_text()
    );

    // Each process ends by itself (its --duration).
    let mut procs = [master, slave, relay];
    let t0 = Instant::now();
    for p in procs.iter_mut() {
        loop {
            if let Ok(Some(st)) = p.child.try_wait() {
                assert!(st.success(), "a process failed ({st}):\n{}", p.log_text());
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(40),
                "a process did not end by itself:\n{}",
                p.log_text()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    let [master, slave, relay] = procs;
    let relay_log = relay.log_text();

    // The relay carried both directions of the UDP data, for a client at the
    // operator host's own address, and dropped about 5 %.
    let dirs: Vec<serde_json::Value> = relay_log
        .lines()
        .filter(|l| l.starts_with('{') && l.contains("\"direction\":\"udp"))
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let busy: Vec<&serde_json::Value> = dirs
        .iter()
        .filter(|d| d["delivered"].as_u64().unwrap_or(0) > 5000)
        .collect();
    assert_eq!(
        busy.len(),
        2,
        "expected one busy UDP path each way:\n{relay_log}"
    );
    for d in &busy {
        let name = d["direction"].as_str().unwrap_or("");
        assert!(
            name.contains("10.201.0.1:"),
            "the relay's client is not the operator host: {name}"
        );
        let loss = d["loss_rate"].as_f64().unwrap_or(0.0);
        assert!((0.03..0.07).contains(&loss), "relay loss {loss} on {name}");
    }

    // The robot followed, and the channel stayed passive at every slave tick.
    let ms = teleop_shell::series::read(&dir.join("master.csv")).unwrap();
    let ss = teleop_shell::series::read(&dir.join("slave.csv")).unwrap();
    let following: Vec<_> = ss.iter().filter(|r| r.following).collect();
    assert!(
        following.len() > 5000,
        "followed for {} ticks only\n--- master\n{}\n--- slave\n{}",
        following.len(),
        master.log_text(),
        slave.log_text()
    );
    let xs: Vec<f64> = following.iter().map(|r| r.pose[0]).collect();
    let travel =
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!(travel > 2.0, "the arm travelled {travel} cm in x");
    let mut min_s = 0.0f64;
    for sr in &ss {
        let i = ms.partition_point(|r| r.t_ns <= sr.t_ns);
        if i > 0 {
            min_s = min_s.min(ms[i - 1].port_energy_j - sr.port_energy_j);
        }
    }
    assert!(min_s >= -1e-9, "channel energy went to {min_s} J");
    // The round trip includes the relay's 2 × 20 ms.
    let mut rtts: Vec<u64> = ms.iter().map(|r| r.rtt_us).filter(|&x| x > 0).collect();
    assert!(!rtts.is_empty(), "the master measured no round trip");
    rtts.sort_unstable();
    let rtt = rtts[rtts.len() / 2];
    assert!((40_000..60_000).contains(&rtt), "median RTT {rtt} µs");
    eprintln!(
        "separate hosts: followed {} ticks, travel {travel:.2} cm, min S {min_s:.3e} J, median RTT {rtt} µs, relay loss {:?}",
        following.len(),
        busy.iter()
            .map(|d| d["loss_rate"].as_f64().unwrap_or(0.0))
            .collect::<Vec<_>>()
    );
    drop(hosts);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The internet deployment: the operator's host, a "cloud" host running `teleop
/// router`, the robot's host. Both sites dial out to the router as clients over
/// mutual TLS (QUIC) with certificates from `teleop certs`, and the router's
/// access control names the cell; the operator's uplink crosses `teleop netem`
/// on the operator's own host (delay and loss on the QUIC datagrams). The
/// operator's and the robot's hosts have no route to each other. The router is
/// killed mid-session: the robot holds; it comes back, both sites reconnect by
/// themselves and follow again only through start-up (a new session).
#[test]
fn through_a_cloud_router_over_mutual_tls_the_sites_follow_and_survive_its_restart() {
    let _serial = serial();
    let Some(hosts) = hosts_or_skip("tq") else {
        return;
    };
    let (m, r, s) = (&hosts.names[0], &hosts.names[1], &hosts.names[2]);
    let dir = tempdir("cloud");
    let pki = dir.join("pki");
    teleop_certs(
        &pki,
        &[
            "--cell",
            "cloudcell",
            "--router",
            "cloud",
            "--san",
            "cloud=10.201.0.2,10.202.0.2",
        ],
    );
    let tls = |name: &str| {
        format!(
            "[zenoh.tls]\nca = {:?}\ncert = {:?}\nkey = {:?}\n",
            pki.join("ca.pem").display().to_string(),
            pki.join(format!("{name}.pem")).display().to_string(),
            pki.join(format!("{name}.key")).display().to_string()
        )
    };
    let router_cfg = dir.join("router.toml");
    std::fs::write(
        &router_cfg,
        format!(
            "[router]\nmetrics = \"127.0.0.1:9200\"\n\n[[router.cell]]\nname = \"cloudcell\"\n\n[zenoh]\nlisten = [\"quic/0.0.0.0:7447\"]\n\n{}",
            tls("cloud")
        ),
    )
    .unwrap();
    // An internet link: a watchdog that rides out a retransmission.
    let site = "[site]\ncell = \"cloudcell\"\nwatchdog_ms = 200\ndegraded_ms = 60\n";
    let slave_cfg = site_config(
        &dir,
        "slave",
        "mode = \"client\"\nconnect = [\"quic/10.202.0.2:7447\"]\ndata_link = \"any\"\nconnect_timeout_ms = 10000",
        &format!(
            "{}\n[environment]\nkind = \"free_space\"\n",
            tls("cloudcell-slave")
        ),
    );
    let master_cfg = site_config(
        &dir,
        "master",
        "mode = \"client\"\nconnect = [\"quic/127.0.0.1:7447\"]\ndata_link = \"any\"\nconnect_timeout_ms = 10000",
        &format!(
            "{}\n[operator]\npreset = \"press-and-glide\"\ndepth_cm = 2.0\n",
            tls("cloudcell-master")
        ),
    );
    for cfg in [&slave_cfg, &master_cfg] {
        let text = std::fs::read_to_string(cfg).unwrap();
        let text = text.replacen("[site]\ncell = \"hosts\"\n", site, 1);
        std::fs::write(cfg, text).unwrap();
    }
    let router_args = ["router", "--config", router_cfg.to_str().unwrap()];
    let router = spawn_in(r, &dir, "router", &router_args);
    let relay = spawn_in(
        m,
        &dir,
        "netem",
        &[
            "netem",
            "--listen",
            "udp/127.0.0.1:7447",
            "--forward",
            "udp/10.201.0.2:7447",
            "--set",
            "delay.mean_ms=20",
            "--set",
            "loss={model=\"bernoulli\",p=0.01}",
            "--seed",
            "5",
        ],
    );
    let slave = spawn_in(
        s,
        &dir,
        "slave",
        &["slave", "--config", slave_cfg.to_str().unwrap()],
    );
    let master = spawn_in(
        m,
        &dir,
        "master",
        &["master", "--config", master_cfg.to_str().unwrap()],
    );
    let following = |secs: u64| {
        in_netns(s, move || {
            wait_metrics(9100, Duration::from_secs(secs), |x| {
                metric(x, "teleop_mode", "") == 1.0
                    && metric(x, "teleop_packets_accepted_total", "") > 1000.0
            })
        })
    };
    assert!(
        following(40),
        "no following through the cloud router:\n--- router\n{}\n--- master\n{}\n--- slave\n{}\n--- relay\n{}",
        router.log_text(),
        master.log_text(),
        slave.log_text(),
        relay.log_text()
    );
    let (clients, known) = in_netns(r, || {
        let m = scrape(9200).unwrap_or_default();
        (
            metric(&m, "teleop_router_transports", "whatami=\"client\""),
            metric(&m, "teleop_router_peer_links", "identity=\"known\""),
        )
    });
    assert_eq!(
        (clients, known),
        (2.0, 2.0),
        "the router does not see the two sites by their certificates"
    );
    let rtt = in_netns(m, || {
        let m = scrape(9100).unwrap_or_default();
        metric(&m, "teleop_rtt_seconds", "")
    });
    assert!(
        rtt > 0.035,
        "the round trip {rtt} s does not include the uplink's 2 × 20 ms"
    );
    eprintln!(
        "cloud router: following, RTT {:.1} ms over the 20 ms uplink relay, 1 % loss",
        rtt * 1e3
    );
    let losses0 = in_netns(s, || {
        metric(
            &scrape(9100).unwrap_or_default(),
            "teleop_link_losses_total",
            "",
        )
    });

    // The cloud host's router dies: the robot holds.
    router.signal(libc::SIGKILL);
    drop(router);
    let held = in_netns(s, move || {
        wait_metrics(9100, Duration::from_secs(10), |x| {
            metric(x, "teleop_mode", "") == 0.0
                && metric(x, "teleop_link_losses_total", "") > losses0
        })
    });
    assert!(
        held,
        "the robot did not hold when the router went:\n{}",
        slave.log_text()
    );
    let router = spawn_in(r, &dir, "router2", &router_args);
    assert!(
        following(60),
        "no following after the router came back:\n--- router\n{}\n--- master\n{}\n--- slave\n{}",
        router.log_text(),
        master.log_text(),
        slave.log_text()
    );
    let log = slave.log_text();
    assert!(
        log.matches("master's hello accepted").count() >= 2,
        "following resumed without a new session:\n{log}"
    );
    let restart = log.rfind("master's hello accepted").unwrap();
    assert!(
        log[restart..].contains("to=\"following\""),
        "no start-up after the new session:\n{log}"
    );
    drop((master, slave, relay, router));
    drop(hosts);
    let _ = std::fs::remove_dir_all(&dir);
}
