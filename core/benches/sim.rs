//! One 1 ms simulation step: slave arm + environment + F/T sensor, and master
//! device + operator.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::rng::Rng;
use teleop_core::sim::{
    ArmParams, Environment, EnvironmentConfig, FtSensor, FtSensorConfig, HandParams, MasterDevice,
    MasterParams, Operator, OperatorScript, SlaveArm, StiffSurfaceConfig,
};

const DT: f64 = 1e-3;

fn slave_step(c: &mut Criterion) {
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0, 0.2, 0.3, 0.0, 1.27, 0.0]);
    let top = arm.tool_pose().translation.vector;
    let mut env = EnvironmentConfig::StiffSurface(StiffSurfaceConfig {
        point_cm: [top.x, top.y, top.z - 0.05],
        ..StiffSurfaceConfig::default()
    })
    .build()
    .unwrap();
    let mut ft = FtSensor::new(FtSensorConfig::default(), Rng::new(1));
    let tau = [0.0, 0.0, 2.0, 0.0, 0.0, 0.0];
    c.bench_function("sim/slave_step_arm_stiff_surface_sensor", |b| {
        b.iter(|| {
            let w = env.wrench(&arm.tool_pose(), &arm.tool_twist(), DT);
            let r = ft.read(&w);
            arm.step(DT, black_box(&tau), &w);
            black_box((r, arm.encoders()))
        })
    });
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0, 0.2, 0.3, 0.0, 1.27, 0.0]);
    c.bench_function("sim/arm_step_only", |b| {
        b.iter(|| {
            arm.step(DT, black_box(&tau), &[0.0; 6]);
            black_box(arm.q())
        })
    });
}

fn master_step(c: &mut Criterion) {
    let mut master =
        MasterDevice::new(MasterParams::default(), Pantograph::default().home_pose()).unwrap();
    let mut op = Operator::new(OperatorScript::free_sinusoid(3.0), HandParams::default());
    let mut t = 0.0;
    c.bench_function("sim/master_step_device_operator", |b| {
        b.iter(|| {
            // Wrap time inside the script so the motion stays in the workspace.
            t = if t > 12.0 { 2.0 } else { t + DT };
            let hand = op.wrench(t, &master.pose(), &master.twist());
            master.step(DT, black_box(&[0.01; 7]), &hand);
            black_box(master.encoders())
        })
    });
}

criterion_group!(benches, slave_step, master_step);
criterion_main!(benches);
