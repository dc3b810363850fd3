//! Properties of the CRS A465 kinematics: IK reproduces poses, finds all branches,
//! the Jacobian matches finite differences of FK, and virtual work holds.

use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};
use teleop_core::kinematics::Pose;
use teleop_core::kinematics::crs::{Crs, Wrist};

/// Rotation difference angle (rad) and translation difference (cm) of two poses.
fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    // ‖Ra − Rb‖_F / √2 equals the rotation angle to first order and, unlike
    // acos((tr − 1)/2), keeps full precision near zero.
    let dr = (a.rotation.matrix() - b.rotation.matrix()).norm() / std::f64::consts::SQRT_2;
    (dt, dr)
}

/// Joints away from the singularities: θ5 not near 0 or ±π, the wrist centre off
/// the waist axis, the elbow not fully extended or folded.
fn regular_joints() -> impl Strategy<Value = [f64; 6]> {
    (
        -3.0..3.0f64,
        -1.5..1.5f64,
        -1.8..1.8f64,
        -3.1..3.1f64,
        prop_oneof![0.1..2.9f64, -2.9..-0.1f64],
        -3.1..3.1f64,
    )
        .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f])
        .prop_filter("away from elbow and waist singularities", |q| {
            let crs = Crs::default();
            let f = crs.frames(q);
            let pc = f.origin[4];
            let r = (pc.x * pc.x + pc.y * pc.y).sqrt();
            // Elbow: |q3 + π/2| away from 0 and π (full extension / fold).
            let rel = (q[2] + PI / 2.0).rem_euclid(PI);
            r > 1.0 && rel > 0.05 && rel < PI - 0.05
        })
}

fn angles_equal_mod_2pi(a: &[f64; 6], b: &[f64; 6], tol: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| ((x - y + PI).rem_euclid(TAU) - PI).abs() < tol)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn ik_solutions_reproduce_pose_and_include_the_generating_joints(q in regular_joints()) {
        let crs = Crs::default();
        let target = crs.fk(&q);
        let sols = crs.ik(&target, None).unwrap();
        prop_assert_eq!(sols.len(), 8);
        for s in sols.as_slice() {
            let (dt, dr) = pose_error(&crs.fk(&s.q), &target);
            prop_assert!(dt < 1e-9 && dr < 1e-9, "solution {:?} misses by {} cm, {} rad", s, dt, dr);
            prop_assert!(s.wrist != Wrist::Singular);
        }
        // The 8 solutions are distinct.
        for (i, a) in sols.as_slice().iter().enumerate() {
            for b in &sols.as_slice()[i + 1..] {
                prop_assert!(!angles_equal_mod_2pi(&a.q, &b.q, 1e-6), "{:?} == {:?}", a, b);
            }
        }
        prop_assert!(
            sols.as_slice().iter().any(|s| angles_equal_mod_2pi(&s.q, &q, 1e-7)),
            "generating q {:?} not among {:?}", q, sols.as_slice()
        );
    }

    #[test]
    fn ik_solutions_reproduce_pose_at_and_near_singularities(
        q1 in -3.0..3.0f64, q2 in -1.5..1.5f64, q4 in -3.0..3.0f64, q6 in -3.0..3.0f64,
        q5 in prop_oneof![Just(0.0), -1e-7..1e-7f64],
        q3 in prop_oneof![Just(-PI / 2.0), -1.8..1.8f64],
    ) {
        let crs = Crs::default();
        let q = [q1, q2, q3, q4, q5, q6];
        let target = crs.fk(&q);
        let sols = crs.ik(&target, Some(&q)).unwrap();
        prop_assert!(!sols.is_empty());
        for s in sols.as_slice() {
            let (dt, dr) = pose_error(&crs.fk(&s.q), &target);
            prop_assert!(dt < 1e-9 && dr < 1e-9, "solution {:?} misses by {} cm, {} rad", s, dt, dr);
            prop_assert!(s.q.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn jacobian_matches_central_finite_differences_of_fk(q in regular_joints()) {
        let crs = Crs::default();
        let j = crs.jacobian(&q);
        let h = 1e-6;
        for i in 0..6 {
            let mut qp = q; qp[i] += h;
            let mut qm = q; qm[i] -= h;
            let (tp, tm) = (crs.fk(&qp), crs.fk(&qm));
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            // Angular velocity from the skew part of Ṙ Rᵀ.
            let rd = (tp.rotation.matrix() - tm.rotation.matrix()) / (2.0 * h);
            let w = rd * crs.fk(&q).rotation.matrix().transpose();
            let omega = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) / 2.0;
            for r in 0..3 {
                prop_assert!((j[(r, i)] - v[r]).abs() < 1e-5, "J[{r},{i}] = {} vs {}", j[(r, i)], v[r]);
                prop_assert!((j[(r + 3, i)] - omega[r]).abs() < 1e-6, "J[{},{i}] = {} vs {}", r + 3, j[(r + 3, i)], omega[r]);
            }
        }
    }

    #[test]
    fn virtual_work_holds_through_the_jacobian_transpose(
        q in regular_joints(),
        qd in prop::array::uniform6(-2.0..2.0f64),
        f in prop::array::uniform6(-50.0..50.0f64),
    ) {
        // A consistent motion: the tool twist ẋ is measured from FK itself (central
        // difference along q̇), not computed with J, so τ·q̇ = F·ẋ with τ = Jᵀ F
        // checks J against the kinematics rather than an algebraic identity.
        let crs = Crs::default();
        let h = 1e-6;
        let step = |sign: f64| -> [f64; 6] { std::array::from_fn(|i| q[i] + sign * h * qd[i]) };
        let (tp, tm) = (crs.fk(&step(1.0)), crs.fk(&step(-1.0)));
        let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let rd = (tp.rotation.matrix() - tm.rotation.matrix()) / (2.0 * h);
        let w = rd * crs.fk(&q).rotation.matrix().transpose();
        let xd = Vector6::new(v.x, v.y, v.z, w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]);
        let xd = Vector6::new(xd[0], xd[1], xd[2], xd[3] / 2.0, xd[4] / 2.0, xd[5] / 2.0);
        let f = Vector6::from(f);
        let tau = crs.jacobian(&q).transpose() * f; // N·cm (linear rows) + N·m
        let qd = Vector6::from(qd);
        let (power_joints, power_tool) = (tau.dot(&qd), f.dot(&xd));
        prop_assert!(
            (power_joints - power_tool).abs() < 1e-5 * (1.0 + f.norm() * xd.norm()),
            "τ·q̇ = {} but F·ẋ = {}", power_joints, power_tool
        );
    }

    #[test]
    fn non_finite_joints_and_poses_are_typed_errors(i in 0usize..6, bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]) {
        let crs = Crs::default();
        let mut q = [0.1; 6];
        q[i] = bad;
        prop_assert!(crs.try_fk(&q).is_err());
        prop_assert!(crs.ik(&crs.fk(&[0.1; 6]), Some(&q)).is_err());
    }
}

#[test]
fn least_motion_solution_is_the_current_branch_for_small_moves() {
    let crs = Crs::default();
    let q = [0.3, 0.4, -0.2, 0.5, 0.7, -0.6];
    let mut q2 = q;
    q2[0] += 0.01;
    q2[4] += 0.01;
    let best = crs.ik_least_motion(&crs.fk(&q2), &q).unwrap();
    assert!(angles_equal_mod_2pi(&best, &q2, 1e-9), "{best:?}");
}
