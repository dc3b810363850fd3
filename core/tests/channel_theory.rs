//! Test 5 of the control issue: the 1-DOF wave channel against its analytic oracles
//! (passivity notes §1). A position-driven master x_m = A sin ωt, a constant delay
//! T_d each way (the plain delay line), and an ideal velocity-controlled slave
//! (ẋ_s = ẋ_sd) against a spring k with a little damping c, integrated implicitly.
//! The force the master feels is fitted over whole periods after the transient:
//! - against the spring, the in-phase stiffness is 1/(1/k + T_d/b) within 5 %;
//! - in free motion it is a mass b·T_d (exactly b·tan(ωT_d)/ω) within 5 %.

use nalgebra::{Matrix2, Vector2};
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::wave::{master_transform, slave_transform};

const DT: f64 = 1e-3;

/// Runs the loop and returns least-squares coefficients of F_md on (r1, r2), where
/// the regressors are picked by `which`: 0 = x, 1 = ẋ, 2 = ẍ.
fn run(b: f64, k: f64, c: f64, td: f64, omega: f64, regress: [usize; 2]) -> Vector2<f64> {
    let delay = (td / DT).round() as usize;
    let mut fwd = DelayLine::new(delay);
    let mut back = DelayLine::new(delay);
    let amp = 1.0;
    let period = std::f64::consts::TAU / omega;
    let settle = 20.0_f64.max(3.0 * period);
    let n_fit = ((4.0 * period) / DT).round() as u64;
    let n_settle = (settle / DT).round() as u64;
    let mut x_s = 0.0;
    let mut us_prev = Sample::default();
    let mut ata = Matrix2::zeros();
    let mut atb = Vector2::zeros();
    for tick in 0..(n_settle + n_fit) {
        let t = tick as f64 * DT;
        let x = amp * (omega * t).sin();
        let xd = amp * omega * (omega * t).cos();
        let xdd = -amp * omega * omega * (omega * t).sin();
        // Master: the wave arriving from the slave this tick (None reads 0).
        let v_m = back.transmit(tick, &us_prev).map_or(0.0, |s| s.value[0]);
        let (f_md, u_m) = master_transform(b, xd, v_m);
        let mut s = Sample::default();
        s.value[0] = u_m;
        let v_s = fwd.transmit(tick, &s).map_or(0.0, |s| s.value[0]);
        // Slave: ẋ = √(2/b) v_s − F/b with F = k (x_prev + T ẋ) + c ẋ, solved implicitly.
        let xd_s = ((2.0 / b).sqrt() * v_s - k * x_s / b) / (1.0 + (k * DT + c) / b);
        x_s += DT * xd_s;
        let f_s = k * x_s + c * xd_s;
        let (xd_check, u_s) = slave_transform(b, f_s, v_s);
        assert!((xd_check - xd_s).abs() < 1e-9 * (1.0 + xd_s.abs()));
        us_prev = Sample::default();
        us_prev.value[0] = u_s;
        if tick >= n_settle {
            let r = [x, xd, xdd];
            let a = Vector2::new(r[regress[0]], r[regress[1]]);
            ata += a * a.transpose();
            atb += a * f_md;
        }
    }
    ata.try_inverse().expect("regressors independent") * atb
}

#[test]
fn felt_stiffness_through_waves_matches_series_spring_and_line() {
    for &(b, k, td) in &[
        (1.0, 10.0, 0.05),
        (1.0, 2.0, 0.1),
        (2.0, 50.0, 0.02),
        (1.0, 5000.0, 0.05), // stiff: explicit Euler would diverge (T k / b = 5)
    ] {
        let omega = 0.3;
        let coef = run(b, k, 0.1 * b, td, omega, [0, 1]);
        let theory = 1.0 / (1.0 / k + td / b);
        let rel = (coef[0] - theory).abs() / theory;
        assert!(
            rel < 0.05,
            "b={b} k={k} Td={td}: felt stiffness {} vs theory {theory} ({:.2} %)",
            coef[0],
            rel * 100.0
        );
        assert!(coef[0] <= b / td * 1.01, "never stiffer than b/T_d");
    }
}

#[test]
fn free_motion_through_waves_feels_like_mass_b_times_delay() {
    for &(b, td) in &[(1.0, 0.05), (2.0, 0.1), (1.0, 0.2)] {
        let omega = 1.0;
        let coef = run(b, 0.0, 0.05 * b, td, omega, [2, 1]);
        let theory = b * td;
        let rel = (coef[0] - theory).abs() / theory;
        assert!(
            rel < 0.05,
            "b={b} Td={td}: felt mass {} vs b·T_d = {theory} ({:.2} %)",
            coef[0],
            rel * 100.0
        );
    }
}
