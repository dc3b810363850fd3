//! The energy reservoir of passivity notes §3: banks the energy that
//! integral-preserving operations leave over, and pays for the ones that need more.
//!
//! Expanding u as m samples u/m keeps the integral and leaves u²(1 − 1/m) unused;
//! compressing m samples as Σû keeps the integral and costs (Σû)² − Σû² (negative
//! costs are deposits). An operation is done integral-preserving only when the
//! reservoir covers its cost, so the reservoir never goes below zero and the
//! channel stays passive while drift shrinks.

/// Banked energy per DOF, in squared wave units × ticks (multiply by T/2 for the
/// channel energy of passivity notes §1). Never negative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reservoir<const N: usize> {
    level: [f64; N],
}

impl<const N: usize> Default for Reservoir<N> {
    fn default() -> Self {
        Reservoir { level: [0.0; N] }
    }
}

impl<const N: usize> Reservoir<N> {
    /// Banked energy of DOF `d` (squared wave units × ticks).
    pub fn level(&self, d: usize) -> f64 {
        self.level[d]
    }

    /// Banked energy of every DOF.
    pub fn levels(&self) -> &[f64; N] {
        &self.level
    }

    /// Takes `cost` from DOF `d` if it is covered (a negative cost is a deposit);
    /// returns whether it was paid.
    pub fn pay(&mut self, d: usize, cost: f64) -> bool {
        if !cost.is_finite() || cost > self.level[d] {
            return false;
        }
        self.level[d] = (self.level[d] - cost).max(0.0);
        true
    }

    /// Empties DOF `d`, returning what it held.
    pub fn drain(&mut self, d: usize) -> f64 {
        std::mem::take(&mut self.level[d])
    }
}
