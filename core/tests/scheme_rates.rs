//! Multi-rate (thesis 4.1.1): the fast loop runs at 1 kHz in the thesis and must
//! also run at 2–10 kHz, with the Jacobians recomputed at 200 Hz whatever the fast
//! rate. Shown here: both sides refresh their Jacobians every rate/200 ticks (and
//! only then), and KFB, PEB and TDPA close the loop over the simulated A465
//! ([`teleop_core::sim::SlaveArm`]) at 2 and 10 kHz as stably and as accurately as
//! at 1 kHz. (The waves' rates are in `scheme_wave.rs`; the full lab rig with the
//! simulated pantograph and operator at 2 and 10 kHz is `lab/tests/rates.rs`.)

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Vector3;
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::energy::ChannelEnergy;
use teleop_core::kinematics::Pose;
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::kfb::KfbConfig;
use teleop_core::scheme::peb::PebConfig;
use teleop_core::scheme::supervisor::{SlaveContext, SlaveLaw, SlaveOut, SlaveRunner};
use teleop_core::scheme::tdpa::TdpaConfig;
use teleop_core::scheme::{
    CartesianMaster, MasterKinematics, MasterState, Mode, SchemeConfig, SlaveSide,
    SupervisorConfig, build,
};
use teleop_core::sim::{ArmParams, SlaveArm};

const Q0: [f64; 6] = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];
const RATES: [f64; 3] = [1000.0, 2000.0, 10000.0];

/// A slave law that records, per tick, whether the Jacobian was fresh and the
/// pose it was handed; it holds (no torque of its own).
struct Probe {
    fresh: Vec<bool>,
    poses: Vec<Vector3<f64>>,
}

impl SlaveLaw for Probe {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        _rx: Option<&Sample>,
        _following: bool,
        _started: bool,
    ) -> SlaveOut {
        self.fresh.push(ctx.jac_fresh);
        self.poses.push(ctx.pose.translation.vector);
        SlaveOut::default()
    }
}

/// The slave's Jacobian and pose are recomputed on ticks 0, n, 2n, … with
/// n = rate/200 (5, 10, 25, 50 at 1, 2, 5, 10 kHz), i.e. 200 times a simulated
/// second, and the pose the law sees stays put in between although the joints
/// move every tick.
#[test]
fn slave_jacobian_refreshes_every_rate_over_200_ticks() {
    for rate in [1000.0, 2000.0, 5000.0, 10000.0] {
        let probe = Probe {
            fresh: Vec::new(),
            poses: Vec::new(),
        };
        let mut s =
            SlaveRunner::new(Crs::default(), probe, &SupervisorConfig::default(), rate).unwrap();
        let n = (rate / 200.0) as usize;
        let ticks = rate as u64; // one second
        let mut q = Q0;
        for tick in 0..ticks {
            q[0] += 1e-4; // moves every tick
            s.step(
                tick,
                &SlaveReading {
                    q,
                    wrench: [0.0; 6],
                    estop: false,
                },
                None,
            );
        }
        let probe = s.law();
        let fresh: Vec<usize> = (0..probe.fresh.len()).filter(|&k| probe.fresh[k]).collect();
        assert_eq!(
            fresh.len(),
            200,
            "{rate} Hz: {} refreshes in 1 s",
            fresh.len()
        );
        assert!(
            fresh.iter().enumerate().all(|(i, &k)| k == i * n),
            "{rate} Hz: refreshed at {:?}…",
            &fresh[..5]
        );
        for k in 1..probe.poses.len() {
            let moved = (probe.poses[k] - probe.poses[k - 1]).norm() > 0.0;
            assert_eq!(moved, probe.fresh[k], "{rate} Hz, tick {k}");
        }
    }
}

/// [`CartesianMaster`] counting its Jacobian evaluations.
struct Counting {
    inner: CartesianMaster,
    states: Arc<AtomicU64>,
}

impl MasterKinematics for Counting {
    fn pose(&self, q: &[f64; 7]) -> Option<Pose> {
        self.inner.pose(q)
    }

    fn state(&self, q: &[f64; 7]) -> Option<MasterState> {
        self.states.fetch_add(1, Ordering::Relaxed);
        self.inner.state(q)
    }
}

/// The master evaluates its Jacobians 200 times a simulated second at every
/// fast rate, for every scheme (through [`build`], as the sites and the lab do).
#[test]
fn master_jacobian_refreshes_200_times_a_second_at_every_rate() {
    for scheme in [
        SchemeConfig::Kfb(KfbConfig::default()),
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ] {
        for rate in [1000.0, 2000.0, 5000.0, 10000.0] {
            let states = Arc::new(AtomicU64::new(0));
            let kin = Counting {
                inner: CartesianMaster::default(),
                states: states.clone(),
            };
            let (mut m, _) = build(
                &scheme,
                rate,
                &SupervisorConfig::default(),
                kin,
                Crs::default(),
            )
            .unwrap();
            for tick in 0..rate as u64 {
                let mut q = [0.0; 7];
                q[0] = 1e-3 * tick as f64;
                let r = MasterReading {
                    q,
                    button: tick < 10,
                    estop: false,
                };
                m.step(tick, &r, None);
            }
            assert_eq!(
                states.load(Ordering::Relaxed),
                200,
                "{} at {rate} Hz",
                scheme.name()
            );
        }
    }
}

/// What one closed-loop run gave.
#[derive(Debug)]
struct Run {
    /// RMSE (cm) over the following ticks of the tool displacement against the
    /// master's displacement one channel delay earlier.
    rmse: f64,
    /// Largest |q̇| of any joint (rad/s).
    max_qd: f64,
    /// Largest |q̇| over the last 0.5 s, the master at rest (rad/s).
    final_qd: f64,
    /// min E(k) (J).
    min_energy: f64,
    /// Ticks on which the slave followed.
    following: u64,
    /// Velocity-limit events at the slave.
    velocity_limit: u64,
}

/// The master (ideal, position-driven) moves 3 cm at 0.5 Hz along x and 1.5 cm at
/// 0.3 Hz along y from t = 0.5 s to 4.5 s, then rests to 6 s; the slave is the
/// simulated A465 (default parameters) at Q0 in free space; 10 ms one-way delay,
/// at `rate` Hz.
fn closed_loop(scheme: &SchemeConfig, rate: f64) -> Run {
    let dt = 1.0 / rate;
    let sup = SupervisorConfig::default();
    let (mut m, mut s) = build(
        scheme,
        rate,
        &sup,
        CartesianMaster::default(),
        Crs::default(),
    )
    .unwrap();
    let mut arm = SlaveArm::try_new(ArmParams::default(), Q0).unwrap();
    let crs = Crs::default();
    let start = crs.fk(&Q0).translation.vector;
    let delay = (0.010 * rate).round() as usize;
    let (mut fwd, mut back) = (DelayLine::new(delay), DelayLine::new(delay));
    let mut from_slave = Sample::default();
    let mut history = vec![Vector3::zeros(); delay + 1];
    let mut e = ChannelEnergy::new(dt);
    let (mut sq, mut n) = (0.0, 0u64);
    let (mut max_qd, mut final_qd) = (0.0_f64, 0.0_f64);
    let ticks = (6.0 * rate) as u64;
    for tick in 0..ticks {
        let t = tick as f64 * dt;
        let go = (t - 0.5).clamp(0.0, 4.0);
        let w = std::f64::consts::TAU;
        let xm = Vector3::new(3.0 * (w * 0.5 * go).sin(), 1.5 * (w * 0.3 * go).sin(), 0.0);
        let mut q = [0.0; 7];
        q[..3].copy_from_slice(xm.as_slice());
        let r = MasterReading {
            q,
            button: t < 0.05,
            estop: false,
        };
        let rx_m = back.transmit(tick, &from_slave);
        let (_, to_slave) = m.step(tick, &r, rx_m.as_ref());
        let rx_s = fwd.transmit(tick, &to_slave);
        let sr = SlaveReading {
            q: arm.encoders(),
            wrench: [0.0; 6],
            estop: false,
        };
        let (c, out) = s.step(tick, &sr, rx_s.as_ref());
        from_slave = out;
        arm.step(dt, &c.tau, &[0.0; 6]);
        e.update(&m.port(), &s.port());
        history[tick as usize % (delay + 1)] = xm;
        // The master's position `delay` ticks ago.
        let delayed = history[(tick as usize + 1) % (delay + 1)];
        if s.status().mode == Mode::Following && tick >= delay as u64 {
            let err = (arm.tool_pose().translation.vector - start) - delayed;
            sq += err.norm_squared();
            n += 1;
        }
        let qd = arm.qd().iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        max_qd = max_qd.max(qd);
        if t > 5.5 {
            final_qd = final_qd.max(qd);
        }
    }
    Run {
        rmse: (sq / n.max(1) as f64).sqrt(),
        max_qd,
        final_qd,
        min_energy: e.min(),
        following: n,
        velocity_limit: s.status().events.velocity_limit,
    }
}

/// KFB, PEB and TDPA over the simulated A465 at 1, 2 and 10 kHz: every run
/// follows, stays finite and slow (no joint over 1 rad/s, no velocity-limit
/// event) and, at 2 and 10 kHz, behaves like at 1 kHz: the RMSE of the tool
/// against the delayed master (below 1 cm at 1 kHz) within ±10 % (+ 0.01 cm of
/// encoder quantization) of the 1 kHz figure (two-sided: a gain discretized with
/// a fixed 1 ms period makes PEB track *better* at 10 kHz, 0.22 against 0.83 cm), and the residual joint motion once
/// the master rests (the last 0.5 s; below 0.05 rad/s at 1 kHz: PEB's integral
/// hunts against the arm's Coulomb friction) no larger than at 1 kHz (25 % +
/// 0.002 rad/s). TDPA keeps E(k) ≥ −1e-9 J at every rate.
#[test]
fn kfb_peb_tdpa_track_alike_at_1_2_and_10_khz_on_the_simulated_arm() {
    for scheme in [
        SchemeConfig::Kfb(KfbConfig::default()),
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ] {
        let name = scheme.name();
        let runs: Vec<Run> = RATES.iter().map(|&r| closed_loop(&scheme, r)).collect();
        for (run, rate) in runs.iter().zip(RATES) {
            eprintln!("{name} at {rate} Hz: {run:?}");
            assert!(
                run.following as f64 > 5.0 * rate,
                "{name} at {rate} Hz: followed {} ticks",
                run.following
            );
            assert!(
                run.rmse.is_finite() && run.max_qd < 1.0 && run.velocity_limit == 0,
                "{name} at {rate} Hz: {run:?}"
            );
            if matches!(scheme, SchemeConfig::Tdpa(_)) {
                assert!(
                    run.min_energy >= -1e-9,
                    "{name} at {rate} Hz: E(k) reached {} J",
                    run.min_energy
                );
            }
        }
        let base = runs[0].rmse;
        assert!(base < 1.0, "{name} at 1 kHz: RMSE {base} cm");
        let rest = runs[0].final_qd;
        assert!(rest < 0.05, "{name} at 1 kHz: {rest} rad/s at rest");
        for (run, rate) in runs.iter().zip(RATES).skip(1) {
            assert!(
                run.final_qd <= 1.25 * rest + 0.002,
                "{name} at {rate} Hz: {} rad/s at rest vs {rest} rad/s at 1 kHz",
                run.final_qd
            );
            assert!(
                (run.rmse - base).abs() <= 0.1 * base + 0.01,
                "{name} at {rate} Hz: RMSE {} cm vs {base} cm at 1 kHz",
                run.rmse
            );
        }
    }
}
