//! Properties of the simulated CRS A465: energy behaviour of the integrator,
//! gravity model, PD control at the thesis's gains, stiff contact at 1 kHz.

use nalgebra::Vector3;
use proptest::prelude::*;
use teleop_core::sim::{
    ArmParams, BoxLid, BoxLidConfig, Environment, SlaveArm, StiffSurface, StiffSurfaceConfig,
};

const DT: f64 = 1e-3;
/// Table 4.1.
const KP: [f64; 6] = [143.24, 143.24, 143.24, 28.65, 28.65, 17.19];
const KD: [f64; 6] = [2.292, 2.292, 2.292, 0.2865, 0.2865, 0.1146];
/// Slave filtered-derivative time constant (4.3): 2 ms.
const TAU_C: f64 = 0.002;

/// The joint PD of (4.1) on encoder readings with the filtered derivative
/// s/(τc s + 1), discretized by backward Euler.
struct JointPd {
    prev: [f64; 6],
    rate: [f64; 6],
}

impl JointPd {
    fn new(q: [f64; 6]) -> Self {
        JointPd {
            prev: q,
            rate: [0.0; 6],
        }
    }
    fn torque(&mut self, qd: &[f64; 6], enc: &[f64; 6], kp: &[f64; 6], kd: &[f64; 6]) -> [f64; 6] {
        let mut tau = [0.0; 6];
        for j in 0..6 {
            self.rate[j] = (TAU_C * self.rate[j] + (enc[j] - self.prev[j])) / (TAU_C + DT);
            self.prev[j] = enc[j];
            tau[j] = kp[j] * (qd[j] - enc[j]) - kd[j] * self.rate[j];
        }
        tau
    }
}

fn total_energy(arm: &SlaveArm) -> f64 {
    arm.kinetic_energy() + arm.potential_energy(&arm.q())
}

#[test]
fn energy_of_unforced_frictionless_gravity_free_arm_is_conserved_over_10_s() {
    let mut arm = SlaveArm::try_new(ArmParams::ideal(), [0.2, -0.3, 0.4, 0.1, 0.6, -0.2]).unwrap();
    arm.set_state(arm.q(), [1.0, -0.8, 1.2, 2.0, -1.5, 2.5]);
    let e0 = total_energy(&arm);
    assert!(e0 > 0.5, "initial kinetic energy {e0}");
    let mut worst = 0.0_f64;
    for _ in 0..10_000 {
        arm.step(DT, &[0.0; 6], &[0.0; 6]);
        worst = worst.max((total_energy(&arm) - e0).abs() / e0);
    }
    assert!(worst < 0.01, "relative energy error reached {worst}");
    // And the joints did move a lot (not a trivially stuck arm).
    assert!(
        arm.q()
            .iter()
            .zip([0.2, -0.3, 0.4, 0.1, 0.6, -0.2])
            .any(|(a, b)| (a - b).abs() > 1.0)
    );
}

#[test]
fn energy_with_friction_decays_and_never_grows() {
    let params = ArmParams {
        gravity_m_s2: 0.0,
        gravity_compensation: 0.0,
        ..ArmParams::default()
    };
    let mut arm = SlaveArm::try_new(params, [0.2, -0.3, 0.4, 0.1, 0.6, -0.2]).unwrap();
    arm.set_state(arm.q(), [1.0, -0.8, 1.2, 2.0, -1.5, 2.5]);
    let mut e = total_energy(&arm);
    let e0 = e;
    for _ in 0..10_000 {
        arm.step(DT, &[0.0; 6], &[0.0; 6]);
        let en = total_energy(&arm);
        // Semi-implicit Euler's O(h) energy wobble is far below the friction loss
        // per step; allow only a rounding-size increase.
        assert!(en <= e + 1e-6 * e0, "energy grew from {e} to {en}");
        e = en;
    }
    assert!(e < 1e-3 * e0, "energy only decayed to {e} of {e0}");
}

#[test]
fn energy_with_gravity_is_conserved_without_friction() {
    let params = ArmParams {
        gravity_compensation: 0.0,
        ..ArmParams::ideal()
    };
    let params = ArmParams {
        gravity_m_s2: 9.81,
        ..params
    };
    let mut arm = SlaveArm::try_new(params, [0.0, 0.5, 0.3, 0.0, 0.4, 0.0]).unwrap();
    let e0 = total_energy(&arm);
    let mut worst = 0.0_f64;
    let mut peak_kinetic = 0.0_f64;
    for _ in 0..5_000 {
        arm.step(DT, &[0.0; 6], &[0.0; 6]);
        worst = worst.max((total_energy(&arm) - e0).abs());
        peak_kinetic = peak_kinetic.max(arm.kinetic_energy());
    }
    // The arm swings (tens of joules exchanged between V and T) with an energy
    // error below 2 % of the exchanged energy.
    assert!(
        peak_kinetic > 10.0,
        "the arm hardly swung: {peak_kinetic} J"
    );
    assert!(
        worst < 0.02 * peak_kinetic,
        "energy error {worst} J of {peak_kinetic} J swung"
    );
}

proptest! {
    #[test]
    fn gravity_torque_matches_finite_differences_of_potential_energy(
        q in prop::array::uniform6(-1.5f64..1.5)
    ) {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        let g = arm.gravity_torque(&q);
        let h = 1e-6;
        for j in 0..6 {
            let mut qp = q;
            let mut qm = q;
            qp[j] += h;
            qm[j] -= h;
            let fd = (arm.potential_energy(&qp) - arm.potential_energy(&qm)) / (2.0 * h);
            prop_assert!((g[j] - fd).abs() < 1e-5 * (1.0 + fd.abs()), "joint {}: {} vs {}", j + 1, g[j], fd);
        }
    }
}

#[test]
fn gravity_loads_shoulder_and_elbow_at_ready_pose() {
    let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
    let g = arm.gravity_torque(&[0.0; 6]);
    // Forearm and wrist ahead of the shoulder: ≈ 19.5 N·m on joints 2 and 3.
    assert!(g[1].abs() > 15.0 && g[1].abs() < 25.0, "{g:?}");
    assert!(g[2].abs() > 15.0 && g[2].abs() < 25.0, "{g:?}");
    assert!(g[0].abs() < 1e-9);
}

fn run_pd(arm: &mut SlaveArm, target: impl Fn(f64) -> [f64; 6], seconds: f64) -> (f64, f64) {
    let mut pd = JointPd::new(arm.encoders());
    let steps = (seconds / DT) as usize;
    let mut max_speed = 0.0_f64;
    let mut last_err = 0.0;
    for k in 0..steps {
        let t = k as f64 * DT;
        let qd = target(t);
        let tau = pd.torque(&qd, &arm.encoders(), &KP, &KD);
        arm.step(DT, &tau, &[0.0; 6]);
        max_speed = arm.qd().iter().fold(max_speed, |m, v| m.max(v.abs()));
        let q = arm.q();
        last_err = (0..6).map(|j| (q[j] - qd[j]).abs()).fold(0.0, f64::max);
        assert!(q.iter().all(|x| x.is_finite()));
    }
    (last_err, max_speed)
}

#[test]
fn pd_hold_at_thesis_gains_is_stable_and_converges() {
    let q0 = [0.3, 0.4, 0.6, -0.5, 0.8, 0.2];
    let target = [0.0, 0.2, 0.9, 0.0, 1.1, 0.0];
    let mut arm = SlaveArm::new(ArmParams::default(), q0);
    let (err, max_speed) = run_pd(&mut arm, |_| target, 8.0);
    assert!(err < 2e-3, "hold error {err} rad");
    assert!(max_speed < 3.2, "speed {max_speed}");
    // Settled: nearly at rest.
    assert!(arm.qd().iter().all(|v| v.abs() < 1e-2), "{:?}", arm.qd());
}

#[test]
fn pd_at_thesis_gains_without_gravity_compensation_settles_where_spring_holds_gravity() {
    let params = ArmParams {
        gravity_compensation: 0.0,
        ..ArmParams::default()
    };
    let target = [0.0, 0.2, 0.9, 0.0, 1.1, 0.0];
    let mut arm = SlaveArm::new(params, target);
    let (_, _) = run_pd(&mut arm, |_| target, 10.0);
    let q = arm.q();
    let g = arm.gravity_torque(&q);
    for j in 0..6 {
        let spring = KP[j] * (target[j] - q[j]);
        assert!(
            (spring - g[j]).abs() < 0.05 * g[j].abs() + 0.05,
            "joint {}: Kp·e {spring} vs g {}",
            j + 1,
            g[j]
        );
    }
    assert!(arm.qd().iter().all(|v| v.abs() < 1e-2));
}

#[test]
fn pd_at_thesis_gains_tracks_a_slow_joint_trajectory() {
    let base = [0.0, 0.2, 0.9, 0.0, 1.1, 0.0];
    let traj = move |t: f64| {
        let s = (std::f64::consts::TAU * 0.3 * t).sin();
        [
            base[0] + 0.3 * s,
            base[1] + 0.15 * s,
            base[2] - 0.2 * s,
            0.4 * s,
            base[4] + 0.3 * s,
            0.5 * s,
        ]
    };
    let mut arm = SlaveArm::new(ArmParams::default(), traj(0.0));
    let mut pd = JointPd::new(arm.encoders());
    let mut worst = 0.0_f64;
    for k in 0..6000 {
        let t = k as f64 * DT;
        let tau = pd.torque(&traj(t), &arm.encoders(), &KP, &KD);
        arm.step(DT, &tau, &[0.0; 6]);
        if t > 2.0 {
            let q = arm.q();
            let qd = traj(t + DT);
            worst = (0..6).map(|j| (q[j] - qd[j]).abs()).fold(worst, f64::max);
        }
    }
    assert!(worst < 0.1, "tracking error {worst} rad");
}

/// Joints with the tool pointing straight down, found by search on joint 5.
fn tool_down_pose(arm: &SlaveArm) -> [f64; 6] {
    let mut best = [0.0, 0.2, 0.3, 0.0, 0.0, 0.0];
    let mut best_dot = 2.0;
    for k in 0..=3600 {
        let q5 = -std::f64::consts::PI + k as f64 * std::f64::consts::PI / 1800.0;
        let q = [0.0, 0.2, 0.3, 0.0, q5, 0.0];
        let z = arm
            .kinematics()
            .fk(&q)
            .rotation
            .matrix()
            .column(2)
            .into_owned();
        let d = z.dot(&Vector3::z());
        if d < best_dot {
            best_dot = d;
            best = q;
        }
    }
    assert!(best_dot < -0.9999, "tool not pointing down: {best_dot}");
    best
}

fn press_on(
    env: &mut dyn Environment,
    k_n_per_m: f64,
    force_n: f64,
    seconds: f64,
) -> (SlaveArm, f64, f64) {
    let _ = k_n_per_m;
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
    let q0 = tool_down_pose(&arm);
    arm.set_state(q0, [0.0; 6]);
    let mut max_force = 0.0_f64;
    let press = [0.0, 0.0, -force_n, 0.0, 0.0, 0.0];
    let mut fz = 0.0;
    for _ in 0..(seconds / DT) as usize {
        let pose = arm.tool_pose();
        let twist = arm.tool_twist();
        let w = env.wrench(&pose, &twist, DT);
        fz = w[2];
        max_force = max_force.max(w[2].abs());
        // Force control on the arm (τ = Jᵀ F), velocity damping at the table 4.1
        // Kd on joints 1–3 and the table 4.1 PD holding the wrist.
        let q = arm.q();
        let qd = arm.qd();
        let jt = arm.wrench_to_torque(&q, &press);
        let mut tau = [0.0; 6];
        for j in 0..6 {
            tau[j] = jt[j] - KD[j] * qd[j];
            if j >= 3 {
                tau[j] += KP[j] * (q0[j] - q[j]);
            }
        }
        arm.step(DT, &tau, &w);
        assert!(arm.q().iter().all(|x| x.is_finite()));
    }
    (arm, fz, max_force)
}

#[test]
fn arm_on_stiff_surface_settles_to_force_over_stiffness() {
    for k in [2e4, 5e4, 1e5] {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        let q0 = tool_down_pose(&arm);
        let top = arm.kinematics().fk(&q0).translation.vector;
        let cfg = StiffSurfaceConfig {
            // Surface 1 mm below the tool: the arm is pushed onto it.
            point_cm: [top.x, top.y, top.z - 0.1],
            stiffness_n_per_m: k,
            ..StiffSurfaceConfig::default()
        };
        let mut s = StiffSurface::new(cfg).unwrap();
        let force = 20.0;
        let (arm, fz, max_force) = press_on(&mut s, k, force, 3.0);
        let expected_cm = force / k * 100.0;
        let pen = s.penetration_cm();
        assert!(s.in_contact(), "k = {k}: lost contact");
        assert!(
            (pen - expected_cm).abs() < 0.03 * expected_cm,
            "k = {k}: penetration {pen} cm, F/k = {expected_cm} cm"
        );
        assert!((fz - force).abs() < 0.5, "k = {k}: contact force {fz} N");
        // No blow-up: the transient stays within a few times the steady force.
        assert!(max_force < 4.0 * force, "k = {k}: peak {max_force} N");
        assert!(
            arm.qd().iter().all(|v| v.abs() < 1e-2),
            "k = {k}: not at rest {:?}",
            arm.qd()
        );
    }
}

#[test]
fn box_lid_deflects_more_in_the_middle_than_near_the_edge() {
    let cfg = BoxLidConfig::default();
    let lid = BoxLid::new(cfg.clone()).unwrap();
    let kc = lid
        .stiffness_at(cfg.centre_cm[0], cfg.centre_cm[1])
        .unwrap();
    let ke = lid
        .stiffness_at(
            cfg.centre_cm[0] + 0.9 * cfg.half_size_cm[0],
            cfg.centre_cm[1],
        )
        .unwrap();
    assert!((kc - cfg.stiffness_centre_n_per_m).abs() < 1e-9);
    assert!(ke > 3.0 * kc, "edge {ke} vs centre {kc}");
    assert!(
        lid.stiffness_at(cfg.centre_cm[0] + 1.1 * cfg.half_size_cm[0], 0.0)
            .is_none()
    );
    // Pressing the arm with 7 N (5.1.1) at the centre and near the edge.
    let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
    let q0 = tool_down_pose(&arm);
    let tip = arm.kinematics().fk(&q0).translation.vector;
    let mut pens = Vec::new();
    for offset in [0.0, 0.85 * cfg.half_size_cm[0]] {
        let c = BoxLidConfig {
            centre_cm: [tip.x - offset, tip.y, tip.z - 0.05],
            ..cfg.clone()
        };
        let mut lid = BoxLid::new(c).unwrap();
        let (_, fz, _) = press_on(&mut lid, 0.0, 7.0, 10.0);
        assert!((fz - 7.0).abs() < 0.3, "lid force {fz}");
        pens.push(lid.penetration_cm());
    }
    assert!(
        pens[0] > 2.5 * pens[1],
        "deflection centre {} vs edge {}",
        pens[0],
        pens[1]
    );
    // 7 N on 500 N/m is 1.4 cm.
    assert!((pens[0] - 1.4).abs() < 0.1, "centre deflection {}", pens[0]);
}

#[test]
fn encoders_quantize_to_100000_counts_per_revolution() {
    let q = [0.123456789, -1.0, 0.5, 2.0, -0.3, 1.234567];
    let arm = SlaveArm::new(ArmParams::default(), q);
    let step = std::f64::consts::TAU / 100_000.0;
    for (e, t) in arm.encoders().iter().zip(arm.q()) {
        let counts = e / step;
        assert!((counts - counts.round()).abs() < 1e-6);
        assert!((e - t).abs() <= step / 2.0 + 1e-12);
    }
}

#[test]
fn torque_and_speed_limits_bound_the_motion() {
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]);
    let p = arm.params().clone();
    for _ in 0..2000 {
        arm.step(DT, &[1e4, -1e4, 1e4, 1e4, -1e4, 1e4], &[0.0; 6]);
        for j in 0..6 {
            assert!(arm.qd()[j].abs() <= p.speed_limit_rad_s[j] + 1e-12);
        }
    }
    // The first step's acceleration is that of the limited torque, not 10⁴ N·m.
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]);
    arm.step(DT, &[1e4, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]);
    let m11 = arm.mass_matrix(&arm.q())[(0, 0)];
    assert!(
        arm.qd()[0] <= p.torque_limit_nm[0] / m11 * DT * 1.5,
        "{}",
        arm.qd()[0]
    );
}

#[test]
fn non_finite_inputs_never_produce_nan() {
    let mut arm = SlaveArm::new(
        ArmParams::default(),
        [f64::NAN, 0.0, f64::INFINITY, 0.0, 0.0, 0.0],
    );
    for _ in 0..100 {
        arm.step(
            DT,
            &[f64::NAN, f64::INFINITY, 0.0, 1.0, 0.0, f64::NEG_INFINITY],
            &[f64::NAN; 6],
        );
        arm.step(f64::NAN, &[0.0; 6], &[0.0; 6]);
    }
    assert!(arm.q().iter().chain(arm.qd().iter()).all(|x| x.is_finite()));
    assert!(arm.tool_twist().iter().all(|x| x.is_finite()));
}

#[test]
fn invalid_parameters_are_named_in_the_error() {
    let mut p = ArmParams::default();
    p.links[2].mass_kg = -1.0;
    let e = SlaveArm::try_new(p, [0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("links[2].mass_kg") && e.contains("-1"), "{e}");
    let p = ArmParams {
        gravity_compensation: 1.5,
        ..ArmParams::default()
    };
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("gravity_compensation") && e.contains("1.5"),
        "{e}"
    );
}

/// Table 4.2 PI gains per DOF [x y z φ θ ψ]: velocities in cm/s and rad/s; forces
/// in N and moments read as N·cm (the reading under which τ = Jᵀ F with the cm
/// Jacobian is 0.01·Jᵀ F on every row).
const KI: [f64; 6] = [30.0, 30.0, 30.0, 5000.0, 2500.0, 2500.0];
const KPI: [f64; 6] = [0.3, 0.3, 0.3, 200.0, 100.0, 100.0];

#[test]
fn peb_cartesian_pi_at_table_4_2_gains_holds_a_pose_after_a_push() {
    for q0 in [
        [0.0, 0.2, 0.9, 0.0, 1.1, 0.0],
        [0.4, -0.2, 1.2, 0.3, 0.7, -0.4],
    ] {
        let mut arm = SlaveArm::new(ArmParams::default(), q0);
        let x0 = arm.tool_pose().translation.vector;
        let mut prev = arm.encoders();
        let mut rate = [0.0; 6];
        // ∫(ẋ_sd − ẋ_s) with ẋ_sd = 0: the controller's position error (cm, rad).
        let mut integral = [0.0; 6];
        let mut max_dev = 0.0_f64;
        for k in 0..6000 {
            let enc = arm.encoders();
            for j in 0..6 {
                rate[j] = (TAU_C * rate[j] + (enc[j] - prev[j])) / (TAU_C + DT);
            }
            prev = enc;
            let jac = arm.kinematics().jacobian(&enc);
            let xdot = jac * nalgebra::Vector6::from(rate);
            let mut f = nalgebra::Vector6::zeros();
            for a in 0..6 {
                integral[a] -= xdot[a] * DT;
                f[a] = KI[a] * integral[a] - KPI[a] * xdot[a];
            }
            let tau: [f64; 6] = (jac.transpose() * f * 0.01).into();
            // A 10 N sideways push on the tool for the first 0.2 s.
            let push = if k < 200 {
                [0.0, 10.0, 0.0, 0.0, 0.0, 0.0]
            } else {
                [0.0; 6]
            };
            arm.step(DT, &tau, &push);
            max_dev = max_dev.max((arm.tool_pose().translation.vector - x0).norm());
            assert!(arm.q().iter().all(|x| x.is_finite()));
        }
        let dev = (arm.tool_pose().translation.vector - x0).norm();
        assert!(
            max_dev > 0.05,
            "the push did not move the tool ({max_dev} cm)"
        );
        assert!(max_dev < 2.0, "excursion {max_dev} cm");
        // Back near the start (the PEB drift of the filtered-velocity integral aside)
        // and at rest.
        assert!(dev < 0.1, "ended {dev} cm from the held pose");
        assert!(arm.qd().iter().all(|v| v.abs() < 1e-2), "{:?}", arm.qd());
    }
}

#[test]
fn torque_limits_give_about_the_published_accelerations() {
    // Published: ≈ 4π rad/s² (joints 1–3), ≈ 25 rad/s² (4–6); at the ready pose
    // with the forearm horizontal, the limit torque over the joint's inertia.
    let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
    let m = arm.mass_matrix(&[0.0, 0.0, 0.0, 0.0, 0.5, 0.0]);
    let lim = arm.params().torque_limit_nm;
    for j in 0..6 {
        let a = lim[j] / m[(j, j)];
        let published = if j < 3 {
            4.0 * std::f64::consts::PI
        } else {
            25.0
        };
        assert!(
            a > 0.5 * published && a < 2.5 * published,
            "joint {}: {a} rad/s²",
            j + 1
        );
    }
}
