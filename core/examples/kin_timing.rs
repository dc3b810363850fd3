//! Speed probes for the CRS A465 kinematics.
//!
//! - `kin_timing fk|fkj|ik|sincos`: 100 000 calls, for `valgrind --tool=callgrind`
//!   (instruction counts per call that do not depend on machine load).
//! - `kin_timing time`: wall-clock ns per call of FK, FK + Jacobian and IK (all
//!   solutions), the minimum over 31 rounds: a quick check on a busy machine, where
//!   the minimum is the round least disturbed. Criterion (`core/benches/crs.rs`) is
//!   the reference measurement.
use std::hint::black_box;
use std::time::Instant;
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::trig::sin_cos;

fn min_ns<F: FnMut(usize)>(iters: usize, mut f: F) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..31 {
        let t0 = Instant::now();
        for i in 0..iters {
            f(i);
        }
        best = best.min(t0.elapsed().as_nanos() as f64 / iters as f64);
    }
    best
}

/// As criterion's `iter`: the routine's output is passed to `black_box`.
/// Minimum and median over 31 rounds.
fn min_ns_out<T, F: FnMut(usize) -> T>(iters: usize, mut f: F) -> (f64, f64) {
    let mut rounds = [0.0; 31];
    for r in rounds.iter_mut() {
        let t0 = Instant::now();
        for i in 0..iters {
            black_box(f(i));
        }
        *r = t0.elapsed().as_nanos() as f64 / iters as f64;
    }
    rounds.sort_by(f64::total_cmp);
    (rounds[0], rounds[15])
}

fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let crs = Crs::default();
    if which == "time" {
        let qs: Vec<[f64; 6]> = (0..64)
            .map(|i| {
                let t = i as f64 * 0.37;
                [
                    0.9 * t.sin(),
                    0.6 * t.cos(),
                    0.5 * (1.3 * t).sin(),
                    1.5 * t.cos(),
                    0.3 + 0.5 * t.sin().abs(),
                    -t,
                ]
            })
            .collect();
        let poses: Vec<_> = qs.iter().map(|q| crs.fk(q)).collect();
        let fk = min_ns(20_000, |i| {
            black_box(crs.fk(black_box(&qs[i & 63])));
        });
        let fkj = min_ns(20_000, |i| {
            black_box(crs.fk_jacobian(black_box(&qs[i & 63])));
        });
        let ik = min_ns(2_000, |i| {
            let _ = black_box(crs.ik(black_box(&poses[i & 63]), None));
        });
        println!("fk {fk:.1} ns, fk_jacobian {fkj:.1} ns, ik_all {ik:.1} ns");
        // The output returned through a second `black_box` (one more copy).
        let fk = min_ns_out(20_000, |i| black_box(crs.fk(black_box(&qs[i & 63]))));
        let fkj = min_ns_out(20_000, |i| {
            black_box(crs.fk_jacobian(black_box(&qs[i & 63])))
        });
        let ik = min_ns_out(2_000, |i| {
            black_box(crs.ik(black_box(&poses[i & 63]), None))
        });
        println!(
            "copied out (min / median): fk {:.1} / {:.1} ns, fk_jacobian {:.1} / {:.1} ns, ik_all {:.1} / {:.1} ns",
            fk.0, fk.1, fkj.0, fkj.1, ik.0, ik.1
        );
        return;
    }
    let n = 100_000u64;
    let mut acc = 0.0;
    for i in 0..n {
        let x = i as f64 * 1e-5;
        match which.as_str() {
            "sincos" => {
                let (s, c) = sin_cos(black_box(x));
                acc += s + c;
            }
            "fk" => {
                acc += black_box(crs.fk(black_box(&[x, 0.2, 0.3, 0.4, 0.5, 0.6])))
                    .translation
                    .vector
                    .x
            }
            "fkj" => {
                acc +=
                    black_box(crs.fk_jacobian(black_box(&[x, 0.2, 0.3, 0.4, 0.5, 0.6]))).1[(0, 0)]
            }
            "ik" => {
                acc += black_box(crs.ik(black_box(&crs.fk(&[x, 0.2, 0.3, 0.4, 0.5, 0.6])), None))
                    .map(|s| s.len())
                    .unwrap_or(0) as f64
            }
            _ => acc += x,
        }
    }
    println!("{acc}");
}
