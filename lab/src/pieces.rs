//! The binding between scenario sections and the pieces the lab composes: the
//! simulated devices, environments, operator and schemes of `teleop-core`, and the
//! channels and link emulator of `teleop-net` — and the composed loop itself
//! ([`TeleopRig`]).
//!
//! Each section embeds the piece's own configuration as it is (serde, unknown keys
//! refused, documented defaults), so a scenario can set every documented parameter
//! of every piece and nothing else; [`validate`] runs each piece's own `validate()`
//! and maps its field name to the scenario's key path.

use crate::LabError;
use crate::link::{EmulatedChannel, LabChannel, PlainPayload, constant_delay};
use crate::output::summary::{LinkSummary, RunInfo};
use crate::runner::{Rig, TickOut};
use crate::scenario::{ChannelKind, Scenario};
use serde::Deserialize;
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_core::device::{MasterReading, SlaveReading};
use teleop_core::energy::ChannelEnergy;
use teleop_core::kinematics::Pose;
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::rng::Rng;
use teleop_core::scheme::{
    self, BoxedMaster, BoxedSlave, MasterKinematics, MasterState, Mode, SchemeConfig,
    SupervisorConfig, pose_to_values,
};
use teleop_core::sim::{
    ArmParams, Environment, EnvironmentConfig, EnvironmentKind, FtSensor, FtSensorConfig,
    HandParams, MasterDevice, MasterParams, Operator, OperatorScript, SlaveArm,
};
use teleop_net::emulator::LinkConfig;

/// `[scheme]`: `kind = "kfb" | "peb" | "wave" | "wave_matrix" | "tdpa"` and the
/// scheme's parameters (teleop-core's `SchemeConfig`; defaults are the thesis's
/// tables 4.1, 4.2, 4.4).
pub type SchemeSection = SchemeConfig;
/// `[supervisor]`: what runs around every scheme (teleop-core's `SupervisorConfig`).
pub type SupervisorSection = SupervisorConfig;
/// `[devices.sensor]`: the force/torque sensor (teleop-core's `FtSensorConfig`).
pub type SensorSection = FtSensorConfig;
/// `[environment]`: `kind = "free_space" | "box_lid" | "stiff_surface"` and its
/// parameters (teleop-core's `EnvironmentConfig`).
pub type EnvironmentSection = EnvironmentConfig;
/// `[channel.csm]`: CSM parameters (teleop-net's `CsmConfig`; `sample_period` is
/// set from `rate_hz`).
pub type CsmSection = teleop_net::csm::CsmConfig;
/// `[channel.wave_integral]`: wave-integral parameters (teleop-net's
/// `WaveIntegralConfig`; `sample_period` is set from `rate_hz`).
pub type WaveIntegralSection = teleop_net::wave_integral::WaveIntegralConfig;
/// `[link.emulator]`: link emulator parameters (teleop-net's `LinkConfig`).
pub type EmulatorSection = LinkConfig;

/// `[devices.arm]`: the CRS A465 and where it starts.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// Initial joint angles θ1…θ6 (rad). Default: [`default_arm_q0`], the tool
    /// pointing straight down at about (37, 0, 55) cm.
    #[serde(default)]
    pub q0: Option<[f64; 6]>,
    /// `[devices.arm.params]`: dynamics (teleop-core's `ArmParams`).
    #[serde(default)]
    pub params: ArmParams,
}

/// `[devices.master]`: the twin pantograph and where its handle starts.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MasterSection {
    /// `[devices.master.params]`: dynamics and limits (teleop-core's `MasterParams`).
    #[serde(default)]
    pub params: MasterParams,
}

pub use teleop_core::sim::OperatorPreset;

/// `[operator]`: the hand and its script.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorSection {
    /// A shipped motion; ignored when `[operator.script]` is given. Default `idle`.
    #[serde(default)]
    pub preset: Option<OperatorPreset>,
    /// Set-point travel of each press of a preset (cm). Default 2.
    #[serde(default = "default_depth")]
    pub depth_cm: f64,
    /// Amplitude of the `free-sinusoid` preset (cm). Default 3.
    #[serde(default = "default_amplitude")]
    pub amplitude_cm: f64,
    /// `[operator.script]`: an explicit script (teleop-core's `OperatorScript`:
    /// `segments = [{ kind = "press", … }, …]`, `button_held_s = [[0, 1.5]]`).
    #[serde(default)]
    pub script: Option<OperatorScript>,
    /// `[operator.hand]`: the hand impedance (teleop-core's `HandParams`).
    #[serde(default)]
    pub hand: HandParams,
}

fn default_depth() -> f64 {
    2.0
}
fn default_amplitude() -> f64 {
    3.0
}

impl Default for OperatorSection {
    fn default() -> Self {
        OperatorSection {
            preset: None,
            depth_cm: default_depth(),
            amplitude_cm: default_amplitude(),
            script: None,
            hand: HandParams::default(),
        }
    }
}

impl OperatorSection {
    /// The script to play.
    pub fn script(&self) -> OperatorScript {
        if let Some(s) = &self.script {
            return s.clone();
        }
        self.preset
            .unwrap_or(OperatorPreset::Idle)
            .script(self.depth_cm, self.amplitude_cm)
    }
}

/// The default start of the arm (teleop-core's [`teleop_core::sim::arm::tool_down_q0`]):
/// the tool pointing straight down at about (37, 0, 55) cm.
pub fn default_arm_q0() -> [f64; 6] {
    teleop_core::sim::arm::tool_down_q0()
}

fn strip_field(field: &str) -> String {
    let mut s = String::new();
    let mut depth = 0;
    for c in field.chars() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            _ if depth == 0 => s.push(c),
            _ => {}
        }
    }
    s
}

/// Runs every piece's own validation on its section; on failure returns the dotted
/// key path of the offending field and the piece's message.
pub fn validate(s: &Scenario) -> Result<(), (String, String)> {
    let sim = |prefix: &str, e: teleop_core::sim::SimError| {
        let key = match &e {
            teleop_core::sim::SimError::InvalidParam { field, .. } => {
                format!("{prefix}.{}", strip_field(field))
            }
            _ => prefix.to_string(),
        };
        (key, e.to_string())
    };
    if let Err(e) = s.scheme.validate() {
        return Err((e.config_key("scheme"), e.to_string()));
    }
    s.supervisor
        .validate()
        .map_err(|e| (e.config_key("supervisor"), e.to_string()))?;
    s.devices
        .arm
        .params
        .validate()
        .map_err(|e| sim("devices.arm.params", e))?;
    if let Some(q0) = s.devices.arm.q0
        && let Some(v) = q0
            .iter()
            .find(|v| !v.is_finite() || v.abs() > 2.0 * std::f64::consts::PI)
    {
        return Err((
            "devices.arm.q0".into(),
            format!("devices.arm.q0 must hold finite angles within ±2π rad, got {v}"),
        ));
    }
    s.devices
        .master
        .params
        .validate()
        .map_err(|e| sim("devices.master.params", e))?;
    s.devices
        .sensor
        .validate()
        .map_err(|e| sim("devices.sensor", e))?;
    s.environment
        .validate()
        .map_err(|e| sim("environment", e))?;
    let o = &s.operator;
    for (key, v) in [
        ("operator.depth_cm", o.depth_cm),
        ("operator.amplitude_cm", o.amplitude_cm),
    ] {
        if !(v.is_finite() && (0.0..=20.0).contains(&v)) {
            return Err((key.into(), format!("{key} must be in [0, 20] cm, got {v}")));
        }
    }
    o.hand.validate().map_err(|e| sim("operator.hand", e))?;
    if s.frequency_response.is_none() {
        o.script()
            .validate()
            .map_err(|e| sim("operator.script", e))?;
    }
    let wave = matches!(
        s.scheme,
        SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_)
    );
    if !matches!(s.channel.kind, ChannelKind::Plain | ChannelKind::PlainHold) && !wave {
        return Err((
            "channel.kind".into(),
            format!(
                "channel.kind = {:?} carries waves; scheme {:?} sends no waves (use \"plain\")",
                s.channel.kind.as_str(),
                s.scheme.name()
            ),
        ));
    }
    if let Some(c) = &s.channel.csm {
        let c = teleop_net::csm::CsmConfig {
            sample_period: s.period(),
            ..*c
        };
        c.validate()
            .map_err(|e| ("channel.csm".to_string(), e.to_string()))?;
    }
    if let Some(c) = &s.channel.wave_integral {
        let c = teleop_net::wave_integral::WaveIntegralConfig {
            sample_period: s.period(),
            ..*c
        };
        c.validate()
            .map_err(|e| ("channel.wave_integral".to_string(), e.to_string()))?;
    }
    if let Some(name) = &s.link.profile {
        LinkConfig::profile(name).map_err(|e| ("link.profile".to_string(), e.to_string()))?;
    }
    for (name, c) in [
        ("link.emulator", &s.link.emulator),
        ("link.emulator_back", &s.link.emulator_back),
    ] {
        if let Some(c) = c {
            c.validate().map_err(|e| {
                let key = match &e {
                    teleop_net::emulator::EmulatorError::InvalidField { field, .. } => {
                        format!("{name}.{}", strip_field(field))
                    }
                    _ => name.to_string(),
                };
                (key, e.to_string())
            })?;
        }
    }
    if s.link.emulator_back.is_some() && s.link.emulator.is_none() {
        return Err((
            "link.emulator_back".to_string(),
            "link.emulator_back needs link.emulator (the master-to-slave direction)".to_string(),
        ));
    }
    Ok(())
}

/// The pantograph as the schemes see it (pose, J⁻¹, Jᵀ, dexterity).
#[derive(Debug, Clone, Copy, Default)]
pub struct PantographKinematics(pub Pantograph);

impl MasterKinematics for PantographKinematics {
    fn pose(&self, q: &[f64; 7]) -> Option<Pose> {
        self.0.fk(q).ok()
    }
    fn state(&self, q: &[f64; 7]) -> Option<MasterState> {
        self.0.fk_jacobian(q).ok().map(|s| MasterState {
            pose: s.pose,
            j_inv: s.j_inv,
            jt: s.jt,
            dexterous: s.dexterous,
        })
    }
}

/// The composed loop: operator → master device → master side → channel → slave
/// side → arm, environment and F/T sensor → back.
///
/// Order within tick k (t = k·T): the master side reads its encoders and what the
/// return channel delivered at tick k − 1; its sample goes through the forward
/// channel and reaches the slave side in the same tick when the delay is 0; the
/// slave side reads its encoders and the sensor (the environment's wrench at the
/// tool's current pose); its sample enters the return channel and reaches the
/// master at tick k + 1 (so the loop has one tick of latency even at 0 delay, as a
/// sampled loop does); then both devices advance by T.
pub struct TeleopRig {
    operator: Operator,
    master: MasterDevice<Pantograph>,
    master_side: BoxedMaster,
    slave_side: BoxedSlave,
    forward: LabChannel,
    back: LabChannel,
    arm: SlaveArm,
    env: EnvironmentKind,
    sensor: FtSensor,
    energy: ChannelEnergy,
    crs: Crs,
    panto: Pantograph,
    dt: f64,
    motion_scale: f64,
    rx_master: Option<Sample>,
    following: bool,
    anchor_master: [f64; 6],
    anchor_slave: [f64; 6],
}

impl TeleopRig {
    /// Link statistics of both directions added, for emulated links.
    pub fn link_summary(&self) -> Option<LinkSummary> {
        let (a, b) = (self.forward.stats()?, self.back.stats()?);
        let mut r = *self.forward.receive_stats()?;
        r.add(self.back.receive_stats()?);
        Some(LinkSummary {
            sent: a.sent + b.sent,
            delivered: a.delivered + b.delivered,
            lost: a.lost.total() + b.lost.total(),
            duplicated: a.duplicated + b.duplicated,
            reordered: a.reordered + b.reordered,
            corrupted: a.corrupted + b.corrupted,
            accepted: r.accepted,
            crc_rejected: r.crc_rejected,
            malformed: r.malformed.total(),
            wrong_session: r.wrong_session,
            unexpected_kind: r.unexpected_kind,
            duplicates: r.duplicates,
            stale: r.stale,
            refused_by_block: r.refused_by_block,
        })
    }

    /// The true twists of the handle and of the tool (cm/s, rad/s): the simulation's
    /// state, not the encoders' estimates.
    pub fn true_twists(&self) -> ([f64; 6], [f64; 6]) {
        (self.master.twist(), self.arm.tool_twist())
    }

    /// The slave side's channel port (F in N, N·m; ẋ in cm/s, rad/s) after the last
    /// tick: for PEB and TDPA (F_s, ẋ_sd), for waves the (F, ẋ) of the waves at the
    /// channel, for KFB (−F_env, ẋ_s).
    pub fn slave_port(&self) -> teleop_core::scheme::Port {
        self.slave_side.port()
    }

    fn raw_poses(&self) -> ([f64; 6], [f64; 6]) {
        let m = self
            .panto
            .fk(&self.master.encoders())
            .unwrap_or_else(|_| self.master.pose());
        let s = self.crs.fk(&self.arm.encoders());
        (pose_to_values(&m), pose_to_values(&s))
    }
}

impl Rig for TeleopRig {
    fn step(&mut self, tick: u64, out: &mut TickOut) {
        let t = tick as f64 * self.dt;
        let m_reading = MasterReading {
            q: self.master.encoders(),
            button: self.operator.button(t),
            estop: false,
        };
        let (m_cmd, m_tx) = self
            .master_side
            .step(tick, &m_reading, self.rx_master.as_ref());
        let rx_slave = self.forward.transmit(tick, &m_tx);
        let tool = self.arm.tool_pose();
        let twist = self.arm.tool_twist();
        // With several arm sub-steps the contact is evaluated in each (the first
        // here, for the sensor), so a stiff one integrates at the sub-step.
        let substeps = self.arm.params().substeps.max(1);
        let f_env = self.env.wrench(&tool, &twist, self.dt / substeps as f64);
        let s_reading = SlaveReading {
            q: self.arm.encoders(),
            wrench: self.sensor.read(&f_env),
            estop: false,
        };
        let (s_cmd, s_tx) = self.slave_side.step(tick, &s_reading, rx_slave.as_ref());
        self.rx_master = self.back.transmit(tick, &s_tx);
        let hand = self
            .operator
            .wrench(t, &self.master.pose(), &self.master.twist());
        // The wrench the motors put on the handle, as the step applies it.
        let f_display = self.master.step(self.dt, &m_cmd.tau, &hand);
        if substeps > 1 {
            self.arm
                .step_against(self.dt, &s_cmd.tau, &f_env, &mut self.env);
        } else {
            self.arm.step(self.dt, &s_cmd.tau, &f_env);
        }
        let energy = self
            .energy
            .update(&self.master_side.port(), &self.slave_side.port());
        let s_status = self.slave_side.status();
        let following =
            s_status.mode == Mode::Following && self.master_side.status().mode == Mode::Following;
        if following && !self.following {
            // Re-anchor the FK error where the supervisor re-anchors the scheme.
            (self.anchor_master, self.anchor_slave) = self.raw_poses();
        }
        self.following = following;
        *out = TickOut {
            err_ctrl: s_status.tracking_error,
            f_env,
            f_display,
            energy_j: energy,
            contact: self.env.in_contact(),
            following,
        };
    }

    /// The master's pose is shown mapped into the slave's workspace through the
    /// anchors of the last start or clutch release: anchor_s + scale·(x_m − anchor_m)
    /// (angles: anchor_s + (φ_m − anchor_m)), so master and slave curves overlay as
    /// in figures 5.3–5.25 and master − slave is the error of figure 5.2.
    fn fk_poses(&self) -> ([f64; 6], [f64; 6]) {
        let (m, s) = self.raw_poses();
        let mut mapped = [0.0; 6];
        for i in 0..6 {
            let scale = if i < 3 { self.motion_scale } else { 1.0 };
            mapped[i] = self.anchor_slave[i] + scale * (m[i] - self.anchor_master[i]);
        }
        (mapped, s)
    }
}

fn payloads(s: &SchemeConfig) -> (PlainPayload, PlainPayload) {
    match s {
        SchemeConfig::Kfb(_) => (PlainPayload::Pose, PlainPayload::Force),
        SchemeConfig::Peb(_) => (PlainPayload::Velocity, PlainPayload::Force),
        SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_) => {
            (PlainPayload::Wave, PlainPayload::Wave)
        }
        SchemeConfig::Tdpa(_) => (PlainPayload::Tdpa, PlainPayload::Tdpa),
    }
}

/// Stream ids for [`Rng::fork`] of the run's seed.
mod stream {
    pub const SENSOR: u64 = 11;
    pub const LINK_FORWARD: u64 = 12;
    pub const LINK_BACK: u64 = 13;
}

/// Builds the composed loop of a validated scenario and the facts its summary needs.
pub fn build(s: &Scenario) -> Result<(Box<TeleopRig>, RunInfo), LabError> {
    let fail = |what: &'static str, message: String| LabError::Build {
        scenario: s.name.clone(),
        what,
        message,
    };
    let rate = s.rate_hz;
    let dt = s.period();
    let panto = Pantograph::default();
    let crs = Crs::default();
    let (master_side, slave_side) = scheme::build(
        &s.scheme,
        rate,
        &s.supervisor,
        PantographKinematics(panto),
        crs,
    )
    .map_err(|e| fail("scheme", e.to_string()))?;
    let master = MasterDevice::new(s.devices.master.params.clone(), panto.home_pose())
        .map_err(|e| fail("master device", e.to_string()))?;
    let q0 = s.devices.arm.q0.unwrap_or_else(default_arm_q0);
    let arm = SlaveArm::try_new(s.devices.arm.params.clone(), q0)
        .map_err(|e| fail("arm", e.to_string()))?;
    let env = s
        .environment
        .build()
        .map_err(|e| fail("environment", e.to_string()))?;
    let sensor = FtSensor::try_new(s.devices.sensor.clone(), Rng::fork(s.seed, stream::SENSOR))
        .map_err(|e| fail("sensor", e.to_string()))?;
    let script = match &s.frequency_response {
        Some(f) => f.script(),
        None => s.operator.script(),
    };
    let operator = Operator::try_new(script, s.operator.hand.clone())
        .map_err(|e| fail("operator", e.to_string()))?;
    let (fwd_payload, back_payload) = payloads(&s.scheme);
    let emulated: Option<LinkConfig> = match (&s.link.profile, &s.link.emulator) {
        (Some(name), _) => {
            Some(LinkConfig::profile(name).map_err(|e| fail("link", e.to_string()))?)
        }
        (None, Some(c)) => Some(c.clone()),
        (None, None) if s.channel.kind != ChannelKind::Plain => {
            // CSM, wave integral and the hold control need the packet path.
            Some(constant_delay(s.link.delay_ms))
        }
        (None, None) => None,
    };
    let link_desc;
    let delay_s;
    let (forward, back) = match emulated {
        None => {
            let d = s.delay_ticks();
            link_desc = format!("{} ms", s.link.delay_ms);
            delay_s = d as f64 * dt;
            (
                LabChannel::Delay(DelayLine::new(d)),
                LabChannel::Delay(DelayLine::new(d)),
            )
        }
        Some(cfg) => {
            link_desc = match &s.link.profile {
                Some(p) => format!("emulator `{p}`"),
                // A per-packet trace sets each datagram's delay and loss itself.
                None if cfg.trace.is_some() => {
                    match cfg.trace.as_ref().and_then(|t| t.path.as_ref()) {
                        Some(path) => format!(
                            "trace {}",
                            path.file_name()
                                .unwrap_or(path.as_os_str())
                                .to_string_lossy()
                        ),
                        None => "trace (inline)".into(),
                    }
                }
                None if s.link.emulator.is_some() => format!(
                    "emulator {} ± {} ms, {}",
                    cfg.delay.mean_ms,
                    cfg.delay.jitter_ms,
                    loss_desc(&cfg)
                ),
                None => format!("{} ms (emulated)", s.link.delay_ms),
            };
            delay_s = cfg.delay.mean_ms * 1e-3;
            let csm = s.channel.csm.unwrap_or_default();
            let wi = s.channel.wave_integral.unwrap_or_default();
            let back_cfg = s.link.emulator_back.clone().unwrap_or_else(|| cfg.clone());
            let mk = |stream: u64, payload, cfg: &LinkConfig| {
                EmulatedChannel::new(
                    cfg.clone(),
                    Rng::fork(s.seed, stream).next_u64(),
                    dt,
                    s.channel.kind,
                    payload,
                    csm,
                    wi,
                )
                .map(|c| LabChannel::Emulated(Box::new(c)))
                .map_err(|e| fail("link", e))
            };
            (
                mk(stream::LINK_FORWARD, fwd_payload, &cfg)?,
                mk(stream::LINK_BACK, back_payload, &back_cfg)?,
            )
        }
    };
    // Along z (the normal of every shipped surface): N·s/cm and N/cm → SI.
    let (wave_b, servo_k, normal_axis) = match &s.scheme {
        SchemeConfig::Wave(c) => (Some(c.b[2] * 100.0), Some(c.ki[2] * 100.0), 2),
        _ => (None, None, 2),
    };
    let k_env = match &s.environment {
        EnvironmentConfig::StiffSurface(c) => Some(c.stiffness_n_per_m),
        _ => None,
    };
    let info = RunInfo {
        scheme: s.scheme.name().to_string(),
        link: link_desc,
        delay_s,
        force_scale: s.supervisor.force_scale,
        wave_impedance_n_s_per_m: wave_b,
        environment_stiffness_n_per_m: k_env,
        servo_stiffness_n_per_m: servo_k,
        normal_axis,
        link_stats: None,
    };
    let rig = TeleopRig {
        operator,
        master,
        master_side,
        slave_side,
        forward,
        back,
        arm,
        env,
        sensor,
        energy: ChannelEnergy::new(dt),
        crs,
        panto,
        dt,
        motion_scale: s.supervisor.motion_scale,
        rx_master: None,
        following: false,
        anchor_master: [0.0; 6],
        anchor_slave: [0.0; 6],
    };
    let mut rig = Box::new(rig);
    let (m, sl) = rig.raw_poses();
    rig.anchor_master = m;
    rig.anchor_slave = sl;
    Ok((rig, info))
}

fn loss_desc(c: &LinkConfig) -> String {
    use teleop_net::emulator::LossConfig;
    match &c.loss {
        LossConfig::None => "no loss".into(),
        LossConfig::Bernoulli { p, .. } => format!("{:.0} % loss", p * 100.0),
        LossConfig::GilbertElliott { p, r, .. } => {
            let r = r.unwrap_or(1.0 - p);
            format!("{:.0} % bursty loss", 100.0 * p / (p + r))
        }
        #[allow(unreachable_patterns)]
        _ => "loss".into(),
    }
}
