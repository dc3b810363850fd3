//! Properties of the simulated twin-pantograph master: table 5.1 force limits,
//! light dynamics, 1000 CPR encoders and their noisy finite-difference velocity.

use proptest::prelude::*;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::sim::{MasterDevice, MasterParams};

const DT: f64 = 1e-3;

fn device() -> MasterDevice {
    MasterDevice::new(MasterParams::default(), Pantograph::default().home_pose()).unwrap()
}

proptest! {
    #[test]
    fn master_never_exerts_more_than_table_5_1_along_any_axis(
        tau in prop::array::uniform7(-50.0f64..50.0)
    ) {
        let m = device();
        let w = m.motor_wrench(&tau);
        let p = MasterParams::default();
        for k in 0..3 {
            prop_assert!(w[k].abs() <= p.force_limit_n[k] + 1e-12, "axis {}: {}", k, w[k]);
            prop_assert!(w[k + 3].abs() <= p.moment_limit_nm[k] + 1e-12);
        }
    }
}

#[test]
fn a_force_at_table_5_1_capability_is_rendered_exactly_through_jt() {
    let m = device();
    let pg = Pantograph::default();
    let st = pg.fk_jacobian(&m.joints()).unwrap();
    assert!(st.dexterous);
    for (k, f) in [(0usize, 2.25), (1, 0.5), (2, 2.6)] {
        let mut force = [0.0; 6];
        force[k] = f;
        // τ = Jᵀ F (3.41): N·cm → N·m.
        let mut tau = [0.0; 7];
        for (j, t) in tau.iter_mut().enumerate() {
            *t = 0.01 * (0..6).map(|c| st.jt[(j, c)] * force[c]).sum::<f64>();
        }
        for (j, t) in tau.iter().enumerate() {
            assert!(
                t.abs() <= m.torque_limits()[j] + 1e-12,
                "joint {j} over its derived limit"
            );
        }
        let w = m.motor_wrench(&tau);
        for c in 0..6 {
            assert!((w[c] - force[c]).abs() < 1e-6, "axis {k}: rendered {w:?}");
        }
    }
    // Beyond capability the y force (0.5 N, the weakest axis) saturates.
    let mut tau = [0.0; 7];
    for (j, t) in tau.iter_mut().enumerate() {
        *t = 0.01 * st.jt[(j, 1)] * 5.0;
    }
    let w = m.motor_wrench(&tau);
    assert!(w[1] <= 0.5 + 1e-12 && w[1] > 0.2, "{w:?}");
}

#[test]
fn handle_is_light_a_newton_accelerates_it_at_four_metres_per_second_squared() {
    let mut m = device();
    let z0 = m.pose().translation.z;
    for _ in 0..20 {
        m.step(DT, &[0.0; 7], &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    }
    // ½ a t² with a = F/m = 4 m/s² = 400 cm/s², t = 0.02 s: 0.08 cm (less a little damping).
    let dz = m.pose().translation.z - z0;
    assert!(dz > 0.07 && dz < 0.085, "moved {dz} cm");
}

#[test]
fn encoders_are_1000_cpr_and_their_finite_difference_velocity_is_noisy() {
    let mut m = device();
    let step = std::f64::consts::TAU / 1000.0;
    // Push the handle to a steady ~5 cm/s along x against its damping.
    let mut prev = m.encoders();
    let mut rates = Vec::new();
    let mut true_rates = Vec::new();
    let mut q_prev = m.joints();
    for k in 0..600 {
        let v = m.twist()[0];
        let f = 0.5 * (5.0 - v); // a stiff velocity servo from the "hand"
        m.step(DT, &[0.0; 7], &[f, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let e = m.encoders();
        for x in e {
            assert!(((x / step) - (x / step).round()).abs() < 1e-9);
        }
        if k > 200 {
            rates.push((e[1] - prev[1]) / DT);
            true_rates.push((m.joints()[1] - q_prev[1]) / DT);
        }
        prev = e;
        q_prev = m.joints();
    }
    let n = rates.len() as f64;
    let mean_true = true_rates.iter().sum::<f64>() / n;
    let err_sd = (rates
        .iter()
        .zip(&true_rates)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        / n)
        .sqrt();
    // Each difference is a whole number of counts: 0 or ±6.28 rad/s.
    for r in &rates {
        let c = r * DT / step;
        assert!((c - c.round()).abs() < 1e-6);
    }
    assert!(mean_true.abs() > 0.01, "joint 2 barely moved: {mean_true}");
    assert!(
        err_sd > 3.0 * mean_true.abs(),
        "noise {err_sd} vs rate {mean_true}"
    );
}

#[test]
fn handle_stays_in_its_workspace_and_kinematics_stay_valid() {
    let mut m = device();
    let home = m.pose().translation.vector;
    let p = MasterParams::default();
    for k in 0..3000 {
        let s = if (k / 500) % 2 == 0 { 1.0 } else { -1.0 };
        m.step(
            DT,
            &[0.0; 7],
            &[5.0 * s, -4.0 * s, 3.0 * s, 0.05 * s, 0.03, -0.04 * s],
        );
        let t = m.pose().translation.vector - home;
        for a in 0..3 {
            assert!(t[a].abs() <= p.workspace_half_extent_cm[a] + 1e-9);
        }
        assert!(m.encoders().iter().all(|x| x.is_finite()));
        let fk = Pantograph::default().fk(&m.joints()).unwrap();
        assert!((fk.translation.vector - m.pose().translation.vector).norm() < 1e-6);
    }
}

#[test]
fn unforced_handle_only_loses_kinetic_energy() {
    let mut m = device();
    for _ in 0..50 {
        m.step(DT, &[0.0; 7], &[1.0, 0.5, -1.0, 0.0, 0.0, 0.0]);
    }
    let ke = |m: &MasterDevice| {
        let t = m.twist();
        0.5 * 0.25 * (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]) * 1e-4
            + 0.5 * 2e-4 * (t[3] * t[3] + t[4] * t[4] + t[5] * t[5])
    };
    let mut e = ke(&m);
    assert!(e > 0.0);
    for _ in 0..2000 {
        m.step(DT, &[0.0; 7], &[0.0; 6]);
        let en = ke(&m);
        assert!(en <= e + 1e-15);
        e = en;
    }
}

#[test]
fn unreachable_initial_pose_is_an_error_and_bad_params_are_named() {
    let far = nalgebra::Translation3::new(200.0, 0.0, 0.0) * Pantograph::default().home_pose();
    assert!(MasterDevice::new(MasterParams::default(), far).is_err());
    let p = MasterParams {
        mass_kg: 0.0,
        ..MasterParams::default()
    };
    let e = MasterDevice::new(p, Pantograph::default().home_pose())
        .unwrap_err()
        .to_string();
    assert!(e.contains("mass_kg"), "{e}");
}

/// The pantograph's kinematics, counting how often the motor map is computed.
struct Counting {
    inner: Pantograph,
    jacobians: std::cell::Cell<u32>,
}

impl teleop_core::sim::HandleKinematics for Counting {
    fn joints(&self, pose: &teleop_core::kinematics::Pose) -> Option<[f64; 7]> {
        self.inner.joints(pose)
    }
    fn jacobians(
        &self,
        q: &[f64; 7],
    ) -> Option<(
        teleop_core::sim::InverseJacobian,
        teleop_core::sim::InverseJacobian,
    )> {
        self.jacobians.set(self.jacobians.get() + 1);
        self.inner.jacobians(q)
    }
}

#[test]
fn motor_map_is_recomputed_at_200_hz_whatever_the_step() {
    for rate in [1000u32, 2000, 5000, 10_000] {
        let kin = Counting {
            inner: Pantograph::default(),
            jacobians: std::cell::Cell::new(0),
        };
        let home = Pantograph::default().home_pose();
        let mut m = MasterDevice::with_kinematics(kin, MasterParams::default(), home).unwrap();
        let dt = 1.0 / f64::from(rate);
        // One second with a gentle push, so the handle moves and stays in reach.
        for _ in 0..rate {
            m.step(dt, &[0.0; 7], &[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
        }
        // One at construction, then 200 in the second.
        let n = m.kinematics().jacobians.get();
        assert_eq!(n, 201, "at {rate} Hz the motor map was computed {n} times");
    }
}
