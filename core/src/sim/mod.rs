//! Simulated devices and environments: the embedded default hardware.
//!
//! Real hardware is optional; these models are what the lab and the sites run by
//! default, detailed enough that the thesis's chapter-5 findings show up in them:
//!
//! - [`SlaveArm`] ([`arm`]): rigid-body dynamics of the CRS A465 (Newton–Euler bias
//!   forces, composite-rigid-body mass matrix on the DH frames of table 2.1), 1:100 gears
//!   with reflected rotor inertia, viscous and smooth Coulomb friction, gravity,
//!   torque and speed limits, 100 000 counts/rev encoders;
//! - [`MasterDevice`] ([`master`]): the twin pantograph as a light Cartesian
//!   mass–damper at the handle driven by weak motors (table 5.1), 1000 CPR encoders;
//! - [`Environment`]s ([`environment`]): free space, the compliant box lid (5.1),
//!   the stiff surface with friction to glide on (5.2), a bonded linear
//!   spring–damper (a known impedance for frequency responses);
//! - [`FtSensor`] ([`ft_sensor`]): the tool force/torque sensor with bias and noise;
//! - [`Operator`] ([`operator`]): a hand impedance tracking a scripted motion.
//!
//! Everything is deterministic (randomness only from a seeded
//! [`crate::rng::Rng`]), takes time as an argument, and allocates nothing per step.
//! Units: cm, rad, N, N·m, s at every interface; inertial parameters are SI (kg,
//! kg·m²) because torques are N·m. Configuration structs are serde
//! (`deny_unknown_fields`) with documented defaults and a `validate()`.

pub mod arm;
pub mod environment;
pub mod ft_sensor;
pub mod master;
pub mod operator;

pub use arm::{ArmParams, LinkInertia, SlaveArm};
pub use environment::{
    BoxLid, BoxLidConfig, Environment, EnvironmentConfig, EnvironmentKind, FreeSpace, SpringDamper,
    SpringDamperConfig, StiffSurface, StiffSurfaceConfig,
};
pub use ft_sensor::{FtSensor, FtSensorConfig};
pub use master::{HandleKinematics, InverseJacobian, MasterDevice, MasterParams};
pub use operator::{HandParams, Operator, OperatorPreset, OperatorScript, Segment};

/// Errors of the simulation's configuration and set-up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of its valid range (or not finite).
    #[error("invalid {field} = {value}: {reason} (valid: {})", valid_range(*lo, *hi))]
    InvalidParam {
        /// The field, as it is spelled in the configuration (e.g. `links[2].mass_kg`).
        field: String,
        /// The offending value.
        value: f64,
        /// What a valid value is.
        reason: &'static str,
        /// The smallest valid value.
        lo: f64,
        /// The largest valid value (∞: no upper bound).
        hi: f64,
    },
    /// The master device's initial pose cannot be reached by the pantograph.
    #[error("master initial pose is outside the pantograph's workspace: {0}")]
    MasterPose(String),
}

/// Checks `value` is finite and within `[lo, hi]`, naming `field` otherwise.
pub(crate) fn check_range(
    field: &str,
    value: f64,
    lo: f64,
    hi: f64,
    reason: &'static str,
) -> Result<(), SimError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(SimError::InvalidParam {
            field: field.to_string(),
            value,
            reason,
            lo,
            hi,
        })
    }
}

/// `[lo, hi]`, or `≥ lo` without an upper bound, for an error message.
fn valid_range(lo: f64, hi: f64) -> String {
    if hi == f64::INFINITY || hi == f64::MAX {
        format!("≥ {lo}")
    } else {
        format!("[{lo}, {hi}]")
    }
}

/// Replaces NaN/∞ by 0: inputs from outside never poison the state.
#[inline]
pub(crate) fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}
