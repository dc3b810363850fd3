//! Properties of the F/T sensor, the scripted operator and the environments'
//! configuration.

use nalgebra::{Rotation3, Translation3, Vector3};
use teleop_core::kinematics::Pose;
use teleop_core::rng::Rng;
use teleop_core::sim::{
    EnvironmentConfig, FtSensor, FtSensorConfig, HandParams, Operator, OperatorScript, Segment,
};

fn at(p: Vector3<f64>) -> Pose {
    Pose::from_parts(Translation3::from(p), Rotation3::identity())
}

#[test]
fn sensor_bias_and_noise_statistics_match_config() {
    let cfg = FtSensorConfig {
        bias: [0.5, -0.25, 1.0, 0.02, -0.01, 0.005],
        noise_std: [0.1, 0.05, 0.2, 0.004, 0.002, 0.001],
        range: [500.0; 6],
    };
    let mut s = FtSensor::try_new(cfg.clone(), Rng::fork(11, 3)).unwrap();
    let n = 40_000;
    let truth = [3.0, -2.0, 10.0, 0.1, 0.0, -0.05];
    let mut sum = [0.0; 6];
    let mut sq = [0.0; 6];
    for _ in 0..n {
        let r = s.read(&truth);
        for k in 0..6 {
            let e = r[k] - truth[k];
            sum[k] += e;
            sq[k] += e * e;
        }
    }
    for k in 0..6 {
        let mean = sum[k] / n as f64;
        let var = sq[k] / n as f64 - mean * mean;
        let sd = var.sqrt();
        // Mean within 5 standard errors; deviation within 3 %.
        assert!(
            (mean - cfg.bias[k]).abs() < 5.0 * cfg.noise_std[k] / (n as f64).sqrt(),
            "axis {k}: mean {mean}"
        );
        assert!(
            (sd - cfg.noise_std[k]).abs() < 0.03 * cfg.noise_std[k],
            "axis {k}: sd {sd}"
        );
    }
}

#[test]
fn sensor_is_deterministic_per_seed_and_saturates_at_range() {
    let cfg = FtSensorConfig::default();
    let mut a = FtSensor::new(cfg.clone(), Rng::new(5));
    let mut b = FtSensor::new(cfg.clone(), Rng::new(5));
    let mut c = FtSensor::new(cfg.clone(), Rng::new(6));
    let w = [1.0; 6];
    let (ra, rb, rc) = (a.read(&w), b.read(&w), c.read(&w));
    assert_eq!(ra, rb);
    assert_ne!(ra, rc);
    let r = a.read(&[1e9, -1e9, f64::NAN, 0.0, 0.0, 0.0]);
    assert_eq!(r[0], cfg.range[0]);
    assert_eq!(r[1], -cfg.range[1]);
    assert!(r[2].is_finite());
}

/// A free handle: a 0.25 kg point mass with light damping, integrated in the test.
struct Handle {
    x: Vector3<f64>,
    v: Vector3<f64>,
}

impl Handle {
    /// One 1 ms step with force `f` (N); positions cm, velocities cm/s.
    fn step(&mut self, f: Vector3<f64>) {
        let m = 0.25;
        let d = 2.0;
        let dt = 1e-3;
        self.v = (self.v + f * (100.0 * dt / m)) / (1.0 + dt * d / m);
        self.x += self.v * dt;
    }
}

#[test]
fn operator_tracks_its_script_in_free_space() {
    let script = OperatorScript {
        segments: vec![
            Segment::Approach {
                duration_s: 1.0,
                target_cm: [30.0, 5.0, 40.0],
            },
            Segment::Sinusoid {
                duration_s: 4.0,
                amplitude_cm: [4.0, 0.0, 2.0],
                frequency_hz: 0.5,
            },
            Segment::Glide {
                duration_s: 1.0,
                delta_cm: [0.0, 3.0, 0.0],
            },
            Segment::Hold { duration_s: 1.0 },
        ],
        button_held_s: vec![],
    };
    let mut op = Operator::try_new(script, HandParams::default()).unwrap();
    let mut h = Handle {
        x: Vector3::new(28.0, 5.0, 40.0),
        v: Vector3::zeros(),
    };
    let mut sq = 0.0;
    let mut n = 0;
    for k in 0..7000 {
        let t = k as f64 * 1e-3;
        let w = op.wrench(t, &at(h.x), &[h.v.x, h.v.y, h.v.z, 0.0, 0.0, 0.0]);
        h.step(Vector3::new(w[0], w[1], w[2]));
        let e = (Vector3::from(op.setpoint_cm()) - h.x).norm();
        sq += e * e;
        n += 1;
    }
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 0.2, "rms tracking error {rms} cm");
    let end = Vector3::new(30.0, 8.0, 40.0);
    assert!((h.x - end).norm() < 0.05, "ended at {:?}", h.x);
}

#[test]
fn operator_limits_its_push_on_contact() {
    // The handle rests on a rigid 5·10⁴ N/m wall at z = 40; the hand presses 5 cm
    // down with a 7 N limit.
    let script = OperatorScript {
        segments: vec![
            Segment::Press {
                duration_s: 1.0,
                direction: [0.0, 0.0, -1.0],
                depth_cm: 5.0,
                max_force_n: 7.0,
            },
            Segment::Hold { duration_s: 2.0 },
        ],
        button_held_s: vec![],
    };
    let mut op = Operator::try_new(script, HandParams::default()).unwrap();
    let mut h = Handle {
        x: Vector3::new(0.0, 0.0, 40.0),
        v: Vector3::zeros(),
    };
    let mut fz = 0.0;
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let w = op.wrench(t, &at(h.x), &[h.v.x, h.v.y, h.v.z, 0.0, 0.0, 0.0]);
        let wall = if h.x.z < 40.0 {
            (500.0 * (40.0 - h.x.z) - 0.5 * h.v.z).max(0.0)
        } else {
            0.0
        };
        h.step(Vector3::new(w[0], w[1], w[2] + wall));
        fz = w[2];
    }
    // Unlimited, a 300 N/m hand 5 cm deep would push 15 N; it stops at 7 N.
    assert!((fz + 7.0).abs() < 0.1, "hand force {fz} N");
    assert!(op.push_saturated());
}

#[test]
fn button_follows_the_scripted_intervals() {
    let script = OperatorScript::free_sinusoid(3.0);
    let op = Operator::new(script, HandParams::default());
    assert!(op.button(0.0));
    assert!(op.button(1.4));
    assert!(!op.button(1.6));
    assert!(op.button(12.7));
    assert!(!op.button(13.1));
}

#[test]
fn chapter_5_scripts_are_valid_and_have_the_documented_lengths() {
    for (s, len) in [
        (OperatorScript::compliant_press(3.0), 24.5),
        (OperatorScript::stiff_press(2.0), 10.0),
        (OperatorScript::press_and_glide(2.0), 16.0),
        (OperatorScript::free_sinusoid(3.0), 14.0),
    ] {
        s.validate().unwrap();
        assert!(
            (s.duration_s() - len).abs() < 1e-9,
            "{} vs {len}",
            s.duration_s()
        );
        assert!(s.button(0.5), "start-up button is held at first");
    }
}

trait ButtonAt {
    fn button(&self, t: f64) -> bool;
}
impl ButtonAt for OperatorScript {
    fn button(&self, t: f64) -> bool {
        Operator::new(self.clone(), HandParams::default()).button(t)
    }
}

#[test]
fn scripts_and_environments_round_trip_through_toml_and_reject_unknown_keys() {
    let s = OperatorScript::press_and_glide(2.0);
    let text = toml::to_string(&s).unwrap();
    let back: OperatorScript = toml::from_str(&text).unwrap();
    assert_eq!(s, back);
    let env: EnvironmentConfig =
        toml::from_str("kind = \"stiff_surface\"\nstiffness_n_per_m = 50000.0\nfriction = 0.2\n")
            .unwrap();
    match &env {
        EnvironmentConfig::StiffSurface(c) => {
            assert_eq!(c.stiffness_n_per_m, 5e4);
            assert_eq!(c.damping_ns_per_m, 100.0);
        }
        other => panic!("wrong kind {other:?}"),
    }
    env.validate().unwrap();
    let bad =
        toml::from_str::<EnvironmentConfig>("kind = \"box_lid\"\nstiffnes_centre_n_per_m = 3.0\n");
    assert!(bad.is_err());
    let bad = toml::from_str::<OperatorScript>(
        "[[segments]]\nkind = \"hold\"\nduration_s = 1.0\ndepth_cm = 2.0\n",
    );
    assert!(bad.is_err());
    let neg: EnvironmentConfig =
        toml::from_str("kind = \"box_lid\"\nstiffness_edge_n_per_m = -5.0\n").unwrap();
    let e = neg.validate().unwrap_err().to_string();
    assert!(
        e.contains("stiffness_edge_n_per_m") && e.contains("-5"),
        "{e}"
    );
}
