//! When the compressor and expander act, from the FIFO fill level: ON/OFF with
//! hysteresis, or smoothly with membership functions (thesis 1.5.7, last paragraph).

use super::{CsmConfig, CsmMode};

/// What the output stage does this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Pop one sample.
    Pass,
    /// Pop m samples and output one, (1.15).
    Compress,
    /// Pop one sample and output it over m ticks, (1.16).
    Expand,
}

/// The switching state (hysteresis flags or smooth-mode credits).
#[derive(Debug, Clone)]
pub struct ModeController {
    mode: CsmMode,
    low: f64,
    target: f64,
    high: f64,
    compress_on: bool,
    expand_on: bool,
    compress_credit: f64,
    expand_credit: f64,
}

impl ModeController {
    /// From a validated configuration.
    pub fn new(cfg: &CsmConfig) -> Self {
        ModeController {
            mode: cfg.mode,
            low: cfg.low,
            target: cfg.target,
            high: cfg.high,
            compress_on: false,
            expand_on: false,
            compress_credit: 0.0,
            expand_credit: 0.0,
        }
    }

    /// Membership of "near full" at fill fraction `fill`: 0 at or below the target,
    /// rising linearly to 1 at `high`.
    pub fn mu_compress(&self, fill: f64) -> f64 {
        ((fill - self.target) / (self.high - self.target)).clamp(0.0, 1.0)
    }

    /// Membership of "near empty" at fill fraction `fill`: 1 at or below `low`,
    /// falling linearly to 0 at the target.
    pub fn mu_expand(&self, fill: f64) -> f64 {
        ((self.target - fill) / (self.target - self.low)).clamp(0.0, 1.0)
    }

    /// Decides this tick's action from the fill fraction (0..=1).
    pub fn decide(&mut self, fill: f64) -> Action {
        match self.mode {
            CsmMode::Fifo => Action::Pass,
            CsmMode::OnOff => {
                if fill >= self.high {
                    self.compress_on = true;
                } else if fill <= self.target {
                    self.compress_on = false;
                }
                if fill <= self.low {
                    self.expand_on = true;
                } else if fill >= self.target {
                    self.expand_on = false;
                }
                if self.compress_on {
                    Action::Compress
                } else if self.expand_on {
                    Action::Expand
                } else {
                    Action::Pass
                }
            }
            CsmMode::Smooth => {
                let mc = self.mu_compress(fill);
                let me = self.mu_expand(fill);
                self.compress_credit = if mc > 0.0 {
                    self.compress_credit + mc
                } else {
                    0.0
                };
                self.expand_credit = if me > 0.0 {
                    self.expand_credit + me
                } else {
                    0.0
                };
                if self.compress_credit >= 1.0 {
                    self.compress_credit -= 1.0;
                    Action::Compress
                } else if self.expand_credit >= 1.0 {
                    self.expand_credit -= 1.0;
                    Action::Expand
                } else {
                    Action::Pass
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_off_compressor_has_hysteresis_between_target_and_high() {
        let mut m = ModeController::new(&CsmConfig::default());
        assert_eq!(m.decide(0.6), Action::Pass);
        assert_eq!(m.decide(0.8), Action::Compress);
        assert_eq!(m.decide(0.6), Action::Compress, "stays on above the target");
        assert_eq!(m.decide(0.5), Action::Pass);
        assert_eq!(m.decide(0.3), Action::Pass, "expander not yet on above low");
        assert_eq!(m.decide(0.2), Action::Expand);
        assert_eq!(m.decide(0.4), Action::Expand, "stays on below the target");
        assert_eq!(m.decide(0.5), Action::Pass);
    }

    #[test]
    fn smooth_mode_acts_with_frequency_given_by_membership() {
        let cfg = CsmConfig {
            mode: CsmMode::Smooth,
            ..CsmConfig::default()
        };
        let mut m = ModeController::new(&cfg);
        // fill 0.625: μ_compress = 0.5, so every other tick compresses.
        let n = (0..100)
            .filter(|_| m.decide(0.625) == Action::Compress)
            .count();
        assert_eq!(n, 50);
        let n = (0..100).filter(|_| m.decide(0.5) != Action::Pass).count();
        assert_eq!(n, 0, "at the target neither acts");
    }
}
