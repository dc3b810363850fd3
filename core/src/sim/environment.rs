//! Environments at the slave tool (thesis chapter 5): free space, the compliant
//! cardboard box lid of 5.1, the stiff surface of 5.2 that the tool glides on, and
//! a linear spring–damper bonded to the tool (a known impedance for the lab's
//! frequency-response experiment).
//!
//! Contact is a point contact at the tool point against a plane. The normal force
//! is a unilateral spring–damper on the penetration δ along the plane's normal,
//! F_n = max(0, k δ + c δ̇), so the surface pushes but never pulls. The tangential
//! force is a smooth stick–slip (elasto-plastic "bristle") model: an anchor point is
//! set where contact begins; while sticking, a tangential spring k_t and damper c_t
//! pull the tool back towards it; when that force would exceed μ F_n the anchor
//! slides along so that the force is exactly μ F_n against the motion (Coulomb
//! slip). The force is continuous in time through stick, slip and release, which
//! keeps the 1 kHz loop integrable.
//!
//! Units: positions cm, velocities cm/s, forces N; configured stiffnesses are N/m and
//! dampings N·s/m (so 100 N/m = 1 N/cm), converted internally.

use super::{SimError, check_range};
use crate::kinematics::Pose;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Something the tool can touch.
pub trait Environment {
    /// Wrench the environment exerts on the tool (base frame, N, N·m) when the tool
    /// point is at `pose` (cm) moving with `twist` (cm/s, rad/s); `dt` (s) advances
    /// the contact's internal state (the friction anchor).
    fn wrench(&mut self, pose: &Pose, twist: &[f64; 6], dt: f64) -> [f64; 6];
    /// True if the last call to [`Environment::wrench`] found the tool in contact.
    fn in_contact(&self) -> bool;
}

/// Nothing to touch: the wrench is always zero.
#[derive(Debug, Clone, Copy, Default)]
pub struct FreeSpace;

impl Environment for FreeSpace {
    fn wrench(&mut self, _pose: &Pose, _twist: &[f64; 6], _dt: f64) -> [f64; 6] {
        [0.0; 6]
    }
    fn in_contact(&self) -> bool {
        false
    }
}

/// The planar contact shared by the box lid and the stiff surface.
#[derive(Debug, Clone, Copy)]
struct PlaneContact {
    point: Vector3<f64>,
    normal: Vector3<f64>,
    /// Friction coefficient μ.
    mu: f64,
    /// Tangential stick stiffness (N/cm) and damping (N·s/cm).
    kt: f64,
    ct: f64,
    anchor: Option<Vector3<f64>>,
    contact: bool,
    penetration_cm: f64,
    normal_force: f64,
}

impl PlaneContact {
    fn new(point: [f64; 3], normal: [f64; 3], mu: f64, kt_n_per_m: f64, ct_ns_per_m: f64) -> Self {
        let n = Vector3::from(normal);
        PlaneContact {
            point: Vector3::from(point),
            normal: n / n.norm(),
            mu,
            kt: kt_n_per_m * 0.01,
            ct: ct_ns_per_m * 0.01,
            anchor: None,
            contact: false,
            penetration_cm: 0.0,
            normal_force: 0.0,
        }
    }

    /// Penetration (cm, > 0 inside) of `p`.
    fn depth(&self, p: &Vector3<f64>) -> f64 {
        (self.point - p).dot(&self.normal)
    }

    /// Contact force for stiffness `k` (N/cm) and damping `c` (N·s/cm) at this point.
    fn force(&mut self, p: &Vector3<f64>, v: &Vector3<f64>, k: f64, c: f64) -> [f64; 6] {
        let delta = self.depth(p);
        if delta.is_nan() || delta <= 0.0 {
            self.release();
            return [0.0; 6];
        }
        let vn = v.dot(&self.normal);
        let fn_mag = (k * delta - c * vn).max(0.0);
        // Tangential: stick spring towards the anchor, capped at μ F_n.
        let pt = p + self.normal * delta; // projection onto the surface
        let vt = v - self.normal * vn;
        let anchor = *self.anchor.get_or_insert(pt);
        let mut ft = (anchor - pt) * self.kt - vt * self.ct;
        let cap = self.mu * fn_mag;
        let mag = ft.norm();
        if mag > cap {
            // Slip: the anchor trails the tool so the spring alone gives μ F_n.
            let dir = if mag > 0.0 {
                ft / mag
            } else {
                Vector3::zeros()
            };
            ft = dir * cap;
            let stretch = if self.kt > 0.0 { cap / self.kt } else { 0.0 };
            self.anchor = Some(pt + dir * stretch);
        }
        self.contact = true;
        self.penetration_cm = delta;
        self.normal_force = fn_mag;
        let f = self.normal * fn_mag + ft;
        let out = [f.x, f.y, f.z, 0.0, 0.0, 0.0];
        if out.iter().all(|x| x.is_finite()) {
            out
        } else {
            [0.0; 6]
        }
    }

    fn release(&mut self) {
        self.anchor = None;
        self.contact = false;
        self.penetration_cm = 0.0;
        self.normal_force = 0.0;
    }
}

fn unit_normal(field: &str, n: &[f64; 3]) -> Result<(), SimError> {
    for (k, &x) in n.iter().enumerate() {
        check_range(
            &format!("{field}[{k}]"),
            x,
            -1e6,
            1e6,
            "a normal component is finite",
        )?;
    }
    let norm = Vector3::from(*n).norm();
    check_range(
        field,
        norm,
        1e-9,
        f64::INFINITY,
        "the normal must not be the zero vector",
    )
}

fn point_ok(field: &str, p: &[f64; 3]) -> Result<(), SimError> {
    for (k, &x) in p.iter().enumerate() {
        check_range(
            &format!("{field}[{k}]"),
            x,
            -1e4,
            1e4,
            "a point lies within 100 m (cm)",
        )?;
    }
    Ok(())
}

/// The stiff surface of 5.2 (a table top): a plane with a stiff unilateral contact,
/// a little damping, and Coulomb friction so the tool can glide on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StiffSurfaceConfig {
    /// A point on the surface (cm). Default (40, 0, 45).
    pub point_cm: [f64; 3],
    /// Outward normal (normalized on use). Default (0, 0, 1): a horizontal table top.
    pub normal: [f64; 3],
    /// Normal stiffness (N/m). Default 3·10⁴ (≥ 2·10⁴ as the issue asks).
    pub stiffness_n_per_m: f64,
    /// Normal damping (N·s/m). Default 100.
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient μ. Default 0.3.
    pub friction: f64,
    /// Tangential stick stiffness (N/m). Default 10⁴.
    pub stick_stiffness_n_per_m: f64,
    /// Tangential stick damping (N·s/m). Default 50.
    pub stick_damping_ns_per_m: f64,
}

impl Default for StiffSurfaceConfig {
    fn default() -> Self {
        StiffSurfaceConfig {
            point_cm: [40.0, 0.0, 45.0],
            normal: [0.0, 0.0, 1.0],
            stiffness_n_per_m: 3e4,
            damping_ns_per_m: 100.0,
            friction: 0.3,
            stick_stiffness_n_per_m: 1e4,
            stick_damping_ns_per_m: 50.0,
        }
    }
}

impl StiffSurfaceConfig {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        point_ok("point_cm", &self.point_cm)?;
        unit_normal("normal", &self.normal)?;
        check_range(
            "stiffness_n_per_m",
            self.stiffness_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1e6,
            "a damping is finite and ≥ 0",
        )?;
        check_range("friction", self.friction, 0.0, 10.0, "μ is in [0, 10]")?;
        check_range(
            "stick_stiffness_n_per_m",
            self.stick_stiffness_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "stick_damping_ns_per_m",
            self.stick_damping_ns_per_m,
            0.0,
            1e6,
            "a damping is finite and ≥ 0",
        )
    }
}

/// The stiff surface of 5.2; see [`StiffSurfaceConfig`].
#[derive(Debug, Clone)]
pub struct StiffSurface {
    config: StiffSurfaceConfig,
    plane: PlaneContact,
}

impl StiffSurface {
    /// A surface from a validated configuration.
    pub fn new(config: StiffSurfaceConfig) -> Result<Self, SimError> {
        config.validate()?;
        let plane = PlaneContact::new(
            config.point_cm,
            config.normal,
            config.friction,
            config.stick_stiffness_n_per_m,
            config.stick_damping_ns_per_m,
        );
        Ok(StiffSurface { config, plane })
    }

    /// Penetration (cm) at the last call, 0 out of contact.
    pub fn penetration_cm(&self) -> f64 {
        self.plane.penetration_cm
    }

    /// Normal force (N) at the last call.
    pub fn normal_force_n(&self) -> f64 {
        self.plane.normal_force
    }

    /// The configuration.
    pub fn config(&self) -> &StiffSurfaceConfig {
        &self.config
    }
}

impl Environment for StiffSurface {
    fn wrench(&mut self, pose: &Pose, twist: &[f64; 6], _dt: f64) -> [f64; 6] {
        let p = pose.translation.vector;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let k = self.config.stiffness_n_per_m * 0.01;
        let c = self.config.damping_ns_per_m * 0.01;
        self.plane.force(&p, &v, k, c)
    }
    fn in_contact(&self) -> bool {
        self.plane.contact
    }
}

/// The compliant cardboard box lid of 5.1: a horizontal rectangle whose stiffness
/// depends on where it is pressed — soft in the middle, stiff near the edges where
/// the box's walls hold it.
///
/// With s = max(|x − x₀|/a, |y − y₀|/b) ∈ [0, 1] the normalized distance from the
/// centre to the rim (1 on the edges), k(x, y) = k_centre + (k_edge − k_centre)·s^p.
/// Outside the rectangle there is no lid (no contact).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxLidConfig {
    /// Centre of the lid's top face (cm). Default (40, 0, 45).
    pub centre_cm: [f64; 3],
    /// Half sizes of the lid along x and y (cm). Default (15, 10).
    pub half_size_cm: [f64; 2],
    /// Stiffness at the centre (N/m). Default 500 (7 N at 1.4 cm).
    pub stiffness_centre_n_per_m: f64,
    /// Stiffness at the edges (N/m). Default 5000.
    pub stiffness_edge_n_per_m: f64,
    /// Exponent p of the stiffness profile. Default 2.
    pub profile_exponent: f64,
    /// Normal damping (N·s/m). Default 10.
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient μ (cardboard). Default 0.4.
    pub friction: f64,
    /// Tangential stick stiffness (N/m). Default 2000.
    pub stick_stiffness_n_per_m: f64,
    /// Tangential stick damping (N·s/m). Default 10.
    pub stick_damping_ns_per_m: f64,
}

impl Default for BoxLidConfig {
    fn default() -> Self {
        BoxLidConfig {
            centre_cm: [40.0, 0.0, 45.0],
            half_size_cm: [15.0, 10.0],
            stiffness_centre_n_per_m: 500.0,
            stiffness_edge_n_per_m: 5000.0,
            profile_exponent: 2.0,
            damping_ns_per_m: 10.0,
            friction: 0.4,
            stick_stiffness_n_per_m: 2000.0,
            stick_damping_ns_per_m: 10.0,
        }
    }
}

impl BoxLidConfig {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        point_ok("centre_cm", &self.centre_cm)?;
        for k in 0..2 {
            check_range(
                &format!("half_size_cm[{k}]"),
                self.half_size_cm[k],
                0.1,
                1e4,
                "a half size is at least 1 mm",
            )?;
        }
        check_range(
            "stiffness_centre_n_per_m",
            self.stiffness_centre_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "stiffness_edge_n_per_m",
            self.stiffness_edge_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "profile_exponent",
            self.profile_exponent,
            0.1,
            10.0,
            "the exponent is in [0.1, 10]",
        )?;
        check_range(
            "damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1e6,
            "a damping is finite and ≥ 0",
        )?;
        check_range("friction", self.friction, 0.0, 10.0, "μ is in [0, 10]")?;
        check_range(
            "stick_stiffness_n_per_m",
            self.stick_stiffness_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "stick_damping_ns_per_m",
            self.stick_damping_ns_per_m,
            0.0,
            1e6,
            "a damping is finite and ≥ 0",
        )
    }
}

/// The compliant box lid of 5.1; see [`BoxLidConfig`].
#[derive(Debug, Clone)]
pub struct BoxLid {
    config: BoxLidConfig,
    plane: PlaneContact,
}

impl BoxLid {
    /// A lid from a validated configuration.
    pub fn new(config: BoxLidConfig) -> Result<Self, SimError> {
        config.validate()?;
        let plane = PlaneContact::new(
            config.centre_cm,
            [0.0, 0.0, 1.0],
            config.friction,
            config.stick_stiffness_n_per_m,
            config.stick_damping_ns_per_m,
        );
        Ok(BoxLid { config, plane })
    }

    /// Lid stiffness (N/m) where the tool presses at (x, y) (cm); `None` off the lid.
    pub fn stiffness_at(&self, x: f64, y: f64) -> Option<f64> {
        let c = &self.config;
        let sx = (x - c.centre_cm[0]).abs() / c.half_size_cm[0];
        let sy = (y - c.centre_cm[1]).abs() / c.half_size_cm[1];
        let s = sx.max(sy);
        if s.is_nan() || s > 1.0 {
            return None;
        }
        Some(
            c.stiffness_centre_n_per_m
                + (c.stiffness_edge_n_per_m - c.stiffness_centre_n_per_m)
                    * s.powf(c.profile_exponent),
        )
    }

    /// Penetration (lid deflection, cm) at the last call.
    pub fn penetration_cm(&self) -> f64 {
        self.plane.penetration_cm
    }

    /// Normal force (N) at the last call.
    pub fn normal_force_n(&self) -> f64 {
        self.plane.normal_force
    }

    /// The configuration.
    pub fn config(&self) -> &BoxLidConfig {
        &self.config
    }
}

impl Environment for BoxLid {
    fn wrench(&mut self, pose: &Pose, twist: &[f64; 6], _dt: f64) -> [f64; 6] {
        let p = pose.translation.vector;
        let Some(k) = self.stiffness_at(p.x, p.y) else {
            self.plane.release();
            return [0.0; 6];
        };
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let c = self.config.damping_ns_per_m * 0.01;
        self.plane.force(&p, &v, k * 0.01, c)
    }
    fn in_contact(&self) -> bool {
        self.plane.contact
    }
}

/// A linear spring–damper bonded to the tool: F = −k (p − p₀) − c ṗ on the three
/// translations, pulling as well as pushing (no contact to make or break), so the
/// environment's impedance is exactly Z_e(s) = c + k/s on every axis. p₀ is
/// `anchor_cm`, or where the tool is at the first call. It is always "in contact".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpringDamperConfig {
    /// Stiffness k (N/m). Default 500.
    pub stiffness_n_per_m: f64,
    /// Damping c (N·s/m). Default 5.
    pub damping_ns_per_m: f64,
    /// Rest point p₀ (cm); default: the tool point at the first call.
    pub anchor_cm: Option<[f64; 3]>,
}

impl Default for SpringDamperConfig {
    fn default() -> Self {
        SpringDamperConfig {
            stiffness_n_per_m: 500.0,
            damping_ns_per_m: 5.0,
            anchor_cm: None,
        }
    }
}

impl SpringDamperConfig {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        check_range(
            "stiffness_n_per_m",
            self.stiffness_n_per_m,
            0.0,
            1e8,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1e6,
            "a damping is finite and ≥ 0",
        )?;
        if let Some(a) = &self.anchor_cm {
            point_ok("anchor_cm", a)?;
        }
        Ok(())
    }
}

/// The bonded spring–damper; see [`SpringDamperConfig`].
#[derive(Debug, Clone)]
pub struct SpringDamper {
    config: SpringDamperConfig,
    anchor: Option<Vector3<f64>>,
}

impl SpringDamper {
    /// A spring–damper from a validated configuration.
    pub fn new(config: SpringDamperConfig) -> Result<Self, SimError> {
        config.validate()?;
        let anchor = config.anchor_cm.map(Vector3::from);
        Ok(SpringDamper { config, anchor })
    }

    /// The configuration.
    pub fn config(&self) -> &SpringDamperConfig {
        &self.config
    }
}

impl Environment for SpringDamper {
    fn wrench(&mut self, pose: &Pose, twist: &[f64; 6], _dt: f64) -> [f64; 6] {
        let p = pose.translation.vector;
        if !p.iter().all(|c| c.is_finite()) {
            return [0.0; 6];
        }
        let p0 = *self.anchor.get_or_insert(p);
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        // N/m · cm · 0.01 = N; N·s/m · cm/s · 0.01 = N.
        let f = (p0 - p) * (self.config.stiffness_n_per_m * 0.01)
            - v * (self.config.damping_ns_per_m * 0.01);
        let out = [f.x, f.y, f.z, 0.0, 0.0, 0.0];
        if out.iter().all(|x| x.is_finite()) {
            out
        } else {
            [0.0; 6]
        }
    }
    fn in_contact(&self) -> bool {
        true
    }
}

/// Which environment a scenario puts at the tool (serde, tagged by `kind`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// Free space (5.3). The default.
    #[default]
    FreeSpace,
    /// The compliant box lid (5.1, 5.4).
    BoxLid(BoxLidConfig),
    /// The stiff surface (5.2, 5.5).
    StiffSurface(StiffSurfaceConfig),
    /// A linear spring–damper bonded to the tool (frequency response).
    SpringDamper(SpringDamperConfig),
}

impl EnvironmentConfig {
    /// Checks the chosen environment's values.
    pub fn validate(&self) -> Result<(), SimError> {
        match self {
            EnvironmentConfig::FreeSpace => Ok(()),
            EnvironmentConfig::BoxLid(c) => c.validate(),
            EnvironmentConfig::StiffSurface(c) => c.validate(),
            EnvironmentConfig::SpringDamper(c) => c.validate(),
        }
    }

    /// Builds the environment.
    pub fn build(&self) -> Result<EnvironmentKind, SimError> {
        Ok(match self {
            EnvironmentConfig::FreeSpace => EnvironmentKind::FreeSpace(FreeSpace),
            EnvironmentConfig::BoxLid(c) => EnvironmentKind::BoxLid(BoxLid::new(c.clone())?),
            EnvironmentConfig::StiffSurface(c) => {
                EnvironmentKind::StiffSurface(StiffSurface::new(c.clone())?)
            }
            EnvironmentConfig::SpringDamper(c) => {
                EnvironmentKind::SpringDamper(SpringDamper::new(c.clone())?)
            }
        })
    }
}

/// One of the environments, statically dispatched (no allocation, no `dyn`).
#[derive(Debug, Clone)]
pub enum EnvironmentKind {
    /// Free space.
    FreeSpace(FreeSpace),
    /// The compliant box lid.
    BoxLid(BoxLid),
    /// The stiff surface.
    StiffSurface(StiffSurface),
    /// The bonded spring–damper.
    SpringDamper(SpringDamper),
}

impl EnvironmentKind {
    /// Penetration (cm) at the last call, 0 in free space or out of contact.
    pub fn penetration_cm(&self) -> f64 {
        match self {
            EnvironmentKind::FreeSpace(_) => 0.0,
            EnvironmentKind::BoxLid(b) => b.penetration_cm(),
            EnvironmentKind::StiffSurface(s) => s.penetration_cm(),
            EnvironmentKind::SpringDamper(_) => 0.0,
        }
    }
}

impl Environment for EnvironmentKind {
    fn wrench(&mut self, pose: &Pose, twist: &[f64; 6], dt: f64) -> [f64; 6] {
        match self {
            EnvironmentKind::FreeSpace(e) => e.wrench(pose, twist, dt),
            EnvironmentKind::BoxLid(e) => e.wrench(pose, twist, dt),
            EnvironmentKind::StiffSurface(e) => e.wrench(pose, twist, dt),
            EnvironmentKind::SpringDamper(e) => e.wrench(pose, twist, dt),
        }
    }
    fn in_contact(&self) -> bool {
        match self {
            EnvironmentKind::FreeSpace(e) => e.in_contact(),
            EnvironmentKind::BoxLid(e) => e.in_contact(),
            EnvironmentKind::StiffSurface(e) => e.in_contact(),
            EnvironmentKind::SpringDamper(e) => e.in_contact(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn an_out_of_range_stiffness_is_refused_with_its_valid_range() {
        let cfg = StiffSurfaceConfig {
            stiffness_n_per_m: 1e9,
            ..StiffSurfaceConfig::default()
        };
        let e = cfg.validate().unwrap_err().to_string();
        assert!(
            e.contains("stiffness_n_per_m = 1000000000") && e.contains("[0, 100000000]"),
            "{e}"
        );
    }

    fn at(x: f64, y: f64, z: f64) -> Pose {
        Pose::from_parts(Translation3::new(x, y, z), nalgebra::Rotation3::identity())
    }

    #[test]
    fn surface_pushes_along_normal_and_never_pulls() {
        let mut s = StiffSurface::new(StiffSurfaceConfig::default()).unwrap();
        let w = s.wrench(&at(40.0, 0.0, 44.9), &[0.0; 6], 1e-3);
        // 0.1 cm at 3·10⁴ N/m = 30 N.
        assert!((w[2] - 30.0).abs() < 1e-9, "{w:?}");
        assert!(s.in_contact());
        // Leaving fast: damping would pull, the clamp forbids it.
        let w = s.wrench(
            &at(40.0, 0.0, 44.999),
            &[0.0, 0.0, 100.0, 0.0, 0.0, 0.0],
            1e-3,
        );
        assert!(w[2] >= 0.0);
        let w = s.wrench(&at(40.0, 0.0, 45.1), &[0.0; 6], 1e-3);
        assert_eq!(w, [0.0; 6]);
        assert!(!s.in_contact());
    }

    #[test]
    fn spring_damper_pulls_and_pushes_about_its_first_point() {
        let mut s = SpringDamper::new(SpringDamperConfig {
            stiffness_n_per_m: 1000.0,
            damping_ns_per_m: 10.0,
            anchor_cm: None,
        })
        .unwrap();
        assert_eq!(s.wrench(&at(40.0, 0.0, 50.0), &[0.0; 6], 1e-3), [0.0; 6]);
        // 1 cm below the anchor at rest: 10 N up; 1 cm above: 10 N down.
        let w = s.wrench(&at(40.0, 0.0, 49.0), &[0.0; 6], 1e-3);
        assert!((w[2] - 10.0).abs() < 1e-12, "{w:?}");
        let w = s.wrench(&at(40.0, 0.0, 51.0), &[0.0; 6], 1e-3);
        assert!((w[2] + 10.0).abs() < 1e-12, "{w:?}");
        // 10 cm/s along x at the anchor: 10 N·s/m · 0.1 m/s = 1 N against it.
        let w = s.wrench(&at(40.0, 0.0, 50.0), &[10.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-3);
        assert!((w[0] + 1.0).abs() < 1e-12, "{w:?}");
        assert!(s.in_contact());
    }

    #[test]
    fn sliding_friction_is_mu_times_normal_force_against_motion() {
        let mut s = StiffSurface::new(StiffSurfaceConfig::default()).unwrap();
        let mut w = [0.0; 6];
        for k in 0..200 {
            let x = 40.0 + 0.01 * k as f64; // 10 cm/s at 1 kHz
            w = s.wrench(&at(x, 0.0, 44.9), &[10.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-3);
        }
        assert!((w[0] + 0.3 * w[2]).abs() < 1e-9, "{w:?}");
        assert!(w[1].abs() < 1e-12);
    }
}
