//! The supervisor around every scheme: start-up (5.6 item 3), clutch re-anchoring
//! with no jump (KFB's pose offset, and the velocity schemes' hold and restart),
//! the latched e-stop on both sides (B.1), motion and force scaling (outside the
//! channel, so a passive channel stays passive), F/T bias removal, and the slave's
//! safety against NaN input, stale commands and joint limits (table 4.3).

use teleop_core::channel::{Channel, DelayLine, Flags, Sample};
use teleop_core::device::{MasterCommand, MasterReading, SlaveCommand, SlaveReading};
use teleop_core::energy::{ChannelEnergy, SI_POWER_WEIGHTS, WaveEnergy};
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::kfb::KfbConfig;
use teleop_core::scheme::peb::PebConfig;
use teleop_core::scheme::supervisor::VelocityEstimator;
use teleop_core::scheme::tdpa::TdpaConfig;
use teleop_core::scheme::wave::{WaveConfig, WaveMatrixConfig};
use teleop_core::scheme::{
    BoxedMaster, BoxedSlave, CartesianMaster, Mode, SchemeConfig, SupervisorConfig, build,
};

const Q0: [f64; 6] = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];

/// The sides over the ideal Cartesian master. These tests set the master's
/// joints directly (a kinematically driven handle that no torque moves), so the
/// supervisor estimates its velocity with the filtered derivative: the wave
/// schemes' default observer predicts the handle from the motor torques, a model
/// that holds for a device (the lab's) and not for this stand-in.
fn sides(scheme: &SchemeConfig, sup: &SupervisorConfig) -> (BoxedMaster, BoxedSlave) {
    let sup = SupervisorConfig {
        master_velocity: VelocityEstimator::Filtered,
        ..sup.clone()
    };
    build(
        scheme,
        1000.0,
        &sup,
        CartesianMaster::default(),
        Crs::default(),
    )
    .unwrap()
}

fn all_schemes() -> Vec<SchemeConfig> {
    vec![
        SchemeConfig::Kfb(KfbConfig::default()),
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Wave(WaveConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ]
}

fn mr(x: f64, button: bool) -> MasterReading {
    let mut q = [0.0; 7];
    q[0] = x;
    MasterReading {
        q,
        button,
        estop: false,
    }
}

fn sr(q: [f64; 6]) -> SlaveReading {
    SlaveReading {
        q,
        wrench: [0.0; 6],
        estop: false,
    }
}

fn cmd(value: [f64; 6]) -> Sample {
    Sample {
        value,
        energy: 0.0,
        flags: Flags::default(),
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn following_starts_only_on_button_release_inside_the_dexterous_workspace() {
    for scheme in all_schemes() {
        let (mut m, _) = sides(&scheme, &SupervisorConfig::default());
        let mut tick = 0;
        let mut step = |m: &mut BoxedMaster, x: f64, b: bool| {
            let (c, s) = m.step(tick, &mr(x, b), None);
            tick += 1;
            (c, s)
        };
        // Never pressed, inside: waiting (released from power-on does not count).
        for _ in 0..10 {
            let (c, s) = step(&mut m, 0.0, false);
            assert!(s.flags.clutch && c.tau.iter().all(|t| *t == 0.0));
        }
        assert_eq!(m.status().mode, Mode::WaitingForStart);
        // Pressed and released outside the dexterous box (±30 cm): still waiting.
        step(&mut m, 50.0, true);
        step(&mut m, 50.0, false);
        assert_eq!(m.status().mode, Mode::WaitingForStart, "{}", scheme.name());
        // Pressed, brought inside, released: following.
        for i in 0..20 {
            step(&mut m, 50.0 - 2.5 * i as f64, true);
        }
        let (_, s) = step(&mut m, 0.0, false);
        assert_eq!(m.status().mode, Mode::Following, "{}", scheme.name());
        assert!(!s.flags.clutch);
        // Afterwards the button is the clutch.
        step(&mut m, 0.0, true);
        assert_eq!(m.status().mode, Mode::Clutched);
        step(&mut m, 0.0, false);
        assert_eq!(m.status().mode, Mode::Following);
    }
}

/// A toy joint-space arm, well damped: q̈ = (τ − c q̇ − k (q − q0))/I,
/// semi-implicit Euler; `k` (N·m/rad) is a joint-space spring to Q0 standing in
/// for an environment that resists the motion (0: free motion).
struct ToyArm {
    q: [f64; 6],
    qd: [f64; 6],
    k: f64,
}

impl ToyArm {
    fn new(k: f64) -> Self {
        ToyArm {
            q: Q0,
            qd: [0.0; 6],
            k,
        }
    }

    fn step(&mut self, dt: f64, tau: &[f64; 6]) {
        let inertia = [0.2, 0.2, 0.1, 0.01, 0.01, 0.005];
        let damping = [5.0, 5.0, 5.0, 0.3, 0.3, 0.2];
        for j in 0..6 {
            let spring = if j < 3 {
                self.k * (self.q[j] - Q0[j])
            } else {
                0.0
            };
            self.qd[j] += dt * (tau[j] - damping[j] * self.qd[j] - spring) / inertia[j];
            self.q[j] += dt * self.qd[j];
        }
    }
}

/// The whole loop at 1 kHz: both sides of a scheme, a delay line each way and the
/// toy arm.
struct Loop {
    m: BoxedMaster,
    s: BoxedSlave,
    fwd: DelayLine,
    back: DelayLine,
    arm: ToyArm,
    from_slave: Sample,
    tick: u64,
}

/// What one tick of [`Loop`] produced.
struct Tick {
    mc: MasterCommand,
    sc: SlaveCommand,
    to_slave: Sample,
    rx_m: Option<Sample>,
    rx_s: Option<Sample>,
}

impl Loop {
    fn new(scheme: &SchemeConfig, sup: &SupervisorConfig, delay: usize, k: f64) -> Self {
        let (m, s) = sides(scheme, sup);
        Loop {
            m,
            s,
            fwd: DelayLine::new(delay),
            back: DelayLine::new(delay),
            arm: ToyArm::new(k),
            from_slave: Sample::default(),
            tick: 0,
        }
    }

    fn step(&mut self, q: [f64; 7], button: bool) -> Tick {
        let tick = self.tick;
        self.tick += 1;
        let reading = MasterReading {
            q,
            button,
            estop: false,
        };
        let rx_m = self.back.transmit(tick, &self.from_slave);
        let (mc, to_slave) = self.m.step(tick, &reading, rx_m.as_ref());
        let rx_s = self.fwd.transmit(tick, &to_slave);
        let (sc, out) = self.s.step(tick, &sr(self.arm.q), rx_s.as_ref());
        self.from_slave = out;
        self.arm.step(1e-3, &sc.tau);
        Tick {
            mc,
            sc,
            to_slave,
            rx_m,
            rx_s,
        }
    }

    /// The tool position by forward kinematics (cm).
    fn tool(&self) -> nalgebra::Vector3<f64> {
        Crs::default().fk(&self.arm.q).translation.vector
    }
}

/// KFB with a delay of 5 ticks over a toy arm: after a clutch, the slave's
/// commanded pose is re-anchored, so releasing the clutch causes no jump, and the
/// motion made while clutched is not replayed.
#[test]
fn kfb_clutch_reanchors_without_a_jump() {
    let sup = SupervisorConfig {
        bias_time_s: 0.0,
        ..SupervisorConfig::default()
    };
    let (mut m, mut s) = sides(&SchemeConfig::Kfb(KfbConfig::default()), &sup);
    let (mut fwd, mut back) = (DelayLine::new(5), DelayLine::new(5));
    let crs = Crs::default();
    let mut arm = ToyArm::new(0.0);
    let mut from_slave = Sample::default();
    let mut x = 0.0;
    let mut max_tau_at_release = 0.0_f64;
    let mut max_err_at_release = 0.0_f64;
    let start = crs.fk(&Q0).translation.vector;
    let mut held = start;
    for tick in 0..4000u64 {
        // Script: press/release to start; move +3 cm; clutch and move +10 cm;
        // release; move +3 cm; rest.
        let (button, dx) = match tick {
            0..=9 => (true, 0.0),
            10..=499 => (false, 0.0),
            500..=999 => (false, 3.0 / 500.0),
            1000..=1999 => (true, if tick < 1500 { 10.0 / 500.0 } else { 0.0 }),
            2000..=2499 => (false, 0.0),
            2500..=2999 => (false, 3.0 / 500.0),
            _ => (false, 0.0),
        };
        x += dx;
        let rx_m = back.transmit(tick, &from_slave);
        let (_, to_slave) = m.step(tick, &mr(x, button), rx_m.as_ref());
        let rx_s = fwd.transmit(tick, &to_slave);
        let (c, out) = s.step(tick, &sr(arm.q), rx_s.as_ref());
        from_slave = out;
        let st = s.status();
        if (1200..2000).contains(&tick) {
            assert_eq!(st.mode, Mode::Clutched);
        }
        if (1990..2040).contains(&tick) {
            max_tau_at_release = max_tau_at_release.max(norm(&c.tau));
            if st.mode == Mode::Following {
                max_err_at_release = max_err_at_release.max(norm(&st.tracking_error[..3]));
            }
        }
        if tick == 1200 {
            held = crs.fk(&arm.q).translation.vector;
            assert!(
                ((held - start).x - 3.0).abs() < 0.5,
                "slave at {} cm",
                (held - start).x
            );
        }
        if tick == 1990 {
            // Clutched: the slave held while the master moved 10 cm.
            let p = crs.fk(&arm.q).translation.vector;
            assert!(
                (p - held).norm() < 0.02,
                "slave moved {} cm while clutched",
                (p - held).norm()
            );
        }
        arm.step(1e-3, &c.tau);
    }
    assert!(
        max_tau_at_release < 1.0,
        "torque jump on release: {max_tau_at_release} N·m"
    );
    assert!(
        max_err_at_release < 0.05,
        "pose jump on release: {max_err_at_release} cm"
    );
    // After release the slave moves 3 cm from where it held (the 10 cm moved
    // while clutched is not replayed).
    let p = crs.fk(&arm.q).translation.vector;
    assert!(
        ((p - held).x - 3.0).abs() < 0.1,
        "slave moved {} cm after release",
        (p - held).x
    );
    assert!((p - held).yz().norm() < 0.1);
}

#[test]
fn estop_latches_on_both_sides_whichever_side_presses_it() {
    for scheme in all_schemes() {
        for slave_presses in [false, true] {
            let sup = SupervisorConfig {
                bias_time_s: 0.0,
                ..SupervisorConfig::default()
            };
            let (mut m, mut s) = sides(&scheme, &sup);
            let (mut fwd, mut back) = (DelayLine::new(20), DelayLine::new(20));
            let mut from_slave = Sample::default();
            for tick in 0..400u64 {
                let press = (200..203).contains(&tick);
                let mut r = mr(0.0, tick < 10);
                r.estop = press && !slave_presses;
                let rx_m = back.transmit(tick, &from_slave);
                let (mc, to_slave) = m.step(tick, &r, rx_m.as_ref());
                let rx_s = fwd.transmit(tick, &to_slave);
                let mut sread = sr(Q0);
                sread.estop = press && slave_presses;
                let (_, out) = s.step(tick, &sread, rx_s.as_ref());
                from_slave = out;
                if tick == 150 {
                    assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
                }
                if tick > 260 {
                    assert_eq!(m.status().mode, Mode::EStopped, "{}", scheme.name());
                    assert_eq!(s.status().mode, Mode::EStopped, "{}", scheme.name());
                    assert!(mc.tau.iter().all(|t| *t == 0.0));
                    assert!(to_slave.flags.estop && out.flags.estop);
                }
            }
        }
    }
}

/// Drives a slave side alone with fabricated master samples.
fn following_slave(scheme: &SchemeConfig, q: [f64; 6]) -> BoxedSlave {
    let sup = SupervisorConfig {
        bias_time_s: 0.0,
        ..SupervisorConfig::default()
    };
    let (_, mut s) = sides(scheme, &sup);
    // The master's start-up first (clutch flag set), as a real master sends it:
    // the slave follows only after it has seen it.
    let mut startup = cmd([0.0; 6]);
    startup.flags.clutch = true;
    startup.flags.button = true;
    for tick in 0..10 {
        s.step(tick, &sr(q), Some(&startup));
    }
    for tick in 10..50 {
        s.step(tick, &sr(q), Some(&cmd([0.0; 6])));
    }
    assert_eq!(s.status().mode, Mode::Following);
    s
}

#[test]
fn slave_does_not_follow_a_master_whose_start_up_it_never_saw() {
    for scheme in all_schemes() {
        let sup = SupervisorConfig {
            bias_time_s: 0.0,
            ..SupervisorConfig::default()
        };
        let (_, mut s) = sides(&scheme, &sup);
        let q = [0.0, 0.2, 0.3, 0.0, 1.2, 0.0];
        for tick in 0..50 {
            s.step(tick, &sr(q), Some(&cmd([0.0; 6])));
        }
        assert_eq!(s.status().mode, Mode::WaitingForStart, "{}", scheme.name());
        // After a restart (link lost), following needs the start-up again.
        let mut startup = cmd([0.0; 6]);
        startup.flags.clutch = true;
        startup.flags.button = true;
        startup.flags.button = true;
        s.step(50, &sr(q), Some(&startup));
        s.step(51, &sr(q), Some(&cmd([0.0; 6])));
        assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
        s.restart(false);
        for tick in 52..80 {
            s.step(tick, &sr(q), Some(&cmd([0.0; 6])));
        }
        assert_eq!(s.status().mode, Mode::WaitingForStart, "{}", scheme.name());
    }
}

#[test]
fn slave_holds_and_reports_on_non_finite_input() {
    for scheme in all_schemes() {
        let mut s = following_slave(&scheme, Q0);
        let mut bad = cmd([f64::NAN, 0.0, f64::INFINITY, 0.0, 0.0, 0.0]);
        bad.energy = f64::NAN;
        let (c, out) = s.step(50, &sr(Q0), Some(&bad));
        assert!(c.tau.iter().all(|t| t.is_finite()), "{}", scheme.name());
        assert!(out.value.iter().all(|v| v.is_finite()) && out.energy.is_finite());
        assert_eq!(s.status().mode, Mode::Holding);
        assert!(s.status().events.non_finite_input >= 1);
        // NaN encoders and NaN wrench: still finite torques, hold.
        let mut r = sr(Q0);
        r.q[2] = f64::NAN;
        r.wrench[0] = f64::NAN;
        let (c, _) = s.step(51, &r, Some(&cmd([1.0; 6])));
        assert!(
            c.tau.iter().all(|t| t.is_finite() && t.abs() < 1.0),
            "{:?}",
            c.tau
        );
        assert_eq!(s.status().mode, Mode::Holding);
        // Back to good input: following again.
        s.step(52, &sr(Q0), Some(&cmd([0.0; 6])));
        assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
    }
}

#[test]
fn slave_holds_position_on_stale_commands() {
    for scheme in all_schemes() {
        let mut s = following_slave(&scheme, Q0);
        let mut q = Q0;
        for tick in 50..300u64 {
            let (c, out) = s.step(tick, &sr(q), None);
            // Holding on a stale link is not waiting for a start-up: the
            // robot's button bit stays clear (the operator owes nothing).
            assert!(!out.flags.button, "{}", scheme.name());
            if tick == 100 {
                // 100 ms watchdog not yet expired.
                assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
            }
            if tick > 152 {
                assert_eq!(s.status().mode, Mode::Holding, "{}", scheme.name());
            }
            if tick > 160 {
                // The hold PD pulls a displaced joint back.
                assert!(c.tau[0] < 0.0, "{}: {:?}", scheme.name(), c.tau);
            }
            if tick == 160 {
                q[0] += 0.01;
            }
        }
        assert!(s.status().events.stale_command > 0);
        s.step(300, &sr(q), Some(&cmd([0.0; 6])));
        assert_eq!(s.status().mode, Mode::Following);
    }
}

#[test]
fn joint_at_its_limit_gets_the_pd_hold_instead_of_torque_pushing_past_it() {
    let crs = Crs::default();
    let mut q = Q0;
    q[1] = crs.limits.upper[1];
    // ẋ_sd = J e₂: the Cartesian velocity of joint 2 moving up; PI torque
    // τ = Jᵀ W K J e₂ has τ₂ > 0, i.e. past the limit.
    let j = crs.jacobian(&q);
    let xd: [f64; 6] = j.column(1).into_owned().into();
    for scheme in [
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ] {
        let mut s = following_slave(&scheme, q);
        let before = s.status().events.joint_limit;
        let mut tau2 = 0.0;
        for tick in 50..60 {
            let (c, _) = s.step(tick, &sr(q), Some(&cmd(xd)));
            tau2 = c.tau[1];
        }
        assert!(s.status().events.joint_limit > before, "{}", scheme.name());
        assert!(
            tau2.abs() < 1e-9,
            "{}: τ₂ = {tau2} at the limit",
            scheme.name()
        );
        // Commanding away from the limit is let through.
        let away = xd.map(|v| -v);
        let (c, _) = s.step(60, &sr(q), Some(&cmd(away)));
        assert!(c.tau[1] < 0.0, "{}", scheme.name());
    }
}

#[test]
fn ft_bias_is_averaged_at_start_up_and_removed() {
    let sup = SupervisorConfig::default(); // 0.2 s of bias averaging
    let (_, mut s) = sides(&SchemeConfig::Kfb(KfbConfig::default()), &sup);
    let bias = [3.0, -1.0, 0.5, 0.02, 0.0, -0.01];
    let mut out = Sample::default();
    for tick in 0..400u64 {
        let mut r = sr(Q0);
        r.wrench = bias;
        if tick >= 300 {
            r.wrench[2] += 4.0; // contact
        }
        let (_, o) = s.step(tick, &r, Some(&cmd([0.0; 6])));
        if tick < 200 {
            assert_ne!(
                s.status().mode,
                Mode::Following,
                "no following during bias removal"
            );
        }
        if tick == 250 {
            assert!(norm(&o.value) < 1e-12, "bias left: {:?}", o.value);
        }
        out = o;
    }
    assert!((out.value[2] - 4.0).abs() < 1e-12 && out.value[0].abs() < 1e-12);
}

#[test]
fn kfb_unreachable_pose_holds_the_last_feasible_target_and_reports() {
    let mut s = following_slave(&SchemeConfig::Kfb(KfbConfig::default()), Q0);
    // The first pose anchored at Q0's tool pose; 200 cm further is out of reach.
    let mut far = [0.0; 6];
    far[0] = 200.0;
    let mut tau = [1.0; 6];
    for tick in 50..60 {
        let (c, _) = s.step(tick, &sr(Q0), Some(&cmd(far)));
        tau = c.tau;
    }
    assert!(s.status().events.ik_infeasible >= 10);
    assert_eq!(s.status().mode, Mode::Following);
    assert!(norm(&tau) < 1e-6, "no motion commanded: {tau:?}");
}

#[test]
fn joint_faster_than_its_limit_is_damped_and_reported() {
    let mut s = following_slave(&SchemeConfig::Peb(PebConfig::default()), Q0);
    let mut q = Q0;
    let mut last = [0.0; 6];
    for tick in 50..80 {
        q[3] += 0.01; // 10 rad/s on joint 4 (limit 5 rad/s)
        let (c, _) = s.step(tick, &sr(q), Some(&cmd([0.0; 6])));
        last = c.tau;
    }
    assert!(s.status().events.velocity_limit > 0);
    assert!(
        last[3] < 0.0 && last.iter().all(|t| t.is_finite()),
        "{last:?}"
    );
}

/// The schemes that send velocities forward (PEB, waves one-per-DOF and matrix,
/// TDPA), with the table 4.4 wave impedances' filters.
fn velocity_schemes() -> Vec<SchemeConfig> {
    vec![
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Wave(WaveConfig::default()),
        SchemeConfig::WaveMatrix(WaveMatrixConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ]
}

/// The master's joint vector with the handle at (x, y, 0) cm, no rotation.
fn at(x: f64, y: f64) -> [f64; 7] {
    let mut q = [0.0; 7];
    q[0] = x;
    q[1] = y;
    q
}

/// Velocity schemes with a delay of 5 ticks over a toy arm. Re-anchoring a
/// velocity command means: while clutched the slave holds (in place to 0.02 cm)
/// and the master sends nothing that moves it (zero velocity or wave, clutch flag
/// set) however fast it moves; on release no stale motion comes out (the slave
/// stays within 0.02 cm of where it held while the master rests, and the torque
/// does not step by more than 0.05 N·m from one tick to the next across the
/// release); afterwards the slave follows the master's motion from the new anchor
/// (3 cm more, not the 10 cm moved while clutched).
#[test]
fn velocity_schemes_clutch_holds_the_slave_and_reanchors_without_a_jump() {
    let sup = SupervisorConfig {
        bias_time_s: 0.0,
        ..SupervisorConfig::default()
    };
    for scheme in velocity_schemes() {
        let name = scheme.name();
        let mut lp = Loop::new(&scheme, &sup, 5, 0.0);
        let start = lp.tool();
        let mut held = start;
        let mut x = 0.0;
        let mut prev_tau = [0.0; 6];
        let mut max_step_at_release = 0.0_f64;
        let mut max_drift_after_release = 0.0_f64;
        let mut resumed_at = None;
        for tick in 0..4000u64 {
            let (button, dx) = match tick {
                0..=9 => (true, 0.0),
                10..=499 => (false, 0.0),
                500..=999 => (false, 3.0 / 500.0),
                1000..=1999 => (true, if tick < 1500 { 10.0 / 500.0 } else { 0.0 }),
                2000..=2499 => (false, 0.0),
                2500..=2999 => (false, 3.0 / 500.0),
                _ => (false, 0.0),
            };
            x += dx;
            let t = lp.step(at(x, 0.0), button);
            let mode = lp.s.status().mode;
            if (1000..2000).contains(&tick) {
                // The master's motion while clutched never enters the channel.
                assert!(t.to_slave.flags.clutch, "{name}");
                assert!(
                    t.to_slave.value.iter().all(|v| *v == 0.0),
                    "{name}: clutched master sent {:?}",
                    t.to_slave.value
                );
            }
            if (1200..2000).contains(&tick) {
                assert_eq!(mode, Mode::Clutched, "{name}");
                assert!(
                    (lp.tool() - held).norm() < 0.02,
                    "{name}: slave moved {} cm while clutched",
                    (lp.tool() - held).norm()
                );
            }
            if tick == 1199 {
                held = lp.tool();
                assert!(
                    (2.0..3.2).contains(&(held - start).x),
                    "{name}: slave at {} cm before the clutch",
                    (held - start).x
                );
            }
            if (1990..2100).contains(&tick) {
                let step = (0..6)
                    .map(|j| (t.sc.tau[j] - prev_tau[j]).abs())
                    .fold(0.0, f64::max);
                max_step_at_release = max_step_at_release.max(step);
            }
            if mode == Mode::Following && tick > 1500 && resumed_at.is_none() {
                resumed_at = Some(tick);
            }
            if (2000..2500).contains(&tick) {
                max_drift_after_release = max_drift_after_release.max((lp.tool() - held).norm());
            }
            prev_tau = t.sc.tau;
        }
        let resumed = resumed_at.expect("following resumed after the clutch");
        assert!(
            (2000..2020).contains(&resumed),
            "{name}: resumed at tick {resumed}"
        );
        assert!(
            max_step_at_release < 0.05,
            "{name}: torque step {max_step_at_release} N·m across the release"
        );
        assert!(
            max_drift_after_release < 0.02,
            "{name}: slave jumped {max_drift_after_release} cm after release"
        );
        let p = lp.tool();
        assert!(
            ((p - held).x - 3.0).abs() < 0.15,
            "{name}: slave moved {} cm after release (3 expected, 13 if replayed)",
            (p - held).x
        );
        assert!((p - held).yz().norm() < 0.1, "{name}");
    }
}

/// Every scheme, 5 ticks of delay, with motion scale 2 and 0.5: the master moves
/// (3, 1, 0) cm and rests; the slave's displacement is the scaled master
/// displacement to 3 % (+ 0.02 cm; TDPA 5 %, see below), translation only (the
/// orientation is not scaled and stays put). KFB, PEB and the waves land within
/// 10⁻⁴ cm.
#[test]
fn motion_scale_scales_the_slave_displacement_for_every_scheme() {
    let mut schemes = all_schemes();
    schemes.push(SchemeConfig::WaveMatrix(WaveMatrixConfig::default()));
    for scheme in schemes {
        for scale in [2.0, 0.5] {
            let name = scheme.name();
            let sup = SupervisorConfig {
                bias_time_s: 0.0,
                motion_scale: scale,
                ..SupervisorConfig::default()
            };
            let mut lp = Loop::new(&scheme, &sup, 5, 0.0);
            let crs = Crs::default();
            let mut start = None;
            let (mut x, mut y) = (0.0, 0.0);
            for tick in 0..3000u64 {
                if (500..1000).contains(&tick) {
                    x += 3.0 / 500.0;
                    y += 1.0 / 500.0;
                }
                lp.step(at(x, y), tick < 10);
                if tick == 499 {
                    assert_eq!(lp.s.status().mode, Mode::Following, "{name}");
                    start = Some(crs.fk(&lp.arm.q));
                }
            }
            let start = start.unwrap();
            let end = crs.fk(&lp.arm.q);
            let d = end.translation.vector - start.translation.vector;
            let want = nalgebra::Vector3::new(3.0, 1.0, 0.0) * scale;
            // TDPA's passivity controller bends the velocity command whenever the
            // slave's output energy runs ahead of the master's input as last
            // received (a round trip behind): its known position drift, 3.5 % here.
            let tol = if matches!(scheme, SchemeConfig::Tdpa(_)) {
                0.05
            } else {
                0.03
            };
            assert!(
                (d - want).norm() < tol * want.norm() + 0.02,
                "{name} × {scale}: slave moved {d:?} cm, want {want:?}"
            );
            let turned = (end.rotation.matrix() - start.rotation.matrix()).norm();
            // TDPA's α, β are scalars on all six DOFs: its drift turns the tool too.
            let tol_r = if matches!(scheme, SchemeConfig::Tdpa(_)) {
                0.03
            } else {
                5e-3
            };
            assert!(
                turned < tol_r,
                "{name} × {scale}: orientation changed by {turned} (‖ΔR‖)"
            );
        }
    }
}

/// A master side brought to following at the origin and then fed `rx`.
fn master_torques(
    scheme: &SchemeConfig,
    force_scale: f64,
    rx: &[Sample],
) -> Vec<(MasterCommand, Sample, [f64; 12])> {
    let sup = SupervisorConfig {
        force_scale,
        ..SupervisorConfig::default()
    };
    let (mut m, _) = sides(scheme, &sup);
    for tick in 0..20 {
        m.step(tick, &mr(0.0, tick < 10), None);
    }
    assert_eq!(m.status().mode, Mode::Following);
    let out: Vec<_> = rx
        .iter()
        .enumerate()
        .map(|(i, s)| {
            // The handle moves a little, so velocity-dependent laws have work to do.
            let x = 0.0005 * i as f64;
            let (c, out) = m.step(20 + i as u64, &mr(x, false), Some(s));
            let p = m.port();
            let mut port = [0.0; 12];
            port[..6].copy_from_slice(&p.force);
            port[6..].copy_from_slice(&p.velocity);
            (c, out, port)
        })
        .collect();
    // In the linear range: nothing saturated, so the comparison is exact.
    assert_eq!(
        m.status().events.saturated,
        0,
        "{}: {:?}",
        scheme.name(),
        out.iter().map(|o| o.0.tau).collect::<Vec<_>>()
    );
    out
}

/// Every scheme, force scale 0.5 and 2: the torque the master applies is exactly
/// s × the torque at scale 1 (inside the device's limits), while what the master
/// sends and its channel port are untouched by s: force scaling sits outside the
/// channel, between the channel's force and the handle, so it cannot make the
/// channel generate energy. For KFB and PEB the displayed force is also checked
/// against the received one: τ = s·w∘F_env (KFB), τ = −s·w∘F_s (PEB), with w the
/// SI weights of the ideal Cartesian master's Jᵀ.
#[test]
fn force_scale_multiplies_the_displayed_force_and_leaves_the_channel_alone() {
    let rx: Vec<Sample> = (0..30)
        .map(|i| {
            let a = 1.0 + 0.02 * i as f64;
            cmd([
                0.25 * a,
                -0.05 * a,
                -0.25 * a,
                0.0004 * a,
                -0.0002 * a,
                0.0002 * a,
            ])
        })
        .collect();
    let mut schemes = all_schemes();
    schemes.push(SchemeConfig::WaveMatrix(WaveMatrixConfig::default()));
    for scheme in &schemes {
        let name = scheme.name();
        let unit = master_torques(scheme, 1.0, &rx);
        assert!(
            unit.iter().any(|(c, _, _)| norm(&c.tau) > 1e-4),
            "{name}: nothing displayed"
        );
        for s in [0.5, 2.0] {
            let scaled = master_torques(scheme, s, &rx);
            for (k, ((c1, o1, p1), (cs, os, ps))) in unit.iter().zip(&scaled).enumerate() {
                for j in 0..7 {
                    assert!(
                        (cs.tau[j] - s * c1.tau[j]).abs() <= 1e-12 * (1.0 + c1.tau[j].abs()),
                        "{name} × {s}, tick {k}, joint {j}: {} vs {}",
                        cs.tau[j],
                        s * c1.tau[j]
                    );
                }
                assert_eq!(o1, os, "{name} × {s}: the sample sent changed");
                assert_eq!(p1, ps, "{name} × {s}: the channel port changed");
            }
            let sign = match scheme {
                SchemeConfig::Kfb(_) => Some(1.0),
                SchemeConfig::Peb(_) => Some(-1.0),
                _ => None,
            };
            if let Some(sign) = sign {
                for ((c, _, _), r) in scaled.iter().zip(&rx) {
                    for (i, w) in SI_POWER_WEIGHTS.iter().enumerate() {
                        let want = sign * s * w * r.value[i];
                        assert!(
                            (c.tau[i] - want).abs() < 1e-12,
                            "{name} × {s}: τ[{i}] = {} vs {want}",
                            c.tau[i]
                        );
                    }
                }
            }
        }
    }
}

/// A light master handle (0.2 kg, 0.5 N·s/m) held by a hand spring (300 N/m,
/// 2 N·s/m) that tracks a reference; the displayed force pushes back, so force
/// scaling changes the master's motion. Ideal Cartesian master: F = τ / w.
struct ToyHandle {
    x: [f64; 3],
    v: [f64; 3],
}

impl ToyHandle {
    fn step(&mut self, dt: f64, reference: &[f64; 3], tau: &[f64; 7]) {
        for i in 0..3 {
            let hand = 3.0 * (reference[i] - self.x[i]) - 0.02 * self.v[i];
            let f = hand + tau[i] / SI_POWER_WEIGHTS[i] - 0.005 * self.v[i];
            // F in N, x in cm: a = 100 F / m.
            self.v[i] += dt * 100.0 * f / 0.2;
            self.x[i] += dt * self.v[i];
        }
    }
}

/// The passive schemes (waves, matrix waves, TDPA) with 50 ms delay each way,
/// against a springy toy arm (the slave pushes back) and a hand-held master that
/// feels the scaled force: with motion scale 2 or 0.5 and force scale 0.5 or 2
/// the channel energy E(k) stays ≥ −1e-9 J at every tick (and for waves equals the
/// wave energy S(k)), while energy does flow (E reaches > 1e-4 J) and forces are
/// displayed. Scaling is applied outside the wave transforms (ẋ is scaled before
/// encoding, the decoded force after), so the channel sees only its own units.
#[test]
fn scaled_passive_channels_never_generate_energy() {
    for scheme in [
        SchemeConfig::Wave(WaveConfig::default()),
        SchemeConfig::WaveMatrix(WaveMatrixConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ] {
        for (ms, fs) in [(2.0, 0.5), (0.5, 2.0), (2.0, 2.0), (1.0, 1.0)] {
            let name = scheme.name();
            let sup = SupervisorConfig {
                bias_time_s: 0.0,
                motion_scale: ms,
                force_scale: fs,
                ..SupervisorConfig::default()
            };
            let mut lp = Loop::new(&scheme, &sup, 50, 20.0);
            let mut hand = ToyHandle {
                x: [0.0; 3],
                v: [0.0; 3],
            };
            let mut e = ChannelEnergy::new(1e-3);
            let mut w = WaveEnergy::new(1e-3);
            let mut max_e = 0.0_f64;
            let mut max_tau = 0.0_f64;
            let mut worst = 0.0_f64;
            for tick in 0..6000u64 {
                let t = tick as f64 * 1e-3;
                let go = (t - 0.5).max(0.0);
                let reference = [
                    3.0 * (2.0 * go).sin(),
                    1.5 * (3.1 * go).sin(),
                    -(1.3 * go).sin(),
                ];
                let mut q = [0.0; 7];
                q[..3].copy_from_slice(&hand.x);
                let tk = lp.step(q, tick < 10);
                hand.step(1e-3, &reference, &tk.mc.tau);
                let ek = e.update(&lp.m.port(), &lp.s.port());
                max_e = max_e.max(ek);
                max_tau = max_tau.max(norm(&tk.mc.tau));
                if !matches!(scheme, SchemeConfig::Tdpa(_)) {
                    let zero = [0.0; 6];
                    let sk = w.update(
                        &tk.to_slave.value,
                        &tk.rx_m.map_or(zero, |x| x.value),
                        &lp.from_slave.value,
                        &tk.rx_s.map_or(zero, |x| x.value),
                    );
                    worst = worst.max((ek - sk).abs() / (1.0 + sk.abs()));
                }
            }
            assert_eq!(lp.s.status().mode, Mode::Following, "{name}");
            assert!(
                e.min() >= -1e-9,
                "{name} (motion {ms}, force {fs}): E(k) reached {} J",
                e.min()
            );
            assert!(worst < 1e-9, "{name}: |E − S| up to {worst:e}");
            assert!(max_e > 1e-4, "{name}: no energy in flight ({max_e:e} J)");
            assert!(max_tau > 1e-3, "{name}: nothing displayed");
            assert!(hand.x.iter().all(|x| x.is_finite() && x.abs() < 20.0));
        }
    }
}

/// `master_velocity = "observer-damping"` on the wave master: the handle's force
/// is the observer's own (the torques equal those of `"observer"`, tick for
/// tick), while the wave it sends carries the rate of the observer's position
/// estimate, whose sum reaches the handle's displacement without the payback's
/// lag: 200 ms after a 1 cm move at 5 cm/s (kinematic handle, no wave coming
/// back) the sent wave's integral u/√(2b) stands nearer the displacement than the
/// observer's output does (0.98 against 0.33 cm when measured), within 3 % of it.
#[test]
fn observer_damping_displays_the_observers_velocity_and_sends_its_positions_rate() {
    let scheme = SchemeConfig::Wave(WaveConfig::default());
    let run = |estimator| {
        let sup = SupervisorConfig {
            master_velocity: estimator,
            ..SupervisorConfig::default()
        };
        let (mut m, _) = build(
            &scheme,
            1000.0,
            &sup,
            CartesianMaster::default(),
            Crs::default(),
        )
        .unwrap();
        for tick in 0..20 {
            m.step(tick, &mr(0.0, tick < 10), None);
        }
        assert_eq!(m.status().mode, Mode::Following);
        let r = (2.0 * WaveConfig::default().b[0]).sqrt();
        let (mut sum, mut sums, mut taus) = (0.0, Vec::new(), Vec::new());
        for i in 0..400 {
            let x = (0.005 * i as f64).min(1.0);
            let (c, out) = m.step(20 + i, &mr(x, false), Some(&cmd([0.0; 6])));
            sum += out.value[0] / r * 1e-3;
            sums.push(sum);
            taus.push(c.tau);
        }
        (sums, taus)
    };
    let (obs_sum, obs_tau) = run(VelocityEstimator::Observer);
    let (dmp_sum, dmp_tau) = run(VelocityEstimator::ObserverDamping);
    assert_eq!(obs_tau, dmp_tau, "the handle's force is the observer's");
    for k in [299, 399] {
        eprintln!(
            "integral of the sent wave {} ms after a 1 cm move: observer {:.4} cm, observer-damping {:.4} cm",
            k - 199,
            obs_sum[k],
            dmp_sum[k]
        );
    }
    // 200 ms after the move ended (the wave's 20 rad/s low-pass has settled).
    let (o, d) = (obs_sum[399], dmp_sum[399]);
    assert!((d - 1.0).abs() < (o - 1.0).abs(), "{d} vs {o}");
    assert!((d - 1.0).abs() < 0.03, "{d}");
}

/// The warm-up a real-time loop runs before each tick ([`MasterSide::warm`]) keeps
/// the next slow-rate tick's kinematic state for a reading that is the same bit
/// for bit; the tick must then compute exactly what it computes without the
/// warm-up: every torque, every sent value and every counter, over a motion that
/// stands on some counts, crosses others, and leaves the pantograph's reach (the
/// kinematics fail there, and the fault is counted the same).
#[test]
fn the_masters_warm_up_changes_no_result() {
    use teleop_core::kinematics::pantograph::Pantograph;
    let p = Pantograph::default();
    let home = p.ik(&p.home_pose()).unwrap();
    let count = std::f64::consts::TAU / 1000.0;
    let scheme = SchemeConfig::Wave(WaveConfig::default());
    let sup = SupervisorConfig::default();
    let mut plain = build(&scheme, 1000.0, &sup, p, Crs::default()).unwrap().0;
    let mut warmed = build(&scheme, 1000.0, &sup, p, Crs::default()).unwrap().0;
    let (mut reused, mut faults) = (0, 0);
    let mut last = None;
    for k in 0..4000u64 {
        let t = k as f64 * 1e-3;
        // Slow drift over a few counts, then (2.5-3 s) the top pantograph
        // turned away from the bottom one: the tips part, no pose.
        let mut q = home;
        for (j, v) in q.iter_mut().enumerate() {
            let wander = 4.0 * count * (t * (0.7 + 0.1 * j as f64)).sin();
            let out = if (2.5..3.0).contains(&t) && j == 0 {
                1.5
            } else {
                0.0
            };
            *v = ((*v + wander + out) / count).round() * count;
        }
        if last == Some(q) {
            reused += 1;
        }
        last = Some(q);
        let reading = MasterReading {
            q,
            button: (100..200).contains(&k),
            estop: false,
        };
        let rx = Sample {
            value: [0.3 * (t * 3.0).sin(), 0.1, -0.2, 0.0, 0.01, 0.0],
            ..Sample::default()
        };
        warmed.warm();
        let a = plain.step(k, &reading, Some(&rx));
        let b = warmed.step(k, &reading, Some(&rx));
        for (x, y) in a.0.tau.iter().zip(&b.0.tau) {
            assert_eq!(x.to_bits(), y.to_bits(), "tick {k}: torque");
        }
        assert_eq!(a.1, b.1, "tick {k}: sample");
        assert_eq!(plain.status(), warmed.status(), "tick {k}: status");
        faults = plain.status().events.kinematics_fault;
    }
    // The run exercised both paths: readings that repeat, and failing ones.
    assert!(reused > 1000, "{reused} repeated readings");
    assert!(faults > 0, "no kinematics fault in the unreachable stretch");
    assert_eq!(plain.status().mode, Mode::Following);
}

#[test]
fn the_contact_force_guard_yields_then_holds_until_the_start_up() {
    let kd = SupervisorConfig::default().hold_kd;
    for scheme in all_schemes() {
        let sup = SupervisorConfig {
            bias_time_s: 0.0,
            contact_force_max_n: Some(20.0),
            ..SupervisorConfig::default()
        };
        let (_, mut s) = sides(&scheme, &sup);
        let mut startup = cmd([0.0; 6]);
        startup.flags.clutch = true;
        startup.flags.button = true;
        startup.flags.button = true;
        let mut tick = 0u64;
        let pressed = |q: [f64; 6], fz: f64| {
            let mut r = sr(q);
            r.wrench[2] = fz;
            r
        };
        let mut step = |s: &mut BoxedSlave, r: SlaveReading, rx: &Sample| {
            tick += 1;
            s.step(tick, &r, Some(rx))
        };
        for _ in 0..10 {
            step(&mut s, pressed(Q0, 0.0), &startup);
        }
        for _ in 0..40 {
            step(&mut s, pressed(Q0, 15.0), &cmd([0.0; 6]));
        }
        assert_eq!(
            s.status().mode,
            Mode::Following,
            "{}: 15 N < 20 N",
            scheme.name()
        );
        assert_eq!(s.status().events.force_limit, 0);
        // 25 N while joint 1 moves at 0.5 rad/s and the master commands motion:
        // the arm yields, damping alone.
        let mut q = Q0;
        let mut c = SlaveCommand::default();
        for _ in 0..30 {
            q[0] += 0.0005;
            c = step(&mut s, pressed(q, 25.0), &cmd([1.0; 6])).0;
            assert_eq!(s.status().mode, Mode::ForceLimited, "{}", scheme.name());
        }
        assert_eq!(s.status().events.force_limit, 30, "{}", scheme.name());
        assert!(
            c.tau[0] < 0.0 && c.tau[0] > -kd[0] * 0.6,
            "{}: joint 1 damped against its motion: {:?}",
            scheme.name(),
            c.tau
        );
        assert!(
            c.tau[1..].iter().all(|t| t.abs() < 1e-9),
            "{}: no torque but the damping: {:?}",
            scheme.name(),
            c.tau
        );
        // Over half the limit: still yielding, and saying it waits for a
        // start-up (the robot's button bit, which the operator's site counts).
        let (_, out) = step(&mut s, pressed(q, 12.0), &cmd([1.0; 6]));
        assert!(out.flags.button && out.flags.clutch, "{}", scheme.name());
        assert_eq!(s.status().mode, Mode::ForceLimited, "{}", scheme.name());
        // Under half: it holds where it is, and the master's commands do not
        // move it until the master's start-up.
        for _ in 0..50 {
            step(&mut s, pressed(q, 5.0), &cmd([1.0; 6]));
            assert_eq!(s.status().mode, Mode::WaitingForStart, "{}", scheme.name());
        }
        let mut pushed = q;
        pushed[0] += 0.01;
        let c = step(&mut s, pressed(pushed, 5.0), &cmd([1.0; 6])).0;
        assert!(
            c.tau[0] < 0.0,
            "{}: the hold pulls back to where the arm came to rest: {:?}",
            scheme.name(),
            c.tau
        );
        // A sample with the clutch flag alone (a master whose encoders read no
        // number for a tick sends one) is no start-up.
        let mut glitch = cmd([0.0; 6]);
        glitch.flags.clutch = true;
        step(&mut s, pressed(q, 5.0), &glitch);
        for _ in 0..20 {
            step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        }
        assert_eq!(
            s.status().mode,
            Mode::WaitingForStart,
            "{}: followed after a clutch flag without the button",
            scheme.name()
        );
        step(&mut s, pressed(q, 5.0), &startup);
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
        // A trip with the button held (the operator clutched): that press is
        // no start-up; a lost link (restart) does not end the yield; a press
        // and release during the yield is the start-up, and following resumes
        // when the yield ends.
        let mut clutched = startup;
        clutched.flags.clutch = true;
        step(&mut s, pressed(q, 5.0), &clutched);
        step(&mut s, pressed(q, 25.0), &clutched);
        assert_eq!(s.status().mode, Mode::ForceLimited, "{}", scheme.name());
        s.restart(false);
        step(&mut s, pressed(q, 15.0), &cmd([0.0; 6]));
        assert_eq!(
            s.status().mode,
            Mode::ForceLimited,
            "{}: a restart ended the yield",
            scheme.name()
        );
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        assert_eq!(
            s.status().mode,
            Mode::WaitingForStart,
            "{}: the press held over the trip counted",
            scheme.name()
        );
        step(&mut s, pressed(q, 25.0), &cmd([0.0; 6]));
        step(&mut s, pressed(q, 25.0), &startup);
        step(&mut s, pressed(q, 25.0), &cmd([0.0; 6]));
        assert_eq!(s.status().mode, Mode::ForceLimited, "{}", scheme.name());
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        assert_eq!(
            s.status().mode,
            Mode::Following,
            "{}: the start-up given during the yield",
            scheme.name()
        );
        // A force that reads no number is over the limit; a torque channel that
        // reads none does not hide a force over it.
        let trips = s.status().events.force_limit;
        let mut r = sr(q);
        r.wrench[1] = f64::NAN;
        step(&mut s, r, &cmd([0.0; 6]));
        assert_eq!(
            s.status().mode,
            Mode::ForceLimited,
            "{}: NaN force",
            scheme.name()
        );
        let mut r = sr(q);
        r.wrench[2] = 25.0;
        r.wrench[4] = f64::INFINITY;
        step(&mut s, r, &cmd([0.0; 6]));
        assert_eq!(s.status().mode, Mode::ForceLimited, "{}", scheme.name());
        assert_eq!(
            s.status().events.force_limit,
            trips + 2,
            "{}",
            scheme.name()
        );
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        assert_eq!(s.status().mode, Mode::WaitingForStart, "{}", scheme.name());
        step(&mut s, pressed(q, 5.0), &startup);
        step(&mut s, pressed(q, 5.0), &cmd([0.0; 6]));
        assert_eq!(s.status().mode, Mode::Following, "{}", scheme.name());
        // The e-stop comes first: pressed over the limit, the arm holds, no
        // torque of the damping's, and the guard does not count.
        let trips = s.status().events.force_limit;
        let mut stop = cmd([0.0; 6]);
        stop.flags.estop = true;
        let mut moving = q;
        moving[0] += 0.0005;
        step(&mut s, pressed(q, 40.0), &stop);
        let c = step(&mut s, pressed(moving, 40.0), &stop).0;
        assert_eq!(s.status().mode, Mode::EStopped, "{}", scheme.name());
        assert_eq!(s.status().events.force_limit, trips, "{}", scheme.name());
        assert!(c.tau.iter().all(|t| t.is_finite()), "{}", scheme.name());
    }
    // Off unless set: any force, still following.
    let mut s = following_slave(&SchemeConfig::Peb(PebConfig::default()), Q0);
    let mut r = sr(Q0);
    r.wrench[2] = 1e4;
    s.step(50, &r, Some(&cmd([0.0; 6])));
    assert_eq!(s.status().mode, Mode::Following);
    assert_eq!(s.status().events.force_limit, 0);
    let bad = SupervisorConfig {
        contact_force_max_n: Some(-1.0),
        ..SupervisorConfig::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("supervisor.contact_force_max_n"), "{e}");
}

/// `tool_speed_max_m_s`: a tool faster than the limit while following gets the
/// joint damping alone (counted with the joints' velocity limit), whatever the
/// master commands; a slower one the scheme's torque; off unless set.
#[test]
fn a_tool_over_its_speed_limit_is_damped_and_reported() {
    let kd = SupervisorConfig::default().hold_kd;
    let run = |limit: Option<f64>, rad_s: f64| {
        let sup = SupervisorConfig {
            bias_time_s: 0.0,
            tool_speed_max_m_s: limit,
            ..SupervisorConfig::default()
        };
        let (_, mut s) = sides(&SchemeConfig::Peb(PebConfig::default()), &sup);
        let mut startup = cmd([0.0; 6]);
        startup.flags.clutch = true;
        startup.flags.button = true;
        for tick in 0..10 {
            s.step(tick, &sr(Q0), Some(&startup));
        }
        for tick in 10..50 {
            s.step(tick, &sr(Q0), Some(&cmd([0.0; 6])));
        }
        assert_eq!(s.status().mode, Mode::Following);
        // The base joint turns at `rad_s` (the tool some 40 cm out: 0.5 rad/s
        // is about 0.2 m/s) while the master commands motion.
        let mut q = Q0;
        let mut c = SlaveCommand::default();
        for tick in 50..100 {
            q[0] += rad_s * 1e-3;
            c = s.step(tick, &sr(q), Some(&cmd([5.0; 6]))).0;
        }
        assert_eq!(s.status().mode, Mode::Following);
        (c.tau, s.status().events.velocity_limit)
    };
    let (fast, n) = run(Some(0.1), 0.5);
    assert!(n > 0, "not reported");
    assert!(
        fast[0] < 0.0 && fast[0] > -kd[0] * 0.6 && fast[1..].iter().all(|t| t.abs() < 1e-12),
        "damping alone: {fast:?}"
    );
    // Without the limit, or slower than it: the scheme's torque, not reported.
    for (limit, rad_s) in [(None, 0.5), (Some(0.1), 0.05)] {
        let (tau, n) = run(limit, rad_s);
        assert_eq!(n, 0, "{limit:?} at {rad_s} rad/s");
        assert!(
            tau[1..].iter().any(|t| t.abs() > 1e-6),
            "{limit:?} at {rad_s} rad/s: {tau:?}"
        );
    }
    let bad = SupervisorConfig {
        tool_speed_max_m_s: Some(0.0),
        ..SupervisorConfig::default()
    };
    let e = bad.validate().unwrap_err();
    assert_eq!(e.config_key("supervisor"), "supervisor.tool_speed_max_m_s");
}
