//! The slave's Coulomb-friction compensation (`[supervisor.slave_friction]`):
//! under the plant's friction it leaves every joint dissipative, on the true
//! velocity by construction and, measured here, on the encoders' filtered
//! derivative the supervisor actually uses; above it the arm runs away.

use teleop_core::filter::FilteredDerivative;
use teleop_core::scheme::{FrictionCompensation, SupervisorConfig};
use teleop_core::sim::arm::tool_down_q0;
use teleop_core::sim::{ArmParams, SlaveArm};

const DT: f64 = 1e-3;

fn compensation(share: f64, speed: f64) -> FrictionCompensation {
    FrictionCompensation {
        coulomb_nm: ArmParams::default().coulomb_nm.map(|c| c * share),
        smoothing_rad_s: speed,
    }
}

#[test]
fn below_the_plant_it_has_the_velocitys_sign_and_never_more_than_the_plants_friction() {
    let p = ArmParams::default();
    let fc = compensation(0.8, 0.05);
    for i in -3000..=3000 {
        let v = i as f64 * 1e-3; // −3 … 3 rad/s
        let t = fc.torque(&[v; 6]);
        for j in 0..6 {
            let plant = p.coulomb_nm[j] * (v / p.coulomb_smoothing_rad_s).tanh();
            assert!(t[j] * v >= 0.0, "joint {j} at {v} rad/s: {}", t[j]);
            assert!(t[j].abs() <= plant.abs() + 1e-15, "joint {j} at {v}");
            // What friction is left still takes power.
            assert!((plant - t[j]) * v >= 0.0);
        }
    }
    // Off by default.
    assert!(!SupervisorConfig::default().slave_friction.active());
}

/// The arm coasts from `qd0` with only the compensation acting (gravity
/// compensated by the drive, no contact), the compensation fed by the
/// encoders through the supervisor's 2 ms filtered derivative: the kinetic
/// energy over the run, and at its end.
fn coast(fc: &FrictionCompensation, qd0: [f64; 6], ticks: usize) -> (Vec<f64>, f64) {
    let mut arm = SlaveArm::new(ArmParams::default(), tool_down_q0());
    arm.set_state(tool_down_q0(), qd0);
    let mut deriv = FilteredDerivative::<6>::new(0.002, DT).unwrap();
    let mut energy = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let qd = deriv.update(&arm.encoders());
        let tau: [f64; 6] = fc.torque(&qd).into();
        arm.step(DT, &tau, &[0.0; 6]);
        energy.push(arm.kinetic_energy());
    }
    let end = *energy.last().unwrap();
    (energy, end)
}

#[test]
fn a_coasting_arm_compensated_from_its_encoders_only_loses_energy_and_stops() {
    let qd0 = [0.6, -0.5, 0.4, 1.5, -1.5, 1.5];
    let e0 = {
        let mut arm = SlaveArm::new(ArmParams::default(), tool_down_q0());
        arm.set_state(tool_down_q0(), qd0);
        arm.kinetic_energy()
    };
    let off = compensation(0.0, 0.05);
    let on = compensation(0.8, 0.05);
    let (e_off, end_off) = coast(&off, qd0, 4000);
    let (e_on, end_on) = coast(&on, qd0, 4000);
    // Never above where it started, and never rising by more than rounding
    // from one tick to the next.
    for (name, e) in [("off", &e_off), ("on", &e_on)] {
        let max = e.iter().cloned().fold(0.0, f64::max);
        assert!(max <= e0 * (1.0 + 1e-9), "{name}: {max} J > {e0} J");
        let gained: f64 = e.windows(2).map(|w| (w[1] - w[0]).max(0.0)).sum();
        eprintln!("{name}: {e0} J at the start, at most {max} J, {gained} J gained over all ticks");
        // The compensation reads the filtered encoder velocity, 2 ms behind
        // the true one: as a joint stops it can push a little past the
        // plant's friction (0.23 µJ over the run here), never by more than a
        // millionth of the motion's energy over the run.
        assert!(gained <= 1e-6 * e0, "{name}: {gained} J gained");
    }
    // Both come to rest within 4 s; the compensated arm coasts longer.
    assert!(
        end_off < 1e-9 * e0 && end_on < 1e-6 * e0,
        "{end_off} {end_on}"
    );
    let half = |e: &[f64]| e.iter().position(|&x| x < 0.5 * e0).unwrap();
    assert!(
        half(&e_on) > half(&e_off),
        "half the energy gone after {} ticks compensated, {} not",
        half(&e_on),
        half(&e_off)
    );
}

#[test]
fn compensation_above_the_plants_friction_drives_the_arm() {
    // 2 F_c: once the tanh has saturated the compensation outruns the
    // plant's Coulomb friction by F_c, which only the viscous friction
    // balances (joint 1 at F_c / b = 0.5 rad/s): pushed at 0.3 rad/s, the arm
    // speeds up instead of stopping.
    let over = compensation(2.0, 0.05);
    let (e, end) = coast(&over, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0], 3000);
    let e0 = e[0];
    assert!(
        end > e0,
        "kinetic energy {end} J at the end, {e0} J at the start"
    );
}

#[test]
fn a_negative_or_non_finite_compensation_is_refused_by_name() {
    let mut cfg = SupervisorConfig::default();
    cfg.slave_friction.coulomb_nm[2] = -0.5;
    let e = cfg.validate().expect_err("negative F̂_c").to_string();
    assert!(e.contains("supervisor.slave_friction.coulomb_nm"), "{e}");
    let mut cfg = SupervisorConfig::default();
    cfg.slave_friction.smoothing_rad_s = 0.0;
    let e = cfg.validate().expect_err("zero v̂").to_string();
    assert!(
        e.contains("supervisor.slave_friction.smoothing_rad_s"),
        "{e}"
    );
    cfg.slave_friction.smoothing_rad_s = f64::NAN;
    assert!(cfg.validate().is_err());
}
