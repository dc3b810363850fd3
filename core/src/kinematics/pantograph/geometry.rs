//! Dimensions of the twin pantograph (thesis table 3.1 and figure 3.4) as
//! configuration, with the defaults and the reasoning behind them.

use super::PantographError;
use serde::{Deserialize, Serialize};

/// Geometry of the twin-pantograph master (cm, rad), table 3.1 and figure 3.4.
///
/// Each of the two five-bar linkages (top and bottom, figure 3.7) has its two base
/// pivots on the axis of its tilt joint q1, which runs along the base y axis at height
/// `top_height` / `bottom_height` (the d of the first row of table 3.1); the pivots
/// lie at y = ±`l1` from the base x–z plane (the d = l1 of the second row, and
/// (3.20), (3.24)). From the pivot at y = +l1 (the pivot of the pseudo-serial
/// manipulator, figure 3.3) the proximal link `l2` (angle q3) and distal link `l3`
/// reach the tip O5bar; from the pivot at y = −l1 the proximal link `l5` (angle q2)
/// and distal link `l4` reach the same tip. The tips of both pantographs carry the
/// handle: the roll motor q4 and a two-axis passive joint (q5, q6) sit at the top tip,
/// the handle frame O8 lies `l8` further along the handle axis j8, and the bottom tip
/// is joined to the handle `tip_separation` from the top tip.
///
/// # Defaults and why
/// The thesis gives l1…l5 and l8 only as symbols. The defaults are chosen so the
/// device is well conditioned over a working volume of about 16 × 16 × 12 cm around
/// its home pose, which with clutching (and any master–slave scale factor) covers
/// the CRS A465's task space:
/// - `tip_separation` = 16 cm: the two pantograph planes are 30.75 − 14.75 = 16 cm
///   apart (table 3.1) and the thesis's tip-distance check 14.4 < d < 17.6 cm is ±10 %
///   of 16 cm;
/// - `l8` = 8 cm: the handle frame O8 halfway between the tips, so that T1 (3.14)
///   distributes the velocity with +l8 to the top tip and −l8 to the bottom tip
///   exactly as printed;
/// - `l1` = 3 cm (base pivots 6 cm apart), `l2` = `l5` = 14 cm, `l3` = `l4` = 19 cm:
///   at the home tip position 20 cm in front of the tilt axis the distal links meet
///   at about 100° and each proximal–distal pair bends by about 106°, far from every
///   five-bar singularity; the tips reach from about 8 to 31 cm in front of the axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PantographGeometry {
    /// Half the distance between the two base pivots of a five-bar (cm), l1 of (3.20).
    pub l1: f64,
    /// Proximal link driven by q3, from the pivot at y = +l1 (cm).
    pub l2: f64,
    /// Distal link from the end of l2 to the tip (cm).
    pub l3: f64,
    /// Distal link from the end of l5 to the tip (cm).
    pub l4: f64,
    /// Proximal link driven by q2, from the pivot at y = −l1 (cm).
    pub l5: f64,
    /// Distance from the top tip O5bar to the handle frame O8 along j8 (cm), A10.
    pub l8: f64,
    /// Nominal distance between the two tips along the handle (cm).
    pub tip_separation: f64,
    /// Relative tolerance of the tip-distance check: 0.1 gives 14.4 < d < 17.6 cm.
    pub tip_tolerance: f64,
    /// Height of the top pantograph's tilt axis above the base (cm), table 3.1.
    pub top_height: f64,
    /// Height of the bottom pantograph's tilt axis above the base (cm), table 3.1.
    pub bottom_height: f64,
    /// Out-of-plane offset of the distal link l3 (cm), the ±4.5 of table 3.1: +4.5
    /// then −4.5 for the top pantograph, the opposite for the bottom one. It does not
    /// move the tip (the two offsets cancel); it places the elbow frame.
    pub stack_offset: f64,
    /// Dexterity index (smallest singularity sine, see
    /// [`PantographState::dexterity`](super::PantographState::dexterity)) below which
    /// the device is reported outside its dexterous workspace and Jᵀ is damped.
    pub dexterity_threshold: f64,
    /// Largest Tikhonov damping μ (relative to the diagonal of the normal matrix)
    /// applied to Jᵀ at zero dexterity; it ramps in quadratically below the threshold.
    pub max_damping: f64,
}

impl Default for PantographGeometry {
    fn default() -> Self {
        PantographGeometry {
            l1: 3.0,
            l2: 14.0,
            l3: 19.0,
            l4: 19.0,
            l5: 14.0,
            l8: 8.0,
            tip_separation: 16.0,
            tip_tolerance: 0.1,
            top_height: 30.75,
            bottom_height: 14.75,
            stack_offset: 4.5,
            dexterity_threshold: 0.25,
            max_damping: 0.05,
        }
    }
}

impl PantographGeometry {
    /// Checks the geometry: lengths finite and positive, the handle frame between the
    /// tips, the tolerance in (0, 1), the heights finite and `tip_separation` apart
    /// within the tolerance, the dexterity threshold in (0, 1) and the damping in
    /// [0, 1]. The error names the field and its value.
    pub fn validate(&self) -> Result<(), PantographError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(PantographError::InvalidGeometry {
                field,
                value,
                reason,
            })
        };
        for (field, value) in [
            ("l1", self.l1),
            ("l2", self.l2),
            ("l3", self.l3),
            ("l4", self.l4),
            ("l5", self.l5),
            ("l8", self.l8),
            ("tip_separation", self.tip_separation),
        ] {
            if !value.is_finite() || value <= 0.0 {
                return bad(field, value, "must be a finite length > 0 cm");
            }
        }
        if self.l8 >= self.tip_separation {
            return bad("l8", self.l8, "must be less than tip_separation");
        }
        if !(self.tip_tolerance > 0.0 && self.tip_tolerance < 1.0) {
            return bad("tip_tolerance", self.tip_tolerance, "must lie in (0, 1)");
        }
        for (field, value) in [
            ("top_height", self.top_height),
            ("bottom_height", self.bottom_height),
            ("stack_offset", self.stack_offset),
        ] {
            if !value.is_finite() {
                return bad(field, value, "must be finite");
            }
        }
        let gap = self.top_height - self.bottom_height;
        if (gap - self.tip_separation).abs() > self.tip_tolerance * self.tip_separation {
            return bad(
                "top_height",
                self.top_height,
                "top_height − bottom_height must match tip_separation within tip_tolerance",
            );
        }
        if !(self.dexterity_threshold > 0.0 && self.dexterity_threshold < 1.0) {
            return bad(
                "dexterity_threshold",
                self.dexterity_threshold,
                "must lie in (0, 1)",
            );
        }
        if !(0.0..=1.0).contains(&self.max_damping) {
            return bad("max_damping", self.max_damping, "must lie in [0, 1]");
        }
        Ok(())
    }

    /// Bounds of the tip-distance check (cm): (1 ∓ tolerance)·separation, 14.4 and
    /// 17.6 cm with the defaults.
    pub fn tip_distance_bounds(&self) -> (f64, f64) {
        (
            (1.0 - self.tip_tolerance) * self.tip_separation,
            (1.0 + self.tip_tolerance) * self.tip_separation,
        )
    }
}
