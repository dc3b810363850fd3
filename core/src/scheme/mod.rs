//! The bilateral control schemes of thesis chapter 4 and the time-domain passivity
//! approach, each as one master side and one slave side.
//!
//! A side is a sans-IO state machine: every tick it takes the device reading and
//! what the channel delivered (`None`: nothing this tick) and returns the device
//! command and the sample to send. Sides never see each other; between them sit two
//! [`crate::channel::Channel`]s.
//!
//! Layering: a scheme contributes only its control law ([`kfb`], [`peb`], [`wave`],
//! [`tdpa`]); everything around it — start-up, clutching, the latched e-stop, motion
//! and force scaling, the multi-rate Jacobians (4.1.1), the velocity filters and
//! the slave's safety (table 4.3 joint limits, velocity and torque limits, stale
//! commands, non-finite input) — is [`supervisor`], shared by all schemes.
//!
//! Ports: each side's [`Port`] is the force and velocity at its channel port, so
//! that [`crate::energy::ChannelEnergy`] gives one passivity figure E(k) for every
//! scheme. Convention: at the master, power into the channel is `force · velocity`;
//! at the slave, power out of the channel is `force · velocity`. Both are in the
//! channel's units (after motion scaling, before force scaling).

pub mod kfb;
pub mod peb;
pub mod supervisor;
pub mod tdpa;
pub mod wave;

use nalgebra::{Matrix6, SMatrix, Vector6};
use serde::{Deserialize, Serialize};

use crate::channel::Sample;
use crate::device::{MasterCommand, MasterReading, SlaveCommand, SlaveReading};
use crate::energy::SI_POWER_WEIGHTS;
use crate::filter::FilterError;
use crate::kinematics::crs::Crs;
use crate::kinematics::pantograph::Pantograph;
use crate::kinematics::{Pose, rotation_from_ypr, yaw_pitch_roll};
use crate::wave::WaveError;

pub use supervisor::{FrictionCompensation, SupervisorConfig};

/// Force and velocity at one side's channel port: [Fx Fy Fz τx τy τz] (N, N·m) and
/// [ẋ ẏ ż ωx ωy ωz] (cm/s, rad/s), base frame, channel units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Port {
    /// Force at the port (N, N·m).
    pub force: [f64; 6],
    /// Velocity at the port (cm/s, rad/s).
    pub velocity: [f64; 6],
}

/// What a side is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Before start-up completes (5.6 item 3): master waiting for the button to be
    /// released inside the dexterous workspace; slave removing the F/T bias or
    /// waiting for the master.
    #[default]
    WaitingForStart,
    /// Teleoperating.
    Following,
    /// Button held: the slave holds, the master moves freely.
    Clutched,
    /// Slave only: holding position because of a safety event (stale commands,
    /// non-finite input).
    Holding,
    /// The latched e-stop (appendix B.1): master torques zero, slave holds.
    EStopped,
    /// Slave only: the contact force passed `supervisor.contact_force_max_n`;
    /// the arm yields (joint damping only) until the force is under half of
    /// it, then holds and waits for the master's start-up.
    ForceLimited,
}

/// Counts of ticks on which each safety event happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SafetyEvents {
    /// A reading or a received sample held NaN/∞ (hold, input ignored).
    pub non_finite_input: u64,
    /// No sample for longer than the watchdog allows (hold position).
    pub stale_command: u64,
    /// Slave: no feasible IK solution for the commanded pose (no motion, 4.2.1).
    pub ik_infeasible: u64,
    /// Slave: a joint at its limit with torque pushing past it (table 4.3 hold).
    pub joint_limit: u64,
    /// Slave: a joint faster than its velocity limit (damped).
    pub velocity_limit: u64,
    /// A torque or force command was saturated to the device's limit.
    pub saturated: u64,
    /// Master: kinematics failed (outside the workspace); last Jacobian kept.
    pub kinematics_fault: u64,
    /// Slave: the contact force was over `supervisor.contact_force_max_n` (the
    /// arm yields).
    pub force_limit: u64,
}

/// A side's status after its last tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SideStatus {
    /// Current mode.
    pub mode: Mode,
    /// Safety event counters.
    pub events: SafetyEvents,
    /// The scheme's own tracking error (slave; cm and rad): KFB the commanded pose
    /// minus the pose (translation, and the rotation vector); PEB/waves/TDPA the
    /// PI integral ∫(ẋ_sd − ẋ_s) of (4.3), the error of figure 5.4.
    pub tracking_error: [f64; 6],
    /// Energy dissipated by this side (J): TDPA's passivity controller, the wave
    /// master's saturation payback; 0 otherwise.
    pub dissipated: f64,
}

/// The master side of a scheme.
pub trait MasterSide: Send {
    /// One fast-loop tick: reading and received sample in, motor command and the
    /// sample to send out.
    fn step(
        &mut self,
        tick: u64,
        reading: &MasterReading,
        rx: Option<&Sample>,
    ) -> (MasterCommand, Sample);
    /// Force and velocity at the channel port after the last tick.
    fn port(&self) -> Port;
    /// Status after the last tick.
    fn status(&self) -> SideStatus;
    /// Back to start-up (5.6 item 3): the side follows again only after the
    /// button has been pressed and released inside the dexterous workspace. With
    /// `clear_estop` a latched e-stop is cleared too (a local action at this site;
    /// nothing received can clear it); without, a latched e-stop stays latched.
    /// The sites call this when the link is lost and when the operator clears an
    /// e-stop.
    fn restart(&mut self, clear_estop: bool);
    /// Runs the next tick's slow-rate work (the 200 Hz Jacobian) on the last
    /// reading: a real-time loop calls this in the spin before a release, so the
    /// tick then finds that code and its data in the caches instead of fetching
    /// them after a millisecond of other threads on its CPU, and a side may keep
    /// the result for a tick whose reading is the same bit for bit (the
    /// kinematics are a function of the angles alone, so the tick computes
    /// exactly what it would have). Never changes a result and is never needed
    /// for correctness; the default does nothing.
    fn warm(&mut self) {}
}

/// The slave side of a scheme.
pub trait SlaveSide: Send {
    /// One fast-loop tick: reading and received sample in, joint torques and the
    /// sample to send out.
    fn step(
        &mut self,
        tick: u64,
        reading: &SlaveReading,
        rx: Option<&Sample>,
    ) -> (SlaveCommand, Sample);
    /// Force and velocity at the channel port after the last tick.
    fn port(&self) -> Port;
    /// Status after the last tick.
    fn status(&self) -> SideStatus;
    /// Back to start-up: hold the current position until the master's samples show
    /// its start-up (the clutch flag set, then cleared) again. With `clear_estop` a
    /// latched e-stop is cleared too (a local action at this site only). The robot
    /// site calls this when the link is lost, so a returning master never moves the
    /// arm without going through start-up.
    fn restart(&mut self, clear_estop: bool);
    /// As [`MasterSide::warm`]: the next tick's slow-rate kinematics on the last
    /// joint angles, to warm the caches. The default does nothing.
    fn warm(&mut self) {}
}

/// The master manipulator's kinematics as the schemes need them (the twin
/// pantograph of chapter 3 implements it; [`CartesianMaster`] is an ideal stand-in).
pub trait MasterKinematics: Send {
    /// Handle pose for the 7 active joints (rad); `None` where undefined.
    fn pose(&self, q: &[f64; 7]) -> Option<Pose>;
    /// Pose, Jacobians and workspace flag; `None` where undefined. A function
    /// of `q` alone (no state of its own): the master runner keeps a result for
    /// a later reading that is the same bit for bit.
    fn state(&self, q: &[f64; 7]) -> Option<MasterState>;
}

/// Master kinematic state at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterState {
    /// Handle pose in the base frame (cm).
    pub pose: Pose,
    /// q̇ = J⁻¹ ẋ (3.39), 7×6; linear columns in rad/cm.
    pub j_inv: SMatrix<f64, 7, 6>,
    /// τ = Jᵀ F (3.41), 7×6, damped Moore–Penrose; linear columns in cm (so N → N·cm).
    pub jt: SMatrix<f64, 7, 6>,
    /// Inside the dexterous workspace.
    pub dexterous: bool,
}

/// The twin pantograph of chapter 3. Its Jᵀ maps [N, N·cm] to N·cm, which is the
/// same as mapping [0.01·N, N·m] to N·m, the weighting [`joint_torque`] uses.
impl MasterKinematics for Pantograph {
    fn pose(&self, q: &[f64; 7]) -> Option<Pose> {
        self.fk(q).ok()
    }

    fn state(&self, q: &[f64; 7]) -> Option<MasterState> {
        self.fk_jacobian(q).ok().map(|s| MasterState {
            pose: s.pose,
            j_inv: s.j_inv,
            jt: s.jt,
            dexterous: s.dexterous,
        })
    }
}

/// An ideal Cartesian master: q1 q2 q3 are x y z (cm), q1b q2b q3b are yaw, pitch,
/// roll (rad, [`rotation_from_ypr`]), q4 is unused. J⁻¹ = [I; 0] to first order
/// (exact on translation); dexterous inside a box of ±`half_extent` cm. Used by
/// tests and benches, and as a model of a perfect haptic device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianMaster {
    /// Half side of the dexterous box (cm).
    pub half_extent: f64,
}

impl Default for CartesianMaster {
    /// A ±30 cm box.
    fn default() -> Self {
        CartesianMaster { half_extent: 30.0 }
    }
}

impl MasterKinematics for CartesianMaster {
    fn pose(&self, q: &[f64; 7]) -> Option<Pose> {
        if q.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Pose::from_parts(
            nalgebra::Translation3::new(q[0], q[1], q[2]),
            rotation_from_ypr(q[3], q[4], q[5]),
        ))
    }

    fn state(&self, q: &[f64; 7]) -> Option<MasterState> {
        let pose = self.pose(q)?;
        let mut j_inv = SMatrix::<f64, 7, 6>::zeros();
        for i in 0..6 {
            j_inv[(i, i)] = 1.0;
        }
        Some(MasterState {
            pose,
            j_inv,
            jt: j_inv,
            dexterous: q[..3].iter().all(|x| x.abs() <= self.half_extent),
        })
    }
}

/// τ = Jᵀ F in N·m for a geometric Jacobian with linear rows in cm: the linear force
/// rows are scaled by 0.01 first.
#[inline]
pub fn joint_torque(j: &Matrix6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    j.tr_mul(&Vector6::from_fn(|i, _| SI_POWER_WEIGHTS[i] * f[i]))
}

/// A pose as the 6 numbers a sample carries: x y z (cm), yaw pitch roll (rad).
pub fn pose_to_values(p: &Pose) -> [f64; 6] {
    let t = p.translation.vector;
    let ypr = yaw_pitch_roll(&p.rotation);
    [t.x, t.y, t.z, ypr.x, ypr.y, ypr.z]
}

/// The inverse of [`pose_to_values`].
pub fn values_to_pose(v: &[f64; 6]) -> Pose {
    Pose::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        rotation_from_ypr(v[3], v[4], v[5]),
    )
}

/// Errors building a scheme.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SchemeError {
    /// A configuration value is out of range.
    #[error("{field} = {value} is invalid ({why})")]
    BadValue {
        /// Dotted field name, e.g. `peb.ki[2]` (an array's element) or
        /// `supervisor.force_scale` (a single value).
        field: String,
        /// The value given.
        value: f64,
        /// The rule it breaks.
        why: &'static str,
    },
    /// The fast-loop rate is not usable.
    #[error("fast-loop rate must be finite and in [100, 100000] Hz, got {0} Hz")]
    BadRate(f64),
    /// A filter could not be built.
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// The wave transform could not be built.
    #[error(transparent)]
    Wave(#[from] WaveError),
}

impl SchemeError {
    /// The dotted configuration key the error is about, for a file's
    /// `[scheme]` (`section` "scheme": `peb.ki[2]` → `scheme.ki`) or
    /// `[supervisor]` (`section` "supervisor": `supervisor.force_scale`); the
    /// section itself when the error names no field of it.
    pub fn config_key(&self, section: &str) -> String {
        let SchemeError::BadValue { field, .. } = self else {
            return section.to_string();
        };
        let base = field.split('[').next().unwrap_or(field);
        match (section, base.split_once('.')) {
            // The supervisor's fields are named as the file writes them.
            ("supervisor", Some(("supervisor", _))) => base.to_string(),
            // A scheme's (`peb.ki`) sit under `[scheme]`.
            (s, Some((scheme, rest))) if s != "supervisor" && scheme != "supervisor" => {
                format!("{section}.{rest}")
            }
            _ => section.to_string(),
        }
    }
}

pub(crate) fn check_all(
    field: &'static str,
    values: &[f64],
    ok: impl Fn(f64) -> bool,
    why: &'static str,
) -> Result<(), SchemeError> {
    for (i, &v) in values.iter().enumerate() {
        if !ok(v) {
            return Err(SchemeError::BadValue {
                // A single value is named without an index.
                field: if values.len() == 1 {
                    field.to_string()
                } else {
                    format!("{field}[{i}]")
                },
                value: v,
                why,
            });
        }
    }
    Ok(())
}

pub(crate) fn nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

pub(crate) fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Which scheme and its parameters (serde: `kind = "kfb" | "peb" | "wave" |
/// "wave_matrix" | "tdpa"` beside the scheme's own fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[allow(clippy::large_enum_variant)] // built once per run, never moved per tick
pub enum SchemeConfig {
    /// Kinesthetic force-based (4.2).
    Kfb(kfb::KfbConfig),
    /// Position error-based (4.3).
    Peb(peb::PebConfig),
    /// Wave variables, one wave per DOF (4.4, 4.5).
    Wave(wave::WaveConfig),
    /// Wave variables, n-DOF matrix form (table 1.3).
    WaveMatrix(wave::WaveMatrixConfig),
    /// Time-domain passivity approach (passivity notes §4).
    Tdpa(tdpa::TdpaConfig),
}

impl SchemeConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<(), SchemeError> {
        match self {
            SchemeConfig::Kfb(c) => c.validate(),
            SchemeConfig::Peb(c) => c.validate(),
            SchemeConfig::Wave(c) => c.validate(),
            SchemeConfig::WaveMatrix(c) => c.validate(),
            SchemeConfig::Tdpa(c) => c.validate(),
        }
    }

    /// The scheme's short name (`kfb`, `peb`, `wave`, `wave_matrix`, `tdpa`).
    pub fn name(&self) -> &'static str {
        match self {
            SchemeConfig::Kfb(_) => "kfb",
            SchemeConfig::Peb(_) => "peb",
            SchemeConfig::Wave(_) => "wave",
            SchemeConfig::WaveMatrix(_) => "wave_matrix",
            SchemeConfig::Tdpa(_) => "tdpa",
        }
    }
}

/// A boxed master side.
pub type BoxedMaster = Box<dyn MasterSide>;
/// A boxed slave side.
pub type BoxedSlave = Box<dyn SlaveSide>;

/// Builds both sides of the configured scheme for a fast loop at `rate_hz` (Hz;
/// 1 kHz in the thesis, 2–10 kHz supported: every filter and integral is
/// discretized from the rate), with the shared supervisor `supervisor`, the master
/// kinematics `master` and the slave model `crs`. Allocates here, never per tick.
pub fn build<K: MasterKinematics + 'static>(
    config: &SchemeConfig,
    rate_hz: f64,
    supervisor: &SupervisorConfig,
    master: K,
    crs: Crs,
) -> Result<(BoxedMaster, BoxedSlave), SchemeError> {
    use supervisor::{MasterRunner, SlaveRunner};
    if !(rate_hz.is_finite() && (100.0..=100_000.0).contains(&rate_hz)) {
        return Err(SchemeError::BadRate(rate_hz));
    }
    config.validate()?;
    supervisor.validate()?;
    let dt = 1.0 / rate_hz;
    Ok(match config {
        SchemeConfig::Kfb(c) => (
            Box::new(MasterRunner::new(
                master,
                kfb::KfbMaster::new(),
                supervisor,
                rate_hz,
            )?),
            Box::new(SlaveRunner::new(
                crs,
                kfb::KfbSlave::new(c),
                supervisor,
                rate_hz,
            )?),
        ),
        SchemeConfig::Peb(c) => (
            Box::new(MasterRunner::new(
                master,
                peb::PebMaster::new(),
                supervisor,
                rate_hz,
            )?),
            Box::new(SlaveRunner::new(
                crs,
                peb::PebSlave::new(c, dt),
                supervisor,
                rate_hz,
            )?),
        ),
        SchemeConfig::Wave(c) => (
            Box::new(MasterRunner::new(
                master,
                wave::WaveMaster::new(c, dt)?,
                supervisor,
                rate_hz,
            )?),
            Box::new(SlaveRunner::new(
                crs,
                wave::WaveSlave::new(c, dt)?,
                supervisor,
                rate_hz,
            )?),
        ),
        SchemeConfig::WaveMatrix(c) => (
            Box::new(MasterRunner::new(
                master,
                wave::WaveMatrixMaster::new(c, dt)?,
                supervisor,
                rate_hz,
            )?),
            Box::new(SlaveRunner::new(
                crs,
                wave::WaveMatrixSlave::new(c, dt)?,
                supervisor,
                rate_hz,
            )?),
        ),
        SchemeConfig::Tdpa(c) => (
            Box::new(MasterRunner::new(
                master,
                tdpa::TdpaMaster::new(c, dt),
                supervisor,
                rate_hz,
            )?),
            Box::new(SlaveRunner::new(
                crs,
                tdpa::TdpaSlave::new(c, dt),
                supervisor,
                rate_hz,
            )?),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error names the key a configuration file writes: an array's element
    /// by its array, a scheme's field under `[scheme]`, a single value without
    /// an index.
    #[test]
    fn an_error_names_the_configuration_key_it_is_about() {
        let e = check_all("peb.ki", &[1.0, 1.0, -1.0], nonneg, "≥ 0").unwrap_err();
        assert_eq!(e.to_string(), "peb.ki[2] = -1 is invalid (≥ 0)");
        assert_eq!(e.config_key("scheme"), "scheme.ki");
        let e = check_all("supervisor.force_scale", &[-1.0], nonneg, "≥ 0").unwrap_err();
        assert_eq!(
            e.to_string(),
            "supervisor.force_scale = -1 is invalid (≥ 0)"
        );
        assert_eq!(e.config_key("supervisor"), "supervisor.force_scale");
        let e = check_all(
            "supervisor.slave_friction.coulomb_nm",
            &[0.0, -1.0],
            nonneg,
            "≥ 0",
        )
        .unwrap_err();
        assert_eq!(
            e.config_key("supervisor"),
            "supervisor.slave_friction.coulomb_nm"
        );
        assert_eq!(SchemeError::BadRate(5.0).config_key("scheme"), "scheme");
        // Every scheme's and the supervisor's own check, through validate.
        let cfg = SupervisorConfig {
            contact_force_max_n: Some(0.0),
            ..SupervisorConfig::default()
        };
        assert_eq!(
            cfg.validate().unwrap_err().config_key("supervisor"),
            "supervisor.contact_force_max_n"
        );
        let cfg = SchemeConfig::Wave(wave::WaveConfig {
            master_cutoff: [-1.0; 6],
            ..wave::WaveConfig::default()
        });
        assert_eq!(
            cfg.validate().unwrap_err().config_key("scheme"),
            "scheme.master_cutoff"
        );
    }
}
