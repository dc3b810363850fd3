//! What runs around every scheme, shared by all of them: start-up (thesis 5.6
//! item 3), clutching, the one latched e-stop (appendix B.1), motion and force
//! scaling, the multi-rate Jacobians (4.1.1), the joint-velocity filters (4.3), and
//! the slave's safety, independent of whatever arrives from the channel.
//!
//! Master ([`MasterRunner`]):
//! - waits until the button has been pressed and is then released inside the
//!   dexterous workspace (5.6 item 3); afterwards the button is the clutch;
//! - while not following it sends zero (velocities, waves) with `flags.clutch` set
//!   and applies no torque, so the operator moves freely;
//! - the Cartesian force displayed is force-scaled, then saturated per axis to the
//!   device's limits (table 5.1: 2.25, 0.5, 2.6 N) before τ = Jᵀ F;
//! - the joint velocities come from the filtered derivative of 4.3, or, for the
//!   wave schemes (whose master puts b ẋ_m on the handle), from the
//!   [`VelocityObserver`] fed with the joint accelerations the last tick's motor
//!   torques give a handle of mass m and inertia I (q̈ = J⁻¹ [100·W/m; W/I],
//!   W = (J⁻¹)ᵀ τ): a 1000-CPR count then no longer becomes a force pulse of
//!   b·(count velocity), and the estimate's lag does not ring against b
//!   ([`crate::filter`] has the design);
//! - or, with `master_velocity = "observer-damping"`, the observer's two
//!   outputs: its paid-back velocity where the velocity makes the handle's own
//!   force (the wave master's damping b v̂, the force's buzz), and the rate of its
//!   position estimate, (p̂(k) − p̂(k−1))/T, in what the law transmits (the
//!   outgoing wave √(2b) v̂ + v_m, [`MasterContext::xdot_line`]). That rate sums
//!   to p̂ at once, where the paid-back velocity follows p̂ only after
//!   `master_observer_settle_s`: the slave, which integrates the wave, follows
//!   the master without that lag, and the kicks of the rate when the prediction
//!   leaves the reading's cell reach the handle only through both wave
//!   low-passes and the slave. The port's power ½(u² − v²) is then
//!   F_md·v̂_p + b v̂_p (v̂_p − v̂_o) (v̂_p the rate, v̂_o the velocity): two
//!   estimates of one velocity that differ by the payback; the channel's S(k)
//!   is measured from the waves either way.
//!
//! Slave ([`SlaveRunner`]):
//! - averages the F/T reading over the first `bias_time_s` and subtracts it
//!   afterwards (start-up bias removal); follows only after that and only while the
//!   master's flags say it follows;
//! - holds position (joint PD of table 4.1 at the latched hold angle) while not
//!   following, on stale commands (no sample for `stale_timeout_s`), on non-finite
//!   input and when e-stopped; on the tick following resumes, the scheme re-anchors
//!   (KFB: pose offset; PI schemes: integrator reset), so there is no jump;
//! - table 4.3: a joint at its limit whose torque pushes past it gets the PD hold
//!   towards the limit instead; joints over their velocity limit get pure damping;
//!   every torque is saturated and checked finite (a non-finite torque is replaced
//!   by the hold torque, and by zero if even that is not finite).
//!
//! - the contact-force guard (`contact_force_max_n`, off unless set): when the
//!   bias-removed F/T force |F| (translational, N) exceeds the limit, in any
//!   mode but the e-stop, the slave stops following and yields: its torque is
//!   the joint damping −K_d q̇ alone (the drive compensates gravity), so
//!   whatever presses on the tool pushes the arm back, and the damping takes
//!   power (passive). Once |F| is at most half the limit the arm holds where it
//!   is and follows again only after the master's start-up (button pressed and
//!   released), as after a lost link: nothing resumes a motion that pressed too
//!   hard without the operator. A press from the trip on counts (one during the
//!   yield resumes following when the yield ends); a restart (a lost link) does
//!   not end the yield; a force that reads no number is over the limit. Ticks
//!   over the limit count as `force_limit`.
//!
//! E-stop: either side's local e-stop, or the flag in any received sample, latches
//! forever; the latched side sets the flag in everything it sends, so the other
//! side latches one channel delay later. Master torques are then zero and the slave
//! holds its position (a controlled stop; the hardware e-stop of B.1 also cuts
//! power).

use nalgebra::{SMatrix, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::{
    MasterKinematics, MasterSide, MasterState, Mode, Port, SafetyEvents, SchemeError, SideStatus,
    SlaveSide, check_all, joint_torque, nonneg, positive,
};
use crate::channel::{Flags, Sample};
use crate::device::{MasterCommand, MasterReading, SlaveCommand, SlaveReading};
use crate::energy::SI_POWER_WEIGHTS;
use crate::filter::{FilteredDerivative, VelocityObserver};
use crate::kinematics::Pose;
use crate::kinematics::crs::Crs;

/// Settings of the supervisor (shared by all schemes). Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Master → slave motion scaling on translation [1].
    pub motion_scale: f64,
    /// Slave → master force scaling [1].
    pub force_scale: f64,
    /// Jacobian recomputation rate (Hz) [200] (4.1.1).
    pub jacobian_rate_hz: f64,
    /// Master joint-velocity filter time constant τc (s) [0.025] (4.3).
    pub master_tau_c: f64,
    /// Slave joint-velocity filter time constant τc (s) [0.002] (4.1, 4.3).
    pub slave_tau_c: f64,
    /// Time over which the F/T bias is averaged at start-up (s) [0.2].
    pub bias_time_s: f64,
    /// Slave watchdog: hold after this long without a sample (s) [0.1].
    pub stale_timeout_s: f64,
    /// Hold PD proportional gains per joint (N·m/rad) [table 4.1].
    pub hold_kp: [f64; 6],
    /// Hold PD derivative gains per joint (N·m·s/rad) [table 4.1].
    pub hold_kd: [f64; 6],
    /// Slave joint velocity limits (rad/s) [3 3 3 5 5 5].
    pub joint_velocity_max: [f64; 6],
    /// Slave joint torque limits (N·m) [100 100 100 20 20 10].
    pub joint_torque_max: [f64; 6],
    /// Margin inside the joint limits at which table 4.3 engages (rad) [0].
    pub joint_limit_margin: f64,
    /// Master Cartesian force limits [Fx Fy Fz (N) τx τy τz (N·m)]
    /// [2.25 0.5 2.6 (table 5.1) 0.1 0.1 0.1 (the simulated pantograph's
    /// `moment_limit_nm`)]. A moment above what the motors give is cut per joint by
    /// the drive, and that cut also bends the forces: the wave schemes' moments sit
    /// at the limit (their rotational b ẋ_m is far above what the handle's inertia
    /// renders at 1 kHz), and with 0.2 N·m here the cut made the displayed force
    /// buzz by about 1 N RMS per axis (issue 11 §3).
    pub master_force_max: [f64; 6],
    /// Master motor torque limit per joint (N·m) [1].
    pub master_torque_max: [f64; 7],
    /// How the master's joint velocities are estimated from its encoders
    /// [`auto`]: `filtered`, the filtered derivative of 4.3 (`master_tau_c`), which
    /// turns every encoder count into a velocity pulse; `observer`, the
    /// [`VelocityObserver`] per joint from the encoders and the joint
    /// accelerations the master's own motor torques cause (through the handle
    /// model `master_mass_kg`, `master_inertia_kg_m2`); `auto`, the observer for
    /// the schemes that feed the master's velocity back into its own force (the
    /// wave schemes: b ẋ_m, 4.4), the filtered derivative for the others;
    /// `observer-damping`, for those schemes the observer's velocity in the
    /// handle's force and the rate of its position estimate in the transmitted
    /// wave (module docs), the filtered derivative for the others.
    pub master_velocity: VelocityEstimator,
    /// Translational mass at the handle (kg) the observer's model assumes [0.25]
    /// (the lab's pantograph, `devices.master.params.mass_kg`).
    pub master_mass_kg: f64,
    /// Rotational inertia at the handle (kg·m²) the observer's model assumes
    /// [2·10⁻⁴] (`devices.master.params.rot_inertia_kg_m2`).
    pub master_inertia_kg_m2: f64,
    /// Counts per revolution of the master's encoders [1000] (the thesis's 1000
    /// CPR): the observer's dead band is half a count.
    pub master_encoder_counts_per_rev: f64,
    /// Bandwidth of the velocity observer (Hz): its triple pole [5].
    pub master_observer_hz: f64,
    /// Time over which the observer pays back the gap between its position and
    /// the sum of its velocities (s) [0.3].
    pub master_observer_settle_s: f64,
    /// `[supervisor.slave_friction]`: the slave's joint Coulomb-friction
    /// compensation while following [off].
    pub slave_friction: FrictionCompensation,
    /// Slave: the largest contact force the arm may exert (N): the norm of the
    /// bias-removed F/T force [none]. Above it the arm yields (joint damping
    /// only) until the force is back under half of it, then holds there and
    /// follows again only through the master's start-up (module docs). A slave
    /// setting: not in the Hello, the master ignores it.
    pub contact_force_max_n: Option<f64>,
    /// Slave: the tool's largest translational speed while following (m/s), by
    /// the Jacobian from the joints' velocities [none]. Above it the scheme's
    /// torque gives way to the joint damping −K_d q̇ (as over a joint's velocity
    /// limit, and counted with it) until the tool is slower again: an arm that
    /// meets a surface at this speed or less hits it with less momentum than
    /// any force guard can take back. A slave setting: not in the Hello, the
    /// master ignores it.
    pub tool_speed_max_m_s: Option<f64>,
}

/// Coulomb-friction compensation at the slave's joints
/// (`[supervisor.slave_friction]`), added to the scheme's joint torques while
/// following: τ_c = F̂_c tanh(q̇ / v̂) on the slave's own joint velocity, before
/// table 4.3's joint limits, the velocity limit and the torque clamp (which
/// still have the last word).
///
/// Why: the position-error schemes (PEB, waves, TDPA) reflect the slave
/// controller's effort, and a geared arm's Coulomb friction takes a share of
/// it. The PI winds up until its integral breaks the friction loose, and the
/// operator feels that wound-up spring, with nothing touched, until the slave
/// creeps back: on the simulated CRS A465 (F_c = 2 N·m on joints 1–2, about
/// 6 N at the tool) the demo's displayed x force sat at the 9 N display limit
/// over a 1 N contact and took 8 s to decay (README, "Slave friction
/// compensation").
///
/// Passive where the model is not overestimated: with F̂_c ≤ F_c and v̂ ≥ v_s
/// per joint, F̂_c tanh(q̇/v̂) has the sign of q̇ and at most the magnitude of
/// the plant's F_c tanh(q̇/v_s), so the friction left, F_c tanh(q̇/v_s) −
/// F̂_c tanh(q̇/v̂), still takes power (q̇ · τ ≥ 0): the compensated joint is
/// dissipative, and no energy enters the loop from it. The joint velocity is
/// the supervisor's filtered derivative of the encoders, not the true one; its
/// noise around zero speed is why v̂ is wider than the plant's v_s, and a joint
/// standing on one encoder count reads zero velocity and gets no torque.
/// Viscous friction is not compensated: it is the damping the wave loop leans
/// on (the demo's task without the arm's viscous friction hit 52 N and rang).
/// For a real arm, identify F_c and stay below it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionCompensation {
    /// F̂_c per joint (N·m) [0 ×6: off].
    pub coulomb_nm: [f64; 6],
    /// v̂ (rad/s), the tanh's speed [0.1].
    pub smoothing_rad_s: f64,
}

impl Default for FrictionCompensation {
    fn default() -> Self {
        FrictionCompensation {
            coulomb_nm: [0.0; 6],
            smoothing_rad_s: 0.1,
        }
    }
}

impl FrictionCompensation {
    /// τ_c at the joint velocities `qd` (N·m).
    #[inline]
    pub fn torque(&self, qd: &[f64; 6]) -> Vector6<f64> {
        let inv = 1.0 / self.smoothing_rad_s;
        Vector6::from_fn(|j, _| self.coulomb_nm[j] * (qd[j] * inv).tanh())
    }

    /// On for some joint.
    pub fn active(&self) -> bool {
        self.coulomb_nm.iter().any(|&c| c > 0.0)
    }
}

/// The master's velocity estimator ([`SupervisorConfig::master_velocity`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityEstimator {
    /// The observer where the scheme feeds the velocity back
    /// ([`MasterLaw::feeds_back_velocity`]), else the filtered derivative.
    #[default]
    Auto,
    /// The filtered derivative s/(τc s + 1) of 4.3 with `master_tau_c`.
    Filtered,
    /// The velocity observer.
    Observer,
    /// For the laws that feed the velocity back (the wave schemes): the
    /// observer's velocity in the handle's own force (the wave master's damping
    /// b v̂), the rate of its position estimate in what the law transmits
    /// ([`MasterContext::xdot_line`], the outgoing wave); the filtered
    /// derivative for the other laws.
    ObserverDamping,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            motion_scale: 1.0,
            force_scale: 1.0,
            jacobian_rate_hz: 200.0,
            master_tau_c: 0.025,
            slave_tau_c: 0.002,
            bias_time_s: 0.2,
            stale_timeout_s: 0.1,
            hold_kp: super::kfb::TABLE_4_1_KP,
            hold_kd: super::kfb::TABLE_4_1_KD,
            joint_velocity_max: [3.0, 3.0, 3.0, 5.0, 5.0, 5.0],
            joint_torque_max: [100.0, 100.0, 100.0, 20.0, 20.0, 10.0],
            joint_limit_margin: 0.0,
            master_force_max: [2.25, 0.5, 2.6, 0.1, 0.1, 0.1],
            master_torque_max: [1.0; 7],
            master_velocity: VelocityEstimator::default(),
            master_mass_kg: 0.25,
            master_inertia_kg_m2: 2e-4,
            master_encoder_counts_per_rev: 1000.0,
            master_observer_hz: 5.0,
            master_observer_settle_s: 0.3,
            slave_friction: FrictionCompensation::default(),
            contact_force_max_n: None,
            tool_speed_max_m_s: None,
        }
    }
}

impl SupervisorConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<(), SchemeError> {
        check_all(
            "supervisor.motion_scale",
            &[self.motion_scale],
            positive,
            "positive",
        )?;
        check_all("supervisor.force_scale", &[self.force_scale], nonneg, "≥ 0")?;
        check_all(
            "supervisor.jacobian_rate_hz",
            &[self.jacobian_rate_hz],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.master_tau_c",
            &[self.master_tau_c],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.slave_tau_c",
            &[self.slave_tau_c],
            positive,
            "positive",
        )?;
        check_all("supervisor.bias_time_s", &[self.bias_time_s], nonneg, "≥ 0")?;
        check_all(
            "supervisor.stale_timeout_s",
            &[self.stale_timeout_s],
            positive,
            "positive",
        )?;
        check_all("supervisor.hold_kp", &self.hold_kp, nonneg, "≥ 0")?;
        check_all("supervisor.hold_kd", &self.hold_kd, nonneg, "≥ 0")?;
        check_all(
            "supervisor.joint_velocity_max",
            &self.joint_velocity_max,
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.joint_torque_max",
            &self.joint_torque_max,
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.joint_limit_margin",
            &[self.joint_limit_margin],
            nonneg,
            "≥ 0",
        )?;
        check_all(
            "supervisor.master_force_max",
            &self.master_force_max,
            nonneg,
            "≥ 0",
        )?;
        check_all(
            "supervisor.master_torque_max",
            &self.master_torque_max,
            nonneg,
            "≥ 0",
        )?;
        check_all(
            "supervisor.master_mass_kg",
            &[self.master_mass_kg],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.master_inertia_kg_m2",
            &[self.master_inertia_kg_m2],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.master_encoder_counts_per_rev",
            &[self.master_encoder_counts_per_rev],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.master_observer_hz",
            &[self.master_observer_hz],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.master_observer_settle_s",
            &[self.master_observer_settle_s],
            positive,
            "positive",
        )?;
        check_all(
            "supervisor.slave_friction.coulomb_nm",
            &self.slave_friction.coulomb_nm,
            nonneg,
            "≥ 0",
        )?;
        check_all(
            "supervisor.slave_friction.smoothing_rad_s",
            &[self.slave_friction.smoothing_rad_s],
            positive,
            "positive",
        )?;
        if let Some(f) = self.contact_force_max_n {
            check_all("supervisor.contact_force_max_n", &[f], positive, "positive")?;
        }
        if let Some(v) = self.tool_speed_max_m_s {
            check_all("supervisor.tool_speed_max_m_s", &[v], positive, "positive")?;
        }
        Ok(())
    }
}

/// What a master law sees each tick.
pub struct MasterContext<'a> {
    /// Tick index.
    pub tick: u64,
    /// Sample period (s).
    pub dt: f64,
    /// Joint angles (rad), finite.
    pub q: &'a [f64; 7],
    /// Handle velocity ẋ_m = (J⁻¹)⁺ q̇_m (cm/s, rad/s), translation already
    /// motion-scaled: channel units.
    pub xdot: Vector6<f64>,
    /// The velocity the law transmits (ẋ_m in the outgoing wave, same units):
    /// [`MasterContext::xdot`] itself, except with `master_velocity =
    /// "observer-damping"`, where `xdot` is the observer's velocity and this the
    /// rate of its position estimate
    /// ([`VelocityObserver::position_rate`]).
    pub xdot_line: Vector6<f64>,
    /// Motion scale on translation.
    pub motion_scale: f64,
    /// The master kinematics (for the pose, KFB).
    pub kin: &'a dyn MasterKinematics,
}

/// What a master law returns each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MasterOut {
    /// Force to apply to the handle (N, N·m, base frame) before force scaling.
    pub handle: Vector6<f64>,
    /// Value to send.
    pub value: [f64; 6],
    /// Energy side value to send (TDPA), else 0.
    pub energy: f64,
    /// The channel port this tick.
    pub port: Port,
    /// Energy dissipated so far (J): TDPA's passivity controller; the wave
    /// master's saturation payback.
    pub dissipated: f64,
}

/// A scheme's master-side law. `following` false: send nothing meaningful (zeros),
/// apply no force, reset what must restart.
pub trait MasterLaw: Send {
    /// One tick.
    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut;
    /// The law's handle force depends on [`MasterContext::xdot`] directly (the
    /// wave master's b ẋ_m): with `master_velocity = "auto"` the supervisor then
    /// estimates the velocity with the observer. Default false.
    fn feeds_back_velocity(&self) -> bool {
        false
    }
    /// After the tick's force went through the device's per-axis limits: what
    /// the motors were told to render, `rendered` (the clipped display divided by
    /// the force scale, channel units, the sign of [`MasterOut::handle`]
    /// negated), with the velocity the law transmitted, `xdot_line`. A law whose
    /// outgoing value carries the port's energy books its own power into the
    /// channel while the operator only works against the rendered force; it must
    /// not be credited with the difference (the what-if of README "Recording and
    /// replay": the handle's 0.1 N·m against the wave's rotational b·ω). Called
    /// each following tick. Default: nothing.
    fn rendered(&mut self, _rendered: &Vector6<f64>, _xdot_line: &Vector6<f64>) {}
}

/// What a slave law sees each tick.
pub struct SlaveContext<'a> {
    /// Tick index.
    pub tick: u64,
    /// Sample period (s).
    pub dt: f64,
    /// Joint angles (rad), finite.
    pub q: &'a [f64; 6],
    /// Filtered joint velocities (rad/s), τc of the supervisor (4.1).
    pub qd: &'a [f64; 6],
    /// Geometric Jacobian (2.4, 2.5), refreshed at the Jacobian rate (4.1.1).
    pub jac: &'a nalgebra::Matrix6<f64>,
    /// Tool pose at the last Jacobian refresh (cm).
    pub pose: &'a Pose,
    /// The Jacobian and pose were recomputed this tick (slow-loop tick, 4.1.1).
    pub jac_fresh: bool,
    /// Tool twist ẋ_s = J q̇_s (cm/s, rad/s).
    pub xdot: Vector6<f64>,
    /// Bias-removed F/T reading (N, N·m, base frame): the environment's force on the tool.
    pub wrench: Vector6<f64>,
    /// The arm model.
    pub crs: &'a Crs,
}

/// What a slave law returns each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlaveOut {
    /// Joint torques (N·m) while following; `None`: hold position.
    pub tau: Option<Vector6<f64>>,
    /// Value to send.
    pub value: [f64; 6],
    /// Energy side value to send (TDPA), else 0.
    pub energy: f64,
    /// The channel port this tick.
    pub port: Port,
    /// No feasible IK this tick (KFB).
    pub ik_infeasible: bool,
    /// See [`SideStatus::tracking_error`].
    pub tracking_error: [f64; 6],
    /// Energy dissipated so far (J): TDPA's passivity controller; the wave
    /// master's saturation payback.
    pub dissipated: f64,
}

/// A scheme's slave-side law. `started`: first tick of following after a hold
/// (re-anchor here).
pub trait SlaveLaw: Send {
    /// One tick.
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut;
}

/// The bit patterns of seven joint angles (for an exact comparison).
#[inline]
fn bits7(q: &[f64; 7]) -> [u64; 7] {
    q.map(f64::to_bits)
}

fn finite_sample(s: &Sample) -> bool {
    s.value.iter().all(|v| v.is_finite()) && s.energy.is_finite()
}

fn ticks(seconds: f64, rate_hz: f64) -> u64 {
    (seconds * rate_hz).round().max(0.0) as u64
}

/// A master side: the shared supervisor around a scheme's master law.
pub struct MasterRunner<K: MasterKinematics, L: MasterLaw> {
    kin: K,
    law: L,
    dt: f64,
    motion_scale: f64,
    force_scale: f64,
    force_max: [f64; 6],
    torque_max: [f64; 7],
    jac_every: u64,
    n: u64,
    deriv: FilteredDerivative<7>,
    /// The law transmits the rate of the observer's position estimate.
    line_from_position: bool,
    observer: Option<VelocityObserver<7>>,
    /// Joint accelerations (rad/s²) the motor torques of the last tick cause.
    applied: [f64; 7],
    mass_kg: f64,
    inertia_kg_m2: f64,
    state: Option<MasterState>,
    /// The last finite joint angles (for [`MasterSide::warm`]).
    q_last: Option<[f64; 7]>,
    /// The joint angles `state` was computed from (bit for bit).
    state_q: [u64; 7],
    /// What [`MasterSide::warm`] computed for the next slow-rate tick, and from
    /// which joint angles: the tick takes it when its reading is the same.
    warmed: Option<([u64; 7], MasterState)>,
    mode: Mode,
    armed: bool,
    estop: bool,
    events: SafetyEvents,
    port: Port,
    dissipated: f64,
}

impl<K: MasterKinematics, L: MasterLaw> MasterRunner<K, L> {
    /// Wraps `law` with kinematics `kin` at `rate_hz`.
    pub fn new(kin: K, law: L, cfg: &SupervisorConfig, rate_hz: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        let dt = 1.0 / rate_hz;
        let observe = match cfg.master_velocity {
            VelocityEstimator::Auto => law.feeds_back_velocity(),
            VelocityEstimator::Filtered => false,
            VelocityEstimator::Observer => true,
            VelocityEstimator::ObserverDamping => law.feeds_back_velocity(),
        };
        let line_from_position =
            observe && cfg.master_velocity == VelocityEstimator::ObserverDamping;
        let observer = if observe {
            Some(VelocityObserver::new(
                1.0,
                std::f64::consts::TAU * cfg.master_observer_hz,
                0.5 * std::f64::consts::TAU / cfg.master_encoder_counts_per_rev,
                cfg.master_observer_settle_s,
                dt,
            )?)
        } else {
            None
        };
        Ok(MasterRunner {
            kin,
            law,
            dt,
            motion_scale: cfg.motion_scale,
            force_scale: cfg.force_scale,
            force_max: cfg.master_force_max,
            torque_max: cfg.master_torque_max,
            jac_every: ((rate_hz / cfg.jacobian_rate_hz).round() as u64).max(1),
            n: 0,
            deriv: FilteredDerivative::new(cfg.master_tau_c, dt)?,
            line_from_position,
            observer,
            applied: [0.0; 7],
            mass_kg: cfg.master_mass_kg,
            inertia_kg_m2: cfg.master_inertia_kg_m2,
            state: None,
            q_last: None,
            state_q: [0; 7],
            warmed: None,
            mode: Mode::WaitingForStart,
            armed: false,
            estop: false,
            events: SafetyEvents::default(),
            port: Port::default(),
            dissipated: 0.0,
        })
    }

    /// The law (for inspection).
    pub fn law(&self) -> &L {
        &self.law
    }

    /// The joint accelerations (rad/s²) motor torques `tau` (N·m) give the handle
    /// model: the wrench W = (J⁻¹)ᵀ τ (N, N·m; the device's map, thesis 3.39),
    /// the handle's acceleration W/m (cm/s²: ×100), W/I, and q̈ = J⁻¹ ẍ.
    fn joint_accelerations(&self, s: &MasterState, tau: &[f64; 7]) -> [f64; 7] {
        let t = SMatrix::<f64, 7, 1>::from_column_slice(tau);
        let w = s.j_inv.tr_mul(&t);
        let a = Vector6::from_fn(|k, _| {
            if k < 3 {
                1e4 * w[k] / self.mass_kg
            } else {
                w[k] / self.inertia_kg_m2
            }
        });
        (s.j_inv * a).into()
    }

    fn flags(&self, button: bool) -> Flags {
        Flags {
            clutch: self.mode != Mode::Following,
            button,
            estop: self.estop,
        }
    }
}

impl<K: MasterKinematics, L: MasterLaw> MasterSide for MasterRunner<K, L> {
    fn step(
        &mut self,
        tick: u64,
        reading: &MasterReading,
        rx: Option<&Sample>,
    ) -> (MasterCommand, Sample) {
        let rx = match rx {
            Some(s) if !finite_sample(s) => {
                self.events.non_finite_input += 1;
                None
            }
            other => other,
        };
        if reading.estop || rx.is_some_and(|s| s.flags.estop) {
            self.estop = true;
        }
        if self.estop {
            self.mode = Mode::EStopped;
        }
        if reading.q.iter().any(|v| !v.is_finite()) {
            self.events.non_finite_input += 1;
            self.port = Port::default();
            self.applied = [0.0; 7];
            let flags = Flags {
                clutch: true,
                ..self.flags(reading.button)
            };
            return (
                MasterCommand::default(),
                Sample {
                    flags,
                    ..Sample::default()
                },
            );
        }
        let qd = match &mut self.observer {
            Some(o) => o.update(&reading.q, &self.applied),
            None => self.deriv.update(&reading.q),
        };
        let qd_line = match &self.observer {
            Some(o) if self.line_from_position => o.position_rate(),
            _ => qd,
        };
        self.q_last = Some(reading.q);
        if self.state.is_none() || self.n.is_multiple_of(self.jac_every) {
            // The kinematic state is a function of the joint angles alone: a
            // reading the state (or the warm-up's) was computed from, bit for
            // bit, gives the same state without computing it again. At 1000
            // counts per revolution most slow-rate ticks read the same counts.
            let bits = bits7(&reading.q);
            let warmed = self.warmed.take();
            if self.state.is_none() || self.state_q != bits {
                let fresh = match warmed {
                    Some((q, w)) if q == bits => Some(w),
                    _ => self.kin.state(&reading.q),
                };
                match fresh {
                    Some(s) => {
                        self.state = Some(s);
                        self.state_q = bits;
                    }
                    // The last state stays, as before; `state_q` still names
                    // its angles, so this reading is tried again next time.
                    None => self.events.kinematics_fault += 1,
                }
            }
        }
        self.n += 1;
        let dexterous = self.state.is_some_and(|s| s.dexterous);
        // Start-up and clutch.
        self.mode = match self.mode {
            Mode::EStopped => Mode::EStopped,
            Mode::WaitingForStart => {
                if reading.button {
                    self.armed = true;
                    Mode::WaitingForStart
                } else if self.armed && dexterous {
                    Mode::Following
                } else {
                    self.armed = false;
                    Mode::WaitingForStart
                }
            }
            _ if reading.button => Mode::Clutched,
            _ => Mode::Following,
        };
        let following = self.mode == Mode::Following;
        let mut xdot = Vector6::zeros();
        let mut xdot_line = Vector6::zeros();
        if let Some(s) = &self.state {
            let handle = |qd: &[f64; 7]| {
                let mut x = s.jt.tr_mul(&SMatrix::<f64, 7, 1>::from_column_slice(qd));
                for v in x.iter_mut().take(3) {
                    *v *= self.motion_scale;
                }
                x
            };
            xdot = handle(&qd);
            xdot_line = if self.line_from_position {
                handle(&qd_line)
            } else {
                xdot
            };
        }
        let ctx = MasterContext {
            tick,
            dt: self.dt,
            q: &reading.q,
            xdot,
            xdot_line,
            motion_scale: self.motion_scale,
            kin: &self.kin,
        };
        let out = self.law.step(&ctx, rx, following);
        self.port = out.port;
        self.dissipated = out.dissipated;
        let mut tau = [0.0; 7];
        if let (true, Some(s)) = (following, &self.state) {
            {
                let mut f = out.handle * self.force_scale;
                let mut sat = false;
                for i in 0..6 {
                    let m = self.force_max[i];
                    if f[i].abs() > m {
                        f[i] = f[i].clamp(-m, m);
                        sat = true;
                    }
                }
                let inv = if self.force_scale != 0.0 {
                    1.0 / self.force_scale
                } else {
                    0.0
                };
                self.law.rendered(&(-f * inv), &xdot_line);
                let fw = Vector6::from_fn(|i, _| SI_POWER_WEIGHTS[i] * f[i]);
                let t = s.jt * fw;
                for i in 0..7 {
                    let m = self.torque_max[i];
                    tau[i] = t[i];
                    if tau[i].abs() > m {
                        tau[i] = tau[i].clamp(-m, m);
                        sat = true;
                    }
                }
                if sat {
                    self.events.saturated += 1;
                }
                if tau.iter().any(|v| !v.is_finite()) {
                    self.events.non_finite_input += 1;
                    tau = [0.0; 7];
                }
            }
        }
        if self.observer.is_some() {
            self.applied = match &self.state {
                Some(s) => self.joint_accelerations(s, &tau),
                None => [0.0; 7],
            };
        }
        let mut value = out.value;
        if value.iter().any(|v| !v.is_finite()) {
            value = [0.0; 6];
        }
        let energy = if out.energy.is_finite() {
            out.energy
        } else {
            0.0
        };
        (
            MasterCommand { tau },
            Sample {
                value,
                energy,
                flags: self.flags(reading.button),
            },
        )
    }

    fn port(&self) -> Port {
        self.port
    }

    fn status(&self) -> SideStatus {
        SideStatus {
            mode: self.mode,
            events: self.events,
            tracking_error: [0.0; 6],
            dissipated: self.dissipated,
        }
    }

    fn restart(&mut self, clear_estop: bool) {
        if clear_estop {
            self.estop = false;
        }
        self.armed = false;
        self.mode = if self.estop {
            Mode::EStopped
        } else {
            Mode::WaitingForStart
        };
        self.port = Port::default();
    }

    fn warm(&mut self) {
        if self.n.is_multiple_of(self.jac_every)
            && let Some(q) = self.q_last
        {
            let bits = bits7(&q);
            if self.state.is_some() && self.state_q == bits {
                // The tick will keep its state if the reading stays; touch it.
                std::hint::black_box(&self.state);
                return;
            }
            self.warmed = self.kin.state(&q).map(|s| (bits, s));
        }
    }
}

/// A slave side: the shared supervisor and safety around a scheme's slave law.
pub struct SlaveRunner<L: SlaveLaw> {
    crs: Crs,
    law: L,
    dt: f64,
    kp: [f64; 6],
    kd: [f64; 6],
    qd_max: [f64; 6],
    tau_max: [f64; 6],
    margin: f64,
    jac_every: u64,
    bias_ticks: u64,
    stale_ticks: u64,
    n: u64,
    deriv: FilteredDerivative<6>,
    jac: nalgebra::Matrix6<f64>,
    pose: Pose,
    q_good: Option<[f64; 6]>,
    q_hold: [f64; 6],
    bias_sum: Vector6<f64>,
    bias: Vector6<f64>,
    since_rx: u64,
    ever_rx: bool,
    master_flags: Flags,
    /// The master's button has been seen going down since the start, the last
    /// restart or the contact-force guard's trip: its start-up is under way.
    armed: bool,
    followed: bool,
    was_following: bool,
    mode: Mode,
    estop: bool,
    events: SafetyEvents,
    port: Port,
    tracking_error: [f64; 6],
    dissipated: f64,
    friction: Option<FrictionCompensation>,
    force_max: Option<f64>,
    /// `tool_speed_max_m_s` in cm/s (the pose's unit).
    tool_speed_max_cm_s: Option<f64>,
    /// The contact-force guard has tripped and the force is not yet back
    /// under half the limit.
    yielding: bool,
}

impl<L: SlaveLaw> SlaveRunner<L> {
    /// Wraps `law` for the arm `crs` at `rate_hz`.
    pub fn new(
        crs: Crs,
        law: L,
        cfg: &SupervisorConfig,
        rate_hz: f64,
    ) -> Result<Self, SchemeError> {
        cfg.validate()?;
        let dt = 1.0 / rate_hz;
        Ok(SlaveRunner {
            crs,
            law,
            dt,
            kp: cfg.hold_kp,
            kd: cfg.hold_kd,
            qd_max: cfg.joint_velocity_max,
            tau_max: cfg.joint_torque_max,
            margin: cfg.joint_limit_margin,
            jac_every: ((rate_hz / cfg.jacobian_rate_hz).round() as u64).max(1),
            bias_ticks: ticks(cfg.bias_time_s, rate_hz),
            stale_ticks: ticks(cfg.stale_timeout_s, rate_hz).max(1),
            n: 0,
            deriv: FilteredDerivative::new(cfg.slave_tau_c, dt)?,
            jac: nalgebra::Matrix6::zeros(),
            pose: Pose::identity(),
            q_good: None,
            q_hold: [0.0; 6],
            bias_sum: Vector6::zeros(),
            bias: Vector6::zeros(),
            since_rx: 0,
            ever_rx: false,
            master_flags: Flags::default(),
            armed: false,
            followed: false,
            was_following: false,
            mode: Mode::WaitingForStart,
            estop: false,
            events: SafetyEvents::default(),
            port: Port::default(),
            tracking_error: [0.0; 6],
            dissipated: 0.0,
            friction: cfg
                .slave_friction
                .active()
                .then(|| cfg.slave_friction.clone()),
            force_max: cfg.contact_force_max_n,
            tool_speed_max_cm_s: cfg.tool_speed_max_m_s.map(|v| 100.0 * v),
            yielding: false,
        })
    }

    /// The law (for inspection).
    pub fn law(&self) -> &L {
        &self.law
    }

    /// The F/T bias removed (N, N·m), once estimated.
    pub fn bias(&self) -> [f64; 6] {
        self.bias.into()
    }

    fn hold_torque(&self, q: &[f64; 6], qd: &[f64; 6]) -> Vector6<f64> {
        Vector6::from_fn(|j, _| self.kp[j] * (self.q_hold[j] - q[j]) - self.kd[j] * qd[j])
    }

    /// The joint damping −K_d q̇ alone (table 4.1's K_d): what a yielding or
    /// too fast arm gets.
    fn damping(&self, qd: &[f64; 6]) -> Vector6<f64> {
        Vector6::from_fn(|j, _| -self.kd[j] * qd[j])
    }
}

impl<L: SlaveLaw> SlaveSide for SlaveRunner<L> {
    fn step(
        &mut self,
        tick: u64,
        reading: &SlaveReading,
        rx: Option<&Sample>,
    ) -> (SlaveCommand, Sample) {
        let mut bad_input = false;
        // Joint angles: fall back on the last good reading.
        let q = if reading.q.iter().all(|v| v.is_finite()) {
            self.q_good = Some(reading.q);
            reading.q
        } else {
            bad_input = true;
            match self.q_good {
                Some(q) => q,
                None => {
                    // Nothing to hold to yet: no torque at all.
                    self.events.non_finite_input += 1;
                    self.port = Port::default();
                    let flags = Flags {
                        clutch: true,
                        button: false,
                        estop: self.estop || reading.estop,
                    };
                    return (
                        SlaveCommand::default(),
                        Sample {
                            flags,
                            ..Sample::default()
                        },
                    );
                }
            }
        };
        if self.n == 0 {
            self.q_hold = q;
        }
        let wrench_ok = reading.wrench.iter().all(|v| v.is_finite());
        bad_input |= !wrench_ok;
        let rx = match rx {
            Some(s) if !finite_sample(s) => {
                bad_input = true;
                None
            }
            other => other,
        };
        if bad_input {
            self.events.non_finite_input += 1;
        }
        if reading.estop || rx.is_some_and(|s| s.flags.estop) {
            self.estop = true;
        }
        let qd = self.deriv.update(&q);
        let jac_fresh = self.n.is_multiple_of(self.jac_every);
        if jac_fresh {
            let (pose, jac) = self.crs.fk_jacobian(&q);
            self.pose = pose;
            self.jac = jac;
        }
        let xdot = self.jac * Vector6::from_column_slice(&qd);
        // F/T bias removal over the first bias_ticks.
        let raw = if wrench_ok {
            Vector6::from_column_slice(&reading.wrench)
        } else {
            Vector6::zeros()
        };
        let bias_done = self.n >= self.bias_ticks;
        if !bias_done {
            self.bias_sum += raw;
            if self.n + 1 == self.bias_ticks {
                self.bias = self.bias_sum / self.bias_ticks as f64;
            }
        }
        let wrench = if bias_done {
            raw - self.bias
        } else {
            Vector6::zeros()
        };
        self.n += 1;
        // The contact-force guard, on the bias-removed force.
        if let Some(f_max) = self.force_max
            && bias_done
            && !self.estop
        {
            // The force alone: a torque channel that reads no number does not
            // hide it, and a force that reads none (a sensor overloaded or
            // failed) is over any limit.
            let force = &reading.wrench[..3];
            let f = if force.iter().all(|v| v.is_finite()) {
                (Vector3::from_column_slice(force) - self.bias.fixed_rows::<3>(0)).norm()
            } else {
                f64::INFINITY
            };
            if f > f_max {
                self.events.force_limit += 1;
                if !self.yielding {
                    // The start-up owed begins now: a press of the button from
                    // here on (during the yield too) counts, none before.
                    self.yielding = true;
                    self.followed = false;
                    self.armed = false;
                }
            } else if self.yielding && f <= 0.5 * f_max {
                // Hold here; follow again only through the start-up.
                self.yielding = false;
                self.q_hold = q;
            }
        }
        // Watchdog and the master's flags.
        match rx {
            Some(s) => {
                self.since_rx = 0;
                self.ever_rx = true;
                // The start-up: the operator's button pressed (seen going
                // down in the master's samples) and then released. A sample
                // with the clutch flag alone (the master's encoders reading no
                // number for a tick, say) is none.
                self.armed |= s.flags.button && !self.master_flags.button;
                self.master_flags = s.flags;
            }
            None => self.since_rx = self.since_rx.saturating_add(1),
        }
        let stale = self.since_rx > self.stale_ticks;
        self.mode = if self.estop {
            Mode::EStopped
        } else if self.yielding {
            Mode::ForceLimited
        } else if !bias_done
            || !self.ever_rx
            || (!self.followed && (self.master_flags.clutch || !self.armed))
        {
            Mode::WaitingForStart
        } else if self.master_flags.clutch {
            Mode::Clutched
        } else if stale || bad_input {
            if stale {
                self.events.stale_command += 1;
            }
            Mode::Holding
        } else {
            Mode::Following
        };
        let following = self.mode == Mode::Following;
        let started = following && !self.was_following;
        if !following && self.was_following {
            self.q_hold = q;
        }
        self.was_following = following;
        self.followed |= following;
        let ctx = SlaveContext {
            tick,
            dt: self.dt,
            q: &q,
            qd: &qd,
            jac: &self.jac,
            pose: &self.pose,
            jac_fresh,
            xdot,
            wrench,
            crs: &self.crs,
        };
        let out = self.law.step(&ctx, rx, following, started);
        if out.ik_infeasible {
            self.events.ik_infeasible += 1;
        }
        self.port = out.port;
        self.tracking_error = out.tracking_error;
        self.dissipated = out.dissipated;
        if self.yielding && !self.estop {
            self.q_hold = q;
        }
        let hold = self.hold_torque(&q, &qd);
        let mut tau = match (following, out.tau) {
            (true, Some(t)) => {
                let mut t = t;
                if let Some(fc) = &self.friction {
                    t += fc.torque(&qd);
                }
                // Table 4.3: at a limit with torque pushing past it, PD to the limit.
                let mut at_limit = false;
                for j in 0..6 {
                    let (lo, hi) = (self.crs.limits.lower[j], self.crs.limits.upper[j]);
                    if q[j] >= hi - self.margin && t[j] > 0.0 {
                        t[j] = self.kp[j] * (hi - q[j]) - self.kd[j] * qd[j];
                        at_limit = true;
                    } else if q[j] <= lo + self.margin && t[j] < 0.0 {
                        t[j] = self.kp[j] * (lo - q[j]) - self.kd[j] * qd[j];
                        at_limit = true;
                    }
                }
                if at_limit {
                    self.events.joint_limit += 1;
                }
                t
            }
            _ if self.mode == Mode::ForceLimited => self.damping(&qd),
            _ => hold,
        };
        let mut fast = false;
        if following
            && let Some(v_max) = self.tool_speed_max_cm_s
            && xdot.fixed_rows::<3>(0).norm() > v_max
        {
            tau = self.damping(&qd);
            fast = true;
        }
        for j in 0..6 {
            if qd[j].abs() > self.qd_max[j] {
                tau[j] = -self.kd[j] * qd[j];
                fast = true;
            }
        }
        if fast {
            self.events.velocity_limit += 1;
        }
        if tau.iter().any(|v| !v.is_finite()) {
            self.events.non_finite_input += 1;
            tau = if hold.iter().all(|v| v.is_finite()) {
                hold
            } else {
                Vector6::zeros()
            };
        }
        let mut sat = false;
        let mut out_tau = [0.0; 6];
        for j in 0..6 {
            let m = self.tau_max[j];
            out_tau[j] = tau[j].clamp(-m, m);
            sat |= tau[j].abs() > m;
        }
        if sat {
            self.events.saturated += 1;
        }
        let mut value = out.value;
        if value.iter().any(|v| !v.is_finite()) {
            value = [0.0; 6];
        }
        let energy = if out.energy.is_finite() {
            out.energy
        } else {
            0.0
        };
        // The slave's button bit: it waits for the operator's start-up (not
        // merely holding on a stale link), what the operator's site warns of.
        let flags = Flags {
            clutch: !following,
            button: matches!(self.mode, Mode::WaitingForStart | Mode::ForceLimited),
            estop: self.estop,
        };
        (
            SlaveCommand { tau: out_tau },
            Sample {
                value,
                energy,
                flags,
            },
        )
    }

    fn port(&self) -> Port {
        self.port
    }

    fn status(&self) -> SideStatus {
        SideStatus {
            mode: self.mode,
            events: self.events,
            tracking_error: self.tracking_error,
            dissipated: self.dissipated,
        }
    }

    fn restart(&mut self, clear_estop: bool) {
        if clear_estop {
            self.estop = false;
        }
        if let Some(q) = self.q_good {
            self.q_hold = q;
        }
        // A yield outlasts a restart (a lost link, the peer's e-stop): only the
        // force ends it, and a button held through the trip still does not
        // count after it.
        self.followed = false;
        self.armed = false;
        self.was_following = false;
        self.master_flags = if self.yielding {
            Flags {
                button: self.master_flags.button,
                ..Flags::default()
            }
        } else {
            Flags::default()
        };
        self.mode = if self.estop {
            Mode::EStopped
        } else {
            Mode::WaitingForStart
        };
        self.port = Port::default();
    }

    fn warm(&mut self) {
        if self.n.is_multiple_of(self.jac_every)
            && let Some(q) = self.q_good
        {
            std::hint::black_box(self.crs.fk_jacobian(std::hint::black_box(&q)));
        }
    }
}

/// τ = Jᵀ F (N·m) for the slave; re-exported helper for the laws.
#[inline]
pub fn slave_torque(ctx: &SlaveContext<'_>, f: &Vector6<f64>) -> Vector6<f64> {
    joint_torque(ctx.jac, f)
}
