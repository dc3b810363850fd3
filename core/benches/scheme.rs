//! One controller tick per side, per scheme, including kinematics: the master
//! side with the twin-pantograph FK/Jacobian (every 5th tick at 1 kHz, FK every
//! tick for KFB), the slave side with the CRS Jacobian (every 5th tick) and, for
//! KFB, the least-motion IK every tick. Both sides are following.
//! Run: `cargo bench -p teleop-core --bench scheme -- --warm-up-time 1 --measurement-time 3`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use teleop_core::channel::{Flags, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::scheme::kfb::KfbConfig;
use teleop_core::scheme::peb::PebConfig;
use teleop_core::scheme::tdpa::TdpaConfig;
use teleop_core::scheme::wave::{WaveConfig, WaveMatrixConfig};
use teleop_core::scheme::{
    BoxedSlave, Mode, SchemeConfig, SupervisorConfig, build, pose_to_values,
};

fn bench(c: &mut Criterion) {
    let panto = Pantograph::default();
    let crs = Crs::default();
    let home = panto.home_pose();
    let readings: Vec<MasterReading> = (0..64)
        .map(|k| {
            let mut p = home;
            p.translation.vector.x += 0.5 * (k as f64 * 0.1).sin();
            MasterReading {
                q: panto.ik(&p).unwrap(),
                button: false,
                estop: false,
            }
        })
        .collect();
    let q_s = [0.1, -0.4, 1.0, 0.2, 0.6, 0.3];
    let slave_readings: Vec<SlaveReading> = (0..64)
        .map(|k| {
            let mut q = q_s;
            q[0] += 1e-3 * (k as f64 * 0.1).sin();
            SlaveReading {
                q,
                wrench: [0.5, 0.0, -1.0, 0.0, 0.0, 0.0],
                estop: false,
            }
        })
        .collect();
    let schemes = [
        SchemeConfig::Kfb(KfbConfig::default()),
        SchemeConfig::Peb(PebConfig::default()),
        SchemeConfig::Wave(WaveConfig::default()),
        SchemeConfig::WaveMatrix(WaveMatrixConfig::default()),
        SchemeConfig::Tdpa(TdpaConfig::default()),
    ];
    let sup = SupervisorConfig {
        bias_time_s: 0.0,
        ..SupervisorConfig::default()
    };
    for scheme in &schemes {
        let (mut m, mut s) = build(scheme, 1000.0, &sup, panto, crs).unwrap();
        // Start both sides following.
        let press = MasterReading {
            button: true,
            ..readings[0]
        };
        m.step(0, &press, None);
        m.step(1, &readings[0], None);
        assert_eq!(m.status().mode, Mode::Following);
        let value = if matches!(scheme, SchemeConfig::Kfb(_)) {
            pose_to_values(&panto.fk(&readings[0].q).unwrap())
        } else {
            [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
        };
        let rx = Sample {
            value,
            energy: 0.0,
            flags: Flags::default(),
        };
        start_following(&mut s, &slave_readings[0], &rx);
        let back = Sample {
            value: [0.2, 0.0, -0.1, 0.0, 0.0, 0.0],
            ..rx
        };
        let mut tick = 2u64;
        c.bench_function(&format!("{}/master_tick", scheme.name()), |b| {
            b.iter(|| {
                tick += 1;
                let r = &readings[(tick % 64) as usize];
                black_box(m.step(tick, black_box(r), Some(&back)))
            })
        });
        bench_slave(
            c,
            &format!("{}/slave_tick", scheme.name()),
            &mut s,
            &slave_readings,
            &rx,
        );
    }
    // The wave slave with the robot's friction compensation (the demo's
    // `[supervisor.slave_friction]`): six tanh more per tick.
    let mut comp = sup.clone();
    comp.slave_friction.coulomb_nm = [1.6, 1.6, 1.2, 0.24, 0.24, 0.16];
    comp.slave_friction.smoothing_rad_s = 0.05;
    let (_, mut s) = build(&schemes[2], 1000.0, &comp, panto, crs).unwrap();
    let rx = Sample {
        value: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
        energy: 0.0,
        flags: Flags::default(),
    };
    start_following(&mut s, &slave_readings[0], &rx);
    bench_slave(
        c,
        "wave/slave_tick_friction_compensated",
        &mut s,
        &slave_readings,
        &rx,
    );
}

/// Ticks 0 and 1: the slave follows once it has seen the master's start-up
/// (its button pressed, then released).
fn start_following(s: &mut BoxedSlave, reading: &SlaveReading, rx: &Sample) {
    let clutched = Sample {
        flags: Flags {
            clutch: true,
            button: true,
            ..Flags::default()
        },
        ..*rx
    };
    s.step(0, reading, Some(&clutched));
    s.step(1, reading, Some(rx));
    assert_eq!(s.status().mode, Mode::Following);
}

/// One following slave tick per iteration, from tick 2 on.
fn bench_slave(
    c: &mut Criterion,
    name: &str,
    s: &mut BoxedSlave,
    readings: &[SlaveReading],
    rx: &Sample,
) {
    let mut tick = 1u64;
    c.bench_function(name, |b| {
        b.iter(|| {
            tick += 1;
            let r = &readings[(tick % 64) as usize];
            black_box(s.step(tick, black_box(r), Some(rx)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
