//! Force/torque sensor at the slave tool: the true wrench plus a constant bias and
//! white Gaussian noise, saturated at the sensor's range.
//!
//! The bias is what the start-up procedure removes (5.6 item 3: "removing the bias
//! of the force torque acquisition unit"); the noise is what the KFB scheme feeds
//! back to the operator. Readings are in the base frame, [Fx Fy Fz τx τy τz] (N,
//! N·m), the force the environment exerts on the tool, as
//! [`crate::device::SlaveReading::wrench`].

use super::{SimError, check_range};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Sensor configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FtSensorConfig {
    /// Constant offset added to every reading (N, N·m).
    /// Default (0.4, −0.3, 0.8, 0.02, −0.015, 0.01).
    pub bias: [f64; 6],
    /// Standard deviation of the white Gaussian noise per axis (N, N·m).
    /// Default 0.05 N (x, y), 0.08 N (z), 0.002 N·m (torques).
    pub noise_std: [f64; 6],
    /// Measuring range: readings saturate at ±range (N, N·m). Default 200 N, 20 N·m.
    pub range: [f64; 6],
}

impl Default for FtSensorConfig {
    fn default() -> Self {
        FtSensorConfig {
            bias: [0.4, -0.3, 0.8, 0.02, -0.015, 0.01],
            noise_std: [0.05, 0.05, 0.08, 0.002, 0.002, 0.002],
            range: [200.0, 200.0, 200.0, 20.0, 20.0, 20.0],
        }
    }
}

impl FtSensorConfig {
    /// An ideal sensor: no bias, no noise, range 10⁶.
    pub fn ideal() -> Self {
        FtSensorConfig {
            bias: [0.0; 6],
            noise_std: [0.0; 6],
            range: [1e6; 6],
        }
    }

    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        for k in 0..6 {
            check_range(
                &format!("bias[{k}]"),
                self.bias[k],
                -1e4,
                1e4,
                "a bias is finite",
            )?;
            check_range(
                &format!("noise_std[{k}]"),
                self.noise_std[k],
                0.0,
                1e4,
                "a noise standard deviation is finite and ≥ 0",
            )?;
            check_range(
                &format!("range[{k}]"),
                self.range[k],
                1e-6,
                1e7,
                "a range is positive",
            )?;
        }
        Ok(())
    }
}

/// The sensor: configuration and its own noise stream.
#[derive(Debug, Clone)]
pub struct FtSensor {
    cfg: FtSensorConfig,
    rng: Rng,
}

impl FtSensor {
    /// A sensor drawing its noise from `rng` (fork one per noise source for
    /// reproducible streams). An invalid configuration is replaced by
    /// [`FtSensorConfig::default`]; use [`FtSensor::try_new`] to get the error.
    pub fn new(cfg: FtSensorConfig, rng: Rng) -> Self {
        match cfg.validate() {
            Ok(()) => FtSensor { cfg, rng },
            Err(_) => FtSensor {
                cfg: FtSensorConfig::default(),
                rng,
            },
        }
    }

    /// A sensor, or the configuration error.
    pub fn try_new(cfg: FtSensorConfig, rng: Rng) -> Result<Self, SimError> {
        cfg.validate()?;
        Ok(FtSensor { cfg, rng })
    }

    /// The configuration.
    pub fn config(&self) -> &FtSensorConfig {
        &self.cfg
    }

    /// One reading of `true_wrench` (N, N·m): + bias + noise, clamped to ±range.
    /// A non-finite true component reads as its bias (never NaN).
    pub fn read(&mut self, true_wrench: &[f64; 6]) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (k, o) in out.iter_mut().enumerate() {
            let x = if true_wrench[k].is_finite() {
                true_wrench[k]
            } else {
                0.0
            };
            let noise = if self.cfg.noise_std[k] > 0.0 {
                self.cfg.noise_std[k] * self.rng.normal()
            } else {
                0.0
            };
            let r = self.cfg.range[k];
            *o = (x + self.cfg.bias[k] + noise).clamp(-r, r);
        }
        out
    }
}
