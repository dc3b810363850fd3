//! Properties of the twin-pantograph kinematics: FK∘IK is the identity on the
//! workspace, J⁻¹ matches finite differences, Jᵀ conserves virtual work, and bad
//! input gives typed errors.

use nalgebra::{Rotation3, SMatrix, Translation3, Vector3, Vector6};
use proptest::prelude::*;
use teleop_core::kinematics::Pose;
use teleop_core::kinematics::pantograph::{Leg, Pantograph, PantographError, PantographGeometry};

/// A pose in the test workspace: home ± (5, 5, 4) cm, handle tilted/rolled ±0.3 rad.
fn workspace_pose(p: &Pantograph, d: [f64; 3], ypr: [f64; 3]) -> Pose {
    let home = p.home_pose();
    let rot = Rotation3::from_euler_angles(ypr[2], ypr[1], ypr[0]) * home.rotation;
    Pose::from_parts(
        Translation3::from(home.translation.vector + Vector3::new(d[0], d[1], d[2])),
        rot,
    )
}

fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    // ‖RaᵀRb − I‖ (Frobenius) ≈ √2·angle, well defined at zero unlike acos.
    let dr = (a.rotation.matrix().transpose() * b.rotation.matrix()
        - nalgebra::Matrix3::identity())
    .norm();
    (dp, dr)
}

fn arb_pose() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    (
        [-5.0..5.0f64, -5.0..5.0f64, -4.0..4.0f64],
        [-0.3..0.3f64, -0.3..0.3f64, -0.3..0.3f64],
    )
}

#[test]
fn home_pose_round_trips_and_is_dexterous() {
    let p = Pantograph::default();
    let home = p.home_pose();
    let q = p.ik(&home).expect("home reachable");
    let back = p.fk(&q).expect("fk at home");
    let (dp, dr) = pose_error(&home, &back);
    assert!(dp < 1e-9 && dr < 1e-9, "dp {dp:e} dr {dr:e} q {q:?}");
    let s = p.fk_jacobian(&q).unwrap();
    assert!(s.dexterous, "dexterity {}", s.dexterity);
    assert_eq!(s.damping, 0.0);
    // Planes horizontal at home: q1 = q1b = 0.
    assert!(q[0].abs() < 1e-12 && q[3].abs() < 1e-12, "{q:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn fk_of_ik_is_identity_on_the_workspace((d, ypr) in arb_pose()) {
        let p = Pantograph::default();
        let pose = workspace_pose(&p, d, ypr);
        let q = p.ik(&pose).unwrap();
        let back = p.fk(&q).unwrap();
        let (dp, dr) = pose_error(&pose, &back);
        prop_assert!(dp < 1e-9, "position error {dp:e} cm");
        prop_assert!(dr < 1e-9, "rotation error {dr:e} rad");
        // And IK∘FK gives the same joints back.
        let q2 = p.ik(&back).unwrap();
        for i in 0..7 {
            prop_assert!((q[i] - q2[i]).abs() < 1e-8, "joint {i}: {} vs {}", q[i], q2[i]);
        }
    }

    #[test]
    fn workspace_box_is_dexterous((d, ypr) in arb_pose()) {
        let p = Pantograph::default();
        let q = p.ik(&workspace_pose(&p, d, ypr)).unwrap();
        let s = p.fk_jacobian(&q).unwrap();
        prop_assert!(s.dexterous, "dexterity {}", s.dexterity);
    }

    /// J⁻¹·ẋ equals the central difference of IK along the motion with twist ẋ.
    #[test]
    fn inverse_jacobian_matches_central_differences_of_ik(
        (d, ypr) in arb_pose(),
        dir in proptest::array::uniform6(-1.0..1.0f64),
    ) {
        let p = Pantograph::default();
        let pose = workspace_pose(&p, d, ypr);
        let q = p.ik(&pose).unwrap();
        let s = p.fk_jacobian(&q).unwrap();
        let xd = Vector6::from_column_slice(&dir);
        let h = 1e-5;
        let moved = |t: f64| {
            let v = Vector3::new(xd[0], xd[1], xd[2]) * t;
            let w = Vector3::new(xd[3], xd[4], xd[5]) * t;
            Pose::from_parts(
                Translation3::from(pose.translation.vector + v),
                Rotation3::new(w) * pose.rotation,
            )
        };
        let qp = p.ik(&moved(h)).unwrap();
        let qm = p.ik(&moved(-h)).unwrap();
        let predicted = s.j_inv * xd;
        for i in 0..7 {
            let mut diff = qp[i] - qm[i];
            diff -= std::f64::consts::TAU * (diff / std::f64::consts::TAU).round();
            let fd = diff / (2.0 * h);
            prop_assert!((fd - predicted[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                "joint {i}: finite difference {fd} vs J⁻¹ẋ {}", predicted[i]);
        }
    }

    /// τ·q̇ = F·ẋ for q̇ = J⁻¹ẋ and τ = JᵀF inside the dexterous workspace.
    #[test]
    fn force_jacobian_conserves_virtual_work(
        (d, ypr) in arb_pose(),
        xd in proptest::array::uniform6(-10.0..10.0f64),
        f in proptest::array::uniform6(-20.0..20.0f64),
    ) {
        let p = Pantograph::default();
        let q = p.ik(&workspace_pose(&p, d, ypr)).unwrap();
        let s = p.fk_jacobian(&q).unwrap();
        let xd = Vector6::from_column_slice(&xd);
        let f = Vector6::from_column_slice(&f);
        let qd = s.j_inv * xd;
        let tau = s.jt * f;
        let p_joint = tau.dot(&qd);
        let p_cart = f.dot(&xd);
        prop_assert!((p_joint - p_cart).abs() < 1e-9 * (1.0 + p_cart.abs()),
            "τ·q̇ = {p_joint}, F·ẋ = {p_cart}");
        // Jᵀ is a left inverse transpose: (J⁻¹)ᵀ·Jᵀ = I.
        let eye: SMatrix<f64, 6, 6> = s.j_inv.transpose() * s.jt;
        prop_assert!((eye - SMatrix::<f64, 6, 6>::identity()).norm() < 1e-9);
    }
}

#[test]
fn tip_distance_fault_names_the_distance() {
    let p = Pantograph::default();
    let mut q = p.ik(&p.home_pose()).unwrap();
    // Tilt the bottom plane so its tip leaves the top tip's vertical.
    q[3] += 0.6;
    let err = p.fk(&q).unwrap_err();
    match &err {
        PantographError::TipDistance { distance, min, max } => {
            assert!(*distance > *max || *distance < *min);
            assert_eq!((*min, *max), (14.4, 17.6));
            let msg = err.to_string();
            assert!(msg.contains(&format!("{distance:.4}")), "{msg}");
        }
        other => panic!("expected TipDistance, got {other:?}"),
    }
}

#[test]
fn non_finite_joints_give_typed_errors() {
    let p = Pantograph::default();
    let q0 = p.ik(&p.home_pose()).unwrap();
    for i in 0..7 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut q = q0;
            q[i] = bad;
            match p.fk(&q) {
                Err(PantographError::NonFiniteJoint { index, .. }) => assert_eq!(index, i),
                other => panic!("q[{i}] = {bad}: {other:?}"),
            }
            assert!(matches!(
                p.fk_jacobian(&q),
                Err(PantographError::NonFiniteJoint { .. })
            ));
        }
    }
}

#[test]
fn five_bar_that_cannot_close_is_reported_with_values() {
    // With the default links the elbows are never more than 2·l1 + l2 + l5 = 34 cm
    // < l3 + l4 apart, so use shorter distal links: l3 = l4 = 12 cm.
    let g = PantographGeometry {
        l3: 12.0,
        l4: 12.0,
        ..PantographGeometry::default()
    };
    let p = Pantograph::new(g).unwrap();
    let half_pi = std::f64::consts::FRAC_PI_2;
    // l2 straight out to +y, l5 straight out to −y: elbows 34 cm apart.
    let q = [0.0, -half_pi, half_pi, 0.0, -half_pi, half_pi, 0.0];
    let err = p.fk(&q).unwrap_err();
    match &err {
        PantographError::FiveBarOpen {
            distance, max, leg, ..
        } => {
            assert_eq!(*leg, Leg::Top);
            assert!((*distance - 34.0).abs() < 1e-9 && *max == 24.0, "{err}");
            assert!(err.to_string().contains("34.0000"), "{err}");
        }
        other => panic!("{other:?}"),
    }
    assert!(Pantograph::new(PantographGeometry { l2: -1.0, ..g }).is_err());
}

#[test]
fn unreachable_and_malformed_poses_give_typed_errors() {
    let p = Pantograph::default();
    let home = p.home_pose();
    for off in [
        Vector3::new(60.0, 0.0, 0.0),
        Vector3::new(-20.0, 0.0, 0.0),
        Vector3::new(0.0, 40.0, 0.0),
    ] {
        let pose = Pose::from_parts(
            Translation3::from(home.translation.vector + off),
            home.rotation,
        );
        assert!(
            matches!(p.ik(&pose), Err(PantographError::OutsideWorkspace { .. })),
            "{off:?}: {:?}",
            p.ik(&pose)
        );
    }
    let mut nan = home;
    nan.translation.vector.x = f64::NAN;
    assert!(matches!(
        p.ik(&nan),
        Err(PantographError::NonFinitePose { row: 0, col: 3, .. })
    ));
    let skewed = Pose::from_parts(
        home.translation,
        Rotation3::from_matrix_unchecked(home.rotation.matrix() * 1.1),
    );
    assert!(matches!(
        p.ik(&skewed),
        Err(PantographError::NotARotation { .. })
    ));
}

proptest! {
    /// Whatever the joints, FK and FK+Jacobian give a typed error or finite output.
    #[test]
    fn arbitrary_joints_never_give_nan(q in proptest::array::uniform7(-10.0..10.0f64)) {
        let p = Pantograph::default();
        if let Ok(pose) = p.fk(&q) {
            prop_assert!(pose.to_homogeneous().iter().all(|v| v.is_finite()));
        }
        if let Ok(s) = p.fk_jacobian(&q) {
            prop_assert!(s.j_inv.iter().chain(s.jt.iter()).all(|v| v.is_finite()));
            prop_assert!(s.dexterity.is_finite() && s.damping.is_finite());
        }
    }

    /// Whatever the pose, IK gives a typed error or joints whose FK is the pose.
    #[test]
    fn arbitrary_poses_give_an_error_or_an_exact_solution(
        t in proptest::array::uniform3(-40.0..40.0f64),
        w in proptest::array::uniform3(-3.0..3.0f64),
    ) {
        let p = Pantograph::default();
        let pose = Pose::from_parts(
            Translation3::new(t[0] + 20.0, t[1], t[2] + 22.75),
            Rotation3::new(Vector3::new(w[0], w[1], w[2])),
        );
        if let Ok(q) = p.ik(&pose) {
            prop_assert!(q.iter().all(|v| v.is_finite()));
            let back = p.fk(&q).unwrap();
            let (dp, dr) = pose_error(&pose, &back);
            prop_assert!(dp < 1e-8 && dr < 1e-8, "dp {dp:e} dr {dr:e}");
        }
    }
}

/// Near the five-bar's own singularity (distal links aligned, reachable with
/// l3 = l4 = 16.5 cm) the undamped Jᵀ grows without bound; the damped one stays
/// bounded and the state reports it is outside the dexterous workspace.
#[test]
fn damped_force_jacobian_stays_bounded_at_the_five_bar_singularity() {
    let damped = Pantograph::new(PantographGeometry {
        l3: 16.5,
        l4: 16.5,
        ..PantographGeometry::default()
    })
    .unwrap();
    let undamped = Pantograph::new(PantographGeometry {
        max_damping: 0.0,
        ..damped.geometry
    })
    .unwrap();
    let half_pi = std::f64::consts::FRAC_PI_2;
    let mut worst_damped: f64 = 0.0;
    let mut last_undamped = 0.0;
    for eps in [1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-8] {
        // Elbows 2·l1 + 28·cos δ = l3 + l4 − eps apart: the tip nearly on O2–O4.
        let delta = ((27.0 - eps) / 28.0_f64).acos();
        let q = [
            0.0,
            -half_pi + delta,
            half_pi - delta,
            0.0,
            -half_pi + delta,
            half_pi - delta,
            0.0,
        ];
        let s = damped.fk_jacobian(&q).unwrap();
        assert!(!s.dexterous && s.damping > 0.0, "eps {eps}: {s:?}");
        assert!(s.jt.iter().all(|v| v.is_finite()));
        worst_damped = worst_damped.max(s.jt.norm());
        last_undamped = undamped.fk_jacobian(&q).unwrap().jt.norm();
    }
    assert!(worst_damped < 100.0, "damped ‖Jᵀ‖ reached {worst_damped}");
    assert!(last_undamped > 1e4, "undamped ‖Jᵀ‖ only {last_undamped}");
}

/// The damping is zero inside the dexterous workspace and ramps in continuously
/// below the threshold: along a line towards the tilt axis it starts at zero and
/// never jumps.
#[test]
fn damping_ramps_in_continuously_at_the_dexterous_boundary() {
    let p = Pantograph::default();
    let mut prev: Option<(f64, f64)> = None;
    let mut crossed = false;
    for k in 0..=300 {
        let mut pose = p.home_pose();
        pose.translation.vector.x -= 14.0 * k as f64 / 300.0;
        let s = p.fk_jacobian(&p.ik(&pose).unwrap()).unwrap();
        assert_eq!(s.dexterous, s.damping == 0.0);
        if let Some((mu, jt)) = prev {
            assert!(
                (s.damping - mu).abs() < 1e-3,
                "damping jumped {mu} → {}",
                s.damping
            );
            assert!(
                (s.jt.norm() - jt).abs() < 0.2,
                "‖Jᵀ‖ jumped {jt} → {}",
                s.jt.norm()
            );
        }
        crossed |= !s.dexterous;
        prev = Some((s.damping, s.jt.norm()));
    }
    assert!(crossed, "the line should leave the dexterous workspace");
}

#[test]
fn geometry_config_fills_defaults_and_rejects_bad_fields() {
    let g: PantographGeometry = serde_json::from_str(r#"{"l2": 15.0}"#).unwrap();
    assert_eq!(g.l2, 15.0);
    assert_eq!(g.l8, PantographGeometry::default().l8);
    assert!(g.validate().is_ok());
    assert!(serde_json::from_str::<PantographGeometry>(r#"{"l9": 1.0}"#).is_err());
    let bad = PantographGeometry {
        l8: 20.0,
        ..PantographGeometry::default()
    };
    match bad.validate() {
        Err(e @ PantographError::InvalidGeometry { field: "l8", .. }) => {
            assert!(e.to_string().contains("l8 = 20"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    let nan = PantographGeometry {
        l1: f64::NAN,
        ..PantographGeometry::default()
    };
    assert!(matches!(
        nan.validate(),
        Err(PantographError::InvalidGeometry { field: "l1", .. })
    ));
}
