//! The kinematics allocate nothing: FK, FK+Jacobian and IK (all solutions) of the
//! CRS A465, checked with a counting global allocator.

use teleop_core::kinematics::crs::Crs;

mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn crs_fk_jacobian_and_ik_allocate_nothing() {
    let crs = Crs::default();
    let q = [0.3, 0.4, -0.2, 0.5, 0.7, -0.6];
    let target = crs.fk(&q);
    let before = allocations();
    let mut acc = 0.0;
    for k in 0..1000 {
        let mut qq = q;
        qq[0] += k as f64 * 1e-4;
        let (p, j) = crs.fk_jacobian(&qq);
        acc += p.translation.vector.x + j[(0, 0)];
        let sols = crs.ik(&target, Some(&qq)).unwrap();
        acc += sols.as_slice()[0].q[0];
        acc += crs.ik_least_motion(&target, &qq).unwrap()[1];
    }
    let after = allocations();
    // The counter does see this thread's allocations.
    let probe = std::hint::black_box(vec![1u8; 16]);
    let probed = allocations();
    assert_eq!(probe.len(), 16);
    assert!(
        probed > after,
        "the counting allocator missed an allocation"
    );
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "kinematics allocated {} times",
        after - before
    );
}
