//! Wave-variable transforms (thesis 1.5, 4.4, 4.5; passivity notes §1).
//!
//! Per DOF, with wave impedance b > 0 (N·s/cm on x y z, N·m·s/rad on φ θ ψ):
//!
//! ```text
//! master: F_md = b ẋ_m + √(2b) v_m        u_m = √(2b) ẋ_m + v_m        (4.4)
//! slave:  ẋ_sd = √(2/b) v_s − F_s / b     u_s = √(2/b) F_s − v_s       (4.5)
//! power:  F_md ẋ_m = ½(u_m² − v_m²),      F_s ẋ_sd = ½(v_s² − u_s²)
//! ```
//!
//! and the n-DOF matrix form of thesis table 1.3 (Alise et al. 2009),
//! u = A F + B ẋ, v = C F − D ẋ with A nonsingular, S skew-symmetric, Q orthogonal,
//! B = ½(I+S)A⁻ᵀ, C = QA and **D = ½Q(I−S)A⁻ᵀ**: the thesis prints D without Q,
//! which conserves power only when Q = I. [`WaveMatrix`] implements the corrected form.
//!
//! Wave units are √(power); the power identities above hold in the raw units of
//! F·ẋ (N·cm/s on the linear DOFs, W on the angular ones).

use nalgebra::{Matrix6, SMatrix, SVector, Vector6};

/// Errors building wave transforms.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WaveError {
    /// A wave impedance is not positive and finite.
    #[error("wave impedance b[{dof}] must be positive and finite, got {value}")]
    BadImpedance {
        /// DOF index 0…5 (x y z φ θ ψ).
        dof: usize,
        /// The value given.
        value: f64,
    },
    /// A matrix of table 1.3 does not meet its condition.
    #[error("wave matrix {name} is invalid: {why} (error {value:e})")]
    BadMatrix {
        /// Which matrix (A, S or Q).
        name: &'static str,
        /// The violated condition.
        why: &'static str,
        /// How far it is off.
        value: f64,
    },
}

/// Master transform of one DOF (4.4): from the master velocity `xdot_m` and the
/// incoming wave `v_m`, the desired master force F_md and the outgoing wave u_m
/// (before any low-pass filter).
#[inline]
pub fn master_transform(b: f64, xdot_m: f64, v_m: f64) -> (f64, f64) {
    let r = (2.0 * b).sqrt();
    (b * xdot_m + r * v_m, r * xdot_m + v_m)
}

/// Slave transform of one DOF (4.5): from the slave force `f_s` and the incoming
/// wave `v_s`, the desired slave velocity ẋ_sd and the outgoing wave u_s.
#[inline]
pub fn slave_transform(b: f64, f_s: f64, v_s: f64) -> (f64, f64) {
    let r = (2.0 / b).sqrt();
    (r * v_s - f_s / b, r * f_s - v_s)
}

/// The port (force, velocity) whose waves are the forward wave `u` and backward
/// wave `v` of one DOF: F = √(b/2)(u + v), ẋ = (u − v)/√(2b); F ẋ = ½(u² − v²).
#[inline]
pub fn port_from_waves(b: f64, u: f64, v: f64) -> (f64, f64) {
    ((0.5 * b).sqrt() * (u + v), (u - v) / (2.0 * b).sqrt())
}

/// Checks six wave impedances.
pub fn validate_impedances(b: &[f64; 6]) -> Result<(), WaveError> {
    for (dof, &value) in b.iter().enumerate() {
        if !(value.is_finite() && value > 0.0) {
            return Err(WaveError::BadImpedance { dof, value });
        }
    }
    Ok(())
}

/// The n-DOF (n = 6) wave transform of table 1.3 with the power-conserving
/// D = ½Q(I−S)A⁻ᵀ: u = A F + B ẋ, v = C F − D ẋ, so Fᵀẋ = ½(|u|² − |v|²).
///
/// The master port maps (ẋ_m, v_m) → (F_md, u_m); the slave port uses the same
/// matrices with the roles of the waves swapped, (F_s, v_s) → (ẋ_sd, u_s), so that
/// F_sᵀẋ_sd = ½(|v_s|² − |u_s|²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveMatrix {
    /// A (nonsingular).
    pub a: Matrix6<f64>,
    /// B = ½(I+S)A⁻ᵀ.
    pub b: Matrix6<f64>,
    /// C = QA.
    pub c: Matrix6<f64>,
    /// D = ½Q(I−S)A⁻ᵀ.
    pub d: Matrix6<f64>,
    c_inv: Matrix6<f64>,
    b_inv: Matrix6<f64>,
    /// [A B; C −D]⁻¹: waves → port (F, ẋ).
    decode: SMatrix<f64, 12, 12>,
}

impl WaveMatrix {
    /// Builds B, C, D from A, S, Q (table 1.3, corrected D). A must be invertible,
    /// S skew-symmetric and Q orthogonal to 1e-9.
    pub fn new(a: Matrix6<f64>, s: Matrix6<f64>, q: Matrix6<f64>) -> Result<Self, WaveError> {
        let bad = |name, why, value| WaveError::BadMatrix { name, why, value };
        if a.iter()
            .chain(s.iter())
            .chain(q.iter())
            .any(|x| !x.is_finite())
        {
            return Err(bad("A, S, Q", "entries must be finite", f64::NAN));
        }
        let skew = (s + s.transpose()).norm();
        if skew > 1e-9 {
            return Err(bad("S", "must be skew-symmetric", skew));
        }
        let orth = (q.transpose() * q - Matrix6::identity()).norm();
        if orth > 1e-9 {
            return Err(bad("Q", "must be orthogonal", orth));
        }
        let a_inv = a
            .try_inverse()
            .ok_or_else(|| bad("A", "must be nonsingular", a.determinant()))?;
        let a_inv_t = a_inv.transpose();
        let i = Matrix6::identity();
        let b = 0.5 * (i + s) * a_inv_t;
        let c = q * a;
        let d = 0.5 * q * (i - s) * a_inv_t;
        let c_inv = c
            .try_inverse()
            .ok_or_else(|| bad("A", "C = QA must be nonsingular", c.determinant()))?;
        let b_inv = b
            .try_inverse()
            .ok_or_else(|| bad("A", "B must be nonsingular", b.determinant()))?;
        let mut m = SMatrix::<f64, 12, 12>::zeros();
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(&a);
        m.fixed_view_mut::<6, 6>(0, 6).copy_from(&b);
        m.fixed_view_mut::<6, 6>(6, 0).copy_from(&c);
        m.fixed_view_mut::<6, 6>(6, 6).copy_from(&(-d));
        let decode = m
            .try_inverse()
            .ok_or_else(|| bad("A", "[A B; C −D] must be nonsingular", m.determinant()))?;
        Ok(WaveMatrix {
            a,
            b,
            c,
            d,
            c_inv,
            b_inv,
            decode,
        })
    }

    /// The diagonal form equal to six independent 1-DOF transforms of impedance
    /// `b`: A = diag(1/√(2b)), S = 0, Q = I.
    pub fn diagonal(b: &[f64; 6]) -> Result<Self, WaveError> {
        validate_impedances(b)?;
        let a = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| 1.0 / (2.0 * b[i]).sqrt()));
        Self::new(a, Matrix6::zeros(), Matrix6::identity())
    }

    /// The waves (u, v) of a port with force `f` and velocity `xdot`.
    pub fn encode(&self, f: &Vector6<f64>, xdot: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        (self.a * f + self.b * xdot, self.c * f - self.d * xdot)
    }

    /// The port (F, ẋ) whose waves are (`u`, `v`): the inverse of [`Self::encode`].
    pub fn decode(&self, u: &Vector6<f64>, v: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        let mut w = SVector::<f64, 12>::zeros();
        w.fixed_rows_mut::<6>(0).copy_from(u);
        w.fixed_rows_mut::<6>(6).copy_from(v);
        let p = self.decode * w;
        (
            p.fixed_rows::<6>(0).into_owned(),
            p.fixed_rows::<6>(6).into_owned(),
        )
    }

    /// Master transform: (ẋ_m, v_m) → (F_md, u_m), from v = C F − D ẋ.
    pub fn master(
        &self,
        xdot_m: &Vector6<f64>,
        v_m: &Vector6<f64>,
    ) -> (Vector6<f64>, Vector6<f64>) {
        let f = self.c_inv * (v_m + self.d * xdot_m);
        (f, self.a * f + self.b * xdot_m)
    }

    /// Slave transform: (F_s, v_s) → (ẋ_sd, u_s), from v_s = A F + B ẋ.
    pub fn slave(&self, f_s: &Vector6<f64>, v_s: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        let xd = self.b_inv * (v_s - self.a * f_s);
        (xd, self.c * f_s - self.d * xd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dof_transforms_conserve_power() {
        for &(b, x, v) in &[(1.0, 2.0, -0.3), (2000.0, 0.01, 5.0), (0.5, -3.0, 1.0)] {
            let (f, u) = master_transform(b, x, v);
            assert!((f * x - 0.5 * (u * u - v * v)).abs() < 1e-9 * (1.0 + f.abs() * x.abs()));
            let (xd, us) = slave_transform(b, x, v);
            assert!((x * xd - 0.5 * (v * v - us * us)).abs() < 1e-9 * (1.0 + (x * xd).abs()));
            let (pf, px) = port_from_waves(b, u, v);
            assert!((pf - f).abs() < 1e-9 * (1.0 + f.abs()) && (px - x).abs() < 1e-9);
        }
    }

    #[test]
    fn diagonal_matrix_form_equals_six_one_dof_transforms() {
        let b = [1.0, 1.0, 1.0, 2000.0, 2000.0, 2000.0];
        let w = WaveMatrix::diagonal(&b).unwrap();
        let xd = Vector6::new(1.0, -2.0, 0.5, 0.1, -0.2, 0.3);
        let v = Vector6::new(0.3, 0.1, -0.4, 2.0, 1.0, -1.0);
        let (f, u) = w.master(&xd, &v);
        for i in 0..6 {
            let (f1, u1) = master_transform(b[i], xd[i], v[i]);
            assert!((f[i] - f1).abs() < 1e-9 * (1.0 + f1.abs()));
            assert!((u[i] - u1).abs() < 1e-9 * (1.0 + u1.abs()));
        }
    }

    #[test]
    fn non_skew_s_is_rejected() {
        let s = Matrix6::identity();
        assert!(WaveMatrix::new(Matrix6::identity(), s, Matrix6::identity()).is_err());
    }
}
