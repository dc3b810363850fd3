//! Speed of the twin-pantograph kinematics: FK, FK + J⁻¹ + Jᵀ (target ≤ 2 µs), IK.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use teleop_core::kinematics::pantograph::Pantograph;

fn pantograph(c: &mut Criterion) {
    let p = Pantograph::default();
    let mut pose = p.home_pose();
    pose.translation.vector += nalgebra::Vector3::new(2.0, -1.5, 1.0);
    let q = p.ik(&pose).unwrap();
    c.bench_function("pantograph_fk", |b| b.iter(|| p.fk(black_box(&q))));
    c.bench_function("pantograph_fk_jacobian", |b| {
        b.iter(|| p.fk_jacobian(black_box(&q)))
    });
    c.bench_function("pantograph_ik", |b| b.iter(|| p.ik(black_box(&pose))));
}

criterion_group!(benches, pantograph);
criterion_main!(benches);
