//! CRS A465 kinematics speed, with rs-opw-kinematics (a closed-form solver for the
//! same arm family) measured in the same run as the baseline.
//! Run: `cargo bench -p teleop-core --bench crs`.

use criterion::{Criterion, criterion_group, criterion_main};
use rs_opw_kinematics::kinematic_traits::Kinematics;
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use std::f64::consts::PI;
use std::hint::black_box;
use teleop_core::kinematics::crs::Crs;

fn joints() -> Vec<[f64; 6]> {
    (0..64)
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
        .collect()
}

fn bench(c: &mut Criterion) {
    let crs = Crs::default();
    let opw = OPWKinematics::new(Parameters {
        a1: 0.0,
        a2: 0.0,
        b: 0.0,
        c1: 33.02,
        c2: 30.48,
        c3: 33.02,
        c4: 12.7,
        offsets: [0.0, 0.0, -PI / 2.0, 0.0, 0.0, 0.0],
        sign_corrections: [1; 6],
        dof: 6,
    });
    let qs = joints();
    let poses: Vec<_> = qs.iter().map(|q| crs.fk(q)).collect();
    let opw_poses: Vec<_> = qs.iter().map(|q| opw.forward(q)).collect();

    // `b.iter` passes each routine's output through `black_box` itself; a second
    // `black_box` around it would copy the (up to 384-byte) result once more per
    // call, a cost of the harness rather than of the kinematics.
    let mut g = c.benchmark_group("crs");
    let mut i = 0usize;
    g.bench_function("fk/teleop", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            crs.fk(black_box(&qs[i]))
        })
    });
    g.bench_function("fk/rs-opw-kinematics", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            opw.forward(black_box(&qs[i]))
        })
    });
    g.bench_function("fk_jacobian/teleop", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            crs.fk_jacobian(black_box(&qs[i]))
        })
    });
    g.bench_function("ik_all/teleop", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            crs.ik(black_box(&poses[i]), None)
        })
    });
    g.bench_function("ik_all/rs-opw-kinematics", |b| {
        b.iter(|| {
            i = (i + 1) & 63;
            opw.inverse(black_box(&opw_poses[i]))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
