//! `teleop bench`: in-process speed figures, one JSON line each
//! (`{"name": ..., "ns_per_call": ...}`). Criterion benchmarks in the crates are
//! the reference measurements (BENCHMARKS.md); this command is a quick check on a
//! deployment machine.

use serde_json::json;
use std::hint::black_box;
use std::time::Instant;
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;

/// Median of 7 rounds of `iters` calls, in ns per call.
fn time<F: FnMut(u64)>(iters: u64, mut f: F) -> f64 {
    let mut rounds = [0.0; 7];
    for r in rounds.iter_mut() {
        let t0 = Instant::now();
        for i in 0..iters {
            f(i);
        }
        *r = t0.elapsed().as_nanos() as f64 / iters as f64;
    }
    rounds.sort_by(f64::total_cmp);
    rounds[3]
}

fn print(name: &str, ns: f64) {
    outln!(
        "{}",
        json!({ "name": name, "ns_per_call": (ns * 10.0).round() / 10.0 })
    );
}

/// Times the kinematics of both devices.
pub fn kin() -> anyhow::Result<()> {
    let crs = Crs::default();
    let qs: Vec<[f64; 6]> = (0..64)
        .map(|i| {
            let t = i as f64 * 0.1;
            [
                0.3 * t.sin(),
                0.2 + 0.3 * t.cos(),
                0.4 - 0.2 * t.sin(),
                0.5 * t.cos(),
                0.6 + 0.2 * t.sin(),
                -0.4 * t,
            ]
        })
        .collect();
    let poses: Vec<_> = qs.iter().map(|q| crs.fk(q)).collect();
    let n = 200_000;
    print(
        "crs_fk",
        time(n, |i| {
            black_box(crs.fk(black_box(&qs[(i & 63) as usize])));
        }),
    );
    print(
        "crs_fk_jacobian",
        time(n, |i| {
            black_box(crs.fk_jacobian(black_box(&qs[(i & 63) as usize])));
        }),
    );
    print(
        "crs_ik_all",
        time(n / 4, |i| {
            let _ = black_box(crs.ik(black_box(&poses[(i & 63) as usize]), None));
        }),
    );
    let panto = Pantograph::default();
    let pq: Vec<[f64; 7]> = (0..64)
        .filter_map(|i| {
            let t = i as f64 * 0.1;
            let home = panto.home_pose();
            let p = home
                * teleop_core::kinematics::Pose::translation(t.sin(), t.cos() - 1.0, 0.5 * t.sin());
            panto.ik(&p).ok()
        })
        .collect();
    anyhow::ensure!(
        !pq.is_empty(),
        "no pantograph pose around home is reachable"
    );
    let m = pq.len() as u64;
    print(
        "pantograph_fk_jt",
        time(n / 4, |i| {
            let _ = black_box(panto.fk_jacobian(black_box(&pq[(i % m) as usize])));
        }),
    );
    Ok(())
}

/// `teleop bench record`: what recording costs at 1 kHz. On the loop thread: the
/// pushes a tick makes into the recorder's rings (the snapshot with the
/// controller's inputs and outputs, one datagram out and one in), against the
/// same tick without the recorder's datagram pushes, in the same run, with a
/// consumer draining every 10 ms as the site's async side does. On the recorder
/// thread: JSON encoding, zstd chunks and writing, per tick (its CPU time, and the
/// wall time beside it); and the file size.
pub fn record(out: &std::path::Path) -> anyhow::Result<()> {
    use teleop_shell::queue::{Datagram, DropCounter, push_or_drop};
    use teleop_shell::record::{self, Batch, RecDatagram, RecordSection, Verdict};
    use teleop_shell::snapshot::Snapshot;
    std::fs::create_dir_all(out)?;
    // Ticks that look like a session's: smooth motion, noisy sensors, packets of
    // wire size with their high-entropy floats and CRC.
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let ticks = 30_000u64;
    let mut snaps = Vec::with_capacity(ticks as usize);
    let mut dgrams = Vec::with_capacity(2 * ticks as usize);
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let noise = |r: u64| (r >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        let mut s = Snapshot {
            tick: k,
            t_ns: 1_000_000 * k,
            period_ns: 1_000_000,
            ..Snapshot::default()
        };
        for i in 0..7 {
            s.io.q[i] = 0.3 * (t * (0.5 + i as f64 * 0.1)).sin() + 1e-5 * noise(next());
            s.io.tau[i] = 0.1 * (t * 0.7 + i as f64).cos() + 1e-3 * noise(next());
        }
        for i in 0..6 {
            s.io.wrench[i] = 5.0 * (t * 0.3).sin().max(0.0) + 0.05 * noise(next());
            s.io.out.value[i] = (t + i as f64).sin() + 1e-4 * noise(next());
            s.pose[i] = 30.0 * (t * 0.2 + i as f64).sin();
            s.force[i] = s.io.wrench[i];
        }
        s.io.rx = Some(s.io.out);
        let bytes: Vec<u8> = (0..100).map(|_| next() as u8).collect();
        dgrams.push(RecDatagram {
            tick: k,
            verdict: Verdict::Sent,
            d: Datagram::from_bytes(s.t_ns, &bytes),
        });
        dgrams.push(RecDatagram {
            tick: k,
            verdict: Verdict::Accepted,
            d: Datagram::from_bytes(s.t_ns, &bytes),
        });
        snaps.push(s);
    }

    // 1. The loop's side.
    let loop_cost = |with_record: bool| -> (f64, f64) {
        let (mut sp, mut sc) = teleop_shell::queue::prefaulted(8192, Snapshot::default());
        let (mut dp, mut dc) = teleop_shell::queue::prefaulted(8192, RecDatagram::default());
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let st = stop.clone();
        let drain = std::thread::spawn(move || {
            while !st.load(std::sync::atomic::Ordering::Relaxed) {
                while sc.pop().is_ok() {}
                while dc.pop().is_ok() {}
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        });
        let drops = DropCounter::default();
        let mut ns = Vec::with_capacity(snaps.len());
        let t_tick = std::time::Duration::from_micros(100);
        for (k, s) in snaps.iter().enumerate() {
            let t0 = Instant::now();
            if with_record {
                push_or_drop(&mut dp, dgrams[2 * k], &drops);
                push_or_drop(&mut dp, dgrams[2 * k + 1], &drops);
            }
            push_or_drop(&mut sp, *s, &drops);
            ns.push(t0.elapsed().as_nanos() as f64);
            // Paced (10 kHz), so the drain keeps up as at the sites.
            let until = t0 + t_tick;
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = drain.join();
        ns.sort_by(f64::total_cmp);
        (ns[ns.len() / 2], ns[ns.len() * 99 / 100])
    };
    let (base50, base99) = loop_cost(false);
    let (rec50, rec99) = loop_cost(true);
    let (base50b, base99b) = loop_cost(false);
    outln!(
        "{}",
        json!({"name": "record: loop-side pushes per tick (snapshot + 2 datagrams)", "ns_p50": rec50, "ns_p99": rec99,
               "baseline_without_datagram_pushes_ns_p50": [base50, base50b], "baseline_ns_p99": [base99, base99b],
               "share_of_1ms_budget_p99": (rec99 / 1e6)})
    );

    // 2. The recorder thread.
    let path = out.join("bench-record.mcap");
    let section = RecordSection {
        path: Some(path.display().to_string()),
        ..RecordSection::default()
    };
    let info = record::SessionInfo {
        role: "slave".into(),
        cell: "bench".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        config_file: "bench.toml".into(),
        config: String::new(),
        overrides: String::new(),
        hello: record::HelloInfo {
            scheme: "wave".into(),
            protocol: 1,
            params_hash: "0".into(),
        },
        rate_hz: 1000.0,
        torque_limits: vec![],
        wall_offset_ns: 0,
        file_index: 0,
        boot_id: String::new(),
        host: String::new(),
        driver_clamp: true,
    };
    let mut batches = Vec::new();
    for (i, chunk) in snaps.chunks(10).enumerate() {
        batches.push(Batch {
            snaps: chunk.to_vec(),
            datagrams: dgrams[20 * i..20 * i + 2 * chunk.len()].to_vec(),
            ..Batch::default()
        });
    }
    let (files, wall, cpu) =
        record::write_batches(&section, info, batches).map_err(anyhow::Error::msg)?;
    let bytes: u64 = files
        .iter()
        .map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0))
        .sum();
    // Its CPU time: the work, however loaded the machine is; the wall time beside.
    let us_per_tick = cpu.as_secs_f64() * 1e6 / ticks as f64;
    let wall_us = wall.as_secs_f64() * 1e6 / ticks as f64;
    outln!(
        "{}",
        json!({"name": "record: recorder thread per tick (JSON, zstd chunks, write)", "us_per_tick": (us_per_tick * 100.0).round() / 100.0,
               "wall_us_per_tick": (wall_us * 100.0).round() / 100.0,
               "share_of_one_core": us_per_tick / 1000.0,
               "mb_per_10_min": (bytes as f64 / ticks as f64 * 600_000.0 / 1e6).round(),
               "file": path.display().to_string()})
    );
    Ok(())
}
