//! The supervisor around every scheme: start-up (5.6 item 3), clutch re-anchoring
//! with no jump, the latched e-stop on both sides (B.1), F/T bias removal, and the
//! slave's safety against NaN input, stale commands and joint limits (table 4.3).

use teleop_core::channel::{Channel, DelayLine, Flags, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::kfb::KfbConfig;
use teleop_core::scheme::peb::PebConfig;
use teleop_core::scheme::tdpa::TdpaConfig;
use teleop_core::scheme::wave::WaveConfig;
use teleop_core::scheme::{
    BoxedMaster, BoxedSlave, CartesianMaster, Mode, SchemeConfig, SupervisorConfig, build,
};

const Q0: [f64; 6] = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];

fn sides(scheme: &SchemeConfig, sup: &SupervisorConfig) -> (BoxedMaster, BoxedSlave) {
    build(
        scheme,
        1000.0,
        sup,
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

/// A toy joint-space arm, well damped: q̈ = (τ − c q̇)/I, semi-implicit Euler.
struct ToyArm {
    q: [f64; 6],
    qd: [f64; 6],
}

impl ToyArm {
    fn step(&mut self, dt: f64, tau: &[f64; 6]) {
        let inertia = [0.2, 0.2, 0.1, 0.01, 0.01, 0.005];
        let damping = [5.0, 5.0, 5.0, 0.3, 0.3, 0.2];
        for j in 0..6 {
            self.qd[j] += dt * (tau[j] - damping[j] * self.qd[j]) / inertia[j];
            self.q[j] += dt * self.qd[j];
        }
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
    let mut arm = ToyArm {
        q: Q0,
        qd: [0.0; 6],
    };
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
    for tick in 0..50 {
        s.step(tick, &sr(q), Some(&cmd([0.0; 6])));
    }
    assert_eq!(s.status().mode, Mode::Following);
    s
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
            let (c, _) = s.step(tick, &sr(q), None);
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
