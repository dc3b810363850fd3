//! The simulation's per-step path allocates nothing: arm + environment + sensor and
//! master + operator, counted by a global allocator over many steps.

use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::rng::Rng;
use teleop_core::sim::{
    ArmParams, BoxLidConfig, Environment, EnvironmentConfig, FtSensor, FtSensorConfig, HandParams,
    MasterDevice, MasterParams, Operator, OperatorScript, SlaveArm, StiffSurfaceConfig,
};

mod common;
use common::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn simulation_steps_allocate_nothing() {
    let dt = 1e-3;
    let mut arm = SlaveArm::new(ArmParams::default(), [0.0, 0.2, 0.3, 0.0, 1.2, 0.0]);
    let top = arm.tool_pose().translation.vector;
    let envs = [
        EnvironmentConfig::FreeSpace,
        EnvironmentConfig::BoxLid(BoxLidConfig {
            centre_cm: [top.x, top.y, top.z - 0.5],
            ..BoxLidConfig::default()
        }),
        EnvironmentConfig::StiffSurface(StiffSurfaceConfig {
            point_cm: [top.x, top.y, top.z - 0.5],
            ..StiffSurfaceConfig::default()
        }),
    ];
    let mut envs = envs.map(|c| c.build().unwrap());
    let mut ft = FtSensor::new(FtSensorConfig::default(), Rng::fork(1, 2));
    let mut master =
        MasterDevice::new(MasterParams::default(), Pantograph::default().home_pose()).unwrap();
    let mut op = Operator::new(OperatorScript::press_and_glide(3.0), HandParams::default());
    // Warm-up outside the count (the operator plans its script at the grasp).
    let _ = op.wrench(0.0, &master.pose(), &master.twist());

    let before = allocations();
    let mut sink = 0.0;
    for k in 0..3000 {
        let t = k as f64 * dt;
        let env = &mut envs[k / 1000];
        let w = env.wrench(&arm.tool_pose(), &arm.tool_twist(), dt);
        let reading = ft.read(&w);
        let tau = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0];
        arm.step(dt, &tau, &w);
        sink += reading[2] + arm.encoders()[0] + env.in_contact() as u8 as f64;

        let hand = op.wrench(t, &master.pose(), &master.twist());
        master.step(dt, &[0.01; 7], &hand);
        sink += master.encoders()[0] + op.button(t) as u8 as f64;
    }
    let after = allocations();
    assert!(sink.is_finite());
    assert_eq!(
        after - before,
        0,
        "allocations during 3000 simulation steps"
    );
}
