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
    println!(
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
