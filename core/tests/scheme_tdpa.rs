//! TDPA on a 1-DOF stiff-wall contact at 200 ms one-way delay (test 6 of the
//! control issue, 1-DOF version; passivity notes §4): the same PI slave, the same
//! operator and wall, with and without the passivity observer/controller pair.
//! Uses the schemes' own pieces ([`VelocityPi`], [`PassivityMaster`],
//! [`PassivitySlave`]) and the plain delay line on the x DOF.

use nalgebra::Vector6;
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::scheme::peb::VelocityPi;
use teleop_core::scheme::tdpa::{PassivityMaster, PassivitySlave};

const DT: f64 = 1e-3;

struct Run {
    /// max |F_s| over the last 10 s (N).
    late_force: f64,
    /// max |x_s| over the last 10 s (cm).
    late_pos: f64,
    /// max |x_s| over the first 10 s (cm).
    early_pos: f64,
    finite: bool,
    min_energy: f64,
}

fn x6(x: f64) -> Vector6<f64> {
    Vector6::new(x, 0.0, 0.0, 0.0, 0.0, 0.0)
}

/// Operator hand (3 N/cm, 0.1 N·s/cm) pulling a 0.5 kg handle towards a reference
/// that ramps to 4 cm in 2 s and holds; a 2 kg slave under the PI of table 4.2
/// against a 2·10⁴ N/m wall at 2 cm. Units cm, N, s (mass in N·s²/cm).
fn simulate(tdpa: bool, seconds: f64) -> Run {
    let delay = 200;
    let (m_m, k_h, c_h) = (0.005, 3.0, 0.1);
    let (m_s, c_s, k_w, c_w, wall) = (0.02, 0.02, 200.0, 0.2, 2.0);
    let mut fwd = DelayLine::new(delay);
    let mut back = DelayLine::new(delay);
    let mut pi = VelocityPi::new(&[30.0; 6], &[0.3; 6], DT);
    let mut pm = PassivityMaster::new(DT, 1e-6, 100.0);
    let mut ps = PassivitySlave::new(DT, 1e-6, 100.0);
    let (mut xm, mut vm, mut xs, mut vs) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let mut to_master = Sample::default();
    let mut energy = 0.0_f64;
    let mut run = Run {
        late_force: 0.0,
        late_pos: 0.0,
        early_pos: 0.0,
        finite: true,
        min_energy: 0.0,
    };
    let n = (seconds / DT) as u64;
    for tick in 0..n {
        let t = tick as f64 * DT;
        // Master side.
        let rx = back.transmit(tick, &to_master);
        let f_md = x6(rx.map_or(0.0, |s| s.value[0]));
        let f_m = if tdpa {
            pm.step(&f_md, &x6(vm), rx.map(|s| s.energy))
        } else {
            f_md
        };
        let mut s = Sample::default();
        s.value[0] = vm;
        s.energy = pm.e_in;
        let p_in = f_m[0] * vm;
        // Handle dynamics: hand force minus the displayed force F_m (semi-implicit).
        let x_ref = 4.0 * (t / 2.0).min(1.0);
        let f_h = k_h * (x_ref - xm) - c_h * vm;
        vm += DT * (f_h - f_m[0]) / m_m;
        xm += DT * vm;
        // Slave side.
        let rx = fwd.transmit(tick, &s);
        let v_md = x6(rx.map_or(0.0, |s| s.value[0]));
        let f_s = pi.peek(&v_md, &x6(vs));
        let v_sd = if tdpa {
            ps.step(&f_s, &v_md, rx.map(|s| s.energy))
        } else {
            v_md
        };
        pi.commit(&v_sd, &x6(vs));
        let p_out = f_s[0] * v_sd[0];
        to_master = Sample::default();
        to_master.value[0] = f_s[0];
        to_master.energy = ps.e_in;
        let f_wall = if xs > wall {
            k_w * (xs - wall) + c_w * vs
        } else {
            0.0
        };
        vs += DT * (f_s[0] - f_wall.max(0.0) - c_s * vs) / m_s;
        xs += DT * vs;
        energy += 0.01 * DT * (p_in - p_out);
        run.min_energy = run.min_energy.min(energy);
        if !(xs.is_finite() && vs.is_finite() && f_s[0].is_finite()) {
            run.finite = false;
            break;
        }
        if t < 10.0 {
            run.early_pos = run.early_pos.max(xs.abs());
        }
        if t >= seconds - 10.0 {
            run.late_force = run.late_force.max(f_s[0].abs());
            run.late_pos = run.late_pos.max(xs.abs());
        }
    }
    run
}

#[test]
fn tdpa_keeps_stiff_wall_contact_bounded_at_200ms_where_peb_diverges() {
    let peb = simulate(false, 60.0);
    let tdpa = simulate(true, 60.0);
    eprintln!(
        "PEB: late |F| {:.3e} N, late |x| {:.3e} cm, min E {:.3e} J, finite {}",
        peb.late_force, peb.late_pos, peb.min_energy, peb.finite
    );
    eprintln!(
        "TDPA: late |F| {:.3e} N, late |x| {:.3e} cm (early {:.3}), min E {:.3e} J",
        tdpa.late_force, tdpa.late_pos, tdpa.early_pos, tdpa.min_energy
    );
    // Plain PEB: the channel generates energy and the contact grows without bound.
    assert!(peb.min_energy < 0.0);
    assert!(!peb.finite || peb.late_pos > 10.0 * tdpa.late_pos.max(1.0));
    // TDPA: bounded; the channel's energy stays ≥ 0 but for the microjoules the
    // cap on α/β leaves undissipated on ticks where |v| or |F| is tiny.
    assert!(tdpa.finite);
    assert!(
        tdpa.late_pos < 10.0,
        "slave stays near the wall: {} cm",
        tdpa.late_pos
    );
    assert!(
        tdpa.late_force < 100.0,
        "force bounded: {} N",
        tdpa.late_force
    );
    assert!(
        tdpa.min_energy > -1e-5,
        "TDPA channel energy {}",
        tdpa.min_energy
    );
}

proptest::proptest! {
    /// The 6-DOF observer/controller pair keeps the two-port's energy
    /// E(k) = T Σ (F_m·v_m − F_s·v_sd) ≥ 0 at every tick whatever the port signals,
    /// even with caps far below what large orientation forces against small
    /// velocities need (the situation of the full lab's master).
    #[test]
    fn ports_never_generate_energy_even_with_tiny_caps(
        seed in 0u64..1_000,
        delay in 1usize..300,
        cap in 1e-4f64..10.0,
        f_scale in 0.1f64..500.0,
        v_scale in 1e-4f64..50.0,
    ) {
        let mut rng = teleop_core::rng::Rng::new(seed);
        let mut fwd = DelayLine::new(delay);
        let mut back = DelayLine::new(delay);
        let mut pm = PassivityMaster::new(DT, 1e-6, cap);
        let mut ps = PassivitySlave::new(DT, 1e-6, cap);
        let mut to_master = Sample::default();
        let mut energy = 0.0_f64;
        let w = teleop_core::energy::SI_POWER_WEIGHTS;
        for tick in 0..2_000u64 {
            let rx = back.transmit(tick, &to_master);
            let f_md = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
            let v_m = Vector6::from_fn(|_, _| v_scale * rng.normal());
            let f_m = pm.step(&f_md, &v_m, rx.map(|s| s.energy));
            let s = Sample {
                value: v_m.into(),
                energy: pm.e_in,
                ..Sample::default()
            };
            let rx = fwd.transmit(tick, &s);
            let v_md = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
            let f_s = Vector6::from_fn(|_, _| f_scale * rng.normal());
            let v_sd = ps.step(&f_s, &v_md, rx.map(|s| s.energy));
            to_master = Sample {
                value: f_s.into(),
                energy: ps.e_in,
                ..Sample::default()
            };
            let p: f64 = (0..6).map(|i| w[i] * (f_m[i] * v_m[i] - f_s[i] * v_sd[i])).sum();
            energy += DT * p;
            let scale = 1e-9 * (1.0 + pm.e_in + ps.e_in);
            proptest::prop_assert!(energy >= -scale, "tick {tick}: E = {energy} J");
        }
    }
}

/// Result of a 1-DOF free-motion run.
struct Free {
    /// |x_md − x_sd| at the end (cm): the slave command's drift from the master's
    /// delayed position, the observer's own `drift`.
    drift: f64,
    /// |x_m(t − T_d) − x_s| at the end (cm): the drift by position.
    position_gap: f64,
    /// Worst E_out − E_in,remote over both ports and all ticks (J; ≤ 0: passive).
    worst_overdraw: f64,
    /// min over ticks of the two-port energy E(k) (J).
    min_energy: f64,
    /// Net energy the drift correction let out (J; < 0 when it absorbed more).
    correction_energy: f64,
}

/// Free motion, 1 DOF (x), 100 ms one-way delay: the hand (3 N/cm, 0.1 N·s/cm)
/// moves a 0.5 kg handle 3 cm out and back twice in 8 s (a 0.25 Hz cosine) and
/// holds for 7 s; a 2 kg slave with viscous friction (2 N·s/m) under the PI of
/// table 4.2. With the delay the slave's outflow at the start of each stroke comes
/// before the master's matching input arrives, so the passivity controller bends
/// v_sd and the command drifts from the master's delayed position.
fn free_motion(compensate: bool) -> Free {
    let delay = 100;
    let (m_m, k_h, c_h) = (0.005, 3.0, 0.1);
    let (m_s, c_s) = (0.02, 0.02);
    let mut fwd = DelayLine::new(delay);
    let mut back = DelayLine::new(delay);
    let mut pi = VelocityPi::new(&[30.0; 6], &[0.3; 6], DT);
    let mut pm = PassivityMaster::new(DT, 1e-6, 100.0);
    let mut ps = PassivitySlave::new(DT, 1e-6, 100.0);
    if compensate {
        ps = ps
            .with_drift_compensation(3.0, 0.1)
            .with_rotation_first(true);
    }
    let (mut xm, mut vm, mut xs, mut vs) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let mut history = vec![0.0_f64; delay + 1];
    let mut to_master = Sample::default();
    let (mut energy, mut min_energy, mut worst) = (0.0_f64, 0.0_f64, f64::NEG_INFINITY);
    let n = 15_000u64;
    for tick in 0..n {
        let t = tick as f64 * DT;
        let rx = back.transmit(tick, &to_master);
        let f_md = x6(rx.map_or(0.0, |s| s.value[0]));
        let f_m = pm.step(&f_md, &x6(vm), rx.map(|s| s.energy));
        let mut s = Sample::default();
        s.value[0] = vm;
        s.energy = pm.e_in;
        let p_in = f_m[0] * vm;
        let x_ref = if t < 8.0 {
            1.5 * (1.0 - (2.0 * std::f64::consts::PI * 0.25 * t).cos())
        } else {
            0.0
        };
        let f_h = k_h * (x_ref - xm) - c_h * vm;
        vm += DT * (f_h - f_m[0]) / m_m;
        xm += DT * vm;
        history[(tick as usize) % (delay + 1)] = xm;
        let rx = fwd.transmit(tick, &s);
        let v_md = x6(rx.map_or(0.0, |s| s.value[0]));
        let f_s = pi.peek(&v_md, &x6(vs));
        let v_sd = ps.step(&f_s, &v_md, rx.map(|s| s.energy));
        pi.commit(&v_sd, &x6(vs));
        let p_out = f_s[0] * v_sd[0];
        to_master = Sample::default();
        to_master.value[0] = f_s[0];
        to_master.energy = ps.e_in;
        vs += DT * (f_s[0] - c_s * vs) / m_s;
        xs += DT * vs;
        energy += 0.01 * DT * (p_in - p_out);
        min_energy = min_energy.min(energy);
        worst = worst
            .max(ps.e_out - ps.remote_in)
            .max(pm.e_out - pm.remote_in);
    }
    // x_m one delay ago (the master's position as the slave can know it).
    let xm_delayed = history[((n as usize) - delay) % (delay + 1)];
    Free {
        drift: ps.drift[0].abs(),
        position_gap: (xm_delayed - xs).abs(),
        worst_overdraw: worst,
        min_energy,
        correction_energy: ps.correction_energy,
    }
}

#[test]
fn drift_compensation_shrinks_the_free_motion_drift_and_never_overdraws_the_budget() {
    let plain = free_motion(false);
    let comp = free_motion(true);
    eprintln!(
        "plain: drift {:.4} cm, gap {:.4} cm, worst overdraw {:.2e} J, min E {:.2e} J",
        plain.drift, plain.position_gap, plain.worst_overdraw, plain.min_energy
    );
    eprintln!(
        "compensated: drift {:.4} cm, gap {:.4} cm, worst overdraw {:.2e} J, min E {:.2e} J, correction {:.3e} J",
        comp.drift, comp.position_gap, comp.worst_overdraw, comp.min_energy, comp.correction_energy
    );
    // Without compensation the passivity controller leaves a steady drift.
    assert!(plain.drift > 0.05, "plain drift {} cm", plain.drift);
    assert!(
        plain.position_gap > 0.05,
        "plain gap {} cm",
        plain.position_gap
    );
    // With it the drift (and the slave's actual gap) shrinks at least fourfold.
    assert!(
        comp.drift < 0.25 * plain.drift,
        "drift {} vs {} cm",
        comp.drift,
        plain.drift
    );
    assert!(
        comp.position_gap < 0.25 * plain.position_gap,
        "gap {} vs {} cm",
        comp.position_gap,
        plain.position_gap
    );
    // The correction acted (here it absorbed more than it emitted: it mostly slowed
    // the slave's overshoot), and never beyond the budget: at every tick
    // E_out ≤ E_in,remote at both ports, so E(k) ≥ 0.
    assert!(comp.correction_energy != 0.0, "{}", comp.correction_energy);
    assert!(
        comp.worst_overdraw <= 1e-12,
        "overdraw {} J",
        comp.worst_overdraw
    );
    assert!(comp.min_energy >= -1e-9, "min E {} J", comp.min_energy);
}

proptest::proptest! {
    /// With the drift compensation (any gain, any share, orientation cut on or off)
    /// every port still never lets out more than entered at the other side, and the
    /// two-port's energy E(k) stays ≥ 0 at every tick, whatever the port signals.
    #[test]
    fn drift_compensated_ports_never_overdraw_their_budget(
        seed in 0u64..1_000,
        delay in 1usize..300,
        gain in 0.0f64..2_000.0,
        fraction in 0.0f64..1.0,
        rotation_first in proptest::bool::ANY,
        f_scale in 0.1f64..500.0,
        v_scale in 1e-4f64..50.0,
    ) {
        let mut rng = teleop_core::rng::Rng::new(seed);
        let mut fwd = DelayLine::new(delay);
        let mut back = DelayLine::new(delay);
        let mut pm = PassivityMaster::new(DT, 1e-6, 100.0);
        let mut ps = PassivitySlave::new(DT, 1e-6, 100.0)
            .with_drift_compensation(gain, fraction)
            .with_rotation_first(rotation_first);
        let mut to_master = Sample::default();
        let mut energy = 0.0_f64;
        let w = teleop_core::energy::SI_POWER_WEIGHTS;
        for tick in 0..2_000u64 {
            let rx = back.transmit(tick, &to_master);
            let f_md = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
            let v_m = Vector6::from_fn(|_, _| v_scale * rng.normal());
            let f_m = pm.step(&f_md, &v_m, rx.map(|s| s.energy));
            let s = Sample {
                value: v_m.into(),
                energy: pm.e_in,
                ..Sample::default()
            };
            let rx = fwd.transmit(tick, &s);
            let v_md = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
            let f_s = Vector6::from_fn(|_, _| f_scale * rng.normal());
            let v_sd = ps.step(&f_s, &v_md, rx.map(|s| s.energy));
            proptest::prop_assert!(v_sd.iter().all(|x| x.is_finite()));
            to_master = Sample {
                value: f_s.into(),
                energy: ps.e_in,
                ..Sample::default()
            };
            let p: f64 = (0..6).map(|i| w[i] * (f_m[i] * v_m[i] - f_s[i] * v_sd[i])).sum();
            energy += DT * p;
            let scale = 1e-9 * (1.0 + pm.e_in + ps.e_in);
            proptest::prop_assert!(energy >= -scale, "tick {tick}: E = {energy} J");
            proptest::prop_assert!(ps.e_out <= ps.remote_in + scale, "tick {tick}: slave overdraw");
            proptest::prop_assert!(pm.e_out <= pm.remote_in + scale, "tick {tick}: master overdraw");
        }
    }
}
