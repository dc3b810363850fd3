//! Kinesthetic force-based scheme (thesis 4.2, figure 4.2, table 4.1).
//!
//! Master: the handle pose x_m (FK of the pantograph, translation motion-scaled)
//! goes forward as [x y z yaw pitch roll]; the sensed tool wrench F_env comes back
//! and is displayed as τ_m = J_mᵀ F_env (force-scaled and saturated by the
//! supervisor).
//!
//! Slave: the received pose, re-anchored by a fixed offset on the first tick of
//! following (so following starts, and resumes after a clutch, with no jump), is
//! solved by the least-motion feasible IK for q_sd (4.2.1; no feasible solution:
//! keep the last q_sd — no motion — and report); joint PD (4.1)
//! τ = K_p (q_sd − q_s) − K_d q̇_s with q̇_s the filtered derivative s/(τc s+1),
//! τc = 2 ms (the supervisor's slave filter). The bias-removed F/T reading goes back.
//!
//! Multi-rate (4.1.1): the closed-form IK runs on the slow-loop ticks, when the
//! Jacobian is refreshed (200 Hz), or every tick with `ik_every_tick`; on the fast
//! ticks between, q_sd follows the target to first order, q_sd += J⁻¹ Δx (Δx the
//! target's change since the last tick: translation and rotation vector), clamped
//! to the joint limits, and the next IK re-synchronizes it exactly.
//!
//! Ports (for E(k)): master (−F_env received, ẋ_m sent), slave (−F_env, ẋ_s): the
//! force the slave exerts on the environment and the tool's velocity.

use nalgebra::{Rotation3, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::supervisor::{MasterContext, MasterLaw, MasterOut, SlaveContext, SlaveLaw, SlaveOut};
use super::{Port, SchemeError, check_all, nonneg, pose_to_values, values_to_pose};
use crate::channel::Sample;
use crate::kinematics::Pose;

/// Table 4.1 proportional gains K_p per joint (N·m/rad).
pub const TABLE_4_1_KP: [f64; 6] = [143.24, 143.24, 143.24, 28.65, 28.65, 17.19];
/// Table 4.1 derivative gains K_d per joint (N·m·s/rad).
pub const TABLE_4_1_KD: [f64; 6] = [2.292, 2.292, 2.292, 0.2865, 0.2865, 0.1146];

/// KFB parameters. Defaults: table 4.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KfbConfig {
    /// Joint PD proportional gains K_p (N·m/rad) (4.1).
    pub kp: [f64; 6],
    /// Joint PD derivative gains K_d (N·m·s/rad) (4.1).
    pub kd: [f64; 6],
    /// Solve the IK on every fast tick instead of at the Jacobian rate [false].
    pub ik_every_tick: bool,
}

impl Default for KfbConfig {
    fn default() -> Self {
        KfbConfig {
            kp: TABLE_4_1_KP,
            kd: TABLE_4_1_KD,
            ik_every_tick: false,
        }
    }
}

impl KfbConfig {
    /// Checks the gains (finite, ≥ 0).
    pub fn validate(&self) -> Result<(), SchemeError> {
        check_all("kfb.kp", &self.kp, nonneg, "finite and ≥ 0")?;
        check_all("kfb.kd", &self.kd, nonneg, "finite and ≥ 0")
    }
}

/// KFB master law.
#[derive(Debug, Clone, Default)]
pub struct KfbMaster {
    last: [f64; 6],
}

impl KfbMaster {
    /// A new master law.
    pub fn new() -> Self {
        KfbMaster::default()
    }
}

impl MasterLaw for KfbMaster {
    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut {
        if let Some(p) = ctx.kin.pose(ctx.q) {
            let mut v = pose_to_values(&p);
            for x in v.iter_mut().take(3) {
                *x *= ctx.motion_scale;
            }
            self.last = v;
        }
        if !following {
            return MasterOut {
                value: self.last,
                ..MasterOut::default()
            };
        }
        // Nothing new: display nothing (repeating a force is not passive).
        let f_env = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
        MasterOut {
            handle: f_env,
            value: self.last,
            energy: 0.0,
            port: Port {
                force: (-f_env).into(),
                velocity: ctx.xdot.into(),
            },
            dissipated: 0.0,
        }
    }
}

/// KFB slave law.
#[derive(Debug, Clone)]
pub struct KfbSlave {
    kp: [f64; 6],
    kd: [f64; 6],
    offset_p: Vector3<f64>,
    offset_r: Rotation3<f64>,
    q_sd: [f64; 6],
    target: Option<Pose>,
    ik_every_tick: bool,
    synced: bool,
}

impl KfbSlave {
    /// A slave law with the gains of `cfg`.
    pub fn new(cfg: &KfbConfig) -> Self {
        KfbSlave {
            kp: cfg.kp,
            kd: cfg.kd,
            offset_p: Vector3::zeros(),
            offset_r: Rotation3::identity(),
            q_sd: [0.0; 6],
            target: None,
            ik_every_tick: cfg.ik_every_tick,
            synced: false,
        }
    }

    /// The desired joint angles q_sd (rad) of the last tick.
    pub fn q_sd(&self) -> [f64; 6] {
        self.q_sd
    }
}

impl SlaveLaw for KfbSlave {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut {
        let f_env = ctx.wrench;
        let port = Port {
            force: (-f_env).into(),
            velocity: ctx.xdot.into(),
        };
        let value: [f64; 6] = f_env.into();
        if !following {
            self.target = None;
            return SlaveOut {
                value,
                port,
                ..SlaveOut::default()
            };
        }
        if started {
            self.q_sd = *ctx.q;
            self.target = None;
        }
        let mut infeasible = false;
        if let Some(s) = rx {
            let xm = values_to_pose(&s.value);
            if started || self.target.is_none() {
                // Re-anchor: the current tool pose corresponds to this master pose.
                let now = ctx.crs.fk(ctx.q);
                self.offset_r = now.rotation * xm.rotation.inverse();
                self.offset_p = now.translation.vector - xm.translation.vector;
            }
            let target = Pose::from_parts(
                (xm.translation.vector + self.offset_p).into(),
                self.offset_r * xm.rotation,
            );
            let previous = self.target.replace(target);
            if started || ctx.jac_fresh || self.ik_every_tick || !self.synced {
                match ctx.crs.ik_least_motion(&target, ctx.q) {
                    Ok(q) => {
                        self.q_sd = q;
                        self.synced = true;
                    }
                    Err(_) => {
                        infeasible = true;
                        self.synced = false;
                    }
                }
            } else if let Some(prev) = previous {
                // First order between IK solutions: J Δq = Δx.
                let dp = target.translation.vector - prev.translation.vector;
                let dr = (target.rotation * prev.rotation.inverse()).scaled_axis();
                let dx = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
                let dq = ctx.jac.lu().solve(&dx);
                if let Some(dq) = dq.filter(|d| d.iter().all(|v| v.is_finite())) {
                    let lim = &ctx.crs.limits;
                    for j in 0..6 {
                        self.q_sd[j] = (self.q_sd[j] + dq[j]).clamp(lim.lower[j], lim.upper[j]);
                    }
                }
            }
        }
        let mut tau = Vector6::zeros();
        for j in 0..6 {
            tau[j] = self.kp[j] * (self.q_sd[j] - ctx.q[j]) - self.kd[j] * ctx.qd[j];
        }
        let mut err = [0.0; 6];
        if let Some(t) = &self.target {
            let p = t.translation.vector - ctx.pose.translation.vector;
            let r = (t.rotation * ctx.pose.rotation.inverse()).scaled_axis();
            err = [p.x, p.y, p.z, r.x, r.y, r.z];
        }
        SlaveOut {
            tau: Some(tau),
            value,
            energy: 0.0,
            port,
            ik_infeasible: infeasible,
            tracking_error: err,
            dissipated: 0.0,
        }
    }
}
