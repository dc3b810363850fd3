//! What must be shown, 1 and 2: the sites as separate processes over Zenoh on
//! loopback (through `teleop netem` on an ideal link), the slave following the
//! master for every scheme and channel; and through a 100 ± 30 ms, 20 % loss
//! link, stable and passive, with the loss in the metrics.

mod common;
use common::*;
use std::time::Duration;

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

#[test]
fn slave_follows_the_master_for_every_scheme_and_channel() {
    let _serial = serial();
    for (scheme, channel) in [
        ("kfb", "plain"),
        ("peb", "plain"),
        ("wave", "plain"),
        ("wave", "csm"),
        ("wave", "wave-integral"),
        ("wave_matrix", "plain"),
        ("tdpa", "plain"),
    ] {
        let (dir, s, text) = demo(
            &format!("follow-{scheme}-{channel}"),
            &[
                "--scheme",
                scheme,
                "--channel",
                channel,
                "--profile",
                "ideal",
                "--duration",
                "9",
            ],
        );
        let following = f(&s, "following_s");
        let rmse = f(&s, "rmse_fk_cm");
        assert!(
            following > 5.0,
            "{scheme}/{channel}: followed only {following} s\n{text}"
        );
        // The press-and-glide task glides the handle about 4 cm along x: the slave
        // must travel with it, and stay within 2 cm RMS of it (PEB drifts most,
        // 1.3 cm here, as the thesis found), 2.5 cm for the wave schemes over the
        // plain channel, whose drift varies most from run to run (waves 1.24-2.25
        // cm over thirteen runs on this machine; the wave matrix, the same law in
        // n-DOF form, 1.23 cm on a quiet machine and 2.02 cm once on a loaded one,
        // where 0.8-1 % of the datagrams were lost on the ideal link, 42 ticks missed).
        let rows = teleop_shell::series::read(&dir.join("slave-series.csv")).unwrap();
        let xs: Vec<f64> = rows
            .iter()
            .filter(|r| r.following)
            .map(|r| r.pose[0])
            .collect();
        let travel = xs.iter().cloned().fold(f64::MIN, f64::max)
            - xs.iter().cloned().fold(f64::MAX, f64::min);
        assert!(
            travel > 2.0,
            "{scheme}/{channel}: the slave travelled {travel} cm in x\n{text}"
        );
        let bound = if scheme.starts_with("wave") && channel == "plain" {
            2.5
        } else {
            2.0
        };
        assert!(
            rmse < bound,
            "{scheme}/{channel}: FK RMSE {rmse} cm\n{text}"
        );
        assert!(
            f(&s, "contact_s") > 0.5,
            "{scheme}/{channel}: never touched the surface\n{text}"
        );
        // The wave schemes and TDPA keep the channel passive; KFB and PEB do not
        // claim to (they send poses, velocities and forces, not waves).
        if scheme.starts_with("wave") || scheme == "tdpa" {
            assert_eq!(s["passive"], true, "{scheme}/{channel}: {text}");
        }
    }
}

#[test]
fn through_100ms_jitter_and_20_percent_loss_the_channel_stays_passive_and_metrics_show_the_loss() {
    let _serial = serial();
    let dir = tempdir("lossy");
    let base = free_tcp().saturating_sub(10).max(20_000);
    let base_s = base.to_string();
    let cell = format!("lossy{}", std::process::id());
    let mut demo = Proc::spawn(
        &dir,
        "demo",
        &[
            "demo",
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
            "--cell",
            &cell,
            "--scheme",
            "wave",
            "--channel",
            "csm",
            "--duration",
            "12",
            "--base-port",
            &base_s,
            "--set",
            "delay={mean_ms=100.0,jitter_ms=30.0,correlation=0.95,distribution=\"normal\",order=\"fifo\"}",
            "--set",
            "loss={model=\"bernoulli\",p=0.2}",
        ],
    );
    // The slave's metrics (base + 4) show the loss while the demo runs.
    let slave_metrics = base + 4;
    let seen = wait_metrics(slave_metrics, Duration::from_secs(40), |m| {
        let lost = metric(m, "teleop_packets_lost_total", "");
        let acc = metric(m, "teleop_packets_accepted_total", "");
        acc > 2000.0 && lost / (lost + acc) > 0.1
    });
    let t0 = std::time::Instant::now();
    while demo.child.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let status = demo.child.try_wait().unwrap();
    let text = demo.log_text();
    assert!(seen, "the slave's metrics never showed the loss\n{text}");
    assert!(status.is_some_and(|s| s.success()), "demo failed\n{text}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    // The relay drops 20 % of the UDP datagrams; the sites count a little less,
    // because until the UDP link's handshake gets through the loss (seconds), the
    // samples ride the delay-only TCP link.
    let loss = f(&s, "loss_m2s");
    assert!((0.10..0.25).contains(&loss), "m→s loss {loss}\n{text}");
    assert!(f(&s, "min_channel_energy_j") >= -1e-9, "S(k) < 0: {s}");
    assert!(f(&s, "following_s") > 3.0, "did not follow: {s}");
    assert!(
        f(&s, "max_contact_force_n") < 60.0,
        "contact force ran away: {s}"
    );
}
