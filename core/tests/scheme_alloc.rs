//! No allocation per tick: every scheme's master side (twin pantograph kinematics)
//! and slave side (CRS kinematics), with the supervisor, run thousands of ticks
//! through start-up, following, clutching, stale samples and NaN input under a
//! counting global allocator that must count zero; and once more with the sides'
//! `warm` before every tick, which must allocate nothing and change nothing.

use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::kfb::KfbConfig;
use teleop_core::scheme::peb::PebConfig;
use teleop_core::scheme::tdpa::TdpaConfig;
use teleop_core::scheme::wave::{WaveConfig, WaveMatrixConfig};
use teleop_core::scheme::{Mode, SchemeConfig, SupervisorConfig, build};

mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn scheme_ticks_allocate_nothing() {
    let panto = Pantograph::default();
    let home = panto.home_pose();
    let n = 3000usize;
    // Master readings prepared up front: a small circle around home.
    let readings: Vec<MasterReading> = (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let mut p = home;
            p.translation.vector.x += 1.0 * (2.0 * t).sin();
            p.translation.vector.y += 1.0 * (2.0 * t).cos() - 1.0;
            let mut q = panto.ik(&p).expect("home circle reachable");
            if k == 2000 {
                q[0] = f64::NAN;
            }
            MasterReading {
                q,
                button: k < 20 || (1500..1600).contains(&k),
                estop: false,
            }
        })
        .collect();
    let schemes = [
        SchemeConfig::Kfb(KfbConfig::default()),
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Wave(WaveConfig::default()),
        SchemeConfig::Wave(WaveConfig {
            drift_gain: 2.0,
            drift_round_trip_s: 0.1,
            ..WaveConfig::default()
        }),
        SchemeConfig::WaveMatrix(WaveMatrixConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ];
    let q_slave = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];
    // The supervisor as it comes, and with the slave's friction compensation.
    let mut compensated = SupervisorConfig::default();
    compensated.slave_friction.coulomb_nm = [1.6, 1.6, 1.2, 0.24, 0.24, 0.16];
    let supervisors = [SupervisorConfig::default(), compensated];
    for (scheme, sup) in schemes
        .iter()
        .flat_map(|s| supervisors.iter().map(move |v| (s, v)))
    {
        // Twice: plainly, and with both sides' `warm` before every tick as the
        // sites' loops call it. Warming allocates nothing and changes nothing:
        // the two runs' commands and samples are the same bits.
        let mut traces = Vec::new();
        for warm in [false, true] {
            let (mut m, mut s) = build(scheme, 1000.0, sup, panto, Crs::default()).unwrap();
            let (mut fwd, mut back) = (DelayLine::new(30), DelayLine::new(30));
            let mut from_slave = Sample::default();
            let mut q = q_slave;
            let (mut m_followed, mut s_followed) = (false, false);
            let mut trace: Vec<[u64; 4]> = Vec::with_capacity(n);
            let bits = |v: &[f64]| v.iter().fold(0u64, |h, x| h.rotate_left(7) ^ x.to_bits());
            let before = allocations();
            for (k, r) in readings.iter().enumerate() {
                let tick = k as u64;
                if warm {
                    m.warm();
                    s.warm();
                }
                let rx_m = back.transmit(tick, &from_slave);
                let (mc, to_slave) = m.step(tick, r, rx_m.as_ref());
                // Stale stretch: nothing reaches the slave for 200 ticks.
                let rx_s = fwd
                    .transmit(tick, &to_slave)
                    .filter(|_| !(2200..2400).contains(&k));
                let sr = SlaveReading {
                    q,
                    wrench: [0.1, 0.0, -0.2, 0.0, 0.0, 0.0],
                    estop: false,
                };
                let (c, out) = s.step(tick, &sr, rx_s.as_ref());
                trace.push([
                    bits(&mc.tau),
                    bits(&to_slave.value),
                    bits(&c.tau),
                    bits(&out.value),
                ]);
                from_slave = out;
                for (qj, t) in q.iter_mut().zip(c.tau) {
                    *qj += 1e-5 * t.clamp(-10.0, 10.0);
                }
                std::hint::black_box((m.port(), s.port()));
                m_followed |= m.status().mode == Mode::Following;
                s_followed |= s.status().mode == Mode::Following;
            }
            let after = allocations();
            // The counter does see this thread's allocations.
            let probe = std::hint::black_box(vec![0u8; 8]);
            let probed = allocations();
            assert!(
                probe.len() == 8 && probed > after,
                "the counter missed an allocation"
            );
            assert!(m_followed && s_followed, "{} never followed", scheme.name());
            assert_eq!(
                after - before,
                0,
                "{} allocated {} times in {n} ticks",
                scheme.name(),
                after - before
            );
            traces.push(trace);
        }
        assert!(
            traces[0] == traces[1],
            "{}: warming the sides changed their output",
            scheme.name()
        );
    }
}
