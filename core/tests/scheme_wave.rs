//! The wave schemes end to end (full sides, plain delay line) and the n-DOF wave
//! matrices: E(k) at the ports equals the wave energy S(k) at every tick, S stays
//! ≥ 0, and table 1.3 with D = ½Q(I−S)A⁻ᵀ conserves power for any A, S, Q. With
//! the drift compensation the slave never delivers more wave energy than it
//! received: E(k) ≥ S(k) computed on the received waves, at every tick.

use nalgebra::{Matrix6, Vector6};
use proptest::prelude::*;
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::energy::{ChannelEnergy, WaveEnergy};
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::wave::{DriftCompensator, WaveConfig, WaveMatrixConfig};
use teleop_core::scheme::{CartesianMaster, Mode, SchemeConfig, SupervisorConfig, build};
use teleop_core::wave::WaveMatrix;

const Q0: [f64; 6] = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];

/// A toy joint-space arm: q̈ = (τ − c q̇)/I, semi-implicit Euler.
struct ToyArm {
    q: [f64; 6],
    qd: [f64; 6],
}

impl ToyArm {
    fn step(&mut self, dt: f64, tau: &[f64; 6]) {
        let inertia = [2.0, 2.0, 1.0, 0.1, 0.1, 0.05];
        for j in 0..6 {
            self.qd[j] += dt * (tau[j] - 1.0 * self.qd[j]) / inertia[j];
            self.q[j] += dt * self.qd[j];
        }
    }
}

/// Runs `scheme` for `seconds` at `rate_hz` with a one-way delay `delay_s`; the
/// master releases its button inside the workspace and then moves sinusoidally.
/// Returns the largest |E(k) − S(k)| relative to 1 + |S|, min S, max S,
/// whether the slave followed, and the smallest E(k) − S(k) (S on the waves as
/// sent and received).
fn run(
    scheme: &SchemeConfig,
    rate_hz: f64,
    delay_s: f64,
    seconds: f64,
) -> (f64, f64, f64, bool, f64) {
    let sup = SupervisorConfig::default();
    let (mut master, mut slave) = build(
        scheme,
        rate_hz,
        &sup,
        CartesianMaster::default(),
        Crs::default(),
    )
    .unwrap();
    let dt = 1.0 / rate_hz;
    let d = (delay_s * rate_hz).round() as usize;
    let (mut fwd, mut back) = (DelayLine::new(d), DelayLine::new(d));
    let mut arm = ToyArm {
        q: Q0,
        qd: [0.0; 6],
    };
    let mut from_slave = Sample::default();
    let mut e = ChannelEnergy::new(dt);
    let mut s = WaveEnergy::new(dt);
    let mut worst = 0.0_f64;
    let mut followed = false;
    let mut max_s = 0.0_f64;
    let mut min_gap = f64::INFINITY;
    for tick in 0..(seconds * rate_hz) as u64 {
        let t = tick as f64 * dt;
        let mut q = [0.0; 7];
        q[0] = 2.0 * (3.0 * (t - 0.05).max(0.0)).sin();
        q[1] = 1.0 * (2.0 * (t - 0.05).max(0.0)).sin();
        q[5] = 0.05 * (t - 0.05).max(0.0).sin();
        let mr = MasterReading {
            q,
            button: t < 0.05,
            estop: false,
        };
        let rx_m = back.transmit(tick, &from_slave);
        let (_, to_slave) = master.step(tick, &mr, rx_m.as_ref());
        let rx_s = fwd.transmit(tick, &to_slave);
        let sr = SlaveReading {
            q: arm.q,
            wrench: [0.0; 6],
            estop: false,
        };
        let (cmd, out) = slave.step(tick, &sr, rx_s.as_ref());
        from_slave = out;
        arm.step(dt, &cmd.tau);
        let zero = [0.0; 6];
        let ek = e.update(&master.port(), &slave.port());
        let sk = s.update(
            &to_slave.value,
            &rx_m.map_or(zero, |x| x.value),
            &from_slave.value,
            &rx_s.map_or(zero, |x| x.value),
        );
        max_s = max_s.max(sk);
        worst = worst.max((ek - sk).abs() / (1.0 + sk.abs()));
        min_gap = min_gap.min(ek - sk);
        followed |= slave.status().mode == Mode::Following;
    }
    (worst, s.min(), max_s, followed, min_gap)
}

#[test]
fn port_energy_equals_wave_energy_and_stays_nonnegative() {
    let wave = SchemeConfig::Wave(WaveConfig {
        ki: [30.0, 30.0, 30.0, 5.0, 5.0, 5.0],
        kpi: [0.3, 0.3, 0.3, 0.5, 0.5, 0.5],
        ..WaveConfig::default()
    });
    let matrix = SchemeConfig::WaveMatrix(WaveMatrixConfig {
        ki: [30.0, 30.0, 30.0, 5.0, 5.0, 5.0],
        kpi: [0.3, 0.3, 0.3, 0.5, 0.5, 0.5],
        ..WaveMatrixConfig::default()
    });
    for scheme in [&wave, &matrix] {
        for &(rate, delay) in &[
            (1000.0, 0.05),
            (1000.0, 0.0),
            (5000.0, 0.05),
            (10000.0, 0.02),
        ] {
            let (worst, min_s, max_s, followed, _) = run(scheme, rate, delay, 2.0);
            assert!(followed, "{} at {rate} Hz never followed", scheme.name());
            assert!(
                worst < 1e-9,
                "{} at {rate} Hz: |E − S| up to {worst:e}",
                scheme.name()
            );
            if delay > 0.0 {
                assert!(
                    max_s > 1e-6,
                    "{} at {rate} Hz: no energy in flight ({max_s:e} J)",
                    scheme.name()
                );
            }
            assert!(
                min_s > -1e-12,
                "{} at {rate} Hz: S(k) reached {min_s:e}",
                scheme.name()
            );
        }
    }
}

/// The drift compensation end to end: the booked port energy E(k) never falls
/// below the wave energy S(k) of the waves as sent and received (the slave
/// delivers at most what arrived), so E(k) ≥ S(k) ≥ 0.
#[test]
fn drift_compensation_never_makes_the_port_energy_balance_negative() {
    for &(rate, delay, gain) in &[
        (1000.0, 0.05, 2.0),
        (1000.0, 0.0, 5.0),
        (5000.0, 0.02, 20.0),
    ] {
        let wave = SchemeConfig::Wave(WaveConfig {
            ki: [30.0, 30.0, 30.0, 5.0, 5.0, 5.0],
            kpi: [0.3, 0.3, 0.3, 0.5, 0.5, 0.5],
            drift_gain: gain,
            drift_round_trip_s: 2.0 * delay + 1.0 / rate,
            drift_fraction: 0.5,
            ..WaveConfig::default()
        });
        let (_, min_s, _, followed, min_gap) = run(&wave, rate, delay, 2.0);
        assert!(followed, "{rate} Hz, {delay} s: never followed");
        assert!(
            min_s > -1e-12,
            "{rate} Hz, {delay} s: S(k) reached {min_s:e}"
        );
        assert!(
            min_gap > -1e-12,
            "{rate} Hz, {delay} s: E(k) − S(k) reached {min_gap:e}"
        );
    }
}

proptest! {
    /// For any received waves, sent waves and commanded velocities, the corrected
    /// wave never carries more energy than the received one, summed up to any
    /// tick: B(k) = T/2 Σ (v_s² − v_s'²) ≥ 0, whatever the drift estimate says.
    #[test]
    fn drift_correction_never_delivers_more_wave_energy_than_received(
        gain in 0.1..50.0f64,
        fraction in 0.01..1.0f64,
        round_trip in 0.001..0.05f64,
        seq in proptest::collection::vec(
            (proptest::array::uniform6(-20.0..20.0f64),
             proptest::array::uniform6(-20.0..20.0f64),
             proptest::array::uniform6(-20.0..20.0f64)),
            1..300),
    ) {
        let dt = 1e-3;
        let cfg = WaveConfig {
            drift_gain: gain,
            drift_round_trip_s: round_trip,
            drift_fraction: fraction,
            ..WaveConfig::default()
        };
        let mut dc = DriftCompensator::new(&cfg, dt).expect("gain > 0");
        let (mut e_in, mut e_out) = ([0.0; 6], [0.0; 6]);
        for (v, u, xd) in &seq {
            let out = dc.correct(&Vector6::from(*v));
            dc.commit(&Vector6::from(*xd), u);
            for i in 0..6 {
                e_in[i] += 0.5 * dt * v[i] * v[i];
                e_out[i] += 0.5 * dt * out[i] * out[i];
                prop_assert!(dc.budget()[i] >= 0.0);
                prop_assert!(
                    e_out[i] <= e_in[i] + 1e-12 * (1.0 + e_in[i]),
                    "DOF {}: delivered {} > received {}", i, e_out[i], e_in[i]
                );
            }
        }
    }
}

fn random_matrix() -> impl Strategy<Value = Matrix6<f64>> {
    proptest::collection::vec(-1.0..1.0f64, 36).prop_map(|v| Matrix6::from_column_slice(&v))
}

proptest! {
    #[test]
    fn matrix_waves_conserve_power_for_any_a_s_q(
        a in random_matrix(), r in random_matrix(), m in random_matrix(),
        f in proptest::array::uniform6(-10.0..10.0f64), x in proptest::array::uniform6(-10.0..10.0f64),
    ) {
        let a = a + Matrix6::identity() * 3.0; // nonsingular
        let s = r - r.transpose();
        let q = (m + Matrix6::identity() * 0.1).qr().q();
        let w = WaveMatrix::new(a, s, q).unwrap();
        let (f, x) = (Vector6::from(f), Vector6::from(x));
        let (u, v) = w.encode(&f, &x);
        let lhs = f.dot(&x);
        prop_assert!((lhs - 0.5 * (u.norm_squared() - v.norm_squared())).abs() < 1e-9 * (1.0 + lhs.abs()));
        // Master transform: (ẋ, v) → (F, u) conserves power; decode inverts encode.
        let (fm, um) = w.master(&x, &v);
        prop_assert!((fm.dot(&x) - 0.5 * (um.norm_squared() - v.norm_squared())).abs() < 1e-8 * (1.0 + fm.dot(&x).abs()));
        let (fd, xd) = w.decode(&u, &v);
        prop_assert!((fd - f).norm() < 1e-8 * (1.0 + f.norm()) && (xd - x).norm() < 1e-8 * (1.0 + x.norm()));
        // Slave transform: (F, v_s) → (ẋ, u_s) with Fᵀẋ = ½(|v_s|² − |u_s|²).
        let (xs, us) = w.slave(&f, &u);
        prop_assert!((f.dot(&xs) - 0.5 * (u.norm_squared() - us.norm_squared())).abs() < 1e-8 * (1.0 + f.dot(&xs).abs()));
    }

    #[test]
    fn thesis_d_without_q_breaks_power_unless_q_is_identity(m in random_matrix()) {
        let q = (m + Matrix6::identity() * 0.1).qr().q();
        prop_assume!((q - Matrix6::identity()).norm() > 0.5);
        let a = Matrix6::identity() * 0.7;
        let w = WaveMatrix::new(a, Matrix6::zeros(), q).unwrap();
        let d_thesis = 0.5 * a.try_inverse().unwrap().transpose();
        let (f, x) = (Vector6::repeat(1.0), Vector6::new(1.0, -2.0, 0.5, 3.0, -1.0, 2.0));
        let u = w.a * f + w.b * x;
        let v = w.c * f - d_thesis * x;
        let err = (f.dot(&x) - 0.5 * (u.norm_squared() - v.norm_squared())).abs();
        // The corrected D holds; the printed one generally does not.
        let (u2, v2) = w.encode(&f, &x);
        prop_assert!((f.dot(&x) - 0.5 * (u2.norm_squared() - v2.norm_squared())).abs() < 1e-9);
        prop_assert!(err > 1e-6 || (w.d - d_thesis).norm() < 1e-6);
    }
}
