//! The pantograph kinematics allocate nothing: FK, FK+Jacobian (J⁻¹ and the damped
//! Jᵀ) and IK, checked with a counting global allocator.

use teleop_core::kinematics::pantograph::Pantograph;

mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn pantograph_fk_jacobian_and_ik_allocate_nothing() {
    let p = Pantograph::default();
    let home = p.home_pose();
    let q0 = p.ik(&home).unwrap();
    // A non-dexterous configuration too, so the damped branch is exercised.
    let mut far = home;
    far.translation.vector.x -= 13.0; // tips 7 cm from the tilt axes
    let q_far = p.ik(&far).unwrap();
    let before = allocations();
    let mut acc = 0.0;
    let mut damped = 0;
    for k in 0..1000 {
        let mut pose = home;
        pose.translation.vector.y += (k as f64) * 1e-3;
        let q = p.ik(&pose).unwrap();
        acc += q[0];
        acc += p.fk(&q0).unwrap().translation.vector.z;
        let s = p.fk_jacobian(&q).unwrap();
        acc += s.jt[(0, 0)] + s.j_inv[(6, 5)];
        let s = p.fk_jacobian(&q_far).unwrap();
        acc += s.jt[(0, 0)];
        damped += usize::from(!s.dexterous);
        // Error paths allocate nothing either.
        let mut bad = q0;
        bad[2] = f64::NAN;
        acc += f64::from(u8::from(p.fk_jacobian(&bad).is_err()));
    }
    let after = allocations();
    assert!(acc.is_finite());
    assert_eq!(
        damped, 1000,
        "the far pose should lie outside the dexterous workspace"
    );
    assert_eq!(
        after - before,
        0,
        "kinematics allocated {} times",
        after - before
    );
}
