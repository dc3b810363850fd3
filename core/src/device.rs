//! What a site's controller reads from and writes to its device each tick.
//!
//! The same types are filled by the simulated devices ([`crate::sim`]) in the lab
//! and by a device driver (simulated by default, real hardware behind the same
//! interface) in the sites, so the controllers cannot tell the difference.

/// Master (twin pantograph) readings for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MasterReading {
    /// The 7 active joint angles (rad), encoder-quantized, in the order of (3.11):
    /// q1 q2 q3 (top pantograph), q1b q2b q3b (bottom), q4 (roll).
    pub q: [f64; 7],
    /// The operator's button: held = clutch (slave holds, master moves freely).
    pub button: bool,
    /// The local e-stop input (latched by the controller, appendix B.1).
    pub estop: bool,
}

/// Master motor command for one tick: joint torques (N·m) in the order of [`MasterReading::q`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MasterCommand {
    /// Motor torques (N·m), already saturated to the device's limits.
    pub tau: [f64; 7],
}

/// Slave (CRS A465) readings for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlaveReading {
    /// Joint angles θ1…θ6 (rad), encoder-quantized (100 000 counts/rev effective).
    pub q: [f64; 6],
    /// Force/torque sensor at the tool, expressed in the base frame:
    /// [Fx Fy Fz τx τy τz] (N, N·m), the force the environment exerts on the tool,
    /// including sensor noise and bias.
    pub wrench: [f64; 6],
    /// The local e-stop input.
    pub estop: bool,
}

/// Slave motor command for one tick: joint torques (N·m, at the joint, after the gears).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlaveCommand {
    /// Joint torques (N·m), already through the safety supervisor.
    pub tau: [f64; 6],
}
